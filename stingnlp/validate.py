"""The independent path validator.

It imports no planner and trusts nothing a planner stored but the samples' positions:
curvature and curvature rate are recomputed from the geometry (the turning of chords),
and the stored θ and κ are checked for consistency with it.  The stored κ column is
*also* held to the bounds (it is the planner's own evidence: a path whose reported
κ breaks a bound is invalid even where the chords cannot see it), and so are the first
and the last chord: a chord that leaves the start pose (or enters the last sample) at
an angle its length cannot turn through under κmax — or under the κ' ramp from the
stored end curvature — fails.  A curvature excursion shorter than one sample therefore
fails at either end as well as inside.

Planners that have an analytic curve hand it in as ``dense`` samples (at a spacing
tied to the bounds, :func:`dense_step`); the same curvature checks and the collision
check then run on that curve too.

Tolerances (all derived from the spacing and the bounds, so that a legal curve passes
at any output spacing ``ds`` the command line accepts, 0.001 mm and up):

* |κ| ≤ κmax·(1 + KAPPA_RTOL) + 4·POSITION_NOISE/h²  and
  |κ'| ≤ κ'max·(1 + KAPPA_RATE_RTOL) + 8·POSITION_NOISE/h³, where h is the chord
  length the estimate uses.  Chord-turning estimates of a curve within the bounds
  never exceed them (they are weighted means of the true κ; checked for clothoids and
  arcs at h = 0.001 … 20 mm in the tests); the second terms bound the effect of
  POSITION_NOISE mm of error in the sample positions (resampling, quadrature, rounding).
* The chords are at least GEOMETRY_MIN_STEP long: at a finer ``ds`` the geometric
  estimates use every m-th sample (at every sample), so that position noise cannot
  masquerade as curvature rate.  The stored κ and the end chords are still checked at
  every sample.
* Stored θ against the chord directions: THETA_TOL + κ'max·h²/12 (the chord of a
  clothoid differs from the mean of its end tangents by κ'h²/12) + |Δκ|·h/4 (a jump of κ
  inside a step, arcs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import ndimage

from .geometry import HEADING_TOL_RAD, PoseLike, TargetLike, as_pose, as_target, wrap_angle

if TYPE_CHECKING:   # pragma: no cover
    from .cspace import ConfigurationSpace
    from .path import Path
    from .probe import Probe

#: Relative slack on the curvature bound (|κ| ≤ κmax·(1 + KAPPA_RTOL)).
KAPPA_RTOL = 1e-3
#: Relative slack on the curvature-rate bound.
KAPPA_RATE_RTOL = 1e-2
#: Start position / heading tolerance (mm, rad): the first sample *is* the start pose.
START_TOL = 1e-6
#: Stored θ against the chord directions (rad), on top of the terms in the module text.
THETA_TOL = 2e-3
#: Stored κ against the chord-turning estimate, as a fraction of κmax, on top of the
#: stored κ's own range over the estimate's chords.
KAPPA_CONSISTENCY = 0.05
#: Relative tolerance on uniform spacing in s and on chord length against Δs.
SPACING_RTOL = 1e-3
#: Arrival-heading tolerance when the target fixes a heading or a range (rad).
HEADING_TOL = HEADING_TOL_RAD
#: Error budget of a sample position (mm): cubic Hermite resampling of dense curve
#: samples, quadrature of θ, float rounding.  Enters the tolerances as described above.
POSITION_NOISE = 1e-10
#: Shortest chord (mm) of the geometric κ and κ' estimates.
GEOMETRY_MIN_STEP = 0.1
#: Bounds on the spacing (mm) of a dense analytic curve (:func:`dense_step`) and on its
#: number of samples.
DENSE_MIN_STEP, DENSE_MAX_STEP, DENSE_MAX_SAMPLES = 1e-3, 0.1, 400_000


@dataclass(frozen=True)
class Violation:
    """One violated check: ``kind``, arc length ``s`` (mm) of the worst sample of a
    contiguous run, the offending ``value`` and the ``limit`` it broke."""

    kind: str
    s: float
    value: float
    limit: float
    detail: str = ""

    def __str__(self) -> str:
        extra = f" ({self.detail})" if self.detail else ""
        return f"{self.kind} at s={self.s:.3f} mm: {self.value:.6g} vs limit {self.limit:.6g}{extra}"


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of :func:`validate`.

    ``ok`` is true when no check failed.  ``waived`` names checks the caller turned
    off; ``measured`` holds the geometric maxima (``max_kappa``, ``max_kappa_rate``,
    from the positions, end chords and dense curve included), the stored ones
    (``max_kappa_stored``, ``max_kappa_rate_stored``), ``min_clearance`` and
    ``target_error``; ``limits`` the bounds checked (``kappa``, ``kappa_rate``, 1/mm
    and 1/mm², without slack).
    """

    violations: tuple = ()
    waived: tuple = ()
    measured: dict = field(default_factory=dict)
    limits: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.violations

    def kinds(self) -> set:
        return {v.kind for v in self.violations}

    def __str__(self) -> str:
        if self.ok:
            w = f" (waived: {', '.join(self.waived)})" if self.waived else ""
            return "valid" + w
        return "invalid:\n" + "\n".join(f"  - {v}" for v in self.violations)


