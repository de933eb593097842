"""The 2-D replan's projection (:mod:`stingnlp.planners.nlp_project`): the previous
optimum bent the least to start at the tip, validated like a solve, IPOPT where it fails."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.nlp.models import PlanarCurve
from stingnlp.planners import nlp_project
from stingnlp.planners.nlp import NLPOptions, NLPPlanner

ROOT = Path(__file__).resolve().parents[1]
CASES = {c["name"]: c for c in json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]}
#: J of a projected replan against IPOPT's from the same tip (it is not re-optimised:
#: measured at most +2.3 % on the regression cases' feasible tips)
J_RTOL = 0.03


def _tip(path, s=5.0, offset=1.0, dtheta=0.05):
    i = int(np.searchsorted(path.s, s))
    n = path.theta[i] + math.pi / 2
    return sn.Pose(path.x[i] + offset * math.cos(n), path.y[i] + offset * math.sin(n), path.theta[i] + dtheta)


def _solved(name):
    c = CASES[name]
    cs = sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{c['map']}.png")
    planner = NLPPlanner(cs, sn.Probe(rmin=c["rmin"]))
    target = sn.Target(*c["target"], heading=c.get("target_heading"))
    res = planner.plan(c["start"], target, rng=0)
    assert res.ok, res.message
    return planner, res, target


@pytest.fixture(scope="module")
def fixed_heading():
    return _solved("coronal-fixed-heading")


@pytest.mark.parametrize("offset, dtheta", [(1.0, 0.05), (-1.0, -0.05)])
def test_a_projected_replan_is_valid_and_close_to_ipopts(fixed_heading, offset, dtheta):
    planner, res, target = fixed_heading
    tip = _tip(res.path, offset=offset, dtheta=dtheta)
    r = planner.replan(res, tip)
    assert r.ok and r.info.get("projected"), r.message
    assert sn.validate(r.path, planner.cspace, planner.probe, tip, target, ds=0.5).ok
    # it starts at the tip and arrives on the fixed heading
    assert (r.path.x[0], r.path.y[0], r.path.theta[0]) == pytest.approx((tip.x, tip.y, tip.theta), abs=1e-9)
    assert math.remainder(r.path.theta[-1] - target.heading, 2 * math.pi) == pytest.approx(0.0, abs=nlp_project.TOL_RAD)
    ipopt = NLPPlanner(planner.cspace, planner.probe, options=NLPOptions(replan_project=False)).replan(res, tip)
    assert ipopt.ok and not ipopt.info.get("projected")
    assert ipopt.info["objective"] <= r.info["objective"] <= ipopt.info["objective"] * (1 + J_RTOL)
    # deterministic, and a replan from the projected result is projected again
    again = planner.replan(res, tip)
    np.testing.assert_array_equal(again.path.points, r.path.points)
    later = planner.replan(r, _tip(r.path, s=5.0, offset=0.3, dtheta=0.0))
    assert later.ok and later.info.get("projected")


def test_the_projection_holds_the_bounds_and_its_values_are_a_consistent_solution(fixed_heading):
    planner, res, target = fixed_heading
    tip = _tip(res.path, offset=1.0, dtheta=0.05)
    i = int(np.argmin(np.hypot(res.path.x - tip.x, res.path.y - tip.y)))
    curve = res.info["curve"]
    n = planner._n_for(curve.length - res.path.s[i])
    v = nlp_project.project(planner, curve, float(res.path.s[i]), (tip.x, tip.y, tip.theta), target, n)
    probe = planner.probe
    assert np.max(np.abs(v["kappa"])) <= probe.kappa_max * (1 + 1e-12)
    assert np.max(np.abs(v["u"])) <= probe.kappa_rate_max * (1 + 1e-9)
    assert (v["x"][-1], v["y"][-1]) == pytest.approx((target.x, target.y), abs=nlp_project.TOL_MM)
    # each node is where the exact curve of the interval before it ends (no defect)
    c = PlanarCurve(v)
    s = np.arange(1, n + 1) * c.h
    x, y, th, k = c._eval(np.arange(n), np.full(n, c.h))
    assert np.allclose(x, v["x"][1:], atol=1e-10) and np.allclose(y, v["y"][1:], atol=1e-10)
    assert np.allclose(th, v["theta"][1:], atol=1e-12) and np.allclose(k, v["kappa"][1:], atol=1e-15)
    assert s[-1] == pytest.approx(v["L"])
    # κ(0) pinned when asked
    pinned = nlp_project.project(planner, curve, float(res.path.s[i]), (tip.x, tip.y, tip.theta), target, n,
                                 kappa0=0.0)
    assert pinned["kappa"][0] == 0.0


def test_where_the_projection_is_not_valid_ipopt_replans(fixed_heading, monkeypatch):
    planner, res, target = fixed_heading
    tip = _tip(res.path, offset=1.0, dtheta=0.05)
    project = nlp_project.project

    def into_the_wall(*a, **kw):          # a projection that leaves the map: the validator refuses it
        v = project(*a, **kw)
        return dict(v, x=v["x"] - 500.0)

    monkeypatch.setattr(nlp_project, "project", into_the_wall)
    r = planner.replan(res, tip)
    assert r.ok and not r.info.get("projected") and r.info.get("iterations", 0) > 0, r.message
    assert sn.validate(r.path, planner.cspace, planner.probe, tip, target, ds=0.5).ok
    monkeypatch.setattr(nlp_project, "project", lambda *a, **kw: None)      # no convergence
    r = planner.replan(res, tip)
    assert r.ok and not r.info.get("projected")


def test_after_a_chain_of_projections_the_replan_reoptimises(fixed_heading, monkeypatch):
    planner, res, target = fixed_heading
    monkeypatch.setattr(nlp_project, "PROJECT_CHAIN", 2)
    r, depths = res, []
    for k in range(3):
        r = planner.replan(r, _tip(r.path, s=2.0, offset=0.2, dtheta=0.0))
        assert r.ok, r.message
        depths.append(r.info.get("projected"))
    assert depths == [1, 2, None]
    assert r.info["iterations"] > 0          # IPOPT's


# ---------------------------------------------------------------------- 3-D
@pytest.fixture(scope="module")
def ball():
    from dataclasses import replace as _replace

    from stingnlp.planners.nlp3d import DEFAULT_OPTIONS, planner_for3d
    from test_rrt3d import DIAMETER, START, TARGET, ball_volume

    vol = ball_volume()
    probe = sn.Probe(rmin=35.0, diameter=DIAMETER)
    planner = planner_for3d(vol, probe)
    res = planner.plan(START, TARGET, rng=0)
    assert res.ok, res.message
    return planner, planner_for3d(vol, probe, _replace(DEFAULT_OPTIONS, replan_project=False)), res, TARGET


def _tip3d(path):
    from test_nlp3d_speed import _tip      # past the ventricle, 0.3 mm and 0.5° off

    return _tip(path)


def test_a_projected_3d_replan_is_valid_holds_the_discs_and_keeps_the_tip_curvature(ball):
    from stingnlp.validate3d import validate3d
    from test_rrt3d import independent_check

    planner, ipopt, res, target = ball
    tip = _tip3d(res.path)
    r = planner.replan(res, tip, rng=0)
    assert r.ok and r.info.get("projected") == 1, r.message
    probe = planner.probe
    assert validate3d(r.path, planner.volume, probe, tip, target).ok
    independent_check(r.path, probe, tip, target)
    curve = r.info["curve"]
    # the discs to the projection's tolerance (on the squares)
    assert np.max(np.hypot(curve.k[:, 0], curve.k[:, 1])) <= probe.kappa_max * math.sqrt(1 + nlp_project.TOL_DISC)
    assert np.max(np.hypot(curve.u[:, 0], curve.u[:, 1])) <= probe.kappa_rate_max * math.sqrt(1 + nlp_project.TOL_DISC)
    # κ(0) is the previous curve's at the tip (the probe's curvature cannot jump)
    p = res.path
    i = min(int(np.argmin(np.linalg.norm(p.points - tip.position, axis=1))), len(p.s) - 3)
    _, F, k = res.info["curve"](np.array([p.s[i]]))
    _, G, q = curve(np.array([0.0]))
    before = F[0, :, 1] * k[0, 0] + F[0, :, 2] * k[0, 1]
    after = G[0, :, 1] * q[0, 0] + G[0, :, 2] * q[0, 1]
    assert np.linalg.norm(after) == pytest.approx(np.linalg.norm(before), rel=1e-6)
    # J near the re-optimised replan's (here below it: the 3-D IPOPT stops at tol 1e-4)
    other = ipopt.replan(res, tip, rng=0)
    assert other.ok and not other.info.get("projected")
    assert r.info["objective"] <= other.info["objective"] * (1 + J_RTOL)


def test_a_3d_projection_that_fails_falls_back_to_ipopt(ball, monkeypatch):
    planner, _, res, target = ball
    monkeypatch.setattr(nlp_project, "project3d", lambda *a, **kw: None)
    r = planner.replan(res, _tip3d(res.path), rng=0)
    assert r.ok and not r.info.get("projected") and r.info["attempts"][0].startswith("Solve_Succeeded")
