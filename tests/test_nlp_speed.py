"""The 2-D NLP's quick route (one arc + a certificate that no other corridor is
cheaper) and its windowed replan: same optimum, the best corridor still wins, every
returned path valid, deterministic (issue 10)."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path as FsPath

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners.corridors import corridor_warm_starts, path_cost
from stingnlp.planners.nlp import NLPOptions, NLPPlanner, plan_nlp
from stingnlp.planners.nlp_quick import arc_guess, certified, class_bounds

from conftest import MAPS
from test_search import two_corridors

ROOT = FsPath(__file__).resolve().parents[1]
CASES = {c["name"]: c for c in json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]}
#: J of the quick route against the corridor route's (the same local optimum, IPOPT tol 1e-6)
J_RTOL = 1e-4


def _case(name):
    c = CASES[name]
    cs = sn.ConfigurationSpace.from_image(MAPS / f"{c['map']}.png")
    return cs, sn.Probe(rmin=c["rmin"]), sn.Pose(*c["start"]), sn.Target(*c["target"], heading=c["target_heading"])


@pytest.fixture(scope="module")
def straight():
    return _case("coronal-straight")


def test_quick_route_skips_the_corridor_search_and_finds_the_same_optimum(straight):
    cs, probe, start, target = straight
    quick = NLPPlanner(cs, probe).plan(start, target, rng=0)
    slow = NLPPlanner(cs, probe, options=NLPOptions(quick=False)).plan(start, target, rng=0)
    assert quick.ok and slow.ok
    assert "arc: certified, no cheaper corridor" in quick.info["attempts"]
    assert quick.info["corridors"] == () and slow.info["corridors"]      # no lattice search ran
    assert sn.validate(quick.path, cs, probe, start, target, ds=0.5).ok
    assert quick.info["objective"] == pytest.approx(slow.info["objective"], rel=J_RTOL)
    # deterministic: no dependence on the seed
    again = NLPPlanner(cs, probe).plan(start, target, rng=7)
    np.testing.assert_array_equal(again.path.points, quick.path.points)


def test_the_arc_guess_goes_round_an_obstacle_on_the_line():
    cs, probe, start, target = two_corridors()     # the block lies on the straight line
    g = arc_guess(cs, probe, start, target, 0.5)
    assert g is not None and g.method == "arcs"     # two arcs: the single one is blocked
    assert np.hypot(g.x[-1] - target.x, g.y[-1] - target.y) < 1e-6
    assert np.max(np.abs(g.kappa)) <= probe.kappa_max * (1 + 1e-9)
    past = g.s > probe.diameter
    assert cs.is_free(g.x[past], g.y[past]).all()
    # no first arc reaches round a wall across the map
    img = np.zeros((60, 100), np.uint8)
    img[:, 50:53] = 255
    wall = sn.ConfigurationSpace.from_array(img)
    assert arc_guess(wall, probe, sn.Pose(10, 30, 0.0), sn.Target(90, 30), 0.5) is None


def test_the_batched_two_arc_costs_are_those_of_each_chain_on_its_own():
    """All first arcs of the two-arc guess are costed at once; each chain's cost (inf
    when not clear or not feasible) is the one its own samples give."""
    from stingnlp.planners import nlp_quick
    from stingnlp.planners.cost_to_go import cost_per_mm
    from stingnlp.planners.rgrrt import arc_edge

    cs, probe, start, target = two_corridors()
    pose0, step = (start.x, start.y, start.theta), 0.25 * cs.resolution
    k1, l1, cost = nlp_quick._two_arc_costs(cs, probe, target, pose0, step)
    per_mm = cost_per_mm(cs, None)
    expected = []
    for a, b in zip(k1, l1):
        chain = nlp_quick._chain(cs, probe, target, [pose0, arc_edge(pose0, float(a), float(b))], step)
        if chain is None:
            expected.append(np.inf)
            continue
        rows = chain[0]
        i, j = nlp_quick._pixels(cs, rows[:, 1], rows[:, 2])
        expected.append(float(np.sum(per_mm[i, j][:-1] * np.diff(rows[:, 0]))))
    expected = np.array(expected)
    assert 0 < np.isfinite(expected).sum() < expected.size         # some chains clear, some not
    np.testing.assert_array_equal(np.isfinite(cost), np.isfinite(expected))
    ok = np.isfinite(expected)
    np.testing.assert_allclose(cost[ok], expected[ok], rtol=1e-12)


def test_the_short_risky_corridor_is_not_certified_and_its_bound_holds():
    """The two-corridor map: solved in the short risky corridor, the certificate must
    not skip the search (the longer corridor is cheaper), and the bound of the class
    round the block is below the cheaper path's cost (a lower bound), also with the
    fast marchings kept within the ends' ellipse for a band (the same classes settled)."""
    cs, probe, start, target = two_corridors()
    found = corridor_warm_starts(cs, probe, start, target, k=3)
    short = next(p for p in found if p.y.min() < 40.0)
    risky = plan_nlp(cs, probe, start, target, initial=short)
    best = plan_nlp(cs, probe, start, target, rng=0)
    assert risky.ok and best.ok and risky.path.y.min() < 40.0 < best.path.y.min()
    assert best.info["objective"] < risky.info["objective"]
    w = risky.info["weights"]
    d = math.hypot(target.x - start.x, target.y - start.y)
    assert not certified(cs, risky.path, risky.info["objective"], target, w, d)
    bounds = class_bounds(cs, risky.path, target, w)
    assert bounds.size >= 1 and np.min(bounds) <= path_cost(best.path, cs, w)
    # marched only within the ends' ellipse for a band above that cost: still below it
    need = 1.2 * path_cost(best.path, cs, w)
    within = class_bounds(cs, risky.path, target, w, need=need)
    assert np.min(within) <= path_cost(best.path, cs, w)
    np.testing.assert_array_equal(within >= need, bounds >= need)


