"""The NLP's problem description and its transcription: the layout table, the bounds of
every block, the two user extensions (an extra cost term, an extra path constraint), the
solver state (:class:`Attempt`) that replanning reads, determinism given the rng, and
the dense evaluator of the solved curve."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.nlp import (Attempt, Block, Constraint, CostTerm, Layout, PathConstraint, PlanarModel, Transcription, integral,
                          keep_away, near_point_cost, standard_problem)
from stingnlp.nlp.problem import MAX_LENGTH_MM, MIN_LENGTH_MM
from stingnlp.planners.nlp import NLPOptions, NLPPlanner

from conftest import MAPS

START, TARGET = (12.0, 52.0, 0.412486), (48.0, 94.0)     # the coronal default case
#: How close (mm) an active keep-away constraint holds the path to its distance.
ACTIVE_TOL_MM = 0.05
#: The end node is the NLP's own, the curve integrates to it: they agree to IPOPT's
#: constraint tolerance (1e-6 of the scaled problem).
DEFECT_TOL = 1e-7
#: IPOPT relaxes bounds slightly (bound_relax_factor 1e-8, absolute in the scaled problem).
BOUND_RTOL = 1e-5


@pytest.fixture(scope="module")
def coronal_map():
    return sn.ConfigurationSpace.from_image(MAPS / "coronal.png")


@pytest.fixture(scope="module")
def base(coronal_map):
    """The default case planned once (seed 0) from RG-RRT warm starts (the extensions
    below were measured from its warm start): the reference for the extensions."""
    res = NLPPlanner(coronal_map, sn.Probe(rmin=35.0), options=NLPOptions(warm_start="rgrrt")).plan(
        START, TARGET, rng=0)
    assert res.ok, res.message
    return res


def _beside(path, s, offset):
    """The point ``offset`` mm to the left of the path at arc length ``s``."""
    i = int(np.searchsorted(path.s, s))
    return (path.x[i] - offset * math.sin(path.theta[i]), path.y[i] + offset * math.cos(path.theta[i]))


def _distance(path, point):
    return float(np.min(np.hypot(path.x - point[0], path.y - point[1])))


# ---------------------------------------------------------------------- layout table
def test_layout_packs_and_unpacks_by_name():
    lay = Layout([Block("L", 1, 0.0, 5.0, guess=1.0), Block("x", 3, -1.0, 1.0), Block("u", 2, "lim", 4.0)])
    assert lay.size == 6 and lay.slices["x"] == slice(1, 4) and lay.slices["u"] == slice(4, 6)
    v = lay.pack({"x": [0.1, 0.2, 0.3], "u": 7.0})
    assert v.tolist() == [1.0, 0.1, 0.2, 0.3, 7.0, 7.0]          # L took its guess; u broadcast
    back = lay.unpack(v)
    assert back["x"].tolist() == [0.1, 0.2, 0.3] and lay.pack(back).tolist() == v.tolist()
    lo, hi = lay.bounds({"lim": -2.0})
    assert lo.tolist() == [0.0, -1, -1, -1, -2.0, -2.0] and hi.tolist() == [5.0, 1, 1, 1, 4.0, 4.0]


@pytest.mark.parametrize("bad, err", [
    (lambda lay: lay.pack({"nope": 1.0}), KeyError),
    (lambda lay: lay.pack({"x": [1.0, 2.0]}), ValueError),
    (lambda lay: lay.unpack(np.zeros(3)), ValueError),
    (lambda lay: lay.bounds(), KeyError),                      # the setting "lim" is missing
])
def test_layout_refuses_what_does_not_fit(bad, err):
    lay = Layout([Block("x", 3), Block("u", 2, "lim")])
    with pytest.raises(err):
        bad(lay)


def test_layout_refuses_a_name_twice():
    with pytest.raises(ValueError, match="twice"):
        Layout([Block("x", 1), Block("x", 2)])


# ---------------------------------------------------------------------- bounds per block
@pytest.fixture(scope="module")
def small(make_skull_map_module):
    cs = make_skull_map_module
    probe = sn.Probe(rmin=35.0)
    extra = PathConstraint("band", lambda pt: pt.y, lower=10.0, upper=140.0)
    depth = Constraint("depth", lambda st: st.var["L"], lower=0.0, upper=90.0)      # a maximum insertion depth
    model = PlanarModel(probe, cs.extent)
    prob = standard_problem(model, clearance_cap=8.0, clearance_from=10.0, regulariser=1e-3,
                            kappa_rate_max=probe.kappa_rate_max, max_length=None).extended(constraints=[extra, depth])
    return cs, probe, Transcription(prob, model, cs.fields_function, 8, max_iter=50, tol=1e-6)


@pytest.fixture(scope="module")
def make_skull_map_module():
    from conftest import skull_map
    return sn.ConfigurationSpace.from_array(skull_map(150), 1.0, 2.0)


def test_decision_blocks_carry_their_bounds(small):
    cs, probe, tr = small
    n = tr.n
    assert tr.x.names == ("L", "cmin", "x", "y", "theta", "kappa", "u")
    assert [tr.x[k].size for k in tr.x.names] == [1, 1, n + 1, n + 1, n + 1, n + 1, n]
    lbx, ubx, _, _ = tr.bounds({"margin": 0.3})
    b = {k: (lbx[s], ubx[s]) for k, s in tr.x.slices.items()}
    xmin, xmax, ymin, ymax = cs.extent
    assert b["L"][0][0] == MIN_LENGTH_MM and b["L"][1][0] == MAX_LENGTH_MM
    assert np.all(b["x"][0] == xmin) and np.all(b["y"][1] == ymax)
    assert np.all(b["kappa"][1] == probe.kappa_max) and np.all(b["u"][0] == -probe.kappa_rate_max)
    assert np.all(np.isinf(b["theta"][0]))
    # a pinned node value touches that value only
    lbx2, ubx2, _, _ = tr.bounds({"margin": 0.3}, [("kappa", 0, 0.0, 0.0), ("theta", -1, 1.0, 1.2)])
    k0, tN = tr.x.slices["kappa"].start, tr.x.slices["theta"].stop - 1
    assert (lbx2[k0], ubx2[k0], lbx2[tN], ubx2[tN]) == (0.0, 0.0, 1.0, 1.2)
    assert np.sum(lbx2 != lbx) == 2 and np.sum(ubx2 != ubx) == 2


def test_constraint_blocks_carry_their_bounds(small):
    _, _, tr = small
    n, m = tr.n, 2 * tr.n + 1
    assert tr.g.names == ("dynamics", "start", "target", "depth", "margin", "reward", "band")
    assert [tr.g[k].size for k in tr.g.names] == [4 * n, 3, 2, 1, m, m, m]
    _, _, lbg, ubg = tr.bounds({"margin": 0.7, "backoff": {"band": 0.5}})
    b = {k: (lbg[s], ubg[s]) for k, s in tr.g.slices.items()}
    for k in ("dynamics", "start", "target"):
        assert np.all(b[k][0] == 0) and np.all(b[k][1] == 0), k
    assert np.all(b["margin"][0] == 0.7) and np.all(np.isinf(b["margin"][1]))
    assert np.all(b["reward"][0] == 0) and np.all(np.isinf(b["reward"][1]))
    assert (b["depth"][0][0], b["depth"][1][0]) == (0.0, 90.0)
    assert np.all(b["band"][0] == 10.5) and np.all(b["band"][1] == 139.5)   # declared, tightened by the backoff


def test_parameters_are_laid_out_from_the_problem(small):
    _, _, tr = small
    assert tr.p.names == ("start", "target", "alpha", "beta", "gamma", "D", "waive", "unrewarded")
    assert tr.p["waive"].size == 2 * tr.n + 1


def test_extra_term_names_must_be_new(coronal_map):
    with pytest.raises(sn.InputError, match="new names"):
        NLPPlanner(coronal_map, sn.Probe(rmin=35.0),
                   options=NLPOptions(extra_costs=[integral("risk", 0.1, lambda pt: pt.risk)]))


@pytest.mark.parametrize("kw", [dict(extra_costs="risk"), dict(extra_costs=[lambda st: 0]),
                                dict(extra_constraints=[CostTerm("c", 1.0, lambda st: 0)])])
def test_bad_extra_terms_are_input_errors(kw):
    with pytest.raises(sn.InputError, match="extra_"):
        NLPOptions(**kw)


# ---------------------------------------------------------------------- the two extensions
def test_extra_cost_term_pushes_the_path_away_from_a_region(coronal_map, base):
    probe = sn.Probe(rmin=35.0)
    region = _beside(base.path, 30.0, -1.0)      # an eloquent area 1 mm right of the optimum
    term = near_point_cost(region, sigma=3.0, weight=0.5)
    res = NLPPlanner(coronal_map, probe, options=NLPOptions(extra_costs=[term])).plan(
        START, TARGET, initial=base.info["initial"])
    assert res.ok, res.message
    assert sn.validate(res.path, coronal_map, probe, START, TARGET).ok
    assert "near_point" in res.info["terms"]
    assert _distance(res.path, region) > _distance(base.path, region) + 0.5

    def bump(path):
        return float(np.trapezoid(np.exp(-((path.x - region[0]) ** 2 + (path.y - region[1]) ** 2) / 18.0), path.s))

    assert bump(res.path) < 0.9 * bump(base.path)
    assert res.info["objective"] == pytest.approx(sum(res.info["terms"].values()), rel=1e-9)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_extra_path_constraint_is_active_and_holds_on_the_validated_path(coronal_map, base, side):
    probe = sn.Probe(rmin=35.0)
    point = _beside(base.path, 30.0, side)       # 1 mm off the unconstrained optimum
    assert _distance(base.path, point) < 1.01
    res = NLPPlanner(coronal_map, probe, options=NLPOptions(extra_constraints=[keep_away(point, 3.0)])).plan(
        START, TARGET, initial=base.info["initial"])
    assert res.ok, res.message
    assert sn.validate(res.path, coronal_map, probe, START, TARGET).ok
    d = _distance(res.path, point)
    assert 3.0 - 1e-6 <= d < 3.0 + ACTIVE_TOL_MM          # holds densely, and is active
    att = res.info["attempt"]
    tr = NLPPlanner(coronal_map, probe, options=NLPOptions(extra_constraints=[keep_away(point, 3.0)])).transcription(att.n)
    assert np.max(np.abs(att.lam_g[tr.g.slices["keep_away"]])) > 1e-6     # a non-zero multiplier


# ---------------------------------------------------------------------- solver state
def test_the_result_carries_its_attempt_and_a_dense_curve(base):
    att = base.info["attempt"]
    assert isinstance(att, Attempt) and att.success and att.n == base.info["n_intervals"]
    assert "_solution" not in base.info
    curve = base.info["curve"]
    p = base.path
    x, y, th, k = curve(p.s)
    assert curve.length == pytest.approx(p.length, abs=1e-9)
    assert np.max(np.hypot(x - p.x, y - p.y)) < 1e-6
    assert np.max(np.abs(k - p.kappa)) < DEFECT_TOL
    assert np.max(np.abs(curve.kappa_rate(p.s[:-1]))) <= sn.Probe(rmin=35.0).kappa_rate_max * (1 + BOUND_RTOL)
    fine = np.linspace(0.0, curve.length, 5001)                      # any resolution
    assert len(curve(fine)[0]) == 5001


def test_a_failed_plan_keeps_its_last_attempt_for_inspection(coronal_map, base):
    starved = NLPPlanner(coronal_map, sn.Probe(rmin=35.0), options=NLPOptions(max_iter=1, refinements=0))
    res = starved.plan(START, TARGET, initial=base.info["initial"])
    assert not res.ok and "attempt" not in res.info
    last = res.info["last_attempt"]
    assert isinstance(last, Attempt) and not last.success and last.iterations == 1


def test_replan_reads_the_attempt(coronal_map, base, monkeypatch):
    from dataclasses import replace

    planner = NLPPlanner(coronal_map, sn.Probe(rmin=35.0), options=NLPOptions(replan_project=False))
    calls = []
    solve = Transcription.solve

    def spy(self, w0, p, bounds, settings, lam=None):
        calls.append((self.n, lam is not None))
        return solve(self, w0, p, bounds, settings, lam)

    monkeypatch.setattr(Transcription, "solve", spy)
    tip = sn.Pose(*_beside(base.path, 5.0, 0.5), float(base.path.theta[10]))
    again = planner.replan(base, tip)
    assert again.ok, again.message
    assert calls[0] == (base.info["attempt"].n, True)            # its mesh and its multipliers
    calls.clear()
    without = replace(base, info={k: v for k, v in base.info.items() if k != "attempt"})
    assert planner.replan(without, tip).ok
    assert calls[0][1] is False                                   # no attempt: a cold start


def test_fresh_replan_is_determined_by_the_callers_rng(coronal_map, base, monkeypatch):
    planner = NLPPlanner(coronal_map, sn.Probe(rmin=35.0), options=NLPOptions(warm_start="rgrrt", replan_project=False))
    run = planner._run

    def warm_fails(start, target, guesses, provided, rng, *a, **kw):
        if provided:                     # the warm replan from the previous solution
            return sn.PlanResult(sn.Status.NO_PATH, None, None, "nlp", start, target, info={"attempts": ["x"]})
        return run(start, target, guesses, provided, rng, *a, **kw)

    monkeypatch.setattr(planner, "_run", warm_fails)
    tip = sn.Pose(*_beside(base.path, 5.0, 0.5), float(base.path.theta[10]))
    a = planner.replan(base, tip, rng=np.random.default_rng(11))
    b = planner.replan(base, tip, rng=11)
    assert a.ok and b.ok
    assert np.array_equal(a.path.x, b.path.x) and a.info["initial"].path.length == b.info["initial"].path.length


def test_solutions_are_ranked_by_the_nlps_own_objective(coronal_map, base):
    """With several solutions the one of lowest J (the NLP's objective, extra terms and
    regulariser included) is returned."""
    probe = sn.Probe(rmin=35.0)
    region = _beside(base.path, 30.0, -1.0)
    # on the 2 mm mesh the two warm starts keep two local optima apart (on 4 mm both reach one)
    opts = NLPOptions(n_solutions=2, extra_costs=[near_point_cost(region, sigma=3.0, weight=0.5)], spacing=2.0, n_min=24)
    planner = NLPPlanner(coronal_map, probe, options=opts)
    detour = NLPPlanner(coronal_map, probe, options=NLPOptions(extra_constraints=[keep_away(region, 3.0)])).plan(
        START, TARGET, initial=base.info["initial"])
    singles = [planner.plan(START, TARGET, initial=g) for g in (detour.path, base.info["initial"])]
    both = planner.plan(START, TARGET, initial=[detour.path, base.info["initial"]])
    assert both.ok and both.info["solutions"] == 2
    j = sorted(r.info["objective"] for r in singles)
    assert j[1] - j[0] > 1e-4 * j[0]                  # two different local optima to choose from
    assert both.info["objective"] == pytest.approx(min(r.info["objective"] for r in singles), rel=1e-6)


def test_planner_for_shares_the_default_options(coronal_map):
    from stingnlp.planners.nlp import planner_for

    probe = sn.Probe(rmin=35.0)
    assert planner_for(coronal_map, probe) is planner_for(coronal_map, probe, NLPOptions())
    extra = NLPOptions(extra_constraints=[keep_away((50.0, 70.0), 3.0)])
    assert planner_for(coronal_map, probe, extra) is not planner_for(coronal_map, probe)