def _runs(mask: np.ndarray) -> Any:
    """Index ranges [a, b) of contiguous True runs."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _report_runs(out, kind, s, value, limit, bad, worst=np.argmax, detail=""):
    runs = _runs(bad)
    if not runs:        # (most calls: the broadcast below costs more than the test)
        return
    limit = np.broadcast_to(np.asarray(limit, float), np.shape(value))
    for a, b in runs:
        i = a + int(worst(value[a:b]))
        out.append(Violation(kind, float(s[i]), float(value[i]), float(limit[i]), detail))


def kappa_tolerance(kappa_max: float, h: Any) -> Any:
    """Largest chord-turning |κ| estimate (1/mm) a legal curve may show over chords of
    length ``h`` (mm)."""
    return kappa_max * (1 + KAPPA_RTOL) + 4.0 * POSITION_NOISE / np.asarray(h, float) ** 2


def kappa_rate_tolerance(kappa_rate_max: float, h: Any) -> Any:
    """Largest |κ'| estimate (1/mm²) a legal curve may show from κ estimates ``h`` apart."""
    return kappa_rate_max * (1 + KAPPA_RATE_RTOL) + 8.0 * POSITION_NOISE / np.asarray(h, float) ** 3


def _median(h: np.ndarray) -> float:
    """``np.median`` of a 1-D array by one partition (a third of its time on a dense
    curve's steps)."""
    n, k = h.size, h.size // 2
    if np.isnan(h).any():
        return math.nan
    if n % 2:
        return float(np.partition(h, k)[k])
    p = np.partition(h, [k - 1, k])
    return float((p[k - 1] + p[k]) / 2)


def stride_for(h: Any) -> int:
    """Samples per chord so that chords of steps ``h`` are ≥ GEOMETRY_MIN_STEP long."""
    step = _median(np.ravel(np.asarray(h, float))) if np.size(h) else GEOMETRY_MIN_STEP
    return max(1, int(math.ceil(GEOMETRY_MIN_STEP / max(step, 1e-12) - 1e-9)))


def dense_step(probe: Probe, length: float | None = None) -> float:
    """Spacing (mm) at which a planner's analytic curve is validated.

    The arc length over which a curve within the κ' bound changes its curvature by at
    most KAPPA_RTOL·κmax (so a κ excursion between dense samples stays within the κ
    check's slack), clipped to [DENSE_MIN_STEP, DENSE_MAX_STEP] and to at most
    DENSE_MAX_SAMPLES samples over ``length``.
    """
    h = KAPPA_RTOL * probe.kappa_max / probe.kappa_rate_max
    h = min(max(h, DENSE_MIN_STEP), DENSE_MAX_STEP)
    if length is not None:
        h = max(h, float(length) / DENSE_MAX_SAMPLES)
    return h


def geometric_curvature(path: "Path", stride: int = 1) -> tuple:
    """Curvature at samples and its rate, from the positions alone.

    With ``stride`` m, κ at sample k is the turn of chord (k, k+m) against chord
    (k−m, k) over half their summed lengths, for every k in [m, N−m]; the rate is
    the difference of κ at samples m apart.

    Returns
    -------
    s_k, kappa : ndarrays of shape (N+1−2m,)
    s_r, rate : ndarrays of shape (N+1−3m,) (empty when too short)
    """
    return _geometric(path.s, path.x, path.y, stride)[:4]


