"""The independent path validator.

It imports no planner and trusts nothing a planner stored but the samples'
positions: curvature and curvature rate are recomputed from the geometry (the turning
of consecutive chords), and the stored θ and κ are only checked for consistency with
it.  Collision is tested on the pixels of the configuration space along the path,
densified to a quarter pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .geometry import as_pose, as_target, wrap_angle

#: Relative slack on the curvature bound (|κ| ≤ κmax·(1 + KAPPA_RTOL)).  Chord-turning
#: estimates of κ are exact on circular arcs and O(ds²·κ'') elsewhere.
KAPPA_RTOL = 1e-3
#: Relative slack on the curvature-rate bound.
KAPPA_RATE_RTOL = 1e-2
#: Start position / heading tolerance (mm, rad): the first sample *is* the start pose.
START_TOL = 1e-6
#: Stored θ against the chord directions (rad); chord direction equals the mean of the
#: end tangents on arcs, and differs by O(κ'·ds²) otherwise — or by up to |Δκ|·ds/4
#: where the curvature jumps inside a step (arcs, Dubins), which is added to it.
THETA_TOL = 2e-3
#: Stored κ against the chord-turning estimate, as a fraction of κmax, on top of the
#: stored κ's own change over one step.
KAPPA_CONSISTENCY = 0.05
#: Relative tolerance on uniform spacing in s and on chord length against Δs.
SPACING_RTOL = 1e-3
#: Arrival-heading tolerance when the target fixes a heading or a range (rad).
HEADING_TOL = 1e-3


@dataclass(frozen=True)
class Violation:
    """One violated check: ``kind``, arc length ``s`` (mm) of the worst sample of a
    contiguous run, the offending ``value`` and the ``limit`` it broke."""

    kind: str
    s: float
    value: float
    limit: float
    detail: str = ""

    def __str__(self):
        extra = f" ({self.detail})" if self.detail else ""
        return f"{self.kind} at s={self.s:.3f} mm: {self.value:.6g} vs limit {self.limit:.6g}{extra}"


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of :func:`validate`.

    ``ok`` is true when no check failed.  ``waived`` names checks the caller turned
    off; ``measured`` holds the geometric maxima (``max_kappa``, ``max_kappa_rate``,
    ``min_clearance``, ``target_error``).
    """

    violations: tuple = ()
    waived: tuple = ()
    measured: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.violations

    def kinds(self) -> set:
        return {v.kind for v in self.violations}

    def __str__(self):
        if self.ok:
            w = f" (waived: {', '.join(self.waived)})" if self.waived else ""
            return "valid" + w
        return "invalid:\n" + "\n".join(f"  - {v}" for v in self.violations)


def _runs(mask: np.ndarray):
    """Index ranges [a, b) of contiguous True runs."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _report_runs(out, kind, s, value, limit, bad, worst=np.argmax, detail=""):
    for a, b in _runs(bad):
        i = a + int(worst(value[a:b]))
        out.append(Violation(kind, float(s[i]), float(value[i]), float(limit), detail))


def geometric_curvature(path):
    """Curvature at interior samples and its rate, from the positions alone.

    Returns
    -------
    s_k, kappa : ndarrays of shape (N-1,)
        κ_k = (turn of chord k against chord k-1) / (mean of the two steps).
    s_r, rate : ndarrays of shape (N-2,)
        Differences of κ_k along s.
    """
    s, x, y = path.s, path.x, path.y
    phi = np.arctan2(np.diff(y), np.diff(x))
    h = np.diff(s)
    turn = wrap_angle(np.diff(phi))
    span = 0.5 * (h[1:] + h[:-1])
    kappa = turn / span
    sk = s[1:-1]
    rate = np.diff(kappa) / np.diff(sk) if len(sk) > 1 else np.zeros(0)
    sr = 0.5 * (sk[1:] + sk[:-1])
    return sk, kappa, sr, rate


def validate(path, cspace, probe, start, target, *, ds: float | None = None, check_kappa_rate: bool = True):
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
    _report_runs(out, "spacing", s[:-1], err, SPACING_RTOL, err > SPACING_RTOL * h + (probe.kappa_max ** 2) * h ** 3 / 24,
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

    # -- curvature and its rate, from the geometry
    sk, kg, sr, rate = geometric_curvature(path)
    kmax = probe.kappa_max
    _report_runs(out, "kappa", sk, np.abs(kg), kmax, np.abs(kg) > kmax * (1 + KAPPA_RTOL))
    waived = []
    if check_kappa_rate:
        lim = probe.kappa_rate_max
        _report_runs(out, "kappa_rate", sr, np.abs(rate), lim, np.abs(rate) > lim * (1 + KAPPA_RATE_RTOL))
    else:
        waived.append("kappa_rate")

    # -- stored θ and κ consistent with the geometry
    phi = np.arctan2(np.diff(y), np.diff(x))  # chord directions
    dth = np.abs(wrap_angle(phi - 0.5 * (th[1:] + th[:-1])))
    _report_runs(out, "theta_consistency", s[:-1], dth, THETA_TOL, dth > THETA_TOL + 0.25 * np.abs(np.diff(k)) * h)
    if len(kg):
        local = np.maximum(np.abs(k[1:-1] - k[:-2]), np.abs(k[2:] - k[1:-1]))
        dk = np.abs(kg - k[1:-1])
        _report_runs(out, "kappa_consistency", sk, dk, KAPPA_CONSISTENCY * kmax,
                     dk > KAPPA_CONSISTENCY * kmax + local)

    # -- collision, on a quarter-pixel densification
    step = 0.25 * cspace.resolution
    m = np.maximum(1, np.ceil(h / step).astype(int))
    idx = np.repeat(np.arange(n), m)
    frac = np.concatenate([np.arange(mi) / mi for mi in m])
    sd = np.append(s[idx] + frac * h[idx], s[-1])
    xd = np.append(x[idx] + frac * np.diff(x)[idx], x[-1])
    yd = np.append(y[idx] + frac * np.diff(y)[idx], y[-1])
    entry = sd < probe.diameter
    free = np.where(entry, cspace.is_free(xd, yd, dilated=False), cspace.is_free(xd, yd))
    clear = cspace.clearance_at(xd, yd)
    _report_runs(out, "collision", sd, -clear, 0.0, ~free,
                 detail="inside the dilated obstacle (raw 'avoid' within the entry length)")

    held = ~entry if (~entry).any() else np.ones_like(entry)
    measured = {
        "max_kappa": float(np.max(np.abs(kg))) if len(kg) else 0.0,
        "max_kappa_rate": float(np.max(np.abs(rate))) if len(rate) else 0.0,
        "min_clearance": float(np.min(clear[held])),
        "target_error": eT,
    }
    return ValidationReport(tuple(out), tuple(waived), measured)
