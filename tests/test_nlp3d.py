"""The 3-D NLP: the spatial model's integrator, solved paths, bounds, arrival, replanning.

On the synthetic ball of brain of ``test_rrt3d`` (a ventricle on the straight line from
a superior entry to a deep target) and on one case of the bundled volume.  Every solved
path must pass validate3d with no waiver *and* the analytic check of ``test_rrt3d``
(ball and ventricle distances, chord-turning κ, normal-plane κ').
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from stingnlp.errors import InputError
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.nlp.models3d import (FRAME, SpatialModel, _magnus, defects, magnus_rotation,
                                   magnus_rotation_array, step, transposed)
from stingnlp.planners import registry
from stingnlp.planners.nlp import NLPOptions
from stingnlp.planners.nlp3d import DEFAULT_OPTIONS, KAPPA_RESERVE, plan_nlp3d, planner_for3d, replan3d
from stingnlp.probe import Probe
from stingnlp.result import Status
from stingnlp.validate3d import validate3d
from test_rrt3d import DIAMETER, START, TARGET, VENT_C, ball_volume, independent_check

PROBE = Probe(rmin=35.0, diameter=DIAMETER)
#: The 3-D planner re-optimising every replan (its IPOPT paths, not the projection)
IPOPT_ONLY = replace(DEFAULT_OPTIONS, replan_project=False)
MAPS = Path(__file__).resolve().parents[1] / "maps"


@pytest.fixture(scope="module")
def vol():
    return ball_volume()


@pytest.fixture(scope="module")
def solved(vol):
    return plan_nlp3d(vol, PROBE, START, TARGET, rng=0)


# ------------------------------------------------------------------ the model
def test_magnus_step_defects_against_a_fine_integration():
    d = defects(2.0, trials=4, seed=3)
    assert d["magnus4"][0] < 1e-7 and d["magnus4"][1] < 1e-7        # position (mm), frame
    assert d["midpoint"][0] > 100 * d["magnus4"][0]                  # the simpler step is much worse
    assert d["rk4"][0] > 10 * d["magnus4"][0]


def test_magnus_on_arrays_has_the_formulas_values():
    """The dense evaluator's rotations (magnus_rotation_array) equal the formulas term by
    term (what the NLP's symbols hold), bit for bit, zero curvature included."""
    rng = np.random.default_rng(2)
    k1, k2 = rng.uniform(-0.05, 0.05, (2, 20000))
    u1, u2 = rng.uniform(-0.01, 0.01, (2, 20000))
    k1[:100] = k2[:100] = u1[:100] = u2[:100] = 0.0
    k2[100:200] = u1[100:200] = 0.0             # planar: one component only
    sig = rng.uniform(0.0, 5.0, (2, 20000))
    fast, terms = magnus_rotation_array(k1, k2, u1, u2, sig), _magnus(k1, k2, u1, u2, sig)
    assert all(np.array_equal(a, b) for a, b in zip(fast, terms))
    assert all(np.array_equal(a, b) for a, b in zip(magnus_rotation(k1, k2, u1, u2, sig), fast))


def test_symbolic_propagation_matches_numeric_and_stays_orthonormal():
    model = SpatialModel(PROBE, (np.full(3, -100.0), np.full(3, 100.0)))
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    F = q * np.sign(np.linalg.det(q))
    nodes = {k: ca.SX.sym(k, 2) for k in model.states}
    ctl = {k: ca.SX.sym(k, 1) for k in model.controls}
    out = model.propagate(nodes, ctl, 3.0, 1.0)
    fn = ca.Function("f", [*nodes.values(), *ctl.values()], [ca.vertcat(*(out[k] for k in model.states))])
    vals = dict(zip("xyz", [1.0, 2.0, 3.0]))
    vals.update(zip(FRAME, F.T.ravel()))
    vals.update(k1=0.02, k2=-0.015)
    u = (0.0015, 0.001)
    got = np.asarray(fn(*[[vals[k], 0.0] for k in model.states], *u)).ravel()
    pos, R, k1, k2 = step([1.0, 2.0, 3.0], F.ravel().tolist(), 0.02, -0.015, *u, 3.0)
    want = np.concatenate([pos, transposed(R), [k1, k2]])
    assert np.allclose(got, want, atol=1e-12)
    Fn = np.array(R).reshape(3, 3)
    assert np.allclose(Fn.T @ Fn, np.eye(3), atol=1e-12)


def test_the_path_and_its_dense_curve_come_from_one_grid_at_the_validators_step(solved, vol, monkeypatch):
    # _validated evaluates the solved curve once, on a grid at dense_step or finer that
    # holds the path's samples; the validator gets that grid as the dense curve
    from stingnlp.planners import nlp3d
    from stingnlp.validate import dense_step

    seen = {}

    def spy(path, volume, probe, start, target, ds=None, dense=None, **kw):
        seen["dense"] = dense(dense_step(probe, path.length))
        return validate3d(path, volume, probe, start, target, ds=ds, dense=seen["dense"])

    monkeypatch.setattr(nlp3d, "validate_path", spy)
    planner = planner_for3d(vol, PROBE)
    curve = solved.info["curve"]
    start, target = vol.check_query(START, TARGET, PROBE)
    path, report, _ = planner._validated(curve, start, target, 0.5)
    s, pts, tan, cur = seen["dense"]
    k = (len(s) - 1) // (len(path.s) - 1)
    assert k * (len(path.s) - 1) == len(s) - 1 and k > 10
    assert np.diff(s).max() <= dense_step(PROBE, curve.length) * (1 + 1e-12)
    assert np.array_equal(path.s, s[::k]) and np.array_equal(path.points, pts[::k])
    assert np.diff(path.s).max() <= 0.5
    # the points are the curve's own, each evaluated on its own too
    p_own, _, _ = curve(path.s)
    assert np.allclose(path.points, p_own, atol=1e-10)
    assert report.ok and report == validate3d(path, vol, PROBE, start, target, ds=0.5, dense=seen["dense"])


def test_chained_dense_positions_equal_each_samples_own_quadrature(solved):
    # SpatialCurve chains short Gauss integrals between the samples of a dense grid; a
    # coarse or unsorted grid integrates each sample from its node: the same curve
    import stingnlp.nlp.models3d as models3d

    curve = solved.info["curve"]
    coarse = np.linspace(0.0, curve.length, 7)
    dense = np.union1d(np.linspace(0.0, curve.length, int(curve.length / 0.01) + 1), coarse)
    assert np.diff(dense).max() <= models3d.CHAIN_STEP            # chained
    p_dense, F_dense, _ = curve(dense)
    at = np.searchsorted(dense, coarse)
    p, F, _ = curve(coarse)
    assert np.allclose(p, p_dense[at], atol=1e-10) and np.allclose(F, F_dense[at], atol=1e-12)
    order = np.random.default_rng(0).permutation(dense.size)
    p, F, _ = curve(dense[order])
    assert np.allclose(p, p_dense[order], atol=1e-10) and np.allclose(F, F_dense[order], atol=1e-12)


# ------------------------------------------------------------------ solving
def test_solved_path_is_valid_and_checked_independently(vol, solved):
    r = solved
    assert r.status is Status.SOLVED, r.message
    rep = validate3d(r.path, vol, PROBE, START, TARGET)
    assert rep.ok and rep.waived == ()
    independent_check(r.path, PROBE, START, TARGET)
    # the detour goes around the ventricle, not through it
    assert np.min(np.linalg.norm(r.path.points - VENT_C, axis=1)) > 6.0 + 1.0
    assert set(r.info["terms"]) == {"length", "clearance", "risk", "regulariser"}
    assert r.info["objective"] == pytest.approx(sum(r.info["terms"].values()), rel=1e-9)


def test_kappa_rate_bound_is_active_and_held(solved):
    curve = solved.info["curve"]
    u = np.hypot(*curve.u.T)
    k = np.hypot(*curve.k.T)
    assert u.max() <= PROBE.kappa_rate_max * (1 + 1e-6)
    assert u.max() >= 0.95 * PROBE.kappa_rate_max            # the rate limits this detour
    assert k.max() <= PROBE.kappa_max * (1 + 1e-6)
    assert solved.report.measured["max_kappa_rate"] <= PROBE.kappa_rate_max * 1.01


def test_nlp_lowers_its_objective_below_the_warm_start(vol, solved):
    pl = planner_for3d(vol, PROBE)
    g = solved.info["initial"]
    tr = pl.transcription(solved.info["n_intervals"])
    guess = pl.model.guess(g.path, tr.n)
    guess["cmin"] = float(np.clip(np.min(vol.clearance(g.path.points)), -8, 8))
    query = pl._query(START, TARGET, solved.info["weights"], g.path.length)
    j_warm = tr.terms(tr.pack(guess), tr.params(query))[0]
    assert solved.info["objective"] < j_warm


def test_cone_arrival_is_held(vol, solved):
    t_free = solved.path.tangents[-1]
    # a cone 0.25 rad wide around a direction 0.5 rad away from the free arrival
    axis = np.cross(t_free, [0.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    ang = 0.5
    d = t_free * math.cos(ang) + np.cross(axis, t_free) * math.sin(ang)
    tgt = Target3D(*TARGET.position, direction=tuple(d), cone=0.25)
    for reserve in (0.0, None):
        r = plan_nlp3d(vol, PROBE, START, tgt, rng=0, options=replace(DEFAULT_OPTIONS, kappa_reserve=reserve))
        assert r.status is Status.SOLVED, r.message
        a = tgt.arrival_angle(r.path.tangents[-1])
        assert a <= 0.25 + 1e-3
        if reserve == 0.0:
            assert a >= 0.25 - 0.02                 # active
        # the default keeps κ within 0.9 κmax, where that binds before the cone; its solve
        # is marginal here (IPOPT converges with one BLAS thread, stops at max_iter with
        # two and the plan is made at the full κmax): info says which, the path obeys it
        assert r.info["kappa_reserve"] in ((0.0,) if reserve == 0.0 else (0.0, KAPPA_RESERVE))
        kmax = (1 - r.info["kappa_reserve"]) * PROBE.kappa_max
        assert validate3d(r.path, vol, PROBE, START, tgt).measured["max_kappa"] <= kmax * 1.001
        assert validate3d(r.path, vol, PROBE, START, tgt).ok
        independent_check(r.path, PROBE, START, tgt)


def test_a_plan_keeps_the_curvature_reserve_and_a_replan_corrects_with_the_full_bound(vol, solved):
    assert solved.info["kappa_reserve"] == KAPPA_RESERVE == 0.1
    curve = solved.info["curve"]
    assert np.max(np.hypot(curve.k[:, 0], curve.k[:, 1])) <= 0.9 * PROBE.kappa_max * (1 + 1e-6)
    rep = validate3d(solved.path, vol, PROBE, START, TARGET)
    assert rep.ok and 0.85 * PROBE.kappa_max < rep.measured["max_kappa"] <= 0.9 * PROBE.kappa_max * 1.001  # it binds
    for options in (None, IPOPT_ONLY):
        tip = _perturbed_tip(solved.path, at=PAST_VENTRICLE * solved.path.length)
        r = replan3d(solved, vol, PROBE, tip, rng=0, options=options)
        assert r.ok and r.info["kappa_reserve"] == 0.0, r.message


def test_a_plan_that_cannot_keep_the_reserve_is_made_at_the_full_bound(vol):
    # round the ventricle within 0.2 κmax (rmin 175 mm) is out of reach: each warm start is
    # solved once within it (N only), then at the full κmax
    r = plan_nlp3d(vol, PROBE, START, TARGET, rng=0, options=replace(DEFAULT_OPTIONS, kappa_reserve=0.8))
    assert r.status is Status.SOLVED and r.info["kappa_reserve"] == 0.0, r.message
    i = r.info["attempts"].index("at the full κmax (no valid path within 0.2 κmax)")
    assert not any("again on" in a for a in r.info["attempts"][:i])     # not retried on 2N within the reserve
    rep = validate3d(r.path, vol, PROBE, START, TARGET)
    assert rep.ok and rep.measured["max_kappa"] > 0.2 * PROBE.kappa_max
    independent_check(r.path, PROBE, START, TARGET)


@pytest.mark.parametrize("project", [True, False])
def test_replan_from_a_perturbed_tip_is_valid(vol, solved, project):
    tip = _perturbed_tip(solved.path, at=PAST_VENTRICLE * solved.path.length)
    r = replan3d(solved, vol, PROBE, tip, rng=0, options=None if project else IPOPT_ONLY)
    assert r.status is Status.SOLVED, r.message
    if project:     # the previous optimum projected onto the tip (nlp_project), not re-optimised
        assert r.info["attempts"] == ["projected from the previous optimum"] and r.info["projected"] == 1
    else:
        assert r.info["attempts"][0].startswith("Solve_Succeeded")        # the warm replan itself
    assert validate3d(r.path, vol, PROBE, tip, TARGET).ok
    independent_check(r.path, PROBE, tip, TARGET)


def test_replan_pins_the_measured_tip_curvature(vol, solved):
    # the controller's measured curvature at the tip, not the previous curve's, is κ(0)
    tip = _perturbed_tip(solved.path, at=PAST_VENTRICLE * solved.path.length)
    i = int(np.argmin(np.linalg.norm(solved.path.points - tip.position, axis=1)))
    side = np.cross(tip.direction, solved.path.curvature[i])
    k_meas = (0.8 * solved.path.curvature[i] + 0.1 * PROBE.kappa_max * side / np.linalg.norm(side)
              + 0.01 * np.asarray(tip.direction))
    r = replan3d(solved, vol, PROBE, tip, rng=0, tip_curvature=k_meas)
    assert r.status is Status.SOLVED, r.message
    normal = k_meas - np.dot(k_meas, tip.direction) * np.asarray(tip.direction)    # along T: dropped
    assert np.allclose(r.path.curvature[0], normal, atol=1e-7)
    assert not np.allclose(r.path.curvature[0], solved.path.curvature[i], atol=1e-3)
    assert validate3d(r.path, vol, PROBE, tip, TARGET).ok
    independent_check(r.path, PROBE, tip, TARGET)


@pytest.mark.parametrize("bad", [(0.1, 0.0, 0.0, 0.0), (np.nan, 0.0, 0.0), "curved", "big"])
def test_replan_refuses_an_impossible_tip_curvature(vol, solved, bad):
    tip = _perturbed_tip(solved.path)
    if bad == "big":                # normal to the tip direction and over κmax
        side = np.cross(tip.direction, [0.0, 0.0, 1.0])
        bad = 1.5 * PROBE.kappa_max * side / np.linalg.norm(side)
    with pytest.raises(InputError, match="tip_curvature"):
        replan3d(solved, vol, PROBE, tip, rng=0, tip_curvature=bad)


#: Where the replan tests' tips are, in path lengths: past the ventricle.  The default
#: plan (κ within 0.9 κmax) passes it 0.24 mm from the margin at 27 mm; a tip at 20 mm
#: off by 0.3 mm towards it has no path that keeps the NLP's 0.3 mm margin (IPOPT:
#: infeasible from the previous curve; the projection, held only to the validator's
#: collision check, still finds one).
PAST_VENTRICLE = 0.7


def _perturbed_tip(path, at=20.0):
    """A tracking error of 0.3 mm and 0.5° at ``at`` mm along ``path``."""
    i = int(np.searchsorted(path.s, at))
    t = path.tangents[i] / np.linalg.norm(path.tangents[i])
    side = np.cross(t, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    rot = math.radians(0.5)
    return Pose3D(*(path.points[i] + 0.3 * side), *(t * math.cos(rot) + side * math.sin(rot)))


def _warm_replan_fails(monkeypatch):
    """NLP3DPlanner._optimise stubbed: its next two solves (a warm replan's, on its mesh
    and on twice it) fail, the later ones are solved; returns the κ(0) of each solve."""
    from stingnlp.planners.nlp3d import NLP3DPlanner

    optimise, calls = NLP3DPlanner._optimise, []

    def warm_fails(self, start, target, guess, n, weights, ds, sw, lam=None, kappa0=None, reserve=0.0):
        out = optimise(self, start, target, guess, n, weights, ds, sw, lam, kappa0, reserve)
        calls.append(kappa0)
        if len(calls) > 2:                  # the fallback's solves
            return out
        return None, None, replace(out[2], status="Stubbed_Failure", success=False), {}

    monkeypatch.setattr(NLP3DPlanner, "_optimise", warm_fails)
    return calls


def test_failed_warm_replan_tries_the_quick_arc_before_growing_trees(vol, solved, monkeypatch):
    # benchmarks/compare3d.py: where the warm replan failed (r80_04_behind) the fallback grew
    # trees for 4.7 s, while a fresh query from the same tip took 0.06 s from its quick arc
    calls = _warm_replan_fails(monkeypatch)
    tip = _perturbed_tip(solved.path, at=0.7 * solved.path.length)     # past the ventricle
    r = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY)
    assert r.status is Status.SOLVED, r.message
    attempts = r.info["attempts"]
    # the warm replan failed on its mesh and on twice it, then the quick arc solved
    assert attempts[0].startswith("Stubbed_Failure on N = ") and attempts[1] == "Stubbed_Failure", attempts
    assert "quick arc:clear" in attempts, attempts
    assert not any(a.startswith(("smooth3d", "rgrrt3d")) for a in attempts), attempts
    assert validate3d(r.path, vol, PROBE, tip, TARGET).ok
    independent_check(r.path, PROBE, tip, TARGET)
    # the probe's curvature at the tip cannot jump: |κ(0)| is the previous curve's there, as
    # in the warm replan
    i = int(np.argmin(np.linalg.norm(solved.path.points - tip.position, axis=1)))
    assert np.linalg.norm(r.path.curvature[0]) == pytest.approx(np.linalg.norm(solved.path.curvature[i]), rel=1e-6)
    assert all(k == calls[0] for k in calls)


def test_a_replan_time_limit_skips_the_fallback_once_spent(vol, solved, monkeypatch):
    # a controller's loop cannot wait seconds for fresh trees after a failed warm replan
    calls = _warm_replan_fails(monkeypatch)
    tip = _perturbed_tip(solved.path, at=0.7 * solved.path.length)
    fast = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY, time_limit=1e-3)
    assert fast.status is not Status.SOLVED and fast.path is None
    assert fast.info["time_limited"] and "time limit of 0.001 s reached" in fast.message
    assert fast.info["attempts"][0].startswith("Stubbed_Failure on N = ") and len(calls) == 2
    assert not any(a.startswith(("quick arc", "smooth3d", "rgrrt3d")) for a in fast.info["attempts"])
    # without the limit the same replan goes on to its fresh fallback (which solves)
    calls.clear()
    slow = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY)
    assert slow.status is Status.SOLVED and not slow.info["time_limited"]
    assert any(a.startswith("quick arc") for a in slow.info["attempts"]), slow.info["attempts"]
    # a limit that is not reached changes nothing
    calls.clear()
    ample = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY, time_limit=600.0)
    assert not ample.info["time_limited"]
    np.testing.assert_array_equal(ample.path.points, slow.path.points)
    for bad in (0.0, -1.0, float("nan"), "1"):
        with pytest.raises(InputError, match="time_limit"):
            replan3d(solved, vol, PROBE, tip, options=IPOPT_ONLY, time_limit=bad)


