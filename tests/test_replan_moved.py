"""The 2-D whole-remainder replan starts IPOPT from the previous multipliers moved
along s onto the remainder's mesh (:func:`stingnlp.planners.nlp_replan.moved_duals_2d`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners import nlp_replan
from stingnlp.planners.nlp import NLPOptions, NLPPlanner

ROOT = Path(__file__).resolve().parents[1]


def _tip(path, s=5.0, offset=1.0, dtheta=0.05):
    i = int(np.searchsorted(path.s, s))
    n = path.theta[i] + math.pi / 2
    return sn.Pose(path.x[i] + offset * math.cos(n), path.y[i] + offset * math.sin(n), path.theta[i] + dtheta)


@pytest.fixture(scope="module")
def case2d():
    c = next(c for c in json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]
             if c["name"] == "coronal-curved-r50")
    planner = NLPPlanner(sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{c['map']}.png"), sn.Probe(rmin=c["rmin"]))
    target = sn.Target(*c["target"], heading=c["target_heading"])
    res = planner.plan(c["start"], target, rng=0)
    assert res.ok, res.message
    return planner, res, target


def test_moved_duals_from_the_start_are_the_previous_ones(case2d):
    # from the path's own start the remainder is the whole path: nothing moves
    planner, res, target = case2d
    att = res.info["attempt"]
    tr = planner.transcription(att.n)
    p = res.path
    start = sn.Pose(float(p.x[0]), float(p.y[0]), float(p.theta[0]))
    lam_x, lam_g = nlp_replan.moved_duals_2d(planner, att, tr, p, start, target)
    L = float(att.values["L"][0])
    assert abs(p.length - L) < 1e-6 * L                     # the dense path is the solved curve
    assert np.allclose(lam_x, att.lam_x, rtol=1e-6, atol=1e-12)
    assert np.allclose(lam_g, att.lam_g, rtol=1e-6, atol=1e-12)


def test_moved_duals_further_along_are_not_the_previous_ones(case2d):
    # 20 mm along, the multipliers of the node blocks are resampled: they must differ
    planner, res, target = case2d
    att = res.info["attempt"]
    tr = planner.transcription(att.n)
    p = res.path
    i = int(np.searchsorted(p.s, 20.0))
    tip = sn.Pose(float(p.x[i]), float(p.y[i]), float(p.theta[i]))
    lam_x, lam_g = nlp_replan.moved_duals_2d(planner, att, tr, p, tip, target)
    assert lam_g.shape == att.lam_g.shape and np.all(np.isfinite(lam_g))
    assert not np.allclose(lam_g, att.lam_g, rtol=1e-3, atol=1e-9)


def test_whole_remainder_replan_from_moved_duals_is_valid(case2d):
    # no window: the whole remainder is re-solved from the moved multipliers
    planner, res, target = case2d
    whole = NLPPlanner(planner.cspace, planner.probe, options=NLPOptions(replan_window=0.0, replan_project=False))
    prev = whole.plan(res.start, target, rng=0)
    tip = _tip(prev.path, offset=-1.0, dtheta=-0.05)
    r = whole.replan(prev, tip)
    assert r.ok, r.message
    assert "window" not in r.info
    assert sn.validate(r.path, whole.cspace, whole.probe, r.start, target, ds=0.5).ok


@pytest.fixture(scope="module")
def around_ventricle():
    c = next(c for c in json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]
             if c["name"] == "coronal-around-ventricle")
    # on the 2 mm mesh (N = 40) the optimum leaves a junction that qualifies for the
    # window (κ ≤ 0.5 κmax for 5 mm either side); the default 4 mm one's does not
    planner = NLPPlanner(sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{c['map']}.png"), sn.Probe(rmin=c["rmin"]),
                         options=NLPOptions(spacing=2.0, n_min=24, replan_project=False))
    target = sn.Target(*c["target"], heading=c.get("target_heading"))
    res = planner.plan(c["start"], target, rng=0)
    assert res.ok, res.message
    return planner, res, target


def test_window_replan_is_solved_on_the_window(around_ventricle):
    planner, res, target = around_ventricle
    tip = _tip(res.path, offset=-1.0, dtheta=0.05)
    r = planner.replan(res, tip)
    assert r.ok and r.info.get("window") == planner.options.replan_window
    assert r.info["iterations"] <= nlp_replan.WINDOW_MAX_ITER
    assert sn.validate(r.path, planner.cspace, planner.probe, r.start, target, ds=0.5).ok
    # validated on its exact curve: the window's, then the previous one from the junction
    cur = r.info["curve"]
    assert isinstance(cur, nlp_replan.SplicedCurve) and cur.length == pytest.approx(r.path.length, abs=1e-9)
    s = np.linspace(0.0, cur.length, int(cur.length / 0.01) + 1)
    x, y, th, k = cur(s)
    # no gap or kink at the junction (at the mesh nodes, the NLP's defects: ~1e-7 mm)
    assert np.allclose(np.hypot(np.diff(x), np.diff(y)), np.diff(s), rtol=0.0, atol=1e-6)
    after = s > cur.head.length
    assert np.allclose(k[after], res.info["curve"](s[after] - cur.head.length + cur.s_join)[3], rtol=0.0, atol=1e-12)
    assert np.allclose(np.column_stack(cur(r.path.s)), np.column_stack([r.path.x, r.path.y, r.path.theta, r.path.kappa]),
                       rtol=0.0, atol=1e-12)
    rep = sn.validate(r.path, planner.cspace, planner.probe, r.start, target, ds=0.5, dense=(s, x, y, th, k))
    assert rep.ok, rep


def test_window_iterations_are_capped_then_the_remainder_is_solved(around_ventricle, monkeypatch):
    # one iteration cannot solve the window: the replan must fall through to the whole
    # remainder and still return a valid path
    planner, res, target = around_ventricle
    monkeypatch.setattr(nlp_replan, "WINDOW_MAX_ITER", 1)
    tip = _tip(res.path, offset=-1.0, dtheta=0.05)
    r = planner.replan(res, tip)
    assert r.ok, r.message
    assert "window" not in r.info
    assert sn.validate(r.path, planner.cspace, planner.probe, r.start, target, ds=0.5).ok
    assert 1 in planner._capped                     # the window's solver, capped, cached apart
