"""The independent path validator in 3-D (imports no planner).

Same rules as :mod:`stingnlp.validate` (2-D).  It trusts nothing a planner stored but the
samples' positions: the curvature comes from the turning angle between consecutive
chords, the curvature rate from the normal-plane part of the change of that curvature
vector (CONVENTIONS: |(I − T Tᵀ) dk/ds|), and the stored tangents and curvature vectors
are checked for consistency with them.  Collision is tested on the trilinear clearance
field along the chords at ≤ :data:`CLEARANCE_STEP` mm.

The ends: chord turning measures κ only at interior samples, so a bend inside the first
or the last step would go unseen.  Three protections close it: the stored curvature
column and its normal-plane differences obey the bounds at every sample, ends included;
the first chord is checked against the start direction and the last chord against the
stored arrival tangent (the angle between a chord of length h and the tangent at its
end is at most κmax·h/2 on a curve with |κ| ≤ κmax); and the curvature these end angles
imply may differ from the first/last interior curvature by at most kappa_rate_max·h.
As in 2-D, on samples closer than ``GEOMETRY_MIN_STEP`` the chord estimates use every
m-th sample (:func:`stingnlp.validate.stride_for`), so that rounding of the positions
cannot pass for curvature rate; the stored frames are still checked at every sample.

Planners with an analytic curve hand it in as ``dense`` samples, as in 2-D (at
:func:`stingnlp.validate.dense_step`, non-uniform spacing allowed): the same curvature,
end and stored-frame checks and the collision check then run on that curve too (collision
on its own points, < :data:`CLEARANCE_STEP` apart), so a bound broken between two output
samples is seen.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .errors import InputError
from .geometry3d import as_pose3d, as_target3d, cross, cross3
from .validate import KAPPA_CONSISTENCY, KAPPA_RATE_RTOL, KAPPA_RTOL, SPACING_RTOL, START_TOL, THETA_TOL
from .validate import dense_step  # noqa: F401  (re-exported: the 3-D planners' dense spacing)
from .validate import ValidationReport, Violation, _report_runs, stride_for

# The tolerances are 2-D's (one source, :mod:`stingnlp.validate`): KAPPA_RTOL and
# KAPPA_RATE_RTOL (relative slack on the bounds), START_TOL (start position, mm, and
# direction, rad: the first sample *is* the start pose), KAPPA_CONSISTENCY (stored
# curvature against the chord-turning estimate, a fraction of κmax, on top of the stored
# curvature's own change over one step) and SPACING_RTOL (uniform spacing, chord length
# against Δs).
#: Stored tangents against the chord directions (rad), 2-D's θ check.
TANGENT_TOL = THETA_TOL
#: Arrival-direction tolerance (rad) for a fixed direction or on top of a cone.
DIRECTION_TOL = 1e-3
#: Largest step (mm) of the clearance test along the chords.
CLEARANCE_STEP = 0.1
#: Checks a caller may waive.
WAIVABLE = ("kappa_rate",)


def _diff(a):
    """``np.diff(a, axis=0)`` (the same subtraction, without its generic set-up)."""
    a = np.asarray(a)
    return a[1:] - a[:-1]


def _dot(a, b):
    """``np.sum(a * b, axis=-1)`` of 3-vectors, the same sum in the same order, without
    numpy's slow reduction along a short last axis (about half this module's time on a
    4500-sample dense curve)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _norm(v, keepdims=False):
    """``np.linalg.norm(v, axis=-1)`` of 3-vectors (the same arithmetic)."""
    n = np.sqrt(_dot(v, v))
    return n[..., None] if keepdims else n


def _sorted_unique(a):
    """``np.unique`` of a non-decreasing integer array, without its sort."""
    return a[np.concatenate([[True], a[1:] != a[:-1]])] if a.size else a


def _unit(v):
    return v / np.maximum(_norm(v, keepdims=True), 1e-300)


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm3(v):
    return math.sqrt(_dot3(v, v))


def _unit3(v):
    n = max(_norm3(v), 1e-300)
    return [x / n for x in v]


