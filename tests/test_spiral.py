"""Cubic and quartic spirals (thesis 2.3.2–2.3.3, 3.1) and the gradient planners."""

import itertools
import math

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners import gradient as gr
from stingnlp.planners import spiral as sp

#: The solvers stop at PLANNER_TOLERANCES (1e-6 mm, 1e-8 rad); comparisons of two
#: converged solutions of the same equations allow ten times that in position.
POS_TOL = 1e-5
#: Coefficients of two converged solutions: relative agreement (the FD update stops at
#: the same residual tolerance, not at the same iterate).
COEF_RTOL = 1e-4


def arc_end(start, R, phi):
    x0, y0, t0 = start
    return (x0 + R * (math.sin(t0 + phi) - math.sin(t0)), y0 - R * (math.cos(t0 + phi) - math.cos(t0)), t0 + phi)


def head_map(blob=None):
    """A 153×153 synthetic head: avoid outside a disc of radius 66 mm about (76, 76),
    two risk blobs, optionally an avoid disc ``blob = (x, y, r)``."""
    n = 153
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    img = np.zeros((n, n), np.uint8)
    img[(xx - 76) ** 2 + (yy - 76) ** 2 > 66.0 ** 2] = 255
    img[(xx - 95) ** 2 + (yy - 60) ** 2 < 15.0 ** 2] = 102
    if blob is not None:
        bx, by, br = blob
        img[(xx - bx) ** 2 + (yy - by) ** 2 < br ** 2] = 255
    return sn.ConfigurationSpace.from_array(img)


PROBE = sn.Probe(rmin=35.0, diameter=2.0, kappa_rate_max=0.002)
START = sn.Pose(30.0, 30.0, math.pi / 4)
TARGET = sn.Target(65.0, 80.0)


@pytest.mark.parametrize("method", ["newton", "thesis"])
@pytest.mark.parametrize("R, phi", [(50.0, 1.0), (35.0, -0.6), (80.0, 2.5)])
def test_pure_arc_is_recovered(method, R, phi):
    k = math.copysign(1.0 / R, phi)
    start = (10.0, 20.0, 0.3)
    end = arc_end(start, k and 1 / k, phi)
    sol = sp.solve_cubic(start + (k,), end + (k,), method=method)
    assert sol.converged
    a, b, c = sol.spiral.coeffs
    L = abs(R * phi)
    assert sol.spiral.length == pytest.approx(L, abs=POS_TOL)
    # κ(s) = κ0 + a s + b s² + c s³ must stay 1/R along the arc: within 1e-7 1/mm,
    # well inside Table 2.1's curvature tolerance of 5e-6 1/mm
    assert max(abs(a) * L, abs(b) * L ** 2, abs(c) * L ** 3) < 1e-7
    np.testing.assert_allclose(sol.spiral.end(), end + (k,), atol=POS_TOL)


def test_arc_from_exact_guess_needs_no_iteration():
    R, phi = 40.0, 0.8
    start = (0.0, 0.0, 0.0)
    sol = sp.solve_cubic(start + (1 / R,), arc_end(start, R, phi) + (1 / R,), initial=(0.0, 0.0, 0.0, R * phi))
    assert sol.converged and sol.iterations == 0


def test_straight_line():
    sol = sp.solve_cubic((5.0, 5.0, 0.5, 0.0), (5 + 40 * math.cos(0.5), 5 + 40 * math.sin(0.5), 0.5, 0.0))
    assert sol.converged
    assert sol.spiral.length == pytest.approx(40.0, abs=POS_TOL)
    assert np.max(np.abs(sol.spiral.coeffs)) < 1e-10


def test_end_posture_is_reached_for_a_curved_case():
    start, target = (0.0, 0.0, 0.2, 0.0), (60.0, 25.0, -0.4, 0.01)
    sol = sp.solve_cubic(start, target)
    assert sol.converged
    end = sol.spiral.end()
    np.testing.assert_allclose(end[:2], target[:2], atol=POS_TOL)
    assert abs(sn.geometry.wrap_angle(end[2] - target[2])) < 1e-7
    assert end[3] == pytest.approx(target[3], abs=1e-8)


