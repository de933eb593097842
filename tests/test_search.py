"""The risk-weighted lattice search, its cost-to-go field and the corridor warm starts."""

import math

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners.corridors import corridor_warm_starts, path_cost, same_class
from stingnlp.planners.cost_to_go import DEFAULT_WEIGHTS, cost_to_go, descent, lookup
from stingnlp.planners.registry import plan, spec
from stingnlp.planners.search import SearchOptions, plan_search

#: FMM's error against the Euclidean distance on a free map, beyond 10 mm of the
#: source: measured 0.3 % median, 2.5 % max at 1 mm/px (the point source is resolved by
#: one pixel; benchmarks/cost_to_go.py); Dijkstra's 8-neighbour metric is 8 % off.
FMM_RTOL = 0.03
SEEDS = (0, 1, 2)


def two_corridors():
    """A block in the middle; the upper corridor is shorter but 'dangerous' (risk 0.8),
    the lower one longer and 'accessible' (risk 0): cost per mm 0.83 vs 0.25."""
    img = np.full((130, 160), 51, np.uint8)
    img[40:101, 60:101] = 255
    img[:40, 55:106] = 204
    img[101:, 55:106] = 0
    return sn.ConfigurationSpace.from_array(img), sn.Probe(rmin=15.0), sn.Pose(10, 60, 0.0), sn.Target(150, 60)