def _angle(a, b):
    """Angles (rad) between rows of a and b, accurate for small angles."""
    return np.arctan2(_norm(cross(a, b)), _dot(a, b))


def geometric_curvature(points, s):
    """Curvature vectors at interior samples and their normal-plane rate, from positions.

    Returns
    -------
    s_k : ndarray (N-2,)
        Where each curvature vector applies: the interior sample moved by a quarter of
        the difference of its two steps.  The turn between two chords is the integral of
        κ between their midpoints, so with steps a (before) and b (after) it is κ at
        s + (b − a)/4 to second order; placing it at s instead would bias the rate by
        about κ′·|b − a|/(2·step) wherever the steps alternate (a strided selection of
        uniform samples: 4 % at κ′max with steps 0.1 mm ± 0.014 mm).
    kvec : ndarray (N-2, 3)
        (turn of chord j against chord j-1) / (mean of the two steps), along the change
        of the chord direction.
    s_r : ndarray (N-3,)
        Midpoints between those places.
    rate : ndarray (N-3,)
        |(I − T Tᵀ) Δk/Δs| with T the chord between the two samples.
    """
    c = _diff(points)
    cu = _unit(c)
    h = _diff(s)
    turn = _angle(cu[:-1], cu[1:])
    span = 0.5 * (h[1:] + h[:-1])
    kvec = (turn / span)[:, None] * _unit(cu[1:] - cu[:-1])
    sk = s[1:-1] + 0.25 * (h[1:] - h[:-1])
    if len(sk) > 1:
        dk = _diff(kvec) / _diff(sk)[:, None]
        t = cu[1:-1]
        dk -= _dot(dk, t)[:, None] * t
        rate = _norm(dk)
    else:
        rate = np.zeros(0)
    return sk, kvec, 0.5 * (sk[1:] + sk[:-1]), rate


def _stored_rate(s, T, K, t=None):
    """|(I − t tᵀ) ΔK/Δs| per step, t the steps' mean tangents (given, or from ``T``)."""
    dk = _diff(K) / _diff(s)[:, None]
    t = _unit(T[1:] + T[:-1]) if t is None else t
    dk -= _dot(dk, t)[:, None] * t
    return _norm(dk)


def _angles_above(a, b, limit):
    """``(angle, above)``: the angles between rows of ``a`` and ``b`` and whether each
    exceeds ``limit`` (an array of values in (0, π/2)), with the arctangent (most of a
    dense curve's check) only where a·b ≤ 0 or ``|a × b| > limit · a·b`` (elsewhere the
    angle is at most its tangent, |a × b| / a·b ≤ limit, and that bound is returned)."""
    sin, dot = _norm(cross(a, b)), _dot(a, b)
    near = (dot <= 0) | (sin > limit * dot)
    angle = sin / np.where(near, 1.0, dot)
    angle[near] = np.arctan2(sin[near], dot[near])
    return angle, near & (angle > limit)


