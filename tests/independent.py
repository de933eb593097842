"""An independent path checker for the tests (it does not import stingnlp.validate).

Curvature from the geometry is the Menger curvature of sample triples (4·area / product
of the sides) on chords of at least ``MIN_CHORD`` mm, plus the angle of the first
chord against the start heading; the stored κ column is checked against the bounds
and against that geometry; clearance is looked up pixel by pixel in the
configuration space's own obstacle images.
"""

from __future__ import annotations

import math

import numpy as np

MIN_CHORD = 0.1     # mm
K_SLACK = 2e-3      # relative, on κmax
R_SLACK = 2e-2      # relative, on κ'max
NOISE = 1e-9        # mm, sample position error allowed for


def menger(x, y, m):
    """Signed curvature through samples (k−m, k, k+m), at k = m .. N−m."""
    ax, ay = x[:-2 * m], y[:-2 * m]
    bx, by = x[m:-m], y[m:-m]
    cx, cy = x[2 * m:], y[2 * m:]
    cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    a = np.hypot(bx - ax, by - ay)
    b = np.hypot(cx - bx, cy - by)
    c = np.hypot(cx - ax, cy - ay)
    return 2.0 * cross / (a * b * c)


def _free(cspace, x, y, dilated):
    grid = cspace.obstacle if dilated else cspace.avoid
    col = np.rint(np.asarray(x) / cspace.resolution).astype(int)
    row = np.rint(np.asarray(y) / cspace.resolution).astype(int)
    inside = (row >= 0) & (row < grid.shape[0]) & (col >= 0) & (col < grid.shape[1])
    out = np.zeros(len(col), bool)
    out[inside] = ~grid[row[inside], col[inside]].astype(bool)
    return out


def problems(path, cspace, probe, start, target, *, rate=True) -> list[str]:
    """Everything wrong with ``path`` for this query; ``[]`` when it is valid."""
    s, x, y, th, k = path.s, path.x, path.y, path.theta, path.kappa
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max
    bad = []
    h = np.diff(s)
    if not np.all(h > 0):
        bad.append("s not increasing")
    if math.hypot(x[0] - start.x, y[0] - start.y) > 1e-6 or abs(math.remainder(th[0] - start.theta, 2 * math.pi)) > 1e-6:
        bad.append("does not begin at the start pose")
    if math.hypot(x[-1] - target.x, y[-1] - target.y) > target.tolerance:
        bad.append("misses the target")
    # the stored κ column
    if np.max(np.abs(k)) > kmax * (1 + K_SLACK):
        bad.append(f"stored |κ| {np.max(np.abs(k)):.4g} > κmax {kmax:.4g}")
    if rate and np.max(np.abs(np.diff(k) / h)) > rmax * (1 + R_SLACK):
        bad.append(f"stored |Δκ/Δs| {np.max(np.abs(np.diff(k) / h)):.4g} > κ'max {rmax:.4g}")
    # geometry
    m = max(1, int(math.ceil(MIN_CHORD / np.median(h) - 1e-9)))
    if len(s) > 2 * m:
        kg = menger(x, y, m)
        span = m * np.median(h)
        if np.max(np.abs(kg)) > kmax * (1 + K_SLACK) + 8 * NOISE / span ** 2:
            bad.append(f"geometric |κ| {np.max(np.abs(kg)):.4g} > κmax {kmax:.4g}")
        if rate and len(kg) > m:
            gr = np.abs(kg[m:] - kg[:-m]) / span
            if np.max(gr) > rmax * (1 + R_SLACK) + 16 * NOISE / span ** 3:
                bad.append(f"geometric |κ'| {np.max(gr):.4g} > κ'max {rmax:.4g}")
        kc = k[m:-m]
        dev = np.abs(kg - kc)
        if rate and np.max(dev) > 0.1 * kmax:
            bad.append(f"stored κ differs from the geometry by {np.max(dev):.3g}")
    # the first chord: a curve with |κ| ≤ κmax turns its chord by at most κmax·h/2
    j = min(m, len(s) - 1)
    alpha = abs(math.remainder(math.atan2(y[j] - y[0], x[j] - x[0]) - start.theta, 2 * math.pi))
    if alpha > 0.5 * kmax * (s[j] - s[0]) * (1 + K_SLACK) + 2 * NOISE / (s[j] - s[0]):
        bad.append(f"first chord leaves the start heading at {alpha:.3g} rad")
    # clearance: quarter-pixel points, raw avoid within the entry length, dilated after
    n = np.maximum(1, np.ceil(h / (0.25 * cspace.resolution)).astype(int))
    t = np.concatenate([i + np.arange(ni) / ni for i, ni in enumerate(n)] + [[len(h)]])
    xs, ys, ss = (np.interp(t, np.arange(len(s)), v) for v in (x, y, s))
    entry = ss < probe.diameter
    ok = np.where(entry, _free(cspace, xs, ys, False), _free(cspace, xs, ys, True))
    if not ok.all():
        bad.append(f"collides at s = {ss[~ok][0]:.2f} mm")
    return bad
