"""A replan's warm start has c_min seated at the smallest of its rows, with the multiplier
stationarity asks for (:meth:`stingnlp.nlp.transcription.Transcription.seat_epigraphs`,
used by :func:`stingnlp.nlp.refine.solve_refined` on a solve from a previous solution's
multipliers)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.nlp import refine
from stingnlp.planners.nlp import NLPOptions, NLPPlanner

ROOT = Path(__file__).resolve().parents[1]
#: How far below its smallest row a converged c_min may sit (mm): IPOPT stops with the
#: row's slack times its multiplier of the order of its tolerance (1e-6); measured 1.1e-6
#: and 2.0e-5 on the 4 mm mesh, from arc warm starts 1e-9 mm apart (Hermite-resampled
#: and exact)
SOLVED_SLACK = 5e-5
CASE = next(c for c in json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]
            if c["name"] == "coronal-curved-r50")


def _planner(**options):
    cspace = sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{CASE['map']}.png")
    return NLPPlanner(cspace, sn.Probe(rmin=CASE["rmin"]), options=NLPOptions(replan_window=0.0, replan_project=False, **options))


@pytest.fixture(scope="module")
def solved():
    planner = _planner()
    target = sn.Target(*CASE["target"], heading=CASE["target_heading"])
    res = planner.plan(CASE["start"], target, rng=0)
    assert res.ok, res.message
    return planner, res, target


def _rows(tr, values, p):
    """f of the reward rows (the rewarded clearances) and ∂J/∂c_min at ``values``."""
    w = tr.pack(values)
    g_of, grad_of = tr.solver.get_function("nlp_g"), tr.solver.get_function("nlp_grad_f")
    j = tr.x.slices["cmin"].start
    g = np.asarray(g_of(w, p)).ravel()
    return g[tr.g.slices["reward"]] + w[j], float(np.asarray(grad_of(w, p)[1]).ravel()[j])


def test_an_optimum_is_left_as_it_is(solved):
    planner, res, _ = solved
    att = res.info["attempt"]
    tr = planner.transcription(att.n)
    values, (lam_x, lam_g) = tr.seat_epigraphs(att.values, att.p, att.duals)
    assert abs(float(values["cmin"]) - float(att.values["cmin"][0])) < SOLVED_SLACK
    assert np.array_equal(lam_x, att.lam_x) and np.array_equal(lam_g, att.lam_g)


def test_an_offset_cmin_is_seated_at_the_smallest_row_with_stationarity_held(solved):
    planner, res, _ = solved
    att = res.info["attempt"]
    tr = planner.transcription(att.n)
    off = dict(att.values, cmin=att.values["cmin"] - 2.0)      # e.g. a clearance on the part passed
    values, (lam_x, lam_g) = tr.seat_epigraphs(off, att.p, att.duals)
    f, grad = _rows(tr, values, att.p)
    assert float(values["cmin"]) == pytest.approx(f.min(), abs=1e-12)
    assert float(values["cmin"]) == pytest.approx(float(att.values["cmin"][0]), abs=SOLVED_SLACK)
    rows, j = tr.g.slices["reward"], tr.x.slices["cmin"].start
    assert np.count_nonzero(lam_g[rows]) == 1 and lam_g[rows][np.argmin(f)] < 0      # a lower bound, active
    assert grad - lam_g[rows].sum() + lam_x[j] == pytest.approx(0.0, abs=1e-15)
    # nothing else moved
    others = np.ones(lam_g.size, bool)
    others[rows] = False
    assert np.array_equal(lam_g[others], att.lam_g[others])


def test_a_cmin_above_its_cap_sits_on_the_bound_which_carries_the_multiplier():
    planner = _planner(clearance_cap=1.0)        # below the path's smallest rewarded clearance (1.47 mm)
    target = sn.Target(*CASE["target"], heading=CASE["target_heading"])
    res = planner.plan(CASE["start"], target, rng=0)
    assert res.ok, res.message
    att = res.info["attempt"]
    tr = planner.transcription(att.n)
    off = dict(att.values, cmin=att.values["cmin"] - 0.5)
    values, (lam_x, lam_g) = tr.seat_epigraphs(off, att.p, att.duals)
    f, grad = _rows(tr, values, att.p)
    j = tr.x.slices["cmin"].start
    assert f.min() > 1.0 and float(values["cmin"]) == 1.0
    assert not np.any(lam_g[tr.g.slices["reward"]]) and lam_x[j] == pytest.approx(-grad) and lam_x[j] > 0


def test_a_seated_replan_reaches_the_same_optimum(solved, monkeypatch):
    planner, res, target = solved
    i = int(np.searchsorted(res.path.s, 5.0))
    nrm = res.path.theta[i] + math.pi / 2
    tip = sn.Pose(res.path.x[i] + math.cos(nrm), res.path.y[i] + math.sin(nrm), res.path.theta[i] + 0.05)
    seated = planner.replan(res, tip)
    monkeypatch.setattr(refine, "SEAT_EPIGRAPHS", False)
    plain = planner.replan(res, tip)
    for r in (seated, plain):
        assert r.ok, r.message
        assert sn.validate(r.path, planner.cspace, planner.probe, tip, target, ds=0.5).ok
    assert seated.info["objective"] == pytest.approx(plain.info["objective"], rel=1e-6)
