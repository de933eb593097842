"""The NLP planner: regression cases on the bundled maps, optimisation, infeasibility,
solver reuse, replanning and its outcomes."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path as FsPath

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners.bezier import plan_globally_smooth
from stingnlp.planners.nlp import NLPOptions, NLPPlanner, plan_nlp, planner_for, same_homotopy

from conftest import MAPS

#: Regression tolerances.  IPOPT stops at tol 1e-6 on a smooth problem, so the optimum
#: is reproducible far better than this; the slack covers BLAS / platform differences
#: and a different warm start reaching the same local optimum.
LENGTH_RTOL = 0.01
RISK_RTOL = 0.03
#: J of the NLP's solution relative to J of its (κ'-infeasible) warm start, at most
KAPPA_RATE_PRICE = 1.05

#: name -> case (map, start, target, rmin, target_heading, stored length and risk),
#: shared with benchmarks/nlp.py
CASES = {c["name"]: c for c in json.loads((FsPath(__file__).parent / "data" / "nlp_regression.json").read_text())["cases"]}


@pytest.fixture(scope="module")
def maps():
    return {m: sn.ConfigurationSpace.from_image(MAPS / f"{m}.png") for m in ("coronal", "axial")}


@pytest.fixture(scope="module")
def solved(maps):
    """Every regression case planned once (seed 0)."""
    out = {}
    for name, c in CASES.items():
        probe = sn.Probe(rmin=c["rmin"])
        tgt = sn.Target(*c["target"], heading=c["target_heading"])
        cs = maps[c["map"]]
        out[name] = (cs, probe, sn.Pose(*c["start"]), tgt, plan_nlp(cs, probe, c["start"], tgt, rng=0))
    return out


@pytest.mark.parametrize("name", CASES)
def test_regression_case(solved, name):
    cs, probe, start, target, res = solved[name]
    length, risk = CASES[name]["length"], CASES[name]["risk"]
    assert res.status is sn.Status.SOLVED, res.message
    rep = sn.validate(res.path, cs, probe, start, target, ds=0.5)
    assert rep.ok, rep
    assert res.costs["length"] == pytest.approx(length, rel=LENGTH_RTOL)
    if risk is not None:
        assert res.costs["risk"] == pytest.approx(risk, rel=RISK_RTOL)
    if target.heading is not None:
        assert abs(res.path.theta[-1] - target.heading) < 1e-3
    assert res.info["ipopt_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert res.info["iterations"] > 0 and res.timings["solve"] > 0


@pytest.mark.parametrize("name", CASES)
def test_nlp_lowers_the_cost_of_its_warm_start(solved, name):
    cs, probe, start, target, res = solved[name]
    guess = res.info["initial"]
    gpath = guess.path if isinstance(guess, sn.PlanResult) else guess
    # the default warm start is the risk-aware search: arcs already low in J but
    # breaking the κ' bound; holding the bound costs the NLP at most a few % of J
    # (measured: ≤ 3.5 % on these cases)
    assert res.info["objective"] < KAPPA_RATE_PRICE * planner_for(cs, probe)._score(
        gpath, start, target, res.info["weights"])
    # the warm start (circular arcs) jumps in curvature; the NLP respects the κ' bound
    assert res.report.measured["max_kappa_rate"] <= probe.kappa_rate_max * 1.01


def test_warm_starts_break_the_rate_bound_that_the_nlp_keeps(solved):
    broken = 0
    for cs, probe, start, target, res in solved.values():
        g = res.info["initial"]
        full = sn.validate(g.path if isinstance(g, sn.PlanResult) else g, cs, probe, start, sn.Target(target.x, target.y))
        broken += "kappa_rate" in full.kinds()
    assert broken >= len(CASES) - 2


def test_chained_dense_positions_equal_each_samples_own_quadrature(solved):
    # PlanarCurve chains Simpson steps between the samples of a dense grid (the
    # validator's); a coarse or unsorted grid integrates each sample from its node
    from stingnlp.nlp.models import CHAIN_STEP

    curve = solved["coronal-around-ventricle"][-1].info["curve"]
    coarse = np.linspace(0.0, curve.length, 7)
    nodes = np.arange(curve.n + 1) * curve.h                       # (where the intervals meet)
    dense = np.union1d(np.linspace(0.0, curve.length, int(curve.length / 0.014) + 1), np.union1d(coarse, nodes))
    assert np.diff(dense).max() <= CHAIN_STEP                      # chained
    at_nodes = np.column_stack(curve(dense))[np.searchsorted(dense, nodes[1:-1])]
    assert np.allclose(at_nodes, np.column_stack([curve.x, curve.y, curve.theta, curve.kappa])[1:-1],
                       rtol=0.0, atol=1e-10)
    got = np.column_stack(curve(dense))
    at = np.searchsorted(dense, coarse)
    assert np.allclose(np.column_stack(curve(coarse)), got[at], rtol=0.0, atol=1e-10)
    order = np.random.default_rng(0).permutation(dense.size)
    assert np.allclose(np.column_stack(curve(dense[order])), got[order], rtol=0.0, atol=1e-10)


def test_solved_curve_is_the_one_its_controls_steer_not_its_nodes(make_skull_map):
    # IPOPT meets the continuity defects only to its tolerance: the nodes of a solution
    # sit up to ~5e-7 mm off the curve the controls steer.  Read as they are, each node
    # restarts the curve there, and the validator's chord-turning κ' (0.1 mm chords) sees
    # the jump as a rate over the bound.  The curve re-chains the nodes from the first.
    from stingnlp.nlp.models import PlanarCurve, rechained_nodes
    from stingnlp.planners._common import finish
    from stingnlp.planners.nlp_paths import exact_curve

    cs = make_skull_map()
    probe = sn.Probe(rmin=50.0)
    n, h = 12, 3.0
    # bang-bang κ': the rate at its bound on every interval (|κ| ≤ 0.9 κmax)
    u = probe.kappa_rate_max * np.array([1, 1, 1, -1, -1, -1, -1, -1, -1, 1, 1, 1], float)
    start = sn.Pose(30.0, 75.0, 0.0)
    x, y, th, k = rechained_nodes((start.x, start.y, start.theta, 0.0), u, h)
    clean = {"L": n * h, "x": x, "y": y, "theta": th, "kappa": k, "u": u}
    jolt = 5e-7 * np.where(np.arange(n + 1) % 2, 1.0, -1.0)
    jolt[0] = 0.0
    noisy = dict(clean, x=x + jolt * -np.sin(th), y=y + jolt * np.cos(th), theta=th + 1e-8 * jolt / 5e-7)
    a, b = PlanarCurve(clean), PlanarCurve(noisy)
    s = np.linspace(0.0, n * h, 2001)
    assert np.allclose(np.column_stack(a(s)), np.column_stack(b(s)), rtol=0.0, atol=1e-12)
    # continuous across the nodes: each interval ends where the next begins
    ends = np.column_stack(b._eval(np.arange(n), np.full(n, h)))
    assert np.allclose(ends, np.column_stack([b.x, b.y, b.theta, b.kappa])[1:], rtol=0.0, atol=1e-12)
    target = sn.Target(float(b.x[-1]), float(b.y[-1]))
    _, report = finish(exact_curve(b), cs, probe, start, target, ds=0.5, method="nlp")
    assert report.ok, str(report)
    assert report.measured["max_kappa_rate"] <= probe.kappa_rate_max * 1.001


def test_target_heading_impossible_within_rmin_is_no_path(maps):
    cs = maps["coronal"]
    t0 = time.perf_counter()
    res = plan_nlp(cs, sn.Probe(rmin=35.0), (12.0, 52.0, 0.412486), sn.Target(48.0, 94.0, heading=1.68 + math.pi),
                   rng=0)
    assert res.status is sn.Status.NO_PATH and res.path is None
    assert time.perf_counter() - t0 < 30.0  # a hang guard, not a timing claim


def test_target_behind_a_wall_is_no_path(make_skull_map):
    cs = make_skull_map(wall=(70, 76))
    res = plan_nlp(cs, sn.Probe(rmin=35.0), (20.0, 75.0, 0.0), (110.0, 75.0), rng=0)
    assert res.status is sn.Status.NO_PATH and res.path is None
    assert "no warm start" in res.message


def test_sidecar_infeasible_cases_are_no_path(maps):
    for m in ("coronal", "axial"):
        for case in maps[m].meta["cases"]:
            if case["feasible"]:
                continue
            res = plan_nlp(maps[m], sn.Probe(rmin=case["rmin"]), case["start"], case["target"], rng=0)
            assert res.status is sn.Status.NO_PATH, (m, case["name"], res.message)


def test_second_query_reuses_the_solver(maps):
    cs = maps["coronal"]
    probe = sn.Probe(rmin=35.0)
    planner = planner_for(cs, probe)
    assert planner_for(cs, probe) is planner
    plan_nlp(cs, probe, (12.0, 52.0, 0.412486), (48.0, 94.0), rng=1)
    built = dict(planner._solvers)
    # a target nearby whose solves need no refinement (one that refines builds 2N once)
    res = plan_nlp(cs, probe, (12.0, 52.0, 0.412486), (48.0, 95.0), rng=2)
    assert res.ok
    assert planner._solvers.keys() == built.keys()
    assert all(planner._solvers[k] is built[k] for k in built)
    assert res.timings["build"] < 0.01


def test_replan_from_a_perturbed_tip(solved):
    cs, probe, start, target, res = solved["coronal-default"]
    planner = planner_for(cs, probe)
    p = res.path
    i = int(np.searchsorted(p.s, 5.0))
    normal = p.theta[i] + math.pi / 2
    tip = sn.Pose(p.x[i] + math.cos(normal), p.y[i] + math.sin(normal), p.theta[i] + 0.05)
    again = planner.replan(res, tip)
    assert again.ok, again.message
    assert sn.validate(again.path, cs, probe, tip, target).ok
    assert again.timings.get("warm_start", 0.0) == 0.0  # no tree: the previous solution is the guess


def test_a_margin_that_does_not_fit_the_passage_is_refined_instead(maps):
    # at N = 24 (a 3 mm mesh) the first solve collides between field points and the
    # margin + 0.3 mm does not fit the passage round the sulcus (IPOPT: infeasible); the
    # collided solution is refined on 2N at its own margin (before: NO_PATH, from every
    # warm start, on a case that N = 16 and 40 solve)
    cs, probe = maps["axial"], sn.Probe(rmin=35.0)
    start, target = sn.Pose(32.0, 23.0, 0.660226), sn.Target(62.0, 70.0)
    res = NLPPlanner(cs, probe, options=NLPOptions(spacing=3.0, n_min=16)).plan(start, target, rng=0)
    assert res.status is sn.Status.SOLVED, res.message
    assert res.info["n_intervals"] == 48 and res.info["margin"] == pytest.approx(0.3)
    assert sn.validate(res.path, cs, probe, start, target).ok


def test_a_warm_start_ipopt_fails_on_is_solved_again_on_twice_the_mesh(maps, monkeypatch):
    # IPOPT's failure on N = 16 stubbed (it reports local infeasibility, which is no
    # proof): the warm start is solved once more on N = 32
    import dataclasses

    from stingnlp.nlp.transcription import Transcription

    solve = Transcription.solve

    def fails_on_16(self, *a, **kw):
        att = solve(self, *a, **kw)
        return dataclasses.replace(att, status="Infeasible_Problem_Detected", success=False) if self.n == 16 else att

    cs, probe = maps["coronal"], sn.Probe(rmin=35.0)
    start, target = sn.Pose(12.0, 52.0, 0.412486), sn.Target(48.0, 94.0)
    initial = plan_nlp(cs, probe, start, target, rng=0).info["initial"]
    monkeypatch.setattr(Transcription, "solve", fails_on_16)
    res = NLPPlanner(cs, probe).plan(start, target, initial=initial, weights=(0.9, 0.05, 0.05))
    assert res.status is sn.Status.SOLVED, res.message
    assert res.info["attempts"][0].endswith("again on 32") and res.info["n_intervals"] == 32
    assert sn.validate(res.path, cs, probe, start, target).ok


@pytest.fixture(scope="module")
def starved(maps):
    """A query, a valid globally smooth warm start for it, and a planner whose IPOPT
    stops after one iteration (so every solve fails)."""
    cs = maps["coronal"]
    probe = sn.Probe(rmin=35.0)
    start, target = (12.0, 52.0, 0.412486), (48.0, 94.0)
    guess = plan_globally_smooth(cs, probe, start, target, rng=0)
    assert guess.ok
    return cs, probe, start, target, guess, NLPPlanner(cs, probe, options=NLPOptions(max_iter=1, refinements=0))


def test_solver_failure_returns_the_valid_warm_start_as_fallback(starved):
    cs, probe, start, target, guess, starved = starved
    res = starved.plan(start, target, initial=guess)
    assert res.status is sn.Status.SOLVER_FAILURE
    assert res.fallback and res.path is guess.path
    assert sn.validate(res.path, cs, probe, start, target).ok
    assert "fallback" in res.message


def test_weights_trade_length_for_risk(maps):
    cs = maps["coronal"]
    probe = sn.Probe(rmin=35.0)
    start, target = (57.0, 10.0, 1.5838147965867306), (60.0, 83.0)
    short = plan_nlp(cs, probe, start, target, rng=0, weights=(0.9, 0.0, 0.1))
    safe = plan_nlp(cs, probe, start, target, rng=0, weights=(0.1, 0.0, 0.9))
    assert short.ok and safe.ok
    assert short.costs["length"] < safe.costs["length"]
    assert safe.costs["risk"] < short.costs["risk"]


def test_entry_curvature_fixed_to_zero(maps):
    cs = maps["coronal"]
    res = plan_nlp(cs, sn.Probe(rmin=50.0), (65.0, 12.0, 1.797066), (51.5, 70.5), rng=0, entry_curvature=0.0)
    assert res.ok
    assert abs(res.path.kappa[0]) < 1e-9


def test_same_homotopy_tells_the_sides_of_an_obstacle_apart(make_skull_map):
    cs = make_skull_map(blob=(75, 75, 10))
    s = np.linspace(0, 1, 201)

    def bow(side):
        x = 30 + 90 * s
        y = 75 + side * 30 * np.sin(np.pi * s)
        th = np.arctan2(np.gradient(y), np.gradient(x))
        return sn.Path(np.concatenate([[0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))]),
                       np.column_stack([x, y, th, np.zeros_like(s)]))

    assert same_homotopy(cs, bow(1), bow(1.3))
    assert not same_homotopy(cs, bow(1), bow(-1))


@pytest.mark.parametrize("kw, fragment", [
    (dict(weights=(0.5, 0.5, 0.5)), "= 1"),
    (dict(weights=(1.2, -0.1, -0.1)), "non-negative"),
    (dict(entry_curvature=0.5), "entry_curvature"),
    (dict(initial="a path"), "initial"),
])
def test_bad_nlp_input(maps, kw, fragment):
    with pytest.raises(sn.InputError, match=fragment):
        plan_nlp(maps["coronal"], sn.Probe(rmin=35.0), (12.0, 52.0, 0.412486), (48.0, 94.0), **kw)


def test_the_2d_planner_refuses_a_curvature_reserve(maps):
    # its replans leave κ(0) free: a reserve would only cost risk (nlp_options.kappa_reserve)
    probe = sn.Probe(rmin=35.0)
    with pytest.raises(sn.InputError, match="kappa_reserve"):
        NLPPlanner(maps["coronal"], probe, options=NLPOptions(kappa_reserve=0.1))
    for ok in (None, 0.0):
        NLPPlanner(maps["coronal"], probe, options=NLPOptions(kappa_reserve=ok))


def test_bad_warm_start_option():
    with pytest.raises(sn.InputError, match="warm_start"):
        NLPOptions(warm_start="dubins")


@pytest.mark.parametrize("kw, fragment", [
    (dict(spacing=0.0), "spacing"),
    (dict(margin=float("nan")), "margin"),
    (dict(n_min=50, n_max=20), "n_min"),
    (dict(quadrature=0), "quadrature"),
    (dict(kappa_reserve=1.0), "kappa_reserve"),
    (dict(kappa_reserve=-0.1), "kappa_reserve"),
    (dict(kappa_reserve=float("nan")), "kappa_reserve"),
])
def test_bad_nlp_options(kw, fragment):
    with pytest.raises(sn.InputError, match=fragment):
        NLPOptions(**kw)


@pytest.mark.parametrize("kw, fragment", [
    (dict(refinements=-1), "refinements"),
    (dict(max_iter=1.5), "max_iter"),
    (dict(n_max=float("nan")), "n_max"),
])
def test_bad_nlp_option_types(kw, fragment):
    with pytest.raises(sn.InputError, match=fragment):
        NLPOptions(**kw)


@pytest.mark.parametrize("kw, fragment", [
    (dict(ds=float("nan")), "ds"),
    (dict(ds=-1.0), "ds"),
    (dict(entry_curvature=float("nan")), "entry_curvature"),
    (dict(rng=-1), "rng"),
])
def test_bad_nlp_query_options(maps, kw, fragment):
    with pytest.raises(sn.InputError, match=fragment):
        plan_nlp(maps["coronal"], sn.Probe(rmin=35.0), (12.0, 52.0, 0.412486), (48.0, 94.0), **kw)


def test_a_fallback_starts_with_the_pinned_entry_curvature(starved):
    # a query with κ(0) pinned (a replan's tip) falls back only to a path that starts so
    cs, probe, start, target, guess, starved = starved
    k0 = float(guess.path.kappa[0])
    far = k0 - math.copysign(5 * probe.kappa_rate_max * guess.path.ds, k0)
    res = starved.plan(start, target, initial=guess, entry_curvature=far)
    assert not res.ok and res.path is None and not res.fallback
    res = starved.plan(start, target, initial=guess, entry_curvature=k0)
    assert res.fallback and res.path is guess.path


def test_a_warm_start_for_another_query_is_never_a_fallback(maps):
    cs = maps["coronal"]
    probe = sn.Probe(rmin=35.0)
    start = (12.0, 52.0, 0.412486)
    other = plan_globally_smooth(cs, probe, start, (45.0, 90.0), rng=0)
    assert other.ok
    starved = NLPPlanner(cs, probe, options=NLPOptions(max_iter=1, refinements=0))
    res = starved.plan(start, (48.0, 94.0), initial=other)
    assert not res.ok and res.path is None and not res.fallback


def test_planners_are_cached_on_the_map(maps):
    import gc
    import weakref

    cs = sn.ConfigurationSpace.from_array(np.where(np.pad(np.zeros((40, 40)), 3, constant_values=1), 255, 0))
    planner_for(cs, sn.Probe(rmin=35.0))
    ref = weakref.ref(cs)
    del cs
    gc.collect()
    assert ref() is None
