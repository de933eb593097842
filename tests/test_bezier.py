"""Bézier maths and the globally smooth planner."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import stingnlp as sn
from independent import problems
from stingnlp.planners.bezier import (bernstein, bezier, bezier_curvature, bezier_samples, make_line_reach,
                                      make_line_steer, plan_globally_smooth)

SEEDS = range(10)
MIN_SUCCESSES = 9
HANG_GUARD_S = 20.0
#: Closed-form values of polynomials evaluated in float64.
EXACT = 1e-12

#: y = x² on x ∈ [−1, 1] as a quadratic Bézier: x = 2t − 1, y = (2t − 1)².
PARABOLA = np.array([[-1.0, 1.0], [0.0, -1.0], [1.0, 1.0]])


def test_bernstein_is_a_partition_of_unity():
    t = np.linspace(0, 1, 7)
    for n in (1, 5, 30, 60):
        b = bernstein(n, t)
        assert b.shape == (7, n + 1) and np.all(b >= 0)
        assert np.allclose(b.sum(axis=1), 1.0, atol=1e-13)


def test_bezier_reproduces_the_parabola_and_its_derivatives():
    t = np.array([0.0, 0.25, 0.5, 1.0])
    x = 2 * t - 1
    assert np.allclose(bezier(PARABOLA, t), np.column_stack([x, x * x]), atol=EXACT)
    assert np.allclose(bezier(PARABOLA, t, 1), np.column_stack([np.full_like(t, 2.0), 4 * x]), atol=EXACT)
    assert np.allclose(bezier(PARABOLA, t, 2), [[0.0, 8.0]] * 4, atol=EXACT)


def test_bezier_curvature_of_the_parabola():
    # κ(x) = y'' / (1 + y'²)^{3/2} = 2 / (1 + 4x²)^{3/2}, positive: θ increases (turns to +y)
    t = np.array([0.0, 0.25, 0.5])
    x = 2 * t - 1
    assert np.allclose(bezier_curvature(PARABOLA, t), 2 / (1 + 4 * x * x) ** 1.5, rtol=1e-12)
    assert bezier_curvature(PARABOLA, [0.5])[0] == pytest.approx(2.0)
    # mirrored (y → −y) the curve turns the other way
    assert bezier_curvature(PARABOLA * [1, -1], [0.5])[0] == pytest.approx(-2.0)


def test_bezier_curvature_at_the_start_by_hand():
    # κ(0) = (n−1)/n · (Δ0 × Δ1) / |Δ0|³ = 1/2 · 1 / 1 for this quadratic
    assert bezier_curvature([[0, 0], [1, 0], [1, 1]], [0.0])[0] == pytest.approx(0.5)


def test_bezier_quarter_circle_curvature():
    R, k = 20.0, 4 / 3 * (math.sqrt(2) - 1)   # the classic cubic approximation
    P = R * np.array([[1, 0], [1, k], [k, 1], [0, 1]])
    kap = bezier_curvature(P, np.linspace(0, 1, 101))
    # at t = 0 by hand: (2/3)·(Δ0 × Δ1)/|Δ0|³ = 2(1 − k) / (3k²R); θ goes π/2 → π, so κ > 0
    assert kap[0] == pytest.approx(2 * (1 - k) / (3 * k * k * R), rel=1e-12)
    assert np.allclose(kap, 1 / R, rtol=0.03) and np.all(kap > 0)   # close to the circle


def test_bezier_samples_arc_length_and_heading():
    s, x, y, th, kap = bezier_samples(PARABOLA, 4001)
    exact = math.sqrt(5) + math.asinh(2) / 2       # ∫ sqrt(1 + 4x²) dx on [−1, 1]
    assert s[-1] == pytest.approx(exact, rel=1e-10)
    assert th[0] == pytest.approx(math.atan2(-4, 2)) and th[-1] == pytest.approx(math.atan2(4, 2))
    chord = np.hypot(np.diff(x), np.diff(y))
    assert np.all(chord <= np.diff(s) + 1e-15) and np.allclose(chord, np.diff(s), rtol=1e-5)


def test_line_steer_modes():
    pose = np.array([0.0, 0.0, 0.0])
    p = np.array([20.0, 10.0])
    seg = make_line_steer(35.0, heading="segment")(pose, p)
    assert np.allclose(seg.end, (20.0, 10.0, math.atan2(10, 20)))
    ch = make_line_steer(35.0, heading="chord")(pose, p)
    # chord of the arc through p: end heading θ + φ = 2·atan2(py, px)
    assert np.allclose(ch.end, (20.0, 10.0, 2 * math.atan2(10, 20)))
    # from the start pose the edges run along the start ray
    start = sn.Pose(0.0, 0.0, 0.0)
    ray = make_line_steer(35.0, start)(pose, p, 8.0)
    assert np.allclose(ray.end, (8.0, 0.0, 0.0))
    assert make_line_steer(35.0, start)(pose, p, None) is None    # exact: not on the ray
    assert bool(make_line_reach(35.0, start)(pose, np.array([1.0, 30.0])))      # root: ahead
    assert not bool(make_line_reach(35.0)(pose, np.array([1.0, 30.0])))
    # segment mode: clipped to 5 mm a 30° turn is not reachable (5 < 70·sin 30°)
    r = make_line_reach(35.0, heading="segment")
    q = np.array([40 * math.cos(0.5236), 40 * math.sin(0.5236)])
    assert bool(r(pose, q, None)) and not bool(r(pose, q, 5.0))


# ---------------------------------------------------------------- planner
@pytest.fixture(scope="module")
def smooth_runs(coronal):
    cs, probe, start, target = coronal
    return [plan_globally_smooth(cs, probe, start, target, rng=seed) for seed in SEEDS]


def test_globally_smooth_default_case_fully_valid(coronal, smooth_runs):
    cs, probe, start, target = coronal
    ok = [r for r in smooth_runs if r.ok]
    assert len(ok) >= MIN_SUCCESSES
    for r in ok:
        rep = sn.validate(r.path, cs, probe, start, target, ds=0.5)   # κ' checked
        assert rep.ok and not rep.waived, str(rep)
        assert problems(r.path, cs, probe, start, target) == []      # and by an independent checker
        cp = r.info["control_points"]
        assert np.allclose(cp[0], start.xy) and np.allclose(cp[-1], target.xy)
        u = np.array([math.cos(start.theta), math.sin(start.theta)])
        d = cp[1] - cp[0]
        assert d @ u > 0 and abs(d[0] * u[1] - d[1] * u[0]) < 1e-9    # P1 on the start ray
        assert r.path.theta[0] == pytest.approx(start.theta, abs=1e-9)
        assert r.info["tries"] >= 1 and len(r.info["tree_path"]) >= 2


def test_globally_smooth_is_deterministic(coronal):
    cs, probe, start, target = coronal
    a = plan_globally_smooth(cs, probe, start, target, rng=5)
    b = plan_globally_smooth(cs, probe, start, target, rng=5)
    assert a.ok and np.array_equal(a.path.points, b.path.points)
    assert np.array_equal(a.info["control_points"], b.info["control_points"])


def test_globally_smooth_wall_gives_no_path_in_bounded_time(make_skull_map):
    cs = make_skull_map(wall=(70, 78))
    probe = sn.Probe(rmin=35.0, diameter=2.0)
    t = time.perf_counter()
    r = plan_globally_smooth(cs, probe, sn.Pose(30.0, 74.5, 0.0), sn.Target(110.0, 74.5), rng=0, time_limit=1.0)
    assert time.perf_counter() - t < HANG_GUARD_S
    assert r.status is sn.Status.NO_PATH and r.path is None
    assert r.info["failures"].get("no_branch", 0) >= 1 and "no_branch" in r.message


def test_globally_smooth_reports_the_most_frequent_failure(make_skull_map):
    # a blob right on the start ray: with 40 mm segments, no resampling and two trees
    # every candidate curve fails; the message must name the most frequent check
    c = 74.5
    cs = make_skull_map(blob=(60.0, 62.0, 12.0))
    probe = sn.Probe(rmin=35.0, diameter=2.0)
    a = math.radians(225)
    start = sn.Pose(c + 68 * math.cos(a), c + 68 * math.sin(a), math.pi / 4)
    r = plan_globally_smooth(cs, probe, start, sn.Target(90.0, 95.0), rng=0, max_tries=2, resample=(),
                             max_step=40.0, prune=False, time_limit=2.0)
    assert r.status is sn.Status.NO_PATH and r.path is None
    assert r.report is not None and not r.report.ok
    fails = r.info["failures"]
    named = r.message.split("most frequent failure: ")[1].split(" ")[0]
    assert fails[named] == max(fails.values()) and f"({fails[named]}x)" in r.message
