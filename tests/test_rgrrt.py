"""RG-RRT core (REACHABLE, VALID EDGE, growth) and the circular-arc planner."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import stingnlp as sn
from independent import problems
from stingnlp.planners.rgrrt import arc_edge, arc_steer, plan_rgrrt, solve_arc
from stingnlp.planners.rrt import EdgeChecker, reachable

SEEDS = range(10)
#: Randomised planners: at least this many of the 10 fixed seeds must succeed.
MIN_SUCCESSES = 9
#: Hang guard only (the measured NO_PATH time is the planner's time_limit, ~1 s).
HANG_GUARD_S = 20.0
#: Exact-geometry tolerance for the closed-form arc formulas (mm, rad).
EXACT = 1e-9


# ---------------------------------------------------------------- REACHABLE (eq. 2.19)
@pytest.mark.parametrize("local, expected", [
    ((10.0, 0.0), True),          # straight ahead
    ((-1.0, 0.0), False),         # behind
    ((0.0, 5.0), False),          # abeam: px must be > 0
    ((5.0, 10.0), False),         # inside the left circle: 125 < 2·35·10
    ((40.0, 20.0), True),         # 2000 >= 1400
    ((24.6, 10.0), True),         # just outside: sqrt(2·35·10 − 100) = 24.495
    ((24.4, 10.0), False),        # just inside
    ((24.4, -10.0), False),       # the right circle is the mirror image
    ((24.6, -10.0), True),
    ((1.0, 80.0), True),          # |py| > 2·rmin: every point ahead is outside
])
def test_reachable_hand_points(local, expected):
    assert bool(reachable(np.array([0.0, 0.0, 0.0]), np.array(local), 35.0)) is expected


def test_reachable_uses_the_node_frame_and_is_vectorised():
    # θ = π/2: ahead is +y, the local +py side (towards θ + π/2) is −x.
    poses = np.array([[10.0, 20.0, math.pi / 2], [10.0, 20.0, -math.pi / 2]])
    assert reachable(poses, np.array([10.0, 40.0]), 35.0).tolist() == [True, False]
    # local (5, 30) from the first pose: 25 + 900 < 2·35·30 -> inside a circle
    assert not reachable(poses[0], np.array([10.0 - 30.0, 20.0 + 5.0]), 35.0)


# ---------------------------------------------------------------- SOLVE PARAMETERS (eq. 2.23)
@pytest.mark.parametrize("phi", [0.6, -0.6, 1.2, 1e-4])
def test_solve_arc_hand_case(phi):
    R, th = 40.0, 0.3
    pose = np.array([1.0, 2.0, th])
    lx, ly = R * math.sin(abs(phi)), math.copysign(R * (1 - math.cos(phi)), phi)
    world = pose[:2] + np.array([math.cos(th) * lx - math.sin(th) * ly, math.sin(th) * lx + math.cos(th) * ly])
    kappa, dphi, length = solve_arc(pose, world)
    assert kappa == pytest.approx(math.copysign(1 / R, phi), rel=1e-6, abs=1e-12)
    assert dphi == pytest.approx(phi, rel=1e-9)
    assert length == pytest.approx(R * abs(phi), rel=1e-9)
    end = arc_steer(pose, world).end
    assert np.allclose(end[:2], world, atol=EXACT) and end[2] == pytest.approx(th + phi, abs=EXACT)


def test_arc_samples_lie_on_the_circle():
    pose, R = (5.0, -3.0, 2.0), 35.0
    e = arc_edge(pose, -1 / R, 50.0)
    rows = e.samples(0.5)
    # right turn (κ < 0): centre at the pose's −(θ + π/2) side
    cx, cy = pose[0] + R * math.sin(pose[2]), pose[1] - R * math.cos(pose[2])
    assert np.allclose(np.hypot(rows[:, 1] - cx, rows[:, 2] - cy), R, atol=EXACT)
    assert np.allclose(np.diff(rows[:, 3]) / np.diff(rows[:, 0]), -1 / R)
    assert rows[-1, 0] == pytest.approx(50.0) and np.all(np.diff(rows[:, 0]) <= 0.5 + 1e-12)


def test_arc_steer_truncates_without_changing_the_radius():
    pose = np.array([0.0, 0.0, 0.0])
    full = arc_steer(pose, np.array([30.0, 20.0]))
    short = arc_steer(pose, np.array([30.0, 20.0]), 5.0)
    assert short.length == 5.0 and short.params["kappa"] == full.params["kappa"]


# ---------------------------------------------------------------- VALID EDGE entry rule
def test_edge_checker_waives_the_margin_only_at_the_entry(make_skull_map):
    cs = make_skull_map()
    probe = sn.Probe(rmin=35.0, diameter=2.0)
    c = 75.0
    # a pixel outside avoid but inside its dilation: right next to the skull
    x0 = next(x for x in np.arange(0.0, c, 1.0) if cs.is_free(x, c, dilated=False))
    assert not cs.is_free(x0, c)
    e = arc_edge((x0, c, 0.0), 0.0, 1.5)
    check = EdgeChecker(cs, probe)
    assert check(e, 0.0)            # within the first diameter mm: raw avoid only
    assert not check(e, 10.0)       # deeper in: the full margin holds
    assert not EdgeChecker(cs, sn.Probe(rmin=35.0, diameter=2.0, max_length=5.0))(e, 4.0)


# ---------------------------------------------------------------- planner on the default case
@pytest.fixture(scope="module")
def rgrrt_runs(coronal):
    cs, probe, start, target = coronal
    return [plan_rgrrt(cs, probe, start, target, rng=seed) for seed in SEEDS]


def test_rgrrt_default_case_success_rate_and_validity(coronal, rgrrt_runs):
    cs, probe, start, target = coronal
    ok = [r for r in rgrrt_runs if r.ok]
    assert len(ok) >= MIN_SUCCESSES
    for r in ok:
        rep = sn.validate(r.path, cs, probe, start, target, ds=0.5, check_kappa_rate=False)
        assert rep.ok, str(rep)
        assert r.report.waived == ("kappa_rate",) and "waived" in r.message
        assert problems(r.path, cs, probe, start, target, rate=False) == []   # independent checker
        assert math.hypot(r.path.x[-1] - target.x, r.path.y[-1] - target.y) < 1e-6   # exactly at the target
        tree = r.info["tree"]
        n = len(tree["poses"])
        assert tree["poses"].shape == (n, 3) and tree["parents"][0] == -1 and len(tree["edges"]) == n - 1
        assert r.info["tree_path"][0] == 0


def test_rgrrt_arc_paths_fail_the_full_validator_on_kappa_rate(coronal, rgrrt_runs):
    """Documents the limitation: κ jumps at arc junctions, so |κ'| is unbounded."""
    cs, probe, start, target = coronal
    multi = [r for r in rgrrt_runs if r.ok and len(r.info["arcs"]) >= 2
             and len({round(k, 9) for k, _ in r.info["arcs"]}) >= 2]
    assert multi, "expected at least one path of several arcs"
    for r in multi:
        full = sn.validate(r.path, cs, probe, start, target, ds=0.5)
        assert "kappa_rate" in full.kinds()
        assert full.kinds() <= {"kappa_rate"}