def maze(legs=5, width=9, length=260, gap=40):
    """Long corridors (free width 7 mm for a 2 mm probe) joined by rooms: ~1 m to go."""
    img = np.full((gap * legs + 20, length + 20), 255, np.uint8)
    for k in range(legs):
        y = 20 + gap * k
        img[y - width // 2: y + width // 2 + 1, 10: length + 10] = 0
        if k < legs - 1:
            cols = slice(length - 45, length + 17) if k % 2 == 0 else slice(3, 55)
            img[y - width // 2: y + gap + width // 2 + 1, cols] = 0
    target = sn.Target(length if legs % 2 else 20, 20 + gap * (legs - 1))
    return sn.ConfigurationSpace.from_array(img), sn.Probe(rmin=15.0), sn.Pose(12, 20, 0.0), target


def check_valid(res, cs, probe):
    assert res.status is sn.Status.SOLVED, res.message
    rep = sn.validate(res.path, cs, probe, res.start, res.target, ds=0.5, check_kappa_rate=False)
    assert rep.ok, str(rep)
    assert rep.waived == ("kappa_rate",)
    assert rep.measured["max_kappa"] <= probe.kappa_max * (1 + 1e-3)


def test_weights_are_the_nlps():
    from stingnlp.planners.nlp import NLP_WEIGHTS

    assert DEFAULT_WEIGHTS == tuple(NLP_WEIGHTS)


@pytest.mark.parametrize("tx, ty", [(40.0, 70.0), (40.5, 70.0), (40.5, 70.5), (40.3, 69.6)],
                         ids=["pixel-centre", "edge", "pixel-corner", "off-grid"])
def test_field_matches_euclidean_distance_on_a_free_map(tx, ty):
    # a target on a pixel corner once gave an all-inf field (no node inside the source circle)
    cs = sn.ConfigurationSpace.from_array(np.zeros((120, 120), np.uint8), probe_diameter=0.0)
    t = sn.Target(tx, ty)
    f = cost_to_go(cs, t)
    ii, jj = np.mgrid[0:120, 0:120]
    d = np.hypot(jj - tx, ii - ty)
    far = d > 10
    alpha = DEFAULT_WEIGHTS[0]                  # risk 0: cost per mm is α
    rel = np.abs(f[far] / alpha - d[far]) / d[far]
    assert rel.max() < FMM_RTOL
    assert cost_to_go(cs, t) is f               # cached on the map


def test_field_is_infinite_where_walled_off():
    img = np.zeros((60, 60), np.uint8)
    img[:, 30] = 255
    cs = sn.ConfigurationSpace.from_array(img)
    f = cost_to_go(cs, (50.0, 30.0))
    assert np.isinf(lookup(f, cs, 10.0, 30.0))
    assert np.isfinite(lookup(f, cs, 45.0, 30.0))


def test_cheaper_longer_corridor_is_taken_for_every_seed():
    cs, probe, start, target = two_corridors()
    for seed in SEEDS:
        res = plan_search(cs, probe, start, target, rng=seed)
        check_valid(res, cs, probe)
        assert res.path.y.max() > 100.0          # below the block (rows 40..100)
        assert res.path.y.min() > 40.0 - 1.0     # never in the upper corridor


def test_field_descent_follows_the_cheap_corridor():
    cs, probe, start, target = two_corridors()
    line = descent(cost_to_go(cs, target), cs, (start.x, start.y))
    assert np.hypot(*(line[-1] - (target.x, target.y))) <= cs.resolution
    assert line[:, 1].max() > 100.0 and line[:, 1].min() > 40.0


def test_corridors_are_distinct_and_ordered_by_cost():
    cs, probe, start, target = two_corridors()
    paths = corridor_warm_starts(cs, probe, start, target, k=2)
    assert len(paths) == 2
    assert paths[0].y.max() > 100.0 and min(p.y.min() for p in paths[1:]) < 40.0
    costs = [p.costs["search_cost"] for p in paths]
    assert costs == sorted(costs)
    assert costs[0] == pytest.approx(path_cost(paths[0], cs))
    for a in range(len(paths)):
        rep = sn.validate(paths[a], cs, probe, start, target, ds=0.5, check_kappa_rate=False)
        assert rep.ok, str(rep)
        for b in range(a):
            assert not same_class(cs, paths[a], paths[b])


def test_deterministic():
    cs, probe, start, target = two_corridors()
    a = plan_search(cs, probe, start, target, rng=0)
    b = plan_search(cs, probe, start, target, rng=123)
    np.testing.assert_array_equal(a.path.points, b.path.points)
    pa = corridor_warm_starts(cs, probe, start, target, k=2)
    pb = corridor_warm_starts(cs, probe, start, target, k=2)
    assert len(pa) == len(pb)
    for p, q in zip(pa, pb):
        np.testing.assert_array_equal(p.points, q.points)


def test_a_spent_deadline_stops_the_searches():
    """A time-limited replan's corridor search: with the time used up no search expands
    a pose and no cut is searched; with time left the same warm starts as without."""
    import time

    from stingnlp.planners._common import Deadline
    from stingnlp.planners.search import search_refined

    cs, probe, start, target = two_corridors()
    spent = Deadline(1e-6)
    time.sleep(1e-3)
    arcs, info = search_refined(cs, probe, start, target, deadline=spent)
    assert arcs is None and info["stopped"] == "time limit reached" and info["expansions"] == 0
    log: list = []
    assert corridor_warm_starts(cs, probe, start, target, k=2, deadline=spent, log=log) == []
    assert len(log) == 1            # the first search stopped; no cut was searched
    ample = corridor_warm_starts(cs, probe, start, target, k=2, deadline=Deadline(600.0))
    for p, q in zip(ample, corridor_warm_starts(cs, probe, start, target, k=2), strict=True):
        np.testing.assert_array_equal(p.points, q.points)


def test_solves_a_maze_that_rgrrt_cannot_warm_start():
    cs, probe, start, target = maze()
    # iteration-bound (not time-bound), so the RG-RRT outcome is deterministic
    rr = sn.plan_rgrrt(cs, probe, start, target, rng=0, time_limit=600.0)
    assert rr.status is sn.Status.NO_PATH
    # the search is bound by expansions only (no clock), so the outcome is deterministic too
    res = plan_search(cs, probe, start, target)
    check_valid(res, cs, probe)
    assert res.path.length > 900.0


def test_no_path_on_a_walled_map():
    img = np.zeros((80, 120), np.uint8)
    img[:, 60:63] = 255
    cs = sn.ConfigurationSpace.from_array(img)
    res = plan_search(cs, sn.Probe(rmin=20.0), sn.Pose(10, 40, 0.0), sn.Target(100, 40))
    assert res.status is sn.Status.NO_PATH and res.path is None
    assert corridor_warm_starts(cs, sn.Probe(rmin=20.0), sn.Pose(10, 40, 0.0), sn.Target(100, 40)) == []


def test_bundled_map_via_registry():
    cs = sn.ConfigurationSpace.from_image("maps/coronal.png")
    probe = sn.Probe(rmin=35.0)
    res = plan(cs, probe, (12.0, 52.0, 0.412486), (48.0, 94.0), method="search", waive=("kappa_rate",))
    check_valid(res, cs, probe)
    assert spec("search").waives == ("kappa_rate",)
    assert res.info["cost"] == pytest.approx(path_cost(res.path, cs), rel=0.02)


def test_nlp_accepts_the_corridor_warm_starts():
    cs, probe, start, target = two_corridors()
    paths = corridor_warm_starts(cs, probe, start, target, k=2)
    res = sn.plan_nlp(cs, probe, start, target, initial=paths)
    assert res.status is sn.Status.SOLVED, res.message
    assert sn.validate(res.path, cs, probe, start, target, ds=0.5).ok
    assert res.path.y.max() > 100.0          # the cheap corridor


@pytest.mark.parametrize("bad, match", [
    (dict(options="fast"), "options: expected a SearchOptions"),
    (dict(steps=2.0), "unknown 'steps'"),
    (dict(weights=(0.0, 0.0, 1.0)), "length weight"),
    (dict(ds=-1.0), "ds: expected"),
])
def test_bad_input(bad, match):
    cs, probe, start, target = two_corridors()
    with pytest.raises(sn.InputError, match=match):
        plan_search(cs, probe, start, target, **bad)


@pytest.mark.parametrize("kw", [dict(step=0.0), dict(curvatures=4), dict(headings=4), dict(refinements=-1),
                                dict(heuristic_weight=0.5), dict(cell=math.nan)])
def test_bad_options(kw):
    with pytest.raises(sn.InputError, match="expected"):
        SearchOptions(**kw)