def test_the_straight_line_bound_settles_first_and_decides_as_the_fast_marching(straight, monkeypatch):
    """The certificate bounds the start's side by the straight line first: where that
    settles every class (the straight case) the start's fast marching is not run; where
    it does not (the two corridors), it is, and the outcome is the full bounds' (same
    decision, same open pixels)."""
    from stingnlp.planners import nlp_quick

    calls = []
    cost_from = nlp_quick._cost_from
    monkeypatch.setattr(nlp_quick, "_cost_from", lambda cs, x, y, *a: calls.append((x, y)) or cost_from(cs, x, y, *a))
    corridors = two_corridors()
    short = next(p for p in corridor_warm_starts(*corridors, k=3) if p.y.min() < 40.0)   # the dearer one
    for (cs, probe, start, target), initial, certified_expected in (
            (straight, arc_guess(*straight, 0.5), True), (corridors, short, False)):
        res = plan_nlp(cs, probe, start, target, initial=initial)
        assert res.ok
        w, d = res.info["weights"], math.hypot(target.x - start.x, target.y - start.y)
        calls.clear()
        ok, open_px = nlp_quick.certify(cs, res.path, res.info["objective"], target, w, d)
        assert ok is certified_expected
        from_start = [c for c in calls if c == (float(res.path.x[0]), float(res.path.y[0]))]
        assert len(from_start) == (0 if ok else 1), calls
        # the decision of the fast-marching bounds alone
        full = nlp_quick.class_bounds(cs, res.path, target, w)
        good = (1.0 - nlp_quick.BOUND_SLACK) * full / d - w[1] >= res.info["objective"]
        assert bool(np.all(good)) is ok
        if not ok:
            _, (labels, ids) = nlp_quick.class_bounds(cs, res.path, target, w, components=True)
            np.testing.assert_array_equal(open_px, np.isin(labels, ids[~good]))