def _geometric(s, x, y, m):
    """(s_k, κ_k, s_r, rate, span_k, gap_r, index_k) on chords of m samples (index_k:
    the slice of the samples s_k are)."""
    n = len(s) - 1
    if n < 2 * m:
        z = np.zeros(0)
        return z, z, z, z, z, z, slice(0, 0)
    # the heading of every chord (k, k+m) once: sample i's are chord i−m's and chord i's
    i = slice(m, n - m + 1)
    chord = np.arctan2(y[m:] - y[:-m], x[m:] - x[:-m])
    span = 0.5 * (s[2 * m:] - s[:-2 * m])
    kappa = wrap_angle(chord[m:] - chord[:-m]) / span
    sk = s[i]
    if len(sk) > m:
        gap = sk[m:] - sk[:-m]
        rate = (kappa[m:] - kappa[:-m]) / gap
        sr = 0.5 * (sk[m:] + sk[:-m])
    else:
        gap = rate = sr = np.zeros(0)
    return sk, kappa, sr, rate, span, gap, i


def _window_range(k, i, m):
    """max − min of the stored κ over [i−m, i+m] for each index in ``i`` (O(N))."""
    hi = ndimage.maximum_filter1d(k, 2 * m + 1, mode="nearest")
    lo = ndimage.minimum_filter1d(k, 2 * m + 1, mode="nearest")
    return (hi - lo)[i]


def _curvature_checks(out, s, x, y, th, k, theta0, probe, check_rate, where):
    """κ and κ' checks on one sampled curve (the path or a dense curve).

    Returns the maxima ``(geometric κ, geometric κ', stored κ, stored κ')``.
    """
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max
    tag = f" ({where})" if where else ""
    h = np.diff(s)
    # the stored κ column: evidence, held to the bounds
    ak = np.abs(k)
    _report_runs(out, "kappa", s, ak, kmax, ak > kmax * (1 + KAPPA_RTOL), detail="stored κ" + tag)
    srate = np.abs(np.diff(k)) / h
    if check_rate:
        _report_runs(out, "kappa_rate", s[:-1], srate, rmax, srate > rmax * (1 + KAPPA_RATE_RTOL),
                     detail="stored κ differenced" + tag)
    # interior, from the chords
    m = stride_for(h)
    sk, kg, sr, rate, span, gap, idx = _geometric(s, x, y, m)
    lim_k = kappa_tolerance(kmax, span)
    _report_runs(out, "kappa", sk, np.abs(kg), lim_k, np.abs(kg) > lim_k, detail="chord turning" + tag)
    lim_r = kappa_rate_tolerance(rmax, np.minimum(gap, span[m:] if len(span) > m else gap))
    if check_rate and len(rate):
        _report_runs(out, "kappa_rate", sr, np.abs(rate), lim_r, np.abs(rate) > lim_r, detail="chord turning" + tag)
    if len(kg):
        dk = np.abs(kg - k[idx])
        noise_k = 4.0 * POSITION_NOISE / span ** 2
        # the stored κ's range over the chords (≥ 0) only where the allowance without it
        # is exceeded (rounding is monotone: below it, below the whole allowance too)
        if np.any(dk > KAPPA_CONSISTENCY * kmax + noise_k):
            allow = KAPPA_CONSISTENCY * kmax + _window_range(k, idx, m) + noise_k
            _report_runs(out, "kappa_consistency", sk, dk, allow, dk > allow,
                         detail="stored κ against the chords" + tag)
    # the end chords, against the start heading and the last sample's heading
    j = min(m, len(s) - 1)
    hc0, hc1 = s[j] - s[0], s[-1] - s[-1 - j]
    a0 = float(wrap_angle(math.atan2(y[j] - y[0], x[j] - x[0]) - theta0))
    a1 = float(wrap_angle(th[-1] - math.atan2(y[-1] - y[-1 - j], x[-1] - x[-1 - j])))
    end_rates = []
    for name, alpha, hc, s_at, k_end, krange in (
            ("first chord from the start pose", a0, hc0, s[0], k[0], np.ptp(k[: j + 1])),
            ("last chord into the end sample", a1, hc1, s[-1], k[-1], np.ptp(k[-1 - j:]))):
        est = 2.0 * alpha / hc                      # weighted mean of κ over the chord
        noise = 4.0 * POSITION_NOISE / hc ** 2
        lim = float(kappa_tolerance(kmax, hc))
        if abs(est) > lim:
            out.append(Violation("kappa", float(s_at), abs(est), lim, f"{name} turns faster than κmax allows" + tag))
        # under |κ'| ≤ κ'max from the end's own κ, the mean can differ from it by κ'max·h/3
        dev = abs(est - k_end)
        end_rates.append(3.0 * dev / hc)
        lim_r = rmax * (1 + KAPPA_RATE_RTOL) * hc / 3.0 + noise
        if check_rate and dev > lim_r:
            out.append(Violation("kappa_rate", float(s_at), 3.0 * dev / hc, 3.0 * lim_r / hc,
                                 f"{name}: its turn needs a faster κ ramp from the stored end κ" + tag))
        allow = KAPPA_CONSISTENCY * kmax + krange + noise
        if dev > allow:
            out.append(Violation("kappa_consistency", float(s_at), dev, allow, f"stored end κ against the {name}" + tag))
    ends = [abs(2.0 * a0 / hc0), abs(2.0 * a1 / hc1)]
    return (max([float(np.max(np.abs(kg), initial=0.0))] + ends),
            max([float(np.max(np.abs(rate), initial=0.0))] + end_rates),
            float(np.max(ak)), float(np.max(srate, initial=0.0)))