def test_a_query_time_limit(vol, solved):
    # spent at once: nothing solved, said so; not reached: the same path as without one
    spent = plan_nlp3d(vol, PROBE, START, TARGET, rng=0, time_limit=1e-9)
    assert spent.status is Status.NO_PATH and spent.path is None and spent.info["time_limited"]
    assert "the time limit was reached first" in spent.message and "last_attempt" not in spent.info
    ample = plan_nlp3d(vol, PROBE, START, TARGET, rng=0, time_limit=600.0)
    assert ample.ok and not ample.info["time_limited"]
    np.testing.assert_array_equal(ample.path.points, solved.path.points)
    for bad in (0.0, float("nan")):
        with pytest.raises(InputError, match="time_limit"):
            plan_nlp3d(vol, PROBE, START, TARGET, time_limit=bad)


def test_a_spent_replan_time_limit_stops_ipopt_without_a_retry(vol, solved):
    tip = _perturbed_tip(solved.path, at=0.7 * solved.path.length)
    r = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY, time_limit=1e-3)
    # the warm replan's IPOPT asked after its first iteration, stopped, and not tried on 2N
    assert r.info["attempts"] == ["User_Requested_Stop"], r.info["attempts"]
    assert r.info["time_limited"] and not r.ok
    assert r.info["last_attempt"].iterations <= 1


