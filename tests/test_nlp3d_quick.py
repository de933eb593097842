"""The 3-D NLP's quick warm start (:mod:`stingnlp.planners.nlp3d_quick`): the single arc
through the target when it is clear, the trees when it is not; deterministic.

On the synthetic ball of brain of ``test_rrt3d`` (a ventricle on the straight line from
its superior entry to its deep target): that query's arc is blocked, while a straight
query 20 mm to the side of the ventricle is clear.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.planners.nlp3d import plan_nlp3d
from stingnlp.planners.nlp3d_quick import METHOD, quick_arc
from stingnlp.probe import Probe
from stingnlp.result import Status
from stingnlp.validate3d import validate3d
from test_rrt3d import BRAIN_R, DIAMETER, START, TARGET, ball_volume, independent_check

PROBE = Probe(rmin=35.0, diameter=DIAMETER)
#: A straight query 20 mm beside the ventricle (entry 2 mm inside the ball's surface).
SIDE_X = -20.0
SIDE_START = Pose3D(SIDE_X, 0.0, math.sqrt(BRAIN_R**2 - SIDE_X**2) - 2.0, 0.0, 0.0, -1.0)
SIDE_TARGET = Target3D(SIDE_X, 0.0, -10.0)


@pytest.fixture(scope="module")
def vol():
    return ball_volume()


def test_quick_arc_is_the_clear_arc_through_the_target_or_none(vol):
    q = quick_arc(vol, PROBE, SIDE_START, SIDE_TARGET, 0.5)
    assert q is not None and q.method == METHOD and q.status is Status.NO_PATH   # a warm start, no answer
    (kappa, length), = q.info["arcs"]
    assert kappa == pytest.approx(0.0, abs=1e-12)
    assert length == pytest.approx(SIDE_START.position[2] - SIDE_TARGET.position[2])
    assert np.allclose(q.path.points[-1], SIDE_TARGET.position, atol=1e-9)
    # through the ventricle, too tight a turn, behind the start: none
    assert quick_arc(vol, PROBE, START, TARGET, 0.5) is None
    tight = Target3D(SIDE_X + 12.0, 0.0, SIDE_START.position[2] - 6.0)
    assert quick_arc(vol, PROBE, SIDE_START, tight, 0.5) is None
    behind = Target3D(SIDE_X, 0.0, SIDE_START.position[2] + 1.0)
    assert quick_arc(vol, PROBE, SIDE_START, behind, 0.5) is None


def test_clear_query_is_solved_from_the_quick_arc_without_trees(vol):
    r = plan_nlp3d(vol, PROBE, SIDE_START, SIDE_TARGET, rng=0)
    assert r.status is Status.SOLVED, r.message
    assert r.info["attempts"][0] == "quick arc:clear"
    assert not any(a.startswith(("smooth3d", "rgrrt3d")) for a in r.info["attempts"])
    assert r.info["initial"].method == METHOD
    rep = validate3d(r.path, vol, PROBE, SIDE_START, SIDE_TARGET)         # no waiver: κ' held
    assert rep.ok and rep.waived == () and "kappa_rate" not in rep.kinds()
    independent_check(r.path, PROBE, SIDE_START, SIDE_TARGET)
    # no randomness on the quick route: another seed gives the same path
    r1 = plan_nlp3d(vol, PROBE, SIDE_START, SIDE_TARGET, rng=1)
    assert np.array_equal(r1.path.points, r.path.points)


def test_blocked_quick_arc_falls_back_to_the_trees_deterministically(vol):
    r = plan_nlp3d(vol, PROBE, START, TARGET, rng=0)
    assert r.status is Status.SOLVED, r.message
    assert r.info["attempts"][0] == "quick arc:blocked"
    assert r.info["initial"].method in ("smooth3d", "rgrrt3d")
    rep = validate3d(r.path, vol, PROBE, START, TARGET)
    assert rep.ok and rep.waived == ()
    independent_check(r.path, PROBE, START, TARGET)
    again = plan_nlp3d(vol, PROBE, START, TARGET, rng=0)
    assert again.info["attempts"] == r.info["attempts"]
    assert np.array_equal(again.path.points, r.path.points)