def envelope(ell=20.0):
    """Nagy and Kelly's envelope (eq. 3.1) with 1 m → ell mm (the solve is scale-free):
    ahead 1..5, across −1..1, |θT| < 4π/5, |κT| < 0.1/ell."""
    return [(f * ell, l * ell, th, k / ell) for f, l, th, k in itertools.product(
        np.linspace(1, 5, 5), np.linspace(-1, 1, 5), np.linspace(-0.75, 0.75, 7) * math.pi, (-0.1, 0.0, 0.1))]


def test_converges_on_the_envelope_from_eq_2_6():
    grid = envelope()
    ok = sum(sp.solve_cubic((0.0, 0.0, 0.0, 0.0), t).converged for t in grid)
    assert ok / len(grid) >= 0.95


def test_newton_and_thesis_update_agree():
    grid = envelope()[::7]
    agreed = 0
    for t in grid:
        a = sp.solve_cubic((0.0, 0.0, 0.0, 0.0), t, method="newton")
        b = sp.solve_cubic((0.0, 0.0, 0.0, 0.0), t, method="thesis")
        if a.converged and b.converged:
            pa = np.array(a.spiral.coeffs + (a.spiral.length,))
            pb = np.array(b.spiral.coeffs + (b.spiral.length,))
            scale = np.array([t[0] ** -2, t[0] ** -3, t[0] ** -4, t[0]])   # per-parameter magnitude
            if np.all(np.abs(pa - pb) <= COEF_RTOL * scale):
                agreed += 1
            assert b.iterations > a.iterations   # µ = 0.2 converges linearly
    assert agreed >= 0.9 * len(grid)


@pytest.mark.parametrize("target", [(-20.0, 5.0, math.pi, 0.0), (40.0, 10.0, 0.3, 0.0), (30.0, 30.0, 1.2, 0.01)])
def test_converged_exactly_when_the_spiral_ends_at_the_target(target):
    # a target behind the start (the spiral would have to turn around) does not converge
    # and must not be reported as converged; reachable ones end at the target posture
    sol = sp.solve_cubic((0.0, 0.0, 0.0, 0.0), target)
    assert sol.spiral is not None
    end = sol.spiral.sample(np.array([sol.spiral.length]))[0]
    met = (math.hypot(end[1] - target[0], end[2] - target[1]) <= 1e-3     # mm; sample() is a quadrature too
           and abs(math.remainder(end[3] - target[2], 2 * math.pi)) <= 1e-6 and abs(end[4] - target[3]) <= 1e-6)
    assert sol.converged == met, (sol.message, end)
    assert sol.converged == (target[0] > 0)


def test_initial_guess_is_eq_2_6():
    a, b, c, L = sp.initial_guess(0.0, (1.0, 0.0, 0.5, 0.0))
    assert L == pytest.approx(1.0 * (0.25 / 5 + 1) + 0.2)
    assert c == 0.0
    # c = 0 spiral then meets θ(L) = θT and κ(L) = κT exactly
    assert a * L ** 2 / 2 + b * L ** 3 / 3 == pytest.approx(0.5)
    assert a * L + b * L ** 2 == pytest.approx(0.0, abs=1e-12)


def test_bad_input():
    with pytest.raises(sn.InputError, match="distinct"):
        sp.solve_cubic((0, 0, 0, 0), (0, 0, 1, 0))
    with pytest.raises(sn.InputError, match="method"):
        sp.solve_cubic((0, 0, 0, 0), (10, 0, 0, 0), method="magic")