def _collision(out, s, x, y, cspace, probe, where="", measure=True):
    """Collision on the chords densified to a quarter pixel; returns the clearance (mm)
    and the entry mask of the densified points (``measure=False``: the clearance only
    where a point collides, NaN elsewhere, for the violations' values)."""
    h = np.diff(s)
    n = len(h)
    step = 0.25 * cspace.resolution
    if np.all(h <= step):           # (a dense curve: already finer than the quarter pixel)
        sd, xd, yd = s, x, y
    else:
        m = np.maximum(1, np.ceil(h / step).astype(int))
        idx = np.repeat(np.arange(n), m)
        first = np.cumsum(m) - m                      # position of each step's first point
        frac = (np.arange(len(idx)) - first[idx]) / m[idx]
        sd = np.append(s[idx] + frac * h[idx], s[-1])
        xd = np.append(x[idx] + frac * np.diff(x)[idx], x[-1])
        yd = np.append(y[idx] + frac * np.diff(y)[idx], y[-1])
    entry = sd < probe.diameter
    free = cspace.is_free(xd, yd)
    if entry.any():                 # within the entry length only raw 'avoid' collides
        free[entry] = cspace.is_free(xd[entry], yd[entry], dilated=False)
    bad = ~free
    if measure:
        clear = cspace.clearance_at(xd, yd)
    else:
        clear = np.full(len(sd), np.nan)
        if bad.any():
            clear[bad] = cspace.clearance_at(xd[bad], yd[bad])
    tag = f"; {where}" if where else ""
    _report_runs(out, "collision", sd, -clear, 0.0, bad,
                 detail="inside the dilated obstacle (raw 'avoid' within the entry length)" + tag)
    return clear, entry


def _as_dense(dense):
    """``dense`` → float arrays (s, x, y, θ, κ), s increasing from 0."""
    arrs = [np.asarray(a, float).ravel() for a in dense]
    if len(arrs) != 5 or len({len(a) for a in arrs}) != 1 or len(arrs[0]) < 2:
        raise ValueError("dense: expected five equal-length arrays (s, x, y, theta, kappa) of at least 2 samples")
    s = arrs[0] - arrs[0][0]
    step = np.diff(s) > 0
    if step.all():
        return [s] + arrs[1:]
    keep = np.concatenate([[True], step])               # duplicate junction samples
    return [s[keep]] + [a[keep] for a in arrs[1:]]


