"""NLP fields on their own grid (stingnlp.fields) and on fine maps (issue 8, section 5)."""

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

import stingnlp as sn
from stingnlp import fields
from stingnlp.cspace import PAD, RISK_SIGMA_MM

CORONAL = Path(__file__).resolve().parents[1] / "maps" / "coronal.png"

#: B-spline evaluation at a node reproduces the node's value to rounding.
NODE_TOL = 1e-9


def evaluate(f, pts):
    return np.array([np.asarray(f(list(p))).ravel() for p in pts])


@pytest.mark.parametrize("shape", [(9,), (7, 11), (6, 8, 5)])
def test_bspline_interpolates_every_node_in_any_dimension(shape):
    rng = np.random.default_rng(len(shape))
    d = len(shape)
    values = rng.normal(size=shape + (2,))
    origin = rng.uniform(-5, 5, d)
    spacing = rng.uniform(0.3, 2.0, d)
    f = fields.bspline_function("f", values, origin, spacing)
    idx = np.array([rng.integers(0, n, 12) for n in shape]).T
    got = evaluate(f, origin + idx * spacing)
    assert got == pytest.approx(values[tuple(idx.T)], abs=NODE_TOL)
    # one channel without a channel axis: the same first channel
    f1 = fields.bspline_function("f1", values[..., 0], origin, spacing)
    assert evaluate(f1, origin + idx * spacing)[:, 0] == pytest.approx(values[tuple(idx.T)][:, 0], abs=NODE_TOL)


@pytest.mark.parametrize("oblique", [False, True])
@pytest.mark.parametrize("shape", [(7, 11), (6, 8, 5)])
def test_spline_taylor_equals_casadi_s_spline_derivatives_in_and_around_the_grid(shape, oblique):
    """SplineTaylor's values, gradients and Hessians against CasADi's B-spline and its
    AD, inside the grid and up to four nodes beyond it (where CasADi's derivative splines
    end earlier than the value's), for d = 2 and 3 and two channels; on an axis-aligned
    grid and on one rotated in world space (the chain rule by matrices, not elementwise);
    at points all inside the grid too (no basis masked); and the NLPs' SX kernel of the
    same arithmetic (:mod:`stingnlp.nlp.spline_kernel`)."""
    import casadi as ca

    rng = np.random.default_rng(len(shape) + 10)
    d = len(shape)
    values = rng.normal(size=shape + (2,))
    origin = rng.uniform(-5, 5, d)
    spacing = rng.uniform(0.3, 2.0, d)
    f = fields.bspline_function("f", values, origin, spacing)
    coef, M, b0 = fields.bspline_coefficients(values, origin, spacing)
    rot = np.linalg.qr(rng.normal(size=(d, d)))[0] if oblique else np.eye(d)
    data = fields.SplineTaylor([(coef, np.asarray(M) @ rot, b0)])       # x -> the grid's y = rot x
    x = ca.MX.sym("x", d)
    F = f(ca.DM(rot) @ x)
    ref = ca.Function("ref", [x], [ca.vertcat(F, ca.vec(ca.jacobian(F, x)),
                                              *(ca.vec(ca.hessian(F[k], x)[0]) for k in range(2)))])
    lo = origin - 4 * spacing
    hi = origin + (np.array(shape) + 3) * spacing
    inner = rng.uniform(origin + spacing, origin + (np.array(shape) - 2) * spacing, size=(50, d))
    g = data._grids[0]
    # up to half a node below or above the second derivative's range: some bases masked
    edges = [(rng.uniform(g.lo[2] - a, g.hi[2] + b, size=(500, d)) - g.b) @ np.linalg.inv(g.MT)
             for a, b in ((0.5, 0.0), (0.0, 0.5))]
    for pts in (rng.uniform(lo, hi, size=(2000, d)) @ rot, inner @ rot, *edges):   # rot x: the grid's points
        a = np.asarray(ref.map(len(pts))(pts.T))
        b = data(pts)
        assert b.shape == ((1 + d + d * d) * 2, len(pts))
        scale = np.abs(a).max(axis=1, keepdims=True) + 1e-12
        assert np.all(np.abs(a - b) <= 1e-10 * scale)
        # the NLPs' kernel of the same arithmetic in SX (numpy only looks up), as its
        # compiled twin runs it (:mod:`stingnlp.nlp.codegen`; tests/test_codegen.py)
        out = np.full((len(pts), d + b.shape[0]), np.nan)
        data.filler(len(pts), "off", vm=True)(pts, out)
        assert np.all(np.isnan(out[:, :d]))
        assert np.all(np.abs(a - out[:, d:].T) <= 1e-10 * scale)


