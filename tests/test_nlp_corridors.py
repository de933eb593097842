"""The NLP's default warm starts: the lattice search's cheapest corridors (issue 10)."""

from __future__ import annotations

import numpy as np

import stingnlp as sn
from stingnlp.planners.nlp import NLPOptions, plan_nlp
from stingnlp.planners.search import SearchOptions

from test_search import maze, two_corridors

SEEDS = (0, 1, 2)


def test_the_cheaper_longer_corridor_for_every_seed():
    cs, probe, start, target = two_corridors()
    paths = []
    for seed in SEEDS:
        res = plan_nlp(cs, probe, start, target, rng=seed)
        assert res.status is sn.Status.SOLVED, res.message
        assert sn.validate(res.path, cs, probe, start, target, ds=0.5).ok     # κ' bound held
        assert res.path.y.max() > 100.0 and res.path.y.min() > 40.0 - 1.0  # the lower, longer corridor
        assert res.path.length > np.hypot(target.x - start.x, target.y - start.y) + 10.0
        # several classes were solved (the risky short one among them), the best kept;
        # or the quick route's solution was certified: no other class can be cheaper
        att = res.info["attempts"]
        assert any(a.startswith("corridors:") and int(a.split(":")[1]) >= 2 for a in att) or \
            "arc: certified, no cheaper corridor" in att
        paths.append(res.path)
    # deterministic: no dependence on the seed
    for p in paths[1:]:
        np.testing.assert_array_equal(p.points, paths[0].points)


def test_rgrrt_default_takes_the_risky_short_corridor_somewhere():
    """Why the default changed: the risk-blind RG-RRT warm start lands in the short
    risky corridor for some seed, and the NLP stays there."""
    cs, probe, start, target = two_corridors()
    rr = NLPOptions(warm_start="rgrrt")
    ys = [plan_nlp(cs, probe, start, target, rng=s, options=rr) for s in SEEDS]
    ok = [r for r in ys if r.ok]
    assert ok and any(r.path.y.min() < 40.0 for r in ok) or len(ok) < len(ys)


def test_solves_a_maze_that_rgrrt_cannot_warm_start():
    cs, probe, start, target = maze()
    # iteration-bound (not time-bound), so the RG-RRT outcome is deterministic
    assert sn.plan_rgrrt(cs, probe, start, target, rng=0, time_limit=600.0).status is sn.Status.NO_PATH
    # ~1 m of path: a coarser mesh than the default keeps the solver small
    res = plan_nlp(cs, probe, start, target, rng=0, options=NLPOptions(
        spacing=4.0, n_max=320, search=SearchOptions()))
    assert res.status is sn.Status.SOLVED, res.message
    assert sn.validate(res.path, cs, probe, start, target, ds=0.5).ok
    assert res.path.length > 900.0