def test_the_straight_line_bound_is_below_the_fast_marching(straight):
    """The certificate's first bound of the start's side is a lower bound: below the
    fast-marching cost from the start everywhere it reaches (less its ≤ 3 % error)."""
    from stingnlp.planners import nlp_quick

    cs, probe, start, target = straight
    w = NLPPlanner(cs, probe).weights
    line = nlp_quick._line_from(cs, start.x, start.y, w)
    fmm = nlp_quick._cost_from(cs, start.x, start.y, w, nlp_quick._relaxed_free(cs, [(start.x, start.y)]))
    reached = np.isfinite(fmm)
    assert reached.mean() > 0.4                                          # the brain
    assert np.all(line[reached] <= 1.03 * fmm[reached] + 1e-9)
    assert np.max(line[reached] / np.maximum(fmm[reached], 1e-9)) > 0.6    # and not a trivial one


def test_the_banded_fast_marching_is_the_whole_field_capped_at_the_band():
    """The certificate's fast marchings stop at the bound it needs: within the band the
    field is the whole map's, past it (where still connected) the band itself, and a
    pocket the marching cannot reach stays inf, as in the whole field (capping it too
    would turn 'no path' into a finite cost)."""
    from stingnlp.planners import nlp_quick

    img = np.zeros((80, 160), np.uint8)
    img[20:60, 100:140] = 255
    img[28:52, 108:132] = 0                                  # a free pocket inside a ring
    cs = sn.ConfigurationSpace.from_array(img, probe_diameter=2.0)
    w = NLPPlanner(cs, sn.Probe(rmin=35.0)).weights
    free = nlp_quick._relaxed_free(cs, [(10.0, 40.0)])
    whole = nlp_quick._cost_from(cs, 10.0, 40.0, w, free)
    band = 0.5 * float(np.max(whole[np.isfinite(whole)]))
    banded = nlp_quick._cost_from(cs, 10.0, 40.0, w, free, band)
    pocket = free & ~np.isfinite(whole)
    assert pocket.sum() > 100                                # the ring's inside is unreachable
    np.testing.assert_array_equal(np.isfinite(banded), np.isfinite(whole))
    reached = np.isfinite(whole)
    np.testing.assert_allclose(banded[reached], np.minimum(whole[reached], band), rtol=0, atol=1e-12)
    assert np.sum(banded[reached] == band) > 0.2 * reached.sum()    # the band cut the marching


def test_the_ends_fields_are_reused_and_marched_again_for_a_wider_band(monkeypatch):
    """The certificate's fast marchings are kept per end (start or target) and weights:
    the same query again marches nothing (nor bounds the start by the straight line
    first: its field is at hand), one that needs a wider band marches again, and the
    decisions are those of fresh fields."""
    from stingnlp.planners import nlp_quick

    cs, probe, start, target = two_corridors()
    short = next(p for p in corridor_warm_starts(cs, probe, start, target, k=3) if p.y.min() < 40.0)
    res = plan_nlp(cs, probe, start, target, initial=short)
    w, d = res.info["weights"], math.hypot(target.x - start.x, target.y - start.y)
    calls = []
    cost_from = nlp_quick._cost_from
    monkeypatch.setattr(nlp_quick, "_cost_from", lambda cs, x, y, *a: calls.append((x, y)) or cost_from(cs, x, y, *a))
    lines = []
    line_from = nlp_quick._line_from
    monkeypatch.setattr(nlp_quick, "_line_from", lambda cs, x, y, *a: lines.append((x, y)) or line_from(cs, x, y, *a))
    J = res.info["objective"]
    first = nlp_quick.certify(cs, res.path, J, target, w, d)
    assert not first[0] and len(calls) == 2                        # the line did not settle: both ends marched
    assert len(lines) == 2                                         # (each end's: their ellipse)
    again = nlp_quick.certify(cs, res.path, J, target, w, d)
    assert len(calls) == 2 and again[0] == first[0]
    assert len(lines) == 2                                         # kept per end
    np.testing.assert_array_equal(again[1], first[1])
    wider = nlp_quick.certify(cs, res.path, 1.5 * J, target, w, d)
    assert len(calls) == 4                                         # a wider band: both marched again
    cs.cache(nlp_quick._CACHE_KEY, dict).clear()
    fresh = nlp_quick.certify(cs, res.path, 1.5 * J, target, w, d)
    assert fresh[0] == wider[0]
    np.testing.assert_array_equal(fresh[1], wider[1])


