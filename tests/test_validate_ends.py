"""The validator's blind spots (issue 8.1, 8.4): excursions shorter than one sample.

Curves are built exactly (chains of circular arcs in closed form, a clothoid from
Fresnel integrals) and sampled at s_k = k·ds, so the positions carry no resampling
error.  Each defect hides between two samples; each must fail, at s = 0, at the end
and inside, whether the stored κ column tells the truth or hides it.  Legal curves at
the bounds (a circle at κmax, a clothoid at κ'max) must pass at every spacing.
"""

import math

import numpy as np
import pytest
from scipy.special import fresnel

import stingnlp as sn
from stingnlp.planners._common import Curve, MIN_STEPS, finish
from stingnlp.validate import dense_step

PROBE = sn.Probe(rmin=35.0, diameter=2.0, kappa_rate_max=0.002)
KMAX = PROBE.kappa_max
START = (5.0, 50.0, 0.0)
SPACINGS = (0.001, 0.01, 0.1, 0.5, 2.0)


@pytest.fixture(scope="module")
def box():
    """200×100 mm open box (1 mm/px), free but for a thin frame."""
    img = np.zeros((100, 200), np.uint8)
    img[:, :3] = 255
    return sn.ConfigurationSpace.from_array(img)


def arc_chain(pieces, start=START):
    """Exact evaluator of a chain of arcs ``[(κ, length), ...]`` from ``start``."""
    poses = [start]
    for k, L in pieces:
        x, y, th = poses[-1]
        poses.append((x + _chord(k, L) * math.cos(th + 0.5 * k * L),
                      y + _chord(k, L) * math.sin(th + 0.5 * k * L), th + k * L))
    lengths = np.array([L for _, L in pieces])
    ends = np.cumsum(lengths)

    def evaluate(s):
        s = np.asarray(s, float)
        i = np.minimum(np.searchsorted(ends, s, side="right"), len(pieces) - 1)
        u = s - (ends[i] - lengths[i])
        k = np.array([pieces[j][0] for j in i])
        x0, y0, t0 = (np.array([poses[j][c] for j in i]) for c in range(3))
        ch = u * np.sinc(0.5 * k * u / math.pi)
        return np.column_stack([s, x0 + ch * np.cos(t0 + 0.5 * k * u), y0 + ch * np.sin(t0 + 0.5 * k * u),
                                t0 + k * u, k])

    return Curve(float(ends[-1]), evaluate)


def _chord(k, L):
    return L * float(np.sinc(0.5 * k * L / math.pi))


def clothoid_arc(rate, kmax, length, start=START):
    """κ = rate·s up to kmax, then the arc at kmax (exact: Fresnel, then closed form)."""
    s1 = kmax / rate
    a = math.sqrt(math.pi / rate)

    def ramp(s):
        S, C = fresnel(s / a)
        return start[0] + a * C, start[1] + a * S

    x1, y1 = ramp(s1)
    th1 = 0.5 * rate * s1 ** 2

    def evaluate(s):
        s = np.asarray(s, float)
        on = s <= s1
        x, y = ramp(np.minimum(s, s1))
        u = np.maximum(s - s1, 0.0)
        ch = u * np.sinc(0.5 * kmax * u / math.pi)
        x = np.where(on, x, x1 + ch * np.cos(th1 + 0.5 * kmax * u))
        y = np.where(on, y, y1 + ch * np.sin(th1 + 0.5 * kmax * u))
        th = np.where(on, 0.5 * rate * s ** 2, th1 + kmax * u)
        k = np.where(on, rate * s, kmax)
        return np.column_stack([s, x, y, th + start[2], k])

    return Curve(length, evaluate)


def sampled(curve, ds, kappa=None):
    """The path s_k = k·ds on ``curve``; ``kappa`` replaces the stored κ column (a
    planner hiding its curvature) when given."""
    n = max(1, int(math.ceil(curve.length / ds - 1e-9)))
    r = curve(np.linspace(0.0, curve.length, n + 1))
    k = r[:, 4] if kappa is None else np.broadcast_to(kappa, r[:, 4].shape)
    return sn.Path(r[:, 0], np.column_stack([r[:, 1], r[:, 2], r[:, 3], k]))


def check(path, box, dense=None, rate=True):
    end = sn.Target(path.x[-1], path.y[-1])
    return sn.validate(path, box, PROBE, START, end, check_kappa_rate=rate, dense=dense)


# ------------------------------------------------------------------ legal curves pass
@pytest.mark.parametrize("ds", SPACINGS)
def test_circle_at_kappa_max_passes_at_any_spacing(box, ds):
    curve = arc_chain([(KMAX, 60.0)])
    rep = check(sampled(curve, ds), box, dense=curve.samples(dense_step(PROBE)))
    assert rep.ok, rep
    assert rep.measured["max_kappa"] == pytest.approx(KMAX, rel=1e-6)


@pytest.mark.parametrize("ds", SPACINGS)
def test_clothoid_at_kappa_rate_max_passes_at_any_spacing(box, ds):
    curve = clothoid_arc(PROBE.kappa_rate_max, KMAX, 40.0)
    rep = check(sampled(curve, ds), box, dense=curve.samples(dense_step(PROBE)))
    assert rep.ok, rep
    assert rep.measured["max_kappa_rate"] == pytest.approx(PROBE.kappa_rate_max, rel=0.02)


def test_a_clothoid_just_over_the_rate_fails(box):
    curve = clothoid_arc(PROBE.kappa_rate_max * 1.05, KMAX, 40.0)
    assert check(sampled(curve, 0.5), box).kinds() >= {"kappa_rate"}