def test_a_warm_replan_ipopt_fails_on_is_solved_again_on_twice_the_mesh(vol, solved, monkeypatch):
    # compare3d.py's r80_04_behind: from its replanning tip (κ(0) pinned at 0.99 κmax) IPOPT
    # reported N = 8 infeasible, from the previous curve and every fresh warm start, where
    # N = 16 solves from the previous curve
    from dataclasses import replace

    from stingnlp.planners.nlp3d import NLP3DPlanner

    optimise, meshes = NLP3DPlanner._optimise, []

    def first_fails(self, start, target, guess, n, weights, ds, sw, lam=None, kappa0=None, reserve=0.0):
        out = optimise(self, start, target, guess, n, weights, ds, sw, lam, kappa0, reserve)
        meshes.append((n, guess, lam))
        if len(meshes) > 1:
            return out
        return None, None, replace(out[2], status="Stubbed_Failure", success=False), {}

    monkeypatch.setattr(NLP3DPlanner, "_optimise", first_fails)
    tip = _perturbed_tip(solved.path, at=0.7 * solved.path.length)
    r = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY)
    assert r.status is Status.SOLVED, r.message
    (n, _, lam), (n2, guess2, lam2) = meshes
    assert r.info["attempts"] == [f"Stubbed_Failure on N = {n}, again on {2 * n}", "Solve_Succeeded"]
    assert n2 == 2 * n and r.info["n_intervals"] >= 2 * n      # (then refined, if the dense check asks)
    # from the previous curve on the finer mesh (not a tree), without the moved multipliers
    assert np.any(lam[1]) and not np.any(lam2[1])
    i = int(np.argmin(np.linalg.norm(solved.path.points - tip.position, axis=1)))
    end = solved.info["curve"].states(np.array([solved.info["curve"].length]))
    assert (guess2["x"][-1], guess2["y"][-1], guess2["z"][-1]) == pytest.approx(
        (end["x"][0], end["y"][0], end["z"][0]), abs=1e-9)
    assert not any(a.startswith(("quick arc", "smooth3d", "rgrrt3d")) for a in r.info["attempts"])
    assert validate3d(r.path, vol, PROBE, tip, TARGET).ok
    independent_check(r.path, PROBE, tip, TARGET)
    # κ(0) is still the probe's at the tip
    assert np.linalg.norm(r.path.curvature[0]) == pytest.approx(np.linalg.norm(solved.path.curvature[i]), rel=1e-6)


