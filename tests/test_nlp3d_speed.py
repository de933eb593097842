"""The 3-D NLP's fast derivatives and warm replanning.

The ``taylor`` transcription (:mod:`stingnlp.nlp.taylor`) must give the same f, g, ∇f,
constraint Jacobian and Hessian of the Lagrangian as CasADi's AD of the MX graph, at
arbitrary points and multipliers — exactly, not approximately.  A replan
(:mod:`stingnlp.nlp.warm`) starts from the previous solved curve turned to the tip's
start frame, keeps the probe's curvature at the tip, and returns a valid path.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import math
from dataclasses import replace

from stingnlp.geometry3d import Pose3D
from stingnlp.nlp.models3d import FRAME
from stingnlp.nlp.taylor import FieldTaylor
from stingnlp.nlp.transcription import Transcription
from stingnlp.nlp.warm import moved_duals, remaining_kappa, remaining_values
from stingnlp.planners.nlp3d import DEFAULT_OPTIONS, nlp_field_data, planner_for3d
from stingnlp.probe import Probe
from stingnlp.result import Status
from stingnlp.validate3d import validate3d
from test_rrt3d import DIAMETER, START, TARGET, ball_volume, independent_check

PROBE = Probe(rmin=35.0, diameter=DIAMETER)


@pytest.fixture(scope="module")
def planner():
    return planner_for3d(ball_volume(), PROBE)


def _point(tr, rng):
    """A random interior point of the NLP: positions near the start, unit-ish frames."""
    v = {k: rng.normal(scale=0.3, size=tr.x[k].size) for k in tr.x.names}
    for j, k in enumerate("xyz"):
        v[k] = START.position[j] + rng.normal(scale=5.0, size=tr.x[k].size)
    v["L"] = np.array([40.0])
    return tr.x.pack(v)


@pytest.mark.parametrize("numpy_data", [False, True])
def test_taylor_derivatives_equal_the_mx_ones(planner, numpy_data):
    n = 8
    mx = Transcription(planner.problem, planner.model, planner.fields, n, max_iter=10, tol=1e-6)
    data = nlp_field_data(planner.volume) if numpy_data else None
    ty = Transcription(planner.problem, planner.model, planner.fields, n, max_iter=10, tol=1e-6,
                       derivatives="taylor", field_data=data)
    assert (mx.x.size, mx.g.size, mx.p.size) == (ty.x.size, ty.g.size, ty.p.size)
    rng = np.random.default_rng(4)
    for _ in range(3):
        w, p = _point(mx, rng), rng.uniform(0.1, 1.0, mx.p.size)
        lam_g = rng.normal(size=mx.g.size)
        calls = {"nlp_f": (w, p), "nlp_g": (w, p), "nlp_grad_f": (w, p), "nlp_jac_g": (w, p),
                 "nlp_hess_l": (w, p, 0.7, lam_g)}
        for name, args in calls.items():
            a = mx.solver.get_function(name)(*args)
            b = ty.solver.get_function(name)(*args)
            a, b = (a, b) if isinstance(a, (list, tuple)) else ([a], [b])
            for u, v in zip(a, b):
                u, v = np.asarray(ca.densify(u)), np.asarray(ca.densify(v))
                assert np.allclose(u, v, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(u).max())), name
        # the named cost terms too
        ja, ta = mx.terms(w, p)
        jb, tb = ty.terms(w, p)
        assert ja == pytest.approx(jb, rel=1e-12) and ta == pytest.approx(tb, rel=1e-12)


def test_numpy_field_data_equal_casadi_s_splines_in_and_around_the_grid(planner):
    """SplineTaylor against the CasADi B-splines' values, gradients and Hessians, also
    beyond the grid where CasADi's derivative splines end earlier than the value's."""
    vol = planner.volume
    x = ca.MX.sym("x", 3)
    F = planner.fields(x)
    ref = ca.Function("ref", [x], [ca.vertcat(F, ca.vec(ca.jacobian(F, x)),
                                              *(ca.vec(ca.hessian(F[k], x)[0]) for k in range(2)))])
    lo, hi = vol.bounds
    rng = np.random.default_rng(1)
    pts = lo + (hi - lo) * rng.uniform(-0.4, 1.4, size=(3000, 3))
    a = np.asarray(ref.map(len(pts))(pts.T))
    b = nlp_field_data(vol)(pts)
    scale = np.abs(a).max(axis=1, keepdims=True) + 1e-12
    assert np.all(np.abs(a - b) <= 1e-10 * scale)


def test_taylor_model_is_exact_to_second_order_at_its_point():
    x = ca.MX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[0] - x[1] ** 2))])
    ft = FieldTaylor(f, 2, 3)
    q = ca.SX.sym("q", 2, 3)
    model = ft.model(q)
    q0 = np.array([[0.1, 0.5, -0.3], [1.0, -0.2, 0.4]])
    data = ca.Function("d", [], [ft.data(ca.DM(q0), 2)])()["o0"]
    fn = ca.Function("m", [q, ft.sym], [model, ca.jacobian(model, q), ca.hessian(model[1, 1], q)[0]])
    val, jac, hes = (np.asarray(ca.densify(v)) for v in fn(q0, data))
    y = ca.MX.sym("y", 2, 3)
    ref = ca.horzcat(*(f(y[:, j]) for j in range(3)))
    rfn = ca.Function("r", [y], [ref, ca.jacobian(ref, y), ca.hessian(ref[1, 1], y)[0]])
    rv, rj, rh = (np.asarray(ca.densify(v)) for v in rfn(q0))
    assert np.allclose(val, rv) and np.allclose(jac, rj) and np.allclose(hes, rh)
    # and away from the point it is only a model (so the data must be refreshed per iterate)
    val2 = np.asarray(fn(q0 + 0.5, data)[0])
    assert not np.allclose(val2, np.asarray(rfn(q0 + 0.5)[0]))


@pytest.fixture(scope="module")
def solved(planner):
    return planner.plan(START, TARGET, rng=0)


def _tip(path, at=None, offset=0.3, deg=0.5):
    """A tracking error of ``offset`` mm and ``deg``° at ``at`` mm (default: past the
    ventricle, test_nlp3d.PAST_VENTRICLE)."""
    from test_nlp3d import PAST_VENTRICLE

    i = int(np.searchsorted(path.s, PAST_VENTRICLE * path.length if at is None else at))
    t = path.tangents[i] / np.linalg.norm(path.tangents[i])
    side = np.cross(t, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    rot = math.radians(deg)
    return Pose3D(*(path.points[i] + offset * side), *(t * math.cos(rot) + side * math.sin(rot)))


def test_moved_duals_on_the_same_mesh_are_the_solution_s(planner, solved):
    att = solved.info["attempt"]
    tr = planner.transcription(att.n)
    lam_x, lam_g = moved_duals(att, tr, tr, 0.0, float(att.values["L"][0]))
    # the start multipliers are rebuilt as the costate at s = 0: the rest is unchanged
    keep = np.ones(tr.g.size, bool)
    keep[tr.g.slices["start"]] = False
    assert np.array_equal(lam_x, att.lam_x) and np.array_equal(lam_g[keep], att.lam_g[keep])


def test_remaining_part_starts_in_the_tips_frame_with_the_same_curvature(planner, solved):
    curve, p = solved.info["curve"], solved.path
    tip = _tip(p)
    s0 = float(p.s[int(np.argmin(np.linalg.norm(p.points - tip.position, axis=1)))])
    values, twist = remaining_values(planner.model, curve, s0, 16, tip)
    assert abs(math.hypot(*twist) - 1.0) < 1e-12
    frame0 = np.array([values[k][0] for k in FRAME]).reshape(3, 3).T
    assert np.allclose(frame0, planner.model.start_frame(tip.direction), atol=0.02)   # T is 0.5° off
    assert np.allclose(frame0[:, 1], planner.model.start_frame(tip.direction)[:, 1], atol=1e-2)
    assert np.allclose([values[k][0] for k in "xyz"], tip.position, atol=1e-12)
    # the curvature vector κ1 M1 + κ2 M2 is the previous curve's (a rotation of the frame
    # about T changes its components, not the vector)
    _, F, k = curve(np.array([s0]))
    before = F[0, :, 1] * k[0, 0] + F[0, :, 2] * k[0, 1]
    after = frame0[:, 1] * values["k1"][0] + frame0[:, 2] * values["k2"][0]
    assert np.allclose(before, after, atol=1e-9)
    assert values["L"] == pytest.approx(curve.length - s0)
    # the projection's reference, κ alone: the same numbers
    alone = remaining_kappa(planner.model, curve, s0, 16, tip)
    assert np.array_equal(alone["k1"], values["k1"]) and np.array_equal(alone["k2"], values["k2"])
    grid = s0 + np.linspace(0.0, curve.length - s0, 17)
    full, frames = curve.states(grid), curve.frame_states(grid)
    assert all(np.array_equal(frames[k], full[k]) for k in FRAME)


@pytest.mark.parametrize("project", [True, False])
def test_replan_is_valid_and_keeps_the_tip_curvature(planner, solved, project):
    tip = _tip(solved.path)
    if not project:
        planner = planner_for3d(planner.volume, PROBE, replace(DEFAULT_OPTIONS, replan_project=False))
    r = planner.replan(solved, tip, rng=0)
    assert r.status is Status.SOLVED, r.message
    # the projection, or the warm replan itself: no new trees
    assert r.info["attempts"] == (["projected from the previous optimum"] if project else ["Solve_Succeeded"])
    assert validate3d(r.path, planner.volume, PROBE, tip, TARGET).ok
    independent_check(r.path, PROBE, tip, TARGET)
    # κ does not jump at the tip: the new path starts with the old path's curvature there
    # (the same magnitude; the vector turned only with the tip's 0.5° misalignment)
    p = solved.path
    i = int(np.argmin(np.linalg.norm(p.points - tip.position, axis=1)))
    _, F, k = solved.info["curve"](np.array([p.s[i]]))
    _, G, q = r.info["curve"](np.array([0.0]))
    before = F[0, :, 1] * k[0, 0] + F[0, :, 2] * k[0, 1]
    after = G[0, :, 1] * q[0, 0] + G[0, :, 2] * q[0, 1]
    assert np.linalg.norm(before) > 0.1 * PROBE.kappa_max                 # a curved part: the check bites
    assert np.linalg.norm(after) == pytest.approx(np.linalg.norm(before), rel=1e-6)
    assert np.linalg.norm(after - before) < math.radians(1.0) * np.linalg.norm(before)