def risky_straight_line():
    """The straight line runs through a long 'dangerous' band (risk 0.8) over a block;
    the detour under the block is ~2× longer but risk-free (cost per mm 0.83 vs 0.25),
    so its lower bound is below the band's cost."""
    img = np.zeros((130, 160), np.uint8)
    img[40:101, 20:141] = 255
    img[:40, 20:141] = 204
    return sn.ConfigurationSpace.from_array(img), sn.Probe(rmin=15.0), sn.Pose(10, 20, 0.0), sn.Target(150, 20)


@pytest.mark.parametrize("seed", (0, 1))
def test_a_valid_arc_in_the_dearer_corridor_does_not_skip_the_search(seed):
    cs, probe, start, target = risky_straight_line()
    assert arc_guess(cs, probe, start, target, 0.5) is not None
    res = plan_nlp(cs, probe, start, target, rng=seed)
    assert res.ok, res.message
    # the detour's lower bound is below J in the band: the corridor search runs ...
    assert "arc: not certified, corridor search" in res.info["attempts"]
    assert sn.validate(res.path, cs, probe, start, target, ds=0.5).ok
    # ... and the answer is the corridor route's, for every seed
    slow = plan_nlp(cs, probe, start, target, rng=seed, options=NLPOptions(quick=False))
    assert res.info["objective"] <= slow.info["objective"] * (1 + J_RTOL)


def test_windowed_replan_is_valid_keeps_the_tail_and_is_deterministic():
    cs, probe, start, target = _case("coronal-around-ventricle")
    # the 2 mm mesh's optimum leaves a junction that qualifies for the window (the
    # default 4 mm one's does not: its replan re-solves the remainder)
    mesh = {"spacing": 2.0, "n_min": 24, "replan_project": False}     # (IPOPT's replans)
    planner = NLPPlanner(cs, probe, options=NLPOptions(**mesh))
    res = planner.plan(start, target, rng=0)
    assert res.ok
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from nlp import tip_pose

    tip = tip_pose(res.path, offset=-1.0, dtheta=0.05)
    again = planner.replan(res, tip)
    assert again.ok, again.message
    assert "window" in again.info, again.info["attempts"]
    assert sn.validate(again.path, cs, probe, again.start, target, ds=0.5).ok    # κ' held at the junction too
    # the rest of the previous path is kept: its last 10 mm are unchanged
    tail = res.path.s > res.path.length - 10.0
    far = np.hypot(again.path.x[-5:, None] - res.path.x[tail][None], again.path.y[-5:, None] - res.path.y[tail][None])
    assert far.min(axis=1).max() < 0.05
    twice = planner.replan(res, tip)
    np.testing.assert_array_equal(twice.path.points, again.path.points)
    # without the window: the whole remainder is re-solved (and valid too)
    whole = NLPPlanner(cs, probe, options=NLPOptions(replan_window=0.0, **mesh)).replan(res, tip)
    assert whole.ok and "window" not in whole.info


def test_a_tip_turned_into_avoid_is_classified_infeasible_with_evidence():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from nlp import tip_evidence, tip_pose

    cs, probe, start, target = _case("axial-csf")
    res = NLPPlanner(cs, probe).plan(start, target, rng=0)
    bad = tip_pose(res.path, offset=1.0, dtheta=0.05)
    assert "tip turned into avoid" in (tip_evidence(cs, probe, bad, target) or "")
    good = tip_pose(res.path, offset=-1.0, dtheta=0.05)
    assert tip_evidence(cs, probe, good, target) is None