# ----------------------------------------------------------------------------- L_eff
def test_l_eff_zero_far_from_obstacles_and_growing_near_them():
    img = np.zeros((100, 100), np.uint8)
    img[45:56, 45:56] = 255      # an 11×11 mm avoid square at the centre
    cs = sn.ConfigurationSpace.from_array(img, probe_diameter=2.0)
    s = np.linspace(0.0, 60.0, 241)

    def cost(offset):
        return sp.l_eff(cs, 20.0 + s, np.full_like(s, 50.0 + offset), s, dc=5.0)

    assert cost(-35.0) == 0.0                  # 15 mm from the map edge, 29 mm from the square
    costs = [cost(o) for o in (-16.0, -13.0, -11.0, -9.0, -8.0)]
    assert costs[0] == 0.0                     # window (Dc = 5) does not reach the dilated square
    assert all(b > a for a, b in zip(costs[1:], costs[2:]))
    assert costs[-1] > 0.0


# ----------------------------------------------------------------------------- planners
def test_plan_cubic_valid_on_a_free_map():
    cs = head_map()
    r = gr.plan_cubic(cs, PROBE, START, TARGET)
    assert r.status is sn.Status.SOLVED and r.report.ok
    assert sn.validate(r.path, cs, PROBE, START, TARGET, ds=0.5).ok
    assert r.info["heading_source"] == "circular-arc heading"
    assert r.path.kappa[0] == pytest.approx(0.0, abs=1e-12)


def test_plan_cubic_thesis_update_gives_the_same_path():
    cs = head_map()
    a = gr.plan_cubic(cs, PROBE, START, TARGET)
    b = gr.plan_cubic(cs, PROBE, START, TARGET, method="thesis")
    assert b.ok
    assert b.path.length == pytest.approx(a.path.length, abs=1e-4)
    assert b.info["iterations"] > a.info["iterations"]


def test_plan_cubic_reports_collision_as_no_path():
    cs = head_map(blob=(52.0, 52.0, 5.0))
    r = gr.plan_cubic(cs, PROBE, START, TARGET)
    assert r.status is sn.Status.NO_PATH and r.path is None
    assert "collision" in r.report.kinds()


def test_quartic_bends_around_an_obstacle_the_cubic_hits():
    # a loose probe, so that the bend is within its limits
    probe = sn.Probe(rmin=10.0, diameter=2.0, kappa_rate_max=0.05)
    cs = head_map(blob=(50.0, 57.0, 5.0))
    cub = gr.plan_cubic(cs, probe, START, TARGET)
    assert "collision" in cub.report.kinds()
    q = gr.plan_quartic(cs, probe, START, TARGET)
    assert q.status is sn.Status.SOLVED, q.message
    assert q.info["cost"] < q.info["cost_initial"]
    assert q.path.costs["min_clearance"] > 0


def test_heading_sweep_flags_kappa_bound_and_bounded_variant_respects_it():
    cs = head_map()
    free = gr.heading_sweep(cs, PROBE, START, TARGET)
    assert len(free) == len(gr.THESIS_HEADINGS)
    for r, h in zip(free, gr.THESIS_HEADINGS):
        assert r.info["target_heading"] == pytest.approx(h)
        assert r.info["converged"]
        if r.ok:
            assert r.info["satisfies_kappa_bound"] and r.info["satisfies_kappa_rate_bound"]
        if not r.info["satisfies_kappa_bound"]:
            assert not r.ok and "kappa" in r.report.kinds()
    assert any(not r.info["satisfies_kappa_bound"] for r in free)
    assert any(r.ok for r in free)
    bounded = gr.heading_sweep(cs, PROBE, START, TARGET, bounded=True)
    for r in bounded:
        if r.ok:
            assert r.path.costs["max_kappa"] <= PROBE.kappa_max * (1 + 1e-3)
    # the bounded variant solves at least every heading the unbounded one did
    assert sum(r.ok for r in bounded) >= sum(r.ok for r in free)


def test_plan_cubic_accepts_a_path_as_initial_guess():
    cs = head_map()
    first = gr.plan_cubic(cs, PROBE, START, TARGET)
    again = gr.plan_cubic(cs, PROBE, START, TARGET, initial=first.path)
    assert again.ok and again.info["iterations"] <= 2
