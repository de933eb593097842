"""The lattice search's budget is a count of expansions, never a clock.

The same query must give the same path on an idle and on a loaded machine: here a
"loaded machine" is a clock that jumps an hour per reading, which ends any wall-clock
budget at once.  Also: the levels of the refined search share one budget, and the
padded-grid collision test is the same test as the straightforward one.
"""

import math
import time

import numpy as np
import pytest
from scipy import ndimage

import stingnlp as sn
from stingnlp.planners import corridors as corridors_mod
from stingnlp.planners.corridors import corridor_warm_starts
from stingnlp.planners.search import CHECK_MARGIN_PX, LatticeSearch, SearchOptions, plan_search, search_refined, solve_arc
from test_search import two_corridors


def detour():
    """A wall with one gap at the far end: the target, just behind the wall, is ~200 mm away by path."""
    img = np.zeros((90, 140), np.uint8)
    img[40:46, :115] = 255
    return sn.ConfigurationSpace.from_array(img), sn.Probe(rmin=15.0), sn.Pose(20, 20, 0.0), sn.Target(20, 70)


class LoadedClock:
    """``time.perf_counter`` / ``time.monotonic`` / ``time.time`` that advance an hour per call."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 3600.0
        return self.t


def test_same_path_on_a_loaded_machine(monkeypatch):
    cs, probe, start, target = detour()
    idle = plan_search(cs, probe, start, target)
    assert idle.status is sn.Status.SOLVED, idle.message
    assert idle.path.length > 150.0                      # the long way round
    fresh_cs = detour()[0]                               # no cached searcher or field
    clock = LoadedClock()
    for name in ("perf_counter", "monotonic", "time"):
        monkeypatch.setattr(time, name, clock)
    loaded = plan_search(fresh_cs, probe, start, target)
    monkeypatch.undo()
    assert loaded.status is sn.Status.SOLVED, loaded.message
    np.testing.assert_array_equal(idle.path.points, loaded.path.points)
    assert loaded.info["expansions"] == idle.info["expansions"]


def test_corridors_same_on_a_loaded_machine(monkeypatch):
    cs, probe, start, target = two_corridors()
    idle = corridor_warm_starts(cs, probe, start, target, k=2)
    clock = LoadedClock()
    for name in ("perf_counter", "monotonic", "time"):
        monkeypatch.setattr(time, name, clock)
    loaded = corridor_warm_starts(two_corridors()[0], probe, start, target, k=2)
    monkeypatch.undo()
    assert len(idle) == len(loaded) == 2
    for p, q in zip(idle, loaded):
        np.testing.assert_array_equal(p.points, q.points)


def test_budget_is_expansions_and_says_so():
    cs, probe, start, target = detour()
    full = plan_search(cs, probe, start, target)
    need = full.info["expansions"]
    short = plan_search(cs, probe, start, target, max_expansions=need // 2)
    assert short.status is sn.Status.NO_PATH and short.path is None
    assert f"budget of {need // 2} expansions spent" in short.message
    assert short.info["expansions"] == need // 2
    again = plan_search(cs, probe, start, target, max_expansions=need)
    np.testing.assert_array_equal(again.path.points, full.path.points)


def test_refinement_levels_share_one_budget():
    # a target behind the start in a corridor too narrow to turn round in: connected
    # (finite cost-to-go) but κ-infeasible, so every level is exhausted without a path
    img = np.full((40, 70), 255, np.uint8)
    img[15:26, 5:65] = 0
    cs = sn.ConfigurationSpace.from_array(img)
    probe, start, target = sn.Probe(rmin=20.0), sn.Pose(40, 20, 0.0), sn.Target(25, 20)
    level1 = search_refined(cs, probe, start, target, options=SearchOptions(refinements=0))[1]
    every = search_refined(cs, probe, start, target, options=SearchOptions(refinements=1))[1]
    assert every["levels"] == 2 and every["stopped"].startswith("every")
    n1 = level1["expansions"]
    assert 10 < n1 < every["expansions"] - 10
    opts = SearchOptions(refinements=1, max_expansions=n1 + 5)
    arcs, info = search_refined(cs, probe, start, target, options=opts)
    assert arcs is None
    assert info["expansions"] == n1 + 5 and info["levels"] == 2
    assert info["stopped"] == f"budget of {n1 + 5} expansions spent"


def test_later_corridor_searches_are_bounded_by_a_count():
    assert isinstance(corridors_mod.LATER_MAX_EXPANSIONS, int) and corridors_mod.LATER_MAX_EXPANSIONS >= 1
    assert not hasattr(corridors_mod, "LATER_TIME_LIMIT")
    assert "time_limit" not in SearchOptions.names()


def _free_reference(search, x, y, s):
    """The collision test written out plainly (clip, inside, four pixels per point)."""
    cs = search.cspace
    h, w = cs.shape
    fy, fx = y / cs.resolution, x / cs.resolution
    d = CHECK_MARGIN_PX
    i0, i1 = np.rint(fy - d).astype(int), np.rint(fy + d).astype(int)
    j0, j1 = np.rint(fx - d).astype(int), np.rint(fx + d).astype(int)
    inside = (i0 >= 0) & (j0 >= 0) & (i1 < h) & (j1 < w)
    i0, i1, j0, j1 = (np.clip(a, 0, n - 1) for a, n in ((i0, h), (i1, h), (j0, w), (j1, w)))

    def hit(g):
        return g[i0, j0] | g[i0, j1] | g[i1, j0] | g[i1, j1]

    bad = np.where(s < search.probe.diameter, hit(cs.avoid), hit(cs.obstacle))
    return inside & ~bad


@pytest.mark.parametrize("seed", [0, 1])
def test_padded_collision_test_is_the_plain_one(seed):
    cs = sn.ConfigurationSpace.from_image("maps/axial.png")
    search = LatticeSearch(cs, sn.Probe(rmin=35.0))
    rng = np.random.default_rng(seed)
    h, w = cs.shape
    x = rng.uniform(-3.0, w + 3.0, 20_000) * cs.resolution
    y = rng.uniform(-3.0, h + 3.0, 20_000) * cs.resolution
    s = rng.uniform(0.0, 4.0, 20_000)                   # about half in the entry margin
    ok, i, j = search._free(x, y, s, None)
    np.testing.assert_array_equal(ok, _free_reference(search, x, y, s))
    assert 0.1 < ok.mean() < 0.9                        # both outcomes are exercised
    assert i.min() >= 0 and i.max() < h and j.min() >= 0 and j.max() < w


def _random_poses(cs, rng, n):
    h, w = cs.shape
    x = rng.uniform(0.0, w, n) * cs.resolution
    y = rng.uniform(0.0, h, n) * cs.resolution
    return x, y, rng.uniform(-math.pi, math.pi, n)


def test_far_pose_shortcut_implies_the_collision_test():
    """Where a pose's pixel is far enough from the bad pixels the search takes every
    primitive from it as free without testing them: the test must agree, near the
    obstacles and the map's edge too (a sufficient condition only)."""
    cs = sn.ConfigurationSpace.from_image("maps/axial.png")
    search = LatticeSearch(cs, sn.Probe(rmin=35.0))
    P = search.prims
    rng = np.random.default_rng(3)
    far = free_all = 0
    for x, y, th in zip(*_random_poses(cs, rng, 6000)):
        s0 = search.probe.diameter + 1.0
        X = x + math.cos(th) * P.dx - math.sin(th) * P.dy
        Y = y + math.sin(th) * P.dx + math.cos(th) * P.dy
        ok, i, j = search._free(X, Y, s0 + P.t[None, :], None)
        free_all += bool(ok.all())
        if search._clear_around(x, y, s0, None):
            far += 1
            assert ok.all(), (x, y, th)
            I, J = search._pixels(X, Y)
            np.testing.assert_array_equal(I, i)
            np.testing.assert_array_equal(J, j)
    assert 0.2 * free_all < far < free_all          # used often, and only a sufficient condition
    assert not search._clear_around(40.0, 40.0, 0.5, None)         # never in the entry margin