def test_a_replan_time_limit_skips_the_fallbacks_once_spent():
    """From a tip turned into avoid the warm replan fails; with its time spent the replan
    returns without the neighbouring corridors and fresh trees, and says so."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from nlp import tip_pose

    cs, probe, start, target = _case("axial-csf")
    planner = NLPPlanner(cs, probe)
    res = planner.plan(start, target, rng=0)
    bad = tip_pose(res.path, offset=1.0, dtheta=0.05)
    fast = planner.replan(res, bad, rng=0, time_limit=1e-3)
    assert not fast.ok and fast.info["time_limited"]
    assert "time limit of 0.001 s reached" in fast.message
    # IPOPT stopped at the deadline too, and was not tried again on twice the mesh
    assert "User_Requested_Stop" in fast.info["attempts"]
    assert not any("again on" in a for a in fast.info["attempts"]), fast.info["attempts"]
    assert not any(a.startswith(("corridors:", "no corridor", "rgrrt", "globally")) for a in fast.info["attempts"])
    slow = planner.replan(res, bad, rng=0)
    assert not slow.ok and not slow.info["time_limited"]
    assert "User_Requested_Stop" not in slow.info["attempts"]
    assert any(a.startswith(("corridors:", "no corridor")) for a in slow.info["attempts"]), slow.info["attempts"]
    with pytest.raises(sn.InputError, match="time_limit"):
        planner.replan(res, bad, time_limit=0)
    # a feasible tip's replan (projected) within its limit: the same path, nothing cut
    good = tip_pose(res.path, offset=-1.0, dtheta=0.05)
    a, b = planner.replan(res, good, time_limit=600.0), planner.replan(res, good)
    assert a.ok and a.info["projected"] and a.info["time_limited"] is False
    np.testing.assert_array_equal(a.path.points, b.path.points)


class _Clock:
    """``time`` for the planners' deadlines with a clock that can jump ahead."""

    def __init__(self):
        self.ahead = 0.0

    def perf_counter(self):
        return time.perf_counter() + self.ahead


def test_a_query_time_limit_returns_the_best_path_found_in_time(monkeypatch):
    """The coronal default query: the quick arc's solution is not certified, so the
    corridor search follows.  With the clock past the limit once the certificate is
    done, the search is skipped and the valid quick solution comes back, marked
    ``time_limited``; a limit that is not reached changes nothing."""
    from stingnlp.planners import _common
    from test_nlp_quick2d import DEFAULT

    cs = sn.ConfigurationSpace.from_image(MAPS / "coronal.png")
    s, t, rmin = DEFAULT
    probe, start, target = sn.Probe(rmin=rmin), sn.Pose(*s), sn.Target(*t)
    planner = NLPPlanner(cs, probe)
    full = planner.plan(start, target, rng=0)
    assert full.ok and not full.info["time_limited"]
    assert any(a.startswith("corridors:") for a in full.info["attempts"])
    ample = planner.plan(start, target, rng=0, time_limit=600.0)
    assert not ample.info["time_limited"]
    np.testing.assert_array_equal(ample.path.points, full.path.points)

    clock = _Clock()
    monkeypatch.setattr(_common, "time", clock)
    certified = NLPPlanner._certified

    def certify_then_jump(self, *a, **k):
        out = certified(self, *a, **k)
        clock.ahead += 1e4
        return out

    monkeypatch.setattr(NLPPlanner, "_certified", certify_then_jump)
    cut = planner.plan(start, target, rng=0, time_limit=600.0)
    assert cut.ok and cut.info["time_limited"], cut.message
    assert "time limit of 600 s reached: warm starts skipped or cut short" in cut.message
    assert not any(a.startswith("corridors:") for a in cut.info["attempts"]), cut.info["attempts"]
    assert sn.validate(cut.path, cs, probe, start, target, ds=0.5).ok
    assert cut.info["initial"].method == "arcs"               # the quick route's solution
    assert cut.info["objective"] >= full.info["objective"] - 1e-9