def test_a_replan_never_falls_back_to_a_path_with_another_curvature_at_the_tip(vol, solved, monkeypatch):
    # every solve fails, and the fresh fallback's one warm start is a valid path from the
    # tip (a fresh query's, κ(0) free) that starts bent otherwise than the probe there
    # (the previous curve's κ): κ cannot jump, so it is no fallback answer
    from dataclasses import replace

    from stingnlp.planners.nlp3d import NLP3DPlanner

    tip = _perturbed_tip(solved.path, at=0.7 * solved.path.length)
    i = int(np.argmin(np.linalg.norm(solved.path.points - tip.position, axis=1)))
    k_tip = solved.path.curvature[i]
    other = plan_nlp3d(vol, PROBE, tip, TARGET, rng=0)
    assert other.ok and np.linalg.norm(other.path.curvature[0] - k_tip) > 5 * PROBE.kappa_rate_max * other.path.ds
    optimise = NLP3DPlanner._optimise

    def fails(self, *a, **k):
        out = optimise(self, *a, **k)
        return None, None, replace(out[2], status="Stubbed_Failure", success=False), {}

    def candidates(self, guesses, provided, *a):
        yield from guesses
        if not provided:
            yield other

    monkeypatch.setattr(NLP3DPlanner, "_optimise", fails)
    monkeypatch.setattr(NLP3DPlanner, "_candidates", candidates)
    r = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY)
    assert r.path is None and not r.ok, r.message
    # with the probe's curvature measured as that path's, it is the fallback
    r = replan3d(solved, vol, PROBE, tip, rng=0, options=IPOPT_ONLY, tip_curvature=other.path.curvature[0])
    assert r.fallback and r.path is other.path