def test_shot_prepass_rejects_only_what_the_full_test_rejects(monkeypatch):
    """The few points looked at before a goal arc's coarse pass: an arc they reject is
    rejected by the full collision test too (short arcs from poses next to the
    obstacles, some starting in the entry margin)."""
    cs = sn.ConfigurationSpace.from_image("maps/axial.png")
    search = LatticeSearch(cs, sn.Probe(rmin=15.0))
    cost = np.ones(cs.shape)
    rng = np.random.default_rng(4)
    near = ndimage.binary_dilation(cs.obstacle, iterations=3) & ~cs.obstacle
    rows, cols = np.nonzero(near)
    rejected = 0
    for k in rng.choice(rows.size, 3000):
        pose = (float(cols[k] * cs.resolution), float(rows[k] * cs.resolution), float(rng.uniform(-math.pi, math.pi)))
        d, a = rng.uniform(4.0, 25.0), pose[2] + rng.uniform(-0.8, 0.8)
        target = sn.Target(pose[0] + d * math.cos(a), pose[1] + d * math.sin(a))
        s0 = float(rng.uniform(0.0, 3.0))
        kappa, _, length = solve_arc(pose, (target.x, target.y))
        if search._shot_blocked(pose, s0, kappa, length, None):
            rejected += 1
            with monkeypatch.context() as m:
                m.setattr(search, "_shot_blocked", lambda *a: False)
                assert search._shot(pose, s0, target, cost, None) is None, (pose, s0, target)
    assert rejected > 300