def test_a_spent_query_time_limit_solves_nothing():
    cs, probe, start, target = _case("axial-csf")
    r = NLPPlanner(cs, probe).plan(start, target, rng=0, time_limit=1e-9)
    assert r.status is sn.Status.NO_PATH and r.path is None and r.info["time_limited"]
    assert "the time limit was reached first" in r.message and "last_attempt" not in r.info     # nothing solved
    via = sn.plan(cs, probe, start, target, method="nlp", time_limit=1e-9)
    assert via.status is sn.Status.NO_PATH and via.info["time_limited"]
    for bad in (0, -1.0, float("nan"), "1"):
        with pytest.raises(sn.InputError, match="time_limit"):
            NLPPlanner(cs, probe).plan(start, target, time_limit=bad)
        assert sn.plan(cs, probe, start, target, method="nlp", time_limit=bad).status is sn.Status.BAD_INPUT


def test_an_ends_first_marching_keeps_to_the_ellipse_and_later_starts_share_the_whole_band(monkeypatch):
    """The first certificate to a target marches both ends only within their ellipse (a
    lower bound all the same: the same decision and open pixels as fields over the whole
    band); a query to the target from a second start marches the target over the whole
    band, and a third start reuses it (its own start marched, the target not)."""
    from stingnlp.planners import nlp_quick

    cs, probe, start, target = two_corridors()
    short = next(p for p in corridor_warm_starts(cs, probe, start, target, k=3) if p.y.min() < 40.0)
    res = plan_nlp(cs, probe, start, target, initial=short)
    w, d = res.info["weights"], math.hypot(target.x - start.x, target.y - start.y)
    J = res.info["objective"]
    calls = []
    cost_from = nlp_quick._cost_from
    monkeypatch.setattr(nlp_quick, "_cost_from", lambda cs, x, y, w, free, band=0.0, within=None: calls.append(
        ((x, y), within is not None)) or cost_from(cs, x, y, w, free, band, within))
    cs.cache(nlp_quick._CACHE_KEY, dict).clear()
    first = nlp_quick.certify(cs, res.path, J, target, w, d)
    assert not first[0]
    assert sorted(calls) == sorted([((target.x, target.y), True), ((float(res.path.x[0]), float(res.path.y[0])), True)])
    # the same, with each end marched over the whole band (no ellipse)
    field = nlp_quick._End.field
    monkeypatch.setattr(nlp_quick._End, "field", lambda self, cs, band, other=None: field(self, cs, band))
    cs.cache(nlp_quick._CACHE_KEY, dict).clear()
    whole = nlp_quick.certify(cs, res.path, J, target, w, d)
    monkeypatch.undo()
    assert whole[0] == first[0]
    np.testing.assert_array_equal(whole[1], first[1])
    # later starts to the same target (the path's own start moved along its first pixels)
    monkeypatch.setattr(nlp_quick, "_cost_from", lambda cs, x, y, w, free, band=0.0, within=None: calls.append(
        ((x, y), within is not None)) or cost_from(cs, x, y, w, free, band, within))
    cs.cache(nlp_quick._CACHE_KEY, dict).clear()
    nlp_quick.certify(cs, res.path, J, target, w, d)
    marched_target = []
    for shift in (1.0, 2.0):
        moved = sn.Path(res.path.s, np.column_stack([res.path.x + shift, res.path.y, res.path.theta,
                                                      res.path.kappa]), "nlp")
        calls.clear()
        nlp_quick.certify(cs, moved, J, target, w, d)
        marched_target.append([c for c in calls if c[0] == (target.x, target.y)])
    assert marched_target[0] == [((target.x, target.y), False)]      # the second start: the whole band
    assert marched_target[1] == []                                    # the third: reused
