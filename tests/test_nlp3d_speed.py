"""The 3-D NLP's fast derivatives and warm replanning.

The ``taylor`` transcription (:mod:`stingnlp.nlp.taylor`) must give the same f, g, ∇f,
constraint Jacobian and Hessian of the Lagrangian as CasADi's AD of the MX graph, at
arbitrary points and multipliers — exactly, not approximately.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from stingnlp.nlp.taylor import FieldTaylor
from stingnlp.nlp.transcription import Transcription
from stingnlp.planners.nlp3d import planner_for3d
from stingnlp.probe import Probe
from test_rrt3d import DIAMETER, START, ball_volume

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


def test_taylor_derivatives_equal_the_mx_ones(planner):
    n = 8
    mx = Transcription(planner.problem, planner.model, planner.fields, n, max_iter=10, tol=1e-6)
    ty = Transcription(planner.problem, planner.model, planner.fields, n, max_iter=10, tol=1e-6,
                       derivatives="taylor")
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