# ------------------------------------------------------------------ kinks shorter than a sample
KINK = (1.0, 0.05)   # κ = 1/mm for 0.05 mm: a 0.05 rad kink, a tenth of a 0.5 mm step


@pytest.mark.parametrize("hide", [False, True], ids=["kappa-stored", "kappa-hidden"])
def test_kink_at_the_start_fails(box, hide):
    curve = arc_chain([KINK, (0.0, 50.0)])
    rep = check(sampled(curve, 0.5, 0.0 if hide else None), box)
    assert not rep.ok and "kappa" in rep.kinds(), rep
    assert min(v.s for v in rep.violations if v.kind == "kappa") < 0.5
    if hide:
        assert any("first chord" in v.detail for v in rep.violations)


@pytest.mark.parametrize("hide", [False, True], ids=["kappa-stored", "kappa-hidden"])
def test_kink_at_the_end_fails(box, hide):
    curve = arc_chain([(0.0, 50.0), KINK])
    rep = check(sampled(curve, 0.5, 0.0 if hide else None), box)
    assert not rep.ok and "kappa" in rep.kinds(), rep
    assert max(v.s for v in rep.violations if v.kind == "kappa") > curve.length - 0.5
    if hide:
        assert any("last chord" in v.detail for v in rep.violations)


@pytest.mark.parametrize("hide", [False, True], ids=["kappa-stored", "kappa-hidden"])
def test_kink_inside_fails(box, hide):
    curve = arc_chain([(0.0, 25.2), KINK, (0.0, 25.0)])
    rep = check(sampled(curve, 0.5, 0.0 if hide else None), box, rate=False)
    assert not rep.ok and "kappa" in rep.kinds(), rep


def test_kink_at_the_start_of_the_dense_curve_fails(box):
    """A 2.9e-4 rad kink: the path's first chord still turns slower than κmax allows
    (only the κ' ramp from the stored κ(0) = 0 gives it away); with κ' waived only the
    planner's own curve shows it."""
    curve = arc_chain([(5 * KMAX, 0.002), (0.0, 50.0)])
    path = sampled(curve, 0.5, 0.0)
    assert any("first chord" in v.detail for v in check(path, box).violations)
    assert check(path, box, rate=False).ok
    rep = check(path, box, dense=curve.samples(dense_step(PROBE)), rate=False)
    assert "kappa" in rep.kinds() and all("dense curve" in v.detail for v in rep.violations), rep


def test_kappa_spike_between_samples_fails(box):
    """3·κmax for 0.1 mm between two samples: the chords turn by less than κmax·ds, so
    the κ bound alone cannot see it from the path; the rate does, and the dense curve
    shows the spike itself (also with the rate waived)."""
    curve = arc_chain([(0.0, 20.2), (3 * KMAX, 0.1), (0.0, 20.0)])
    path = sampled(curve, 0.5, 0.0)
    assert check(path, box).kinds() >= {"kappa_rate"}
    dense = curve.samples(dense_step(PROBE))
    rep = check(path, box, dense=dense, rate=False)
    assert any(v.kind == "kappa" and "dense curve" in v.detail for v in rep.violations), rep
    honest = check(sampled(curve, 0.5), box, dense=dense, rate=False)
    assert "kappa" in honest.kinds()


@pytest.mark.parametrize("hide", [False, True], ids=["kappa-stored", "kappa-flat"])
def test_kappa_rate_break_at_the_end_fails(box, hide):
    """κ climbs to 0.9·κmax within the last 0.2 mm (64× the rate bound), κ ≤ κmax."""
    steps = [(0.9 * KMAX * (j + 1) / 10, 0.02) for j in range(10)]
    curve = arc_chain([(0.0, 40.1)] + steps)
    rep = check(sampled(curve, 0.5, 0.0 if hide else None), box)
    assert not rep.ok and rep.kinds() & {"kappa_rate", "kappa_consistency"}, rep
    assert max(v.s for v in rep.violations) > curve.length - 0.5


def test_kappa_rate_break_at_the_start_fails(box):
    """The start chord leaves the pose turning as κ = 0.9·κmax would, the stored κ(0) = 0:
    no κ ramp from 0 within the κ' bound turns that fast."""
    curve = arc_chain([(0.9 * KMAX, 0.5), (0.0, 40.0)])
    k = np.zeros(len(sampled(curve, 0.5)))
    rep = check(sampled(curve, 0.5, k), box)
    assert any(v.kind == "kappa_rate" and "first chord" in v.detail for v in rep.violations), rep


# ------------------------------------------------------------------ planner-side pieces
def test_finish_caps_a_ds_longer_than_the_path(box):
    curve = arc_chain([(0.5 * KMAX, 12.0)])
    end = sn.Target(*curve(np.array([curve.length]))[0, 1:3])
    path, rep = finish(curve, box, PROBE, START, end, ds=50.0, method="test")
    assert rep.ok, rep
    assert len(path) == MIN_STEPS + 1 and rep.measured["ds_capped"] == pytest.approx(12.0 / MIN_STEPS)


def test_result_guard_refuses_over_bound_costs(box):
    """A path whose own costs break a bound never comes back SOLVED."""
    from stingnlp.planners._common import Stopwatch, result

    curve = arc_chain([(0.5 * KMAX, 20.0)])
    end = sn.Target(*curve(np.array([curve.length]))[0, 1:3])
    path, rep = finish(curve, box, PROBE, START, end, ds=0.5, method="test")
    assert result(sn.Status.SOLVED, path, rep, "test", START, end, Stopwatch()).ok
    lying = path.with_costs(dict(path.costs, max_kappa=2 * KMAX))
    res = result(sn.Status.SOLVED, lying, rep, "test", START, end, Stopwatch())
    assert res.status is sn.Status.NO_PATH and res.path is None and "max_kappa" in res.message
