"""Shortest Dubins paths (forward-only, curvature-bounded) in stingnlp's frame.

Used by the benchmarks for two things:

* the *Dubins lower bound* of a query: the shortest path with |κ| ≤ 1/rmin from the start
  pose to the target position, ignoring obstacles and the κ' bound, minimised over the
  arrival heading (:func:`lower_bound`);
* turning OMPL's Dubins solution paths (a list of states, consecutive ones joined by
  their shortest Dubins path) into dense ``(s, x, y, θ, κ)`` samples
  (:func:`sample_chain`), since OMPL 2.0.1's Python bindings do not expose the segment
  types of a ``DubinsPath``.

Frame (README "Conventions in brief"): θ from +x towards +y, κ = dθ/ds; a "left" segment has κ = +1/r
(θ increasing), as in OMPL's ``DUBINS_LEFT``.  The word formulas are the classic ones
(Shkel & Lumelsky 2001; A. Walker's ``dubins.c``), written for arrays of arrival
headings so the lower-bound sweep is one vectorised call.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
WORDS = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")
_SIGN = {"L": 1.0, "S": 0.0, "R": -1.0}


#: Round-off allowance of the word formulas: a squared straight length p² ≥ -ZERO is
#: taken as 0 (OMPL's DUBINS_ZERO), and so is a turn within WRAP of a full circle.
#: Without them a pose pair joined by one exact arc (OMPL's interpolated states) lost
#: its CSC word to a NaN and got a word with an extra 2π·r loop instead.
ZERO = 1e-7
WRAP = 1e-9


def _mod(a):
    return np.mod(a, TWO_PI)


def _turn(a):
    """A turn angle in [0, 2π), with round-off just below 2π mapped to 0."""
    m = np.mod(a, TWO_PI)
    return np.where(m > TWO_PI - WRAP, 0.0, m)


def _sqrt0(p2):
    return np.sqrt(np.where(p2 >= -ZERO, np.maximum(p2, 0.0), np.nan))


def _merge(t, p, q):
    """LSL / RSR with no straight part: one turn of (t + q) mod 2π (the split between t
    and q is then arbitrary, and their sum may carry a spurious full circle)."""
    none = p < 1e-6
    return np.where(none, _turn(t + q), t), p, np.where(none, 0.0, q)


def _acos0(c):
    return np.arccos(np.where(np.abs(c) <= 1 + ZERO, np.clip(c, -1.0, 1.0), np.nan))


def _words(alpha, beta, d):
    """Normalised segment lengths (t, p, q) of the six words; NaN where impossible.

    alpha, beta : arrays (broadcast) — start / end headings relative to the chord.
    d : chord length / r.
    Returns an array (6, 3, ...) in the order of :data:`WORDS`.
    """
    sa, sb, ca, cb = np.sin(alpha), np.sin(beta), np.cos(alpha), np.cos(beta)
    cab = np.cos(alpha - beta)
    nan = np.full(np.broadcast(alpha, beta, d).shape, np.nan)
    out = []
    with np.errstate(invalid="ignore"):
        # LSL
        p = _sqrt0(2 + d * d - 2 * cab + 2 * d * (sa - sb))
        tmp = np.arctan2(cb - ca, d + sa - sb)
        out.append(_merge(_turn(-alpha + tmp), p, _turn(beta - tmp)))
        # RSR
        p = _sqrt0(2 + d * d - 2 * cab + 2 * d * (sb - sa))
        tmp = np.arctan2(ca - cb, d - sa + sb)
        out.append(_merge(_turn(alpha - tmp), p, _turn(-beta + tmp)))
        # LSR
        p = _sqrt0(-2 + d * d + 2 * cab + 2 * d * (sa + sb))
        tmp = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        out.append((_turn(-alpha + tmp), p, _turn(-_mod(beta) + tmp)))
        # RSL
        p = _sqrt0(-2 + d * d + 2 * cab - 2 * d * (sa + sb))
        tmp = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        out.append((_turn(alpha - tmp), p, _turn(beta - tmp)))
        # RLR
        p = _mod(TWO_PI - _acos0((6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8))
        t = _turn(alpha - np.arctan2(ca - cb, d - sa + sb) + p / 2)
        out.append((t, p, _turn(alpha - beta - t + p)))
        # LRL
        p = _mod(TWO_PI - _acos0((6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8))
        t = _turn(-alpha - np.arctan2(ca - cb, d + sa - sb) + p / 2)
        out.append((t, p, _turn(_mod(beta) - alpha - t + p)))
    return np.array([[np.broadcast_to(v, nan.shape) for v in w] for w in out])


def _frame(start, end_xy, rmin):
    dx, dy = end_xy[0] - start[0], end_xy[1] - start[1]
    d = math.hypot(dx, dy) / rmin
    phi = math.atan2(dy, dx) if d > 0 else 0.0
    return d, phi


def shortest(start, end, rmin: float):
    """The shortest Dubins path between two poses.

    Parameters
    ----------
    start, end : (x, y, θ)
    rmin : float
        Turning radius (mm).

    Returns
    -------
    word : str
        One of :data:`WORDS`.
    lengths : tuple of 3 floats
        Segment lengths in mm.
    """
    d, phi = _frame(start, end, rmin)
    alpha = _mod(start[2] - phi)
    beta = _mod(end[2] - phi)
    tpq = _words(np.asarray(alpha), np.asarray(beta), d)  # (6, 3)
    tot = np.sum(tpq, axis=1)
    i = int(np.nanargmin(tot))
    return WORDS[i], tuple(float(v) * rmin for v in tpq[i])


def distance(start, end, rmin: float) -> float:
    """Length (mm) of the shortest Dubins path between two poses."""
    return float(sum(shortest(start, end, rmin)[1]))


def lower_bound(start, target_xy, rmin: float, n: int = 1440) -> tuple[float, float]:
    """Shortest curvature-bounded path to a *position*, over ``n`` arrival headings.

    Returns
    -------
    length : float
        mm (minimum over the sweep, refined by golden-section search around the best
        sweep heading).
    heading : float
        The arrival heading that attains it (rad).
    """
    d, phi = _frame(start, target_xy, rmin)
    alpha = _mod(start[2] - phi)

    def f(th):
        tpq = _words(np.asarray(alpha), _mod(np.asarray(th) - phi), d)
        return np.nanmin(np.sum(tpq, axis=1), axis=0) * rmin

    th = np.linspace(-math.pi, math.pi, n, endpoint=False)
    vals = f(th)
    k = int(np.nanargmin(vals))
    lo, hi = th[k] - TWO_PI / n, th[k] + TWO_PI / n
    g = (math.sqrt(5) - 1) / 2
    for _ in range(40):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if f(a) <= f(b):
            hi = b
        else:
            lo = a
    best = 0.5 * (lo + hi)
    fb = float(f(best))
    if fb <= vals[k]:
        return fb, best
    return float(vals[k]), float(th[k])


def sample(start, word: str, lengths, rmin: float, step: float = 0.05):
    """Dense exact samples of a Dubins path.

    Returns
    -------
    s, x, y, theta, kappa : ndarrays
        From s = 0 (the start pose) to the end, spacing ≤ ``step``; κ at a segment
        junction belongs to the following segment.
    end : (x, y, θ)
    """
    x0, y0, t0 = (float(v) for v in start)
    out = [[], [], [], [], []]
    s0 = 0.0
    segs = [(_SIGN[c] / rmin, L) for c, L in zip(word, lengths) if L > 1e-12]
    for j, (k, L) in enumerate(segs):
        m = max(1, int(math.ceil(L / step)))
        sl = np.arange(m) / m * L
        if j == len(segs) - 1:
            sl = np.append(sl, L)
        th = t0 + k * sl
        if abs(k) > 0:
            xs = x0 + (np.sin(th) - math.sin(t0)) / k
            ys = y0 - (np.cos(th) - math.cos(t0)) / k
        else:
            xs = x0 + sl * math.cos(t0)
            ys = y0 + sl * math.sin(t0)
        for a, v in zip(out, (s0 + sl, xs, ys, th, np.full_like(sl, k))):
            a.append(v)
        te = t0 + k * L
        if abs(k) > 0:
            x0, y0 = x0 + (math.sin(te) - math.sin(t0)) / k, y0 - (math.cos(te) - math.cos(t0)) / k
        else:
            x0, y0 = x0 + L * math.cos(t0), y0 + L * math.sin(t0)
        t0 = te
        s0 += L
    if not segs:
        return tuple(np.array([0.0, 1e-9]) if i == 0 else np.array([v, v]) for i, v in
                     enumerate((0.0, x0, y0, t0, 0.0))) + ((x0, y0, t0),)
    return tuple(np.concatenate(a) for a in out) + ((x0, y0, t0),)


def sample_chain(poses, rmin: float, step: float = 0.05):
    """Dense samples of consecutive poses joined by their shortest Dubins paths.

    Parameters
    ----------
    poses : sequence of (x, y, θ)
        E.g. the states of an OMPL solution path on a ``DubinsStateSpace``.

    Returns
    -------
    s, x, y, theta, kappa : ndarrays, θ continuous (unwrapped) along the chain.
    """
    parts = [[], [], [], [], []]
    s_off = 0.0
    cur = tuple(float(v) for v in poses[0])
    for nxt in poses[1:]:
        word, lengths = shortest(cur, nxt, rmin)
        if sum(lengths) < 1e-9:
            continue
        s, x, y, th, k, end = sample(cur, word, lengths, rmin, step)
        # the joint belongs to the next edge (its κ): drop each edge's end sample,
        # and put the chain's final point back at the end
        for a, v in zip(parts, (s[:-1] + s_off, x[:-1], y[:-1], th[:-1], k[:-1])):
            a.append(v)
        last = (s[-1] + s_off, x[-1], y[-1], th[-1], k[-1])
        s_off += sum(lengths)
        cur = end  # continue from the exact end, θ unwrapped along the chain
    if not parts[0]:
        raise ValueError("dubins chain: expected poses that are not all equal")
    for a, v in zip(parts, last):
        a.append(np.array([v]))
    return tuple(np.concatenate(a) for a in parts)