def test_deterministic(vol, solved):
    again = plan_nlp3d(vol, PROBE, START, TARGET, rng=0)
    assert np.array_equal(again.path.points, solved.path.points)


def test_no_path_when_the_target_is_sealed():
    sealed = ball_volume(ventricle=False, shell=((0.0, 0.0, -10.0), 8.0, 12.0))
    r = plan_nlp3d(sealed, PROBE, START, Target3D(0.0, 0.0, -10.0), rng=0, options=NLPOptions(n_guesses=1))
    assert r.status is Status.NO_PATH and r.path is None


def test_bad_input(vol, solved):
    with pytest.raises(InputError):
        plan_nlp3d(vol, PROBE, (0.0, 0.0, 50.0, 0.0, 0.0, 0.0), TARGET)        # zero direction
    with pytest.raises(InputError):
        plan_nlp3d(vol, PROBE, (0.0, 0.0, 500.0, 0.0, 0.0, -1.0), TARGET)      # outside the volume
    with pytest.raises(InputError):
        plan_nlp3d(vol, PROBE, (0.0, 0.0, 0.0), TARGET)                        # a 2-D pose
    with pytest.raises(InputError):
        plan_nlp3d(vol, Probe(rmin=35.0, diameter=3.0), START, TARGET)          # not the volume's probe
    with pytest.raises(InputError):
        plan_nlp3d(vol, PROBE, START, TARGET, options={"spacing": 2.0})
    with pytest.raises(InputError):
        plan_nlp3d(vol, PROBE, START, TARGET, initial="a path")
    with pytest.raises(InputError):
        replan3d("not a result", vol, PROBE, START)
    res = registry.plan(vol, PROBE, START, (0.0, 0.0, 70.0), method="nlp")      # target outside
    assert res.status is Status.BAD_INPUT and "target" in res.message