def test_rgrrt_is_deterministic(coronal):
    cs, probe, start, target = coronal
    a = plan_rgrrt(cs, probe, start, target, rng=3)
    b = plan_rgrrt(cs, probe, start, target, rng=np.random.default_rng(3))
    assert a.ok and b.ok and np.array_equal(a.path.points, b.path.points)


def test_rgrrt_shortcut_does_not_lengthen(coronal):
    cs, probe, start, target = coronal
    for seed in (0, 1, 2):
        raw = plan_rgrrt(cs, probe, start, target, rng=seed, shortcut=False)
        cut = plan_rgrrt(cs, probe, start, target, rng=seed, shortcut=True)
        assert raw.ok and cut.ok
        assert cut.path.length <= raw.path.length + 0.5
        assert len(cut.info["arcs"]) <= len(raw.info["arcs"])


# ---------------------------------------------------------------- no path
def wall_case(make_skull_map):
    cs = make_skull_map(wall=(70, 78))
    return cs, sn.Probe(rmin=35.0, diameter=2.0), sn.Pose(30.0, 74.5, 0.0), sn.Target(110.0, 74.5)


def test_rgrrt_wall_gives_no_path_in_bounded_time(make_skull_map):
    cs, probe, start, target = wall_case(make_skull_map)
    t = time.perf_counter()
    r = plan_rgrrt(cs, probe, start, target, rng=0, time_limit=1.0)
    assert time.perf_counter() - t < HANG_GUARD_S
    assert r.status is sn.Status.NO_PATH and r.path is None and "reached" in r.message


def test_rgrrt_bad_goal_bias_is_input_error(coronal):
    cs, probe, start, target = coronal
    with pytest.raises(sn.InputError, match="goal_bias"):
        plan_rgrrt(cs, probe, start, target, rng=0, goal_bias=1.5)