def validate(path: "Path", cspace: "ConfigurationSpace", probe: Probe, start: PoseLike, target: TargetLike, *,
             ds: float | None = None, check_kappa_rate: bool = True, dense: Any = None) -> ValidationReport:
    """Check a path against the map, the probe and the query.

    Parameters
    ----------
    path : Path
    cspace : ConfigurationSpace
    probe : Probe
    start : Pose or (x, y, theta)
    target : Target or (x, y)
    ds : float, optional
        The requested spacing; samples must be no further apart than it.
    check_kappa_rate : bool
        ``False`` waives the |κ'| bound (for circular-arc and Dubins baselines, whose
        curvature jumps); the report lists it under ``waived``.
    dense : tuple (s, x, y, theta, kappa) of arrays, optional
        The planner's own curve, sampled more finely than ``path`` (non-uniform
        spacing allowed; see :func:`dense_step`).  Its stored and geometric κ and κ',
        its end chords and its collisions are checked as well (violations say
        "dense curve").

    Returns
    -------
    ValidationReport
    """
    start = as_pose(start)
    target = as_target(target)
    cspace.check_probe(probe)
    out: list[Violation] = []
    s, x, y, th, k = path.s, path.x, path.y, path.theta, path.kappa
    h = np.diff(s)
    n = len(h)
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max

    # -- spacing: s_k = k·ds, a shorter last step allowed; chords match Δs
    ds0 = h[0]
    if ds is not None and ds0 > ds * (1 + SPACING_RTOL):
        out.append(Violation("spacing", 0.0, float(ds0), float(ds), "step larger than requested ds"))
    body = h[:-1] if n > 1 else h
    bad = np.abs(body - ds0) > SPACING_RTOL * ds0
    if n > 1 and h[-1] > ds0 * (1 + SPACING_RTOL):
        bad = np.append(bad, True)
    _report_runs(out, "spacing", s[:-1], np.abs(h - ds0)[: len(bad)], ds0, bad, detail="non-uniform steps")
    chord = np.hypot(np.diff(x), np.diff(y))
    err = np.abs(chord - h)
    # a chord of an arc is shorter than the arc by ≈ κ²h³/24
    _report_runs(out, "spacing", s[:-1], err, SPACING_RTOL, err > SPACING_RTOL * h + kmax ** 2 * h ** 3 / 24,
                 detail="chord length differs from Δs")

    # -- start and target
    e0 = math.hypot(x[0] - start.x, y[0] - start.y)
    if e0 > START_TOL:
        out.append(Violation("start", 0.0, e0, START_TOL, "first point is not the start position"))
    eth = abs(float(wrap_angle(th[0] - start.theta)))
    if eth > START_TOL:
        out.append(Violation("start", 0.0, eth, START_TOL, "first heading is not the start heading"))
    eT = math.hypot(x[-1] - target.x, y[-1] - target.y)
    if eT > target.tolerance:
        out.append(Violation("target", float(s[-1]), eT, target.tolerance, "last point misses the target"))
    if not target.heading_ok(th[-1], HEADING_TOL):
        want = target.heading if target.heading is not None else target.heading_range
        out.append(Violation("target_heading", float(s[-1]), float(th[-1]), HEADING_TOL, f"wanted {want}"))
    if probe.max_length is not None and s[-1] > probe.max_length:
        out.append(Violation("length", float(s[-1]), float(s[-1]), probe.max_length, "longer than max insertion"))

    # -- curvature and its rate: geometry, stored κ, end chords
    waived = [] if check_kappa_rate else ["kappa_rate"]
    # (the first chord is held to the first stored heading, which "start" ties to the pose)
    kg_max, rate_max, ks_max, rs_max = _curvature_checks(out, s, x, y, th, k, th[0], probe, check_kappa_rate, "")

    # -- stored θ consistent with the chord directions
    phi = np.arctan2(np.diff(y), np.diff(x))
    dth = np.abs(wrap_angle(phi - 0.5 * (th[1:] + th[:-1])))
    allow = THETA_TOL + rmax * h ** 2 / 12.0 + 0.25 * np.abs(np.diff(k)) * h
    _report_runs(out, "theta_consistency", s[:-1], dth, allow, dth > allow)

    # -- collision, on a quarter-pixel densification
    clear, entry = _collision(out, s, x, y, cspace, probe)

    # -- the planner's dense curve, if any
    if dense is not None:
        ds_, dx, dy, dt, dk = _as_dense(dense)
        e = math.hypot(dx[0] - start.x, dy[0] - start.y)
        if e > START_TOL:
            out.append(Violation("start", 0.0, e, START_TOL, "dense curve does not begin at the start position"))
        g = _curvature_checks(out, ds_, dx, dy, dt, dk, start.theta, probe, check_kappa_rate, "dense curve")
        kg_max, rate_max = max(kg_max, g[0]), max(rate_max, g[1])
        ks_max, rs_max = max(ks_max, g[2]), max(rs_max, g[3])
        _collision(out, ds_, dx, dy, cspace, probe, "dense curve", measure=False)

    held = ~entry if (~entry).any() else np.ones_like(entry)
    measured = {
        "max_kappa": kg_max,
        "max_kappa_rate": rate_max,
        "max_kappa_stored": ks_max,
        "max_kappa_rate_stored": rs_max,
        "min_clearance": float(np.min(clear[held])),
        "target_error": eT,
    }
    limits = {"kappa": kmax, "kappa_rate": rmax}
    return ValidationReport(tuple(out), tuple(waived), measured, limits)