def test_registered_for_volumes_and_the_3d_cli_default():
    from stingnlp import cli3d

    assert "nlp" in registry.methods(3) and "nlp" in registry.methods(2)
    assert cli3d.default_method() == "nlp"


def test_bundled_volume_default_case():
    import json

    from stingnlp.volume import Volume

    vol = Volume.from_nifti(MAPS / "mni_brain.nii.gz", probe_diameter=2.0)
    case = json.loads((MAPS / "mni_brain.json").read_text())["default_case"]
    probe = Probe(rmin=case.get("rmin", 35.0), diameter=2.0)
    start, target = Pose3D(*case["start"]), Target3D(*case["target"])
    r = registry.plan(vol, probe, start, target, method="nlp", rng=0)
    assert r.status is Status.SOLVED, r.message
    assert validate3d(r.path, vol, probe, start, target).ok
    # the NLP lowers the risk of its warm start
    assert r.path.costs["risk"] < r.info["initial"].path.costs["risk"]


def test_rgrrt3d_arcs_warm_start_the_nlp_when_smooth3d_finds_none(vol, monkeypatch):
    # smooth3d can lose an RG-RRT branch that threads a narrow gap (benchmarks: hard_r50_00,
    # hard_r80_03); the branch's own arcs then warm-start the NLP, which makes κ continuous
    import stingnlp.planners.smooth3d as smooth3d
    from stingnlp.result import PlanResult

    def nothing(volume, probe, start, target, **kw):
        return PlanResult(Status.NO_PATH, None, None, "smooth3d", message="stubbed: no path")

    monkeypatch.setattr(smooth3d, "plan_smooth3d", nothing)
    res = plan_nlp3d(vol, PROBE, START, TARGET, rng=0)
    assert res.status is Status.SOLVED, res.message
    assert any(a.startswith("rgrrt3d:solved") for a in res.info["attempts"]), res.info["attempts"]
    rep = validate3d(res.path, vol, PROBE, START, TARGET)     # κ′ bound held (rgrrt3d's own arcs break it)
    assert rep.ok, rep.violations