def _curvature_checks(out, s, P, T, K, start_dir, probe, check_rate, where):
    """κ and κ′ checks on one sampled curve (the path or a dense curve): from the chords,
    at the two end chords, and on the stored frames (bounds and consistency).

    Returns the maxima ``(geometric κ, geometric κ′, stored κ)``.
    """
    tag = f" ({where})" if where else ""
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max
    # from the chords of every m-th sample (chords ≥ GEOMETRY_MIN_STEP, as in 2-D, so
    # that rounding of the positions cannot pass for curvature rate on a fine curve)
    h = _diff(s)
    m = stride_for(h)
    sel = _sorted_unique(np.round(np.linspace(0, len(s) - 1, max(1, (len(s) - 1) // m) + 1)).astype(int))
    ss, Ps = s[sel], P[sel]
    hs = _diff(ss)
    sk, kg, sr, rate = geometric_curvature(Ps, ss)
    kgn = _norm(kg)
    _report_runs(out, "kappa", sk, kgn, kmax, kgn > kmax * (1 + KAPPA_RTOL), detail="chord turning" + tag)
    last = (len(s) - 1) % m
    if last:
        # the rate on chords of exactly m samples: the selection above mixes chords of m
        # and m + 1 samples, whose chord-midpoint errors (∝ κ′·h²) differ and leave about
        # 1 % at κ′max in the rate.  Two phases: one from the first sample, one ending at
        # the last, so that both ends are covered.  (With m dividing the steps, the
        # selection is the one phase: every m-th sample.)
        phases = [geometric_curvature(P[r::m], s[r::m])[2:] for r in (0, last)]
        sr, rate = (np.concatenate(a) for a in zip(*phases))
        order = np.argsort(sr, kind="stable")
        sr, rate = sr[order], rate[order]
    if check_rate:
        _report_runs(out, "kappa_rate", sr, rate, rmax, rate > rmax * (1 + KAPPA_RATE_RTOL),
                     detail="chord turning" + tag)

    # the ends: first chord against the start direction, last chord against the arrival
    # (on 3-vectors of Python floats: numpy's per-call cost is most of it)
    ends = ((start_dir, Ps[1] - Ps[0], hs[0], 0), (T[-1], Ps[-1] - Ps[-2], hs[-1], -1))
    for tan, chord, hj, side in ends:
        tan, c, hj = [float(v) for v in tan], _unit3([float(v) for v in chord]), float(hj)
        ang = math.atan2(_norm3(cross3(tan, c)), _dot3(tan, c))
        k_end = 2.0 * ang / hj
        s_at = float(s[0] if side == 0 else s[-1])
        if k_end > kmax * (1 + KAPPA_RTOL) + 1e-12:
            out.append(Violation("kappa", s_at, k_end, kmax, "end chord turns away from the end tangent" + tag))
        if check_rate and len(kg):
            # the end curvature is normal to the end tangent, towards (start) or away
            # from (arrival) the chord; compare normal-plane parts across the step
            ct = _dot3(c, tan)
            perp = _unit3([(c[j] - ct * tan[j]) * (1 if side == 0 else -1) for j in range(3)])
            dk = [k_end * perp[j] - float(kg[side][j]) for j in range(3)]
            dc = _dot3(dk, c)
            jump = _norm3([dk[j] - dc * c[j] for j in range(3)])
            if jump > rmax * hj * (1 + KAPPA_RATE_RTOL) + KAPPA_RTOL * kmax:
                out.append(Violation("kappa_rate", s_at, jump / hj, rmax, "curvature jump within the end step" + tag))

    # stored frames: bounds at every sample, and consistency with the geometry
    Kn = _norm(K)
    _report_runs(out, "kappa", s, Kn, kmax, Kn > kmax * (1 + KAPPA_RTOL), detail="stored curvature" + tag)
    t_mid = _unit(T[1:] + T[:-1])
    srate = _stored_rate(s, T, K, t_mid)
    if check_rate:
        _report_runs(out, "kappa_rate", s[:-1], srate, rmax, srate > rmax * (1 + KAPPA_RATE_RTOL),
                     detail="stored curvature differences" + tag)
    dK = _norm(_diff(K))
    dt, bad_t = _angles_above(_unit(_diff(P)), t_mid, TANGENT_TOL + 0.25 * dK * h)
    _report_runs(out, "tangent_consistency", s[:-1], dt, TANGENT_TOL, bad_t, detail=where)
    if len(kg):
        # the stored curvature may change over the strided chords around a sample
        hi = ndimage.maximum_filter1d(Kn, 2 * m + 1, mode="nearest")[sel[1:-1]]
        lo = ndimage.minimum_filter1d(Kn, 2 * m + 1, mode="nearest")[sel[1:-1]]
        dKs = _norm(_diff(K[sel]))
        local = np.maximum(np.maximum(dKs[:-1], dKs[1:]), hi - lo)
        dk = _norm(kg - K[sel[1:-1]])
        _report_runs(out, "kappa_consistency", sk, dk, KAPPA_CONSISTENCY * kmax, dk > KAPPA_CONSISTENCY * kmax + local,
                     detail=where)

    return float(kgn.max(initial=0.0)), float(rate.max(initial=0.0)), float(Kn.max())


def _collision(out, s, P, volume, probe, where):
    """Collision on the trilinear clearance along the chords (≤ CLEARANCE_STEP); returns
    the clearance and the entry mask of the densified points."""
    tag = f"; {where}" if where else ""
    h = _diff(s)
    n = len(h)
    m = np.maximum(1, np.ceil(h / CLEARANCE_STEP).astype(int))
    if m.max(initial=1) == 1:       # (a dense curve's test points: the samples themselves)
        sd, pd = s, P
    else:
        idx = np.repeat(np.arange(n), m)
        first = np.repeat(np.cumsum(m) - m, m)              # each chord's first sub-point
        frac = (np.arange(idx.size) - first) / np.repeat(m, m)
        sd = np.append(s[idx] + frac * h[idx], s[-1])
        pd = np.vstack([P[idx] + frac[:, None] * _diff(P)[idx], P[-1:]])
    entry = sd < probe.diameter
    clear = volume.clearance(pd)
    hit = clear < 0
    if entry.any():         # raw 'avoid' decides within the entry length (only there: it costs)
        hit[entry] = volume.in_avoid(pd[entry])
    _report_runs(out, "collision", sd, -clear, 0.0, hit,
                 detail="inside the dilated obstacle (raw 'avoid' within the entry length)" + tag)
    return clear, entry


def _at_clearance_step(s, P):
    """The samples of a uniformly dense curve (steps ≤ CLEARANCE_STEP / 2) that the
    collision test needs: one at or before each multiple of CLEARANCE_STEP / 2, and the
    last, so that consecutive ones are < CLEARANCE_STEP apart and are points of the curve
    (its chords between them are not tested, its points are).  Other curves: all."""
    h = _diff(s)
    half = 0.5 * CLEARANCE_STEP
    if len(h) == 0 or float(h.max()) > half:
        return s, P
    grid = np.arange(0.0, float(s[-1]), half)
    keep = _sorted_unique(np.append(np.searchsorted(s, grid, side="right") - 1, len(s) - 1))
    return s[keep], P[keep]


def _as_dense(dense):
    """``dense`` → float arrays (s (m,), points, tangents, curvature (m, 3)), s from 0,
    repeated samples (junctions) dropped."""
    if not isinstance(dense, (tuple, list)):
        dense = (dense.s, dense.points, dense.tangents, dense.curvature)
    if len(dense) != 4:
        raise InputError(f"dense: expected (s, points, tangents, curvature), got {len(dense)} items")
    s = np.asarray(dense[0], float).ravel()
    arrs = [np.asarray(a, float).reshape(-1, 3) for a in dense[1:]]
    if len(s) < 2 or any(len(a) != len(s) for a in arrs):
        raise InputError(f"dense: expected at least 2 samples and (m, 3) arrays of m = {len(s)} rows, got "
                         f"{[a.shape for a in arrs]}")
    s = s - s[0]
    keep = np.concatenate([[True], _diff(s) > 0])
    if keep.all():          # (no junctions: no copies)
        return s, arrs[0], _unit(arrs[1]), arrs[2]
    return s[keep], arrs[0][keep], _unit(arrs[1][keep]), arrs[2][keep]


def validate3d(path, volume, probe, start, target, *, waive=(), ds=None, dense=None) -> ValidationReport:
    """Check a :class:`~stingnlp.path3d.Path3D` against the volume, the probe and the query.

    Parameters
    ----------
    path : Path3D
    volume : Volume
    probe : Probe
    start : Pose3D or (x, y, z, dx, dy, dz)
    target : Target3D or (x, y, z)
    waive : iterable of str
        Checks to turn off (only ``"kappa_rate"``, for arc planners whose κ jumps);
        listed in the report's ``waived``.
    ds : float, optional
        The requested spacing; samples must be no further apart than it.
    dense : tuple (s, points, tangents, curvature) or an object with those attributes, optional
        The planner's analytic curve, densely sampled (s increasing, any spacing; see
        :func:`~stingnlp.validate.dense_step`).  Its geometric and stored κ and κ′, its
        end chords and its collision are checked too (violations say "dense curve").

    Returns
    -------
    ValidationReport
        ``measured`` holds ``max_kappa``, ``max_kappa_rate``, ``min_clearance``,
        ``target_error`` and ``arrival_angle``.
    """
    start = as_pose3d(start)
    target = as_target3d(target)
    volume.check_probe(probe)
    waived = tuple(dict.fromkeys(waive))
    bad_w = [w for w in waived if w not in WAIVABLE]
    if bad_w:
        raise InputError(f"waive: expected names from {list(WAIVABLE)}, got {bad_w}")
    out: list[Violation] = []
    s, P = path.s, path.points
    T, K = _unit(path.tangents), path.curvature
    h = _diff(s)
    n = len(h)
    kmax = probe.kappa_max
    check_rate = "kappa_rate" not in waived

    # -- spacing: s_k = k·ds, a shorter last step allowed; chords match Δs
    ds0 = h[0]
    if ds is not None and ds0 > ds * (1 + SPACING_RTOL):
        out.append(Violation("spacing", 0.0, float(ds0), float(ds), "step larger than requested ds"))
    body = h[:-1] if n > 1 else h
    bad = np.abs(body - ds0) > SPACING_RTOL * ds0
    if n > 1:
        bad = np.append(bad, h[-1] > ds0 * (1 + SPACING_RTOL))
    _report_runs(out, "spacing", s[:-1], np.abs(h - ds0)[: len(bad)], ds0, bad, detail="non-uniform steps")
    chord = _norm(_diff(P))
    err = np.abs(chord - h)
    _report_runs(out, "spacing", s[:-1], err, SPACING_RTOL, err > SPACING_RTOL * h + kmax ** 2 * h ** 3 / 24,
                 detail="chord length differs from Δs")

    # -- start and target
    e0 = float(np.linalg.norm(P[0] - start.position))
    if e0 > START_TOL:
        out.append(Violation("start", 0.0, e0, START_TOL, "first point is not the start position"))
    a0 = float(_angle(T[0], start.direction))
    if a0 > START_TOL:
        out.append(Violation("start", 0.0, a0, START_TOL, "first tangent is not the start direction"))
    if bool(volume.in_avoid(P[0])):
        out.append(Violation("start", 0.0, 0.0, 0.0, "first point inside 'avoid'"))
    eT = float(np.linalg.norm(P[-1] - target.position))
    if eT > target.tolerance:
        out.append(Violation("target", float(s[-1]), eT, target.tolerance, "last point misses the target"))
    arrival = target.arrival_angle(T[-1])
    if not target.direction_ok(T[-1], DIRECTION_TOL):
        lim = (target.cone or 0.0) + DIRECTION_TOL
        out.append(Violation("target_direction", float(s[-1]), arrival, lim, f"wanted {target.direction}"
                             + (f" within {target.cone:g} rad" if target.cone else "")))
    if probe.max_length is not None and s[-1] > probe.max_length:
        out.append(Violation("length", float(s[-1]), float(s[-1]), probe.max_length, "longer than max insertion"))

    # -- curvature, its rate, the ends and the stored frames; collision
    kg_max, rate_max, ks_max = _curvature_checks(out, s, P, T, K, start.direction, probe, check_rate, "")
    clear, entry = _collision(out, s, P, volume, probe, "")

    # -- the planner's dense curve, if any
    if dense is not None:
        ds_, dP, dT, dK = _as_dense(dense)
        e = float(np.linalg.norm(dP[0] - start.position))
        if e > START_TOL:
            out.append(Violation("start", 0.0, e, START_TOL, "dense curve does not begin at the start position"))
        g = _curvature_checks(out, ds_, dP, dT, dK, start.direction, probe, check_rate, "dense curve")
        kg_max, rate_max, ks_max = max(kg_max, g[0]), max(rate_max, g[1]), max(ks_max, g[2])
        sc, Pc = _at_clearance_step(ds_, dP)
        _collision(out, sc, Pc, volume, probe, "dense curve")

    held = ~entry if (~entry).any() else np.ones_like(entry)
    measured = {
        "max_kappa": float(max(kg_max, ks_max)),
        "max_kappa_rate": float(rate_max),
        "min_clearance": float(np.min(clear[held])),
        "target_error": eT,
        "arrival_angle": float(arrival),
    }
    return ValidationReport(tuple(out), waived, measured)