def test_bspline_is_smooth_between_nodes():
    # a smooth function sampled at 0.5 spacing: the interpolant is within 1e-3 of it
    # away from the boundary (the cubic B-spline's error is O(h⁴ f''''))
    x = np.arange(0, 10.01, 0.5)
    y = np.arange(0, 8.01, 0.5)
    g = lambda a, b: np.sin(0.5 * a) * np.cos(0.3 * b)  # noqa: E731
    f = fields.bspline_function("g", g(*np.meshgrid(x, y, indexing="ij")), (0.0, 0.0), (0.5, 0.5))
    pts = np.random.default_rng(1).uniform(2, 6, (20, 2))
    assert evaluate(f, pts)[:, 0] == pytest.approx(g(pts[:, 0], pts[:, 1]), abs=1e-3)


def test_bspline_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="expected 2-D values"):
        fields.bspline_function("f", np.zeros((3, 3, 3, 3)), (0, 0), (1, 1))


@pytest.mark.parametrize("half", [0, 1, 3])
def test_box_mean_against_brute_force(half):
    rng = np.random.default_rng(half)
    img = rng.integers(0, 6, (17, 23)).astype(np.uint8)
    rows = np.arange(-4, 21, 3)
    cols = np.arange(-5, 27, 4)
    padded = np.pad(img.astype(float), 40, constant_values=5.0)
    ref = np.array([[padded[r + 40 - half: r + 41 + half, c + 40 - half: c + 41 + half].mean() for c in cols]
                    for r in rows])
    assert fields.box_mean(img, (rows, cols), half, 5.0) == pytest.approx(ref, abs=1e-12)
    # the generic (numpy) path of any dimension agrees with the 2-D OpenCV one
    assert fields.box_mean(img.astype(np.int64), (rows, cols), half, 5.0) == pytest.approx(ref, abs=1e-12)


def test_smoothing_at_step_one_is_the_pixel_gaussian():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 6, (30, 25)).astype(np.uint8)
    rows, cols = np.arange(-PAD, 30 + PAD), np.arange(-PAD, 25 + PAD)
    got = fields.smoothed_on_grid(img, (rows, cols), 1, 1.5, 5.0)
    ref = ndimage.gaussian_filter(np.pad(img.astype(float), PAD, constant_values=5.0), 1.5, mode="nearest")
    assert np.array_equal(got, ref)


def test_field_step():
    assert fields.field_step(1.0) == 1
    assert fields.field_step(0.5) == 1
    assert fields.field_step(0.25) == 2
    assert fields.field_step(0.0375) == 13
    assert fields.field_step(0.1, target=0.0) == 1


# ------------------------------------------------------------------ fields of a fine map
@pytest.fixture(scope="module")
def fine():
    """The coronal map ×7 (0.143 mm/px): fields every 3 pixels (0.43 mm)."""
    return sn.ConfigurationSpace.from_image(CORONAL).upsampled(7)


def test_one_mm_maps_keep_the_pixel_grid():
    cs = sn.ConfigurationSpace.from_image(CORONAL)
    assert cs.field_step == 1
    (x0, y0), h, shape = cs.field_grid
    assert (x0, y0, h) == (-PAD, -PAD, 1.0) and shape == (150 + 2 * PAD, 150 + 2 * PAD)


