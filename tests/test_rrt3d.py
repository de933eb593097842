"""3-D warm-start planners (rgrrt3d, smooth3d) and the planar lower bound.

A synthetic volume: a ball of brain (radius 55 mm, 1.5 mm voxels) with a spherical
ventricle of ``avoid`` on the line from a superior entry to a deep target, so a path
must go around it.  Every SOLVED path must pass validate3d *and* an independent check
written here from the analytic geometry (ball and ventricle distances, chord-turning
curvature, normal-plane curvature rate).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stingnlp.errors import InputError
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.planners import registry
from stingnlp.planners.arcs3d import arc_to, planar_lower_bound, reachable, solve_arc
from stingnlp.planners.rrt3d import plan_rgrrt3d
from stingnlp.planners.smooth3d import plan_smooth3d
from stingnlp.probe import Probe
from stingnlp.result import Status
from stingnlp.validate3d import validate3d
from stingnlp.volume import Volume

BRAIN_R = 55.0          #: mm, radius of the ball of brain
VENT_R = 6.0            #: mm
SPACING = 1.5           #: mm per voxel
DIAMETER = 2.0
#: Voxelisation allowance (mm) of the analytic distances: half a voxel diagonal.
VOXEL_TOL = 0.5 * math.sqrt(3) * SPACING
START = Pose3D(0.0, 0.0, BRAIN_R - 2.0, 0.0, 0.0, -1.0)
TARGET = Target3D(5.0, 0.0, -15.0)
#: The ventricle sits on the straight line, 40 % of the way from the entry.
VENT_C = START.position + 0.4 * (TARGET.position - START.position)
PLANNERS = {"rgrrt3d": plan_rgrrt3d, "smooth3d": plan_smooth3d}


def ball_volume(*, ventricle=True, shell=None, everything_avoid=False) -> Volume:
    """Gray-value volume: avoid (255) outside the ball and in the ventricle; ``shell`` =
    (centre, r_in, r_out) adds a closed shell of avoid."""
    n = int(math.ceil(2 * (BRAIN_R + 4) / SPACING)) | 1
    ax = (np.arange(n) - n // 2) * SPACING
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    p = np.stack([x, y, z], axis=-1)
    data = np.full((n, n, n), 51, np.uint8)
    data[np.linalg.norm(p, axis=-1) > BRAIN_R] = 255
    if ventricle:
        data[np.linalg.norm(p - VENT_C, axis=-1) < VENT_R] = 255
    if shell is not None:
        c, r0, r1 = shell
        d = np.linalg.norm(p - np.asarray(c), axis=-1)
        data[(d >= r0) & (d <= r1)] = 255
    if everything_avoid:
        data[:] = 255
    affine = np.diag([SPACING, SPACING, SPACING, 1.0])
    affine[:3, 3] = -(n // 2) * SPACING
    return Volume.from_array(data, affine, probe_diameter=DIAMETER, name="ball")


@pytest.fixture(scope="module")
def vol():
    return ball_volume()


def independent_check(path, probe, start, target, *, rate=True):
    """Geometry checked from the points alone, against the analytic ball and ventricle."""
    p, s = path.points, path.s
    assert np.allclose(p[0], start.position, atol=1e-6)
    assert np.linalg.norm(p[-1] - target.position) <= 0.5
    assert np.allclose(np.diff(s), s[1] - s[0], rtol=1e-6, atol=1e-9)
    rad = 0.5 * probe.diameter
    inner = s > probe.diameter
    assert np.all(np.linalg.norm(p[inner], axis=1) <= BRAIN_R - rad + VOXEL_TOL)
    assert np.all(np.linalg.norm(p - VENT_C, axis=1) >= VENT_R + rad - VOXEL_TOL)
    d = np.diff(p, axis=0)
    h = np.linalg.norm(d, axis=1)
    t = d / h[:, None]
    turn = np.arccos(np.clip(np.sum(t[1:] * t[:-1], axis=1), -1, 1))
    kappa = turn / (0.5 * (h[1:] + h[:-1]))
    assert kappa.max() <= probe.kappa_max * 1.002
    if rate:
        k = (t[1:] - t[:-1]) / (0.5 * (h[1:] + h[:-1]))[:, None]
        dk = np.diff(k, axis=0) / h[1:-1, None]
        tm = t[1:-1]
        normal = dk - np.sum(dk * tm, axis=1)[:, None] * tm
        assert np.linalg.norm(normal, axis=1).max() <= probe.kappa_rate_max * 1.02
    return kappa


# ------------------------------------------------------------------ arcs and bounds
def test_reachable_is_the_torus_test():
    rmin = 35.0
    p, t = np.zeros(3), np.array([0.0, 0.0, 1.0])
    # on the tight circle in any plane containing t: radius exactly rmin (the torus surface)
    for ang in np.linspace(0, 2 * math.pi, 7):
        n = np.array([math.cos(ang), math.sin(ang), 0.0])
        q = rmin * math.sin(1.0) * t + rmin * (1 - math.cos(1.0)) * n
        nn, kappa, phi, length = solve_arc(p, t, q)
        assert kappa == pytest.approx(1 / rmin, rel=1e-9)
        assert phi == pytest.approx(1.0, rel=1e-9)
        assert length == pytest.approx(rmin, rel=1e-9)
        assert np.allclose(nn, n, atol=1e-9)
        assert reachable(p, t, q * 1.01, rmin) and not reachable(p, t, 0.5 * (q + rmin * n), rmin)
    assert not reachable(p, t, -t, rmin)                       # behind
    arc = arc_to(p, t, np.array([3.0, 4.0, 20.0]))
    end, _ = arc.end()
    assert np.allclose(end, [3.0, 4.0, 20.0], atol=1e-9)


def test_planar_lower_bound_closed_forms():
    r = 35.0
    p, t = np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 0.0])
    side = np.array([0.0, 0.0, 1.0])
    assert planar_lower_bound(p, t, p + 50 * t, r) == pytest.approx(50.0)
    assert planar_lower_bound(p, t, p + r * t + r * side, r) == pytest.approx(0.5 * math.pi * r)
    assert planar_lower_bound(p, t, p + 2 * r * side, r) == pytest.approx(math.pi * r)
    # arc then tangent line: q at distance 100 ahead of the turn's centre r·side
    q = p + 100 * t + r * side
    assert planar_lower_bound(p, t, q, r) == pytest.approx(r * math.asin(r / 100) + math.sqrt(100 ** 2 - r ** 2))
    # inside the tight turn (CC): longer than the direct distance, continuous at the circle
    inner = planar_lower_bound(p, t, p + (2 * r - 1e-6) * side, r)
    assert inner == pytest.approx(math.pi * r, rel=1e-3)
    q = p + r * side
    assert planar_lower_bound(p, t, q, r) > math.pi * r
    # invariant under a rotation about t
    q1 = p + 20 * t + 30 * side
    q2 = p + 20 * t + 30 * np.array([1.0, 0.0, 0.0])
    assert planar_lower_bound(p, t, q1, r) == pytest.approx(planar_lower_bound(p, t, q2, r))


def test_planar_lower_bound_matches_dubins_to_a_point():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import dubins

    rng = np.random.default_rng(3)
    for a, b in rng.uniform([-80, 0], [80, 80], (20, 2)):
        ref, _ = dubins.lower_bound((0.0, 0.0, 0.0), (a, b), 35.0)
        lb = planar_lower_bound([0, 0, 0], [1, 0, 0], [a, 0.0, b], 35.0)
        assert lb == pytest.approx(ref, abs=1e-3)


# ------------------------------------------------------------------ planners
@pytest.mark.parametrize("method", sorted(PLANNERS))
@pytest.mark.parametrize("rmin", [35.0])
def test_detour_around_the_ventricle(vol, method, rmin):
    probe = Probe(rmin=rmin, diameter=DIAMETER)
    line = START.position + np.linspace(0, 1, 200)[:, None] * (TARGET.position - START.position)
    assert np.any(np.linalg.norm(line - VENT_C, axis=1) < VENT_R)          # the straight line is blocked
    res = PLANNERS[method](vol, probe, START, TARGET, rng=1)
    assert res.status is Status.SOLVED, res.message
    waive = ("kappa_rate",) if method == "rgrrt3d" else ()
    assert validate3d(res.path, vol, probe, START, TARGET, waive=waive).ok
    independent_check(res.path, probe, START, TARGET, rate=method == "smooth3d")
    off = res.path.points - START.position
    axis = (TARGET.position - START.position) / np.linalg.norm(TARGET.position - START.position)
    lateral = np.linalg.norm(off - np.outer(off @ axis, axis), axis=1).max()
    assert lateral >= VENT_R + 1.0 - VOXEL_TOL                                # it went round
    assert res.path.length >= planar_lower_bound(START.position, START.direction, TARGET.position, rmin) - 1e-6
    assert res.path.length > np.linalg.norm(TARGET.position - START.position)
    assert res.costs["length"] == pytest.approx(res.path.length) and res.costs["min_clearance"] >= 0
    assert "solved" in repr(res)


@pytest.mark.parametrize("method", sorted(PLANNERS))
def test_deterministic_per_seed(vol, method):
    probe = Probe(rmin=35.0, diameter=DIAMETER)
    a = PLANNERS[method](vol, probe, START, TARGET, rng=7)
    b = PLANNERS[method](vol, probe, START, TARGET, rng=7)
    assert a.ok and b.ok
    assert np.array_equal(a.path.points, b.path.points)


def test_cone_target_by_rejection(vol):
    probe = Probe(rmin=35.0, diameter=DIAMETER)
    cone = math.radians(20)
    target = Target3D(0.0, 15.0, -10.0, direction=(0.0, 0.0, -1.0), cone=cone)
    for method, fn in PLANNERS.items():
        res = fn(vol, probe, START, target, rng=0)
        assert res.ok, (method, res.message)
        t_end = res.path.tangents[-1] / np.linalg.norm(res.path.tangents[-1])
        assert math.acos(float(np.clip(-t_end[2], -1, 1))) <= cone + 2e-3


def test_smooth3d_curvature_is_continuous(vol):
    probe = Probe(rmin=35.0, diameter=DIAMETER)
    arcs = plan_rgrrt3d(vol, probe, START, TARGET, rng=1)
    smooth = plan_smooth3d(vol, probe, START, TARGET, rng=1)
    jump = lambda p: np.linalg.norm(np.diff(p.curvature, axis=0), axis=1).max()  # noqa: E731
    assert jump(arcs.path) > 0.5 * probe.kappa_max                  # arcs: κ jumps
    assert jump(smooth.path) <= probe.kappa_rate_max * smooth.path.ds * 1.05
    assert smooth.report.waived == ()


def test_no_path_to_a_sealed_target():
    vol = ball_volume(ventricle=False, shell=((0.0, 0.0, -10.0), 8.0, 12.0))
    probe = Probe(rmin=35.0, diameter=DIAMETER)
    opts = {"max_iter": 600, "max_tries": 1}
    for fn in PLANNERS.values():
        res = fn(vol, probe, START, Target3D(0.0, 0.0, -10.0), rng=0, options=opts)
        assert res.status is Status.NO_PATH and res.path is None


def test_all_avoid_and_start_in_avoid_are_bad_input(vol):
    probe = Probe(rmin=35.0, diameter=DIAMETER)
    everything = ball_volume(everything_avoid=True)
    inside_vent = Pose3D(*VENT_C, 0.0, 0.0, -1.0)
    for method in PLANNERS:
        for v, start in ((everything, START), (vol, inside_vent)):
            res = registry.plan(v, probe, start, TARGET, method=method, rng=0)
            assert res.status is Status.BAD_INPUT and "start" in res.message
        with pytest.raises(InputError, match="options"):
            PLANNERS[method](vol, probe, START, TARGET, options={"bogus": 1})
        with pytest.raises(InputError, match="3-D stingnlp Volume"):
            PLANNERS[method](np.zeros((4, 4)), probe, START, TARGET)


def test_registered_as_3d_methods():
    assert {"rgrrt3d", "smooth3d"} <= set(registry.available_methods(3))
    assert "rgrrt3d" not in registry.methods() and "rgrrt" in registry.methods()      # 2-D by default
    assert {"rgrrt", "rgrrt3d"} <= set(registry.methods(None))
    assert registry.spec("rgrrt3d").waives == ("kappa_rate",) and registry.spec("smooth3d").waives == ()


# ------------------------------------------------------------------ the 3-D benchmark's set-up
def _bench():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import cases3d
    import compare3d

    return cases3d, compare3d


def test_benchmark_cases_are_what_the_issue_asks_for():
    cases3d, _ = _bench()
    cases = cases3d.load()
    assert len(cases) >= 20
    assert {35.0, 50.0, 80.0} <= {c["rmin"] for c in cases}
    assert sum(c["behind_ventricle"] for c in cases) >= 6
    for c in cases:
        start = Pose3D(*c["start"])                      # normalised, finite
        assert abs(np.linalg.norm(c["start"][3:]) - 1) < 1e-5
        assert np.linalg.norm(np.asarray(c["target"]) - start.position) > 20.0


def test_ompl_frame_is_level_with_the_target_in_its_plane():
    _, compare3d = _bench()
    rng = np.random.default_rng(5)
    for _ in range(10):
        start = Pose3D(*rng.normal(size=3) * 20, *rng.normal(size=3))
        target = Target3D(*rng.normal(size=3) * 40)
        rot = compare3d.level_frame(start, target)
        assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-12) and np.linalg.det(rot) > 0
        assert np.allclose(rot @ start.direction, [1, 0, 0], atol=1e-12)
        assert abs((rot @ (target.position - start.position))[2]) < 1e-9


def test_smooth3d_meets_a_fixed_arrival_direction(vol):
    probe = Probe(rmin=35.0, diameter=DIAMETER)
    target = Target3D(0.0, 15.0, -10.0, direction=(0.0, 0.0, -1.0))
    res = plan_smooth3d(vol, probe, START, target, rng=0)
    assert res.ok, res.message
    assert validate3d(res.path, vol, probe, START, target).ok
    t_end = res.path.tangents[-1] / np.linalg.norm(res.path.tangents[-1])
    assert math.acos(float(np.clip(-t_end[2], -1, 1))) <= 1e-3
    independent_check(res.path, probe, START, target)