def test_fine_map_fields_sit_on_pixel_centres(fine):
    assert fine.field_step == 3
    (x0, y0), h, (nr, nc) = fine.field_grid
    assert h == pytest.approx(3 / 7) and x0 == pytest.approx(-PAD * 3 / 7)
    # the grid covers the map box with PAD nodes to spare
    xmin, xmax, ymin, ymax = fine.extent
    assert x0 + (nc - 1 - PAD) * h >= xmax - h and y0 + (nr - 1 - PAD) * h >= ymax - h
    # at its nodes the clearance spline is the validator's pixel clearance
    rng = np.random.default_rng(0)
    i = rng.integers(0, 1050 // 3, 30)
    j = rng.integers(0, 1050 // 3, 30)
    x, y = 3 * j * fine.resolution, 3 * i * fine.resolution
    got = evaluate(fine.clearance_function, np.column_stack([x, y]))[:, 0]
    assert got == pytest.approx(fine.clearance[3 * i, 3 * j], abs=NODE_TOL)


def test_fine_map_fields_follow_the_pixel_fields(fine):
    rng = np.random.default_rng(1)
    pts = rng.uniform(10, 140, (300, 2))
    f = evaluate(fine.fields_function, pts)
    # clearance: within 0.3 node spacings (0.13 mm) of the exact pixel clearance, and
    # over it by at most 0.2 spacings in free space — inside the NLP's 0.3 mm margin
    # (between nodes the spline rounds the distance field's ridges and corners; on a
    # 1 mm map, whose fields are on its 1 mm pixels, the same bounds are in mm)
    h = fine.field_grid[1]
    clr = fine.clearance_at(pts[:, 0], pts[:, 1])
    assert np.abs(f[:, 0] - clr).max() < 0.3 * h
    free = clr > 0
    assert free.sum() > 100 and (f[free, 0] - clr[free]).max() < 0.2 * h
    # risk: the same σ = 1.5 mm blur as on the pixels, to within 1 % of the risk range
    row, col = fine.world_to_pixel(pts[:, 0], pts[:, 1])
    ref = ndimage.map_coordinates(fine.risk_smooth, [row, col], order=1)
    assert np.abs(f[:, 1] - ref).max() < 0.01
    assert RISK_SIGMA_MM / fine.field_grid[1] > 3      # the grid resolves the blur


def test_default_case_on_a_fine_map_plans_the_same_path(fine):
    from stingnlp.planners.nlp import planner_for

    coarse = sn.ConfigurationSpace.from_image(CORONAL)
    dc = coarse.meta["default_case"]
    probe = sn.Probe(rmin=35.0, diameter=2.0, kappa_rate_max=0.002)
    start, target = sn.Pose(*dc["start"]), sn.Target(*dc["target"])
    ref = planner_for(coarse, probe).plan(start, target, rng=0)
    r = planner_for(fine, probe).plan(start, target, rng=0)
    assert r.status is sn.Status.SOLVED
    assert sn.validate(r.path, fine, probe, start, target).ok
    # the map is the same anatomy shifted by < half a 1 mm pixel: the same path class,
    # lengths within 0.5 mm and risk integrals within 3 %
    assert r.costs["length"] == pytest.approx(ref.costs["length"], abs=0.5)
    assert r.costs["risk"] == pytest.approx(ref.costs["risk"], rel=0.03)


def test_window_field_is_the_2d_truncated_gaussian():
    cs = sn.ConfigurationSpace.from_image(CORONAL)
    dc = 5.0
    r = 5
    k = np.arange(-r, r + 1)
    g = np.exp(-0.5 * (k / 2.5) ** 2)
    G = np.outer(g, g)
    G /= G.sum()
    img = np.pad(np.asarray(cs.obstacle, float), PAD + r, constant_values=1.0)
    ref = np.clip(ndimage.correlate(img, G, mode="constant", cval=1.0)[r:-r, r:-r], 0, 1)
    assert cs.window_field(dc) == pytest.approx(ref, abs=1e-12)
    f = cs.pixel_field_function("w", cs.window_field(dc))
    assert float(f([40.0, 60.0])) == pytest.approx(ref[60 + PAD, 40 + PAD], abs=NODE_TOL)
