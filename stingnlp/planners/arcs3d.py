"""Constant-curvature arcs in 3-D: REACHABLE, SOLVE PARAMETERS, exact frames, and the
planar lower bound on the length of a curvature-bounded path from a pose to a point.

An arc from position p with unit tangent T lies in the plane spanned by T and a unit
normal N ⊥ T.  With curvature κ ≥ 0 (radius 1/κ), at arc length s::

    x(s) = p + sin(κs)/κ · T + (1 − cos κs)/κ · N
    T(s) = cos(κs) T + sin(κs) N
    k(s) = dT/ds = κ (−sin(κs) T + cos(κs) N)

κ = 0 is the straight segment (N is then arbitrary).

REACHABLE in 3-D (the 3-D form of thesis eq. 2.19).  Let d = q − p, a = d·T the part
ahead and b = |d × T| = |d − aT| the distance of q from the tangent line.  The only arc
through q tangent to T lies in the plane of T and d (N = (d − aT)/b); in that plane's
local coordinates (a, b) it is the 2-D arc of the thesis, of radius

    r = |d|² / (2 b) = |d|² / (2 |d × T|).

So q is reachable by one arc of radius ≥ rmin iff |d|² ≥ 2·rmin·|d × T|, i.e. q lies
outside the solid *horn torus* swept by the circle of radius rmin centred at rmin·N when
N turns about T (the 2-D pair of circles revolved about the heading).  As in 2-D we also
ask a > 0, so an arc turns by less than π.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

#: |d × T| below this fraction of |d| counts as straight ahead (a line segment).
STRAIGHT_RTOL = 1e-12


def perpendicular(t) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``t`` (deterministic)."""
    t = np.asarray(t, float)
    e = np.zeros(3)
    e[int(np.argmin(np.abs(t)))] = 1.0
    n = e - (e @ t) * t
    return n / np.linalg.norm(n)


def reachable(points, tangents, q, rmin: float):
    """REACHABLE: can one arc of radius ≥ ``rmin``, tangent to each node's direction,
    reach ``q`` while turning by less than π?

    Parameters
    ----------
    points, tangents : array_like of shape (n, 3) (or (3,))
        Node positions (mm) and unit tangents.
    q : array_like (3,)
        The point (mm).
    rmin : float
        Smallest radius (mm).

    Returns
    -------
    ndarray of bool, shape (n,) (or a bool)
    """
    d = np.asarray(q, float) - np.asarray(points, float)
    a = np.sum(d * tangents, axis=-1)
    d2 = np.sum(d * d, axis=-1)
    b = np.sqrt(np.maximum(d2 - a * a, 0.0))
    return (a > 0) & (d2 >= 2.0 * rmin * b)


def solve_arc(p, t, q):
    """SOLVE PARAMETERS (thesis eq. 2.23, in the plane of ``t`` and ``q − p``).

    Parameters
    ----------
    p, t : array_like (3,)
        Start position (mm) and unit tangent.
    q : array_like (3,)
        The point to reach (mm).

    Returns
    -------
    normal : ndarray (3,)
        Unit normal of the arc's plane (towards the turn).
    kappa, phi, length : float
        Curvature (1/mm, ≥ 0), turning angle (rad) and arc length (mm); for a point
        straight ahead κ = φ = 0 and the length is the distance.
    """
    p, t, q = (np.asarray(v, float) for v in (p, t, q))
    d = q - p
    a = float(d @ t)
    bvec = d - a * t
    b = float(np.linalg.norm(bvec))
    dist = float(np.linalg.norm(d))
    if b <= STRAIGHT_RTOL * max(dist, 1.0):
        return perpendicular(t), 0.0, 0.0, a
    n = bvec / b
    phi = 2.0 * math.atan2(b, a)
    half = 0.5 * phi
    return n, 2.0 * b / (dist * dist), phi, dist * half / math.sin(half)


def arc_frames(p, t, n, kappa: float, s):
    """Exact positions, unit tangents and curvature vectors along an arc.

    Parameters
    ----------
    p, t, n : array_like (3,)
        Start position (mm), unit tangent, unit normal ⊥ t.
    kappa : float
        Curvature (1/mm, ≥ 0).
    s : array_like (m,)
        Arc lengths from the start (mm).

    Returns
    -------
    points, tangents, curvature : ndarrays (m, 3)
    """
    p, t, n = (np.asarray(v, float) for v in (p, t, n))
    s = np.asarray(s, float)[:, None]
    x = kappa * s
    along = s * np.sinc(x / math.pi)                        # sin(κs)/κ
    side = 0.5 * kappa * s * s * np.sinc(x / (2 * math.pi)) ** 2   # (1 − cos κs)/κ
    c, sn = np.cos(x), np.sin(x)
    return p + along * t + side * n, c * t + sn * n, kappa * (c * n - sn * t)


@dataclass(frozen=True)
class Arc:
    """One arc (or segment, κ = 0) of a path: start position ``p``, tangent ``t``,
    normal ``n``, curvature ``kappa`` (1/mm) and ``length`` (mm)."""

    p: np.ndarray
    t: np.ndarray
    n: np.ndarray
    kappa: float
    length: float

    def frames(self, s):
        """:func:`arc_frames` at local arc lengths ``s`` in [0, length]."""
        return arc_frames(self.p, self.t, self.n, self.kappa, s)

    def end(self):
        """End position and tangent."""
        pts, tan, _ = self.frames(np.array([self.length]))
        return pts[0], tan[0] / np.linalg.norm(tan[0])

    def truncated(self, length: float) -> "Arc":
        return Arc(self.p, self.t, self.n, self.kappa, float(length))


def arc_to(p, t, q, max_length: float | None = None) -> Arc | None:
    """The arc from (``p``, ``t``) through ``q`` (stopping after ``max_length`` mm if
    given: truncation keeps the radius), or None when ``q`` is not ahead."""
    n, kappa, phi, length = solve_arc(p, t, q)
    if not (length > 1e-9 and math.isfinite(length)):
        return None
    if max_length is not None and length > max_length:
        length = float(max_length)
    return Arc(np.asarray(p, float), np.asarray(t, float), n, kappa, float(length))


# ------------------------------------------------------------------ planar lower bound
def planar_lower_bound(p, t, q, rmin: float) -> float:
    """Length (mm) of the shortest path of curvature ≤ 1/rmin from the pose (``p``, ``t``)
    to the point ``q``, arrival direction free.

    The shortest such path is planar, in the plane of ``t`` and ``q − p``.  In that
    plane's coordinates (a ahead, b ≥ 0 to the side) let C = (0, rmin) be the centre of
    the tight turn towards q and ρ = |q − C|.  If ρ ≥ rmin it is an arc on C then the
    tangent line (CS): rmin·θ + √(ρ² − rmin²).  If ρ < rmin the point is inside that
    turn and it is two tight arcs (CC): first away from q (centre (0, −rmin)) by α,
    then towards it on the circle tangent there that passes through q.

    Parameters
    ----------
    p, t, q : array_like (3,)
    rmin : float

    Returns
    -------
    float
    """
    p, t, q = (np.asarray(v, float) for v in (p, t, q))
    d = q - p
    a = float(d @ t)
    b = float(np.linalg.norm(d - a * t))
    r = float(rmin)
    if b <= STRAIGHT_RTOL * max(abs(a), 1.0) and a >= 0:
        return a
    vx, vy = a, b - r                                   # q − C
    rho = math.hypot(vx, vy)
    if rho >= r:
        tang = math.sqrt(max(rho * rho - r * r, 0.0))
        gamma = math.atan2(vy, vx) - math.acos(min(1.0, r / rho))
        theta = (gamma + 0.5 * math.pi) % (2 * math.pi)
        return r * theta + tang
    return _cc_length(a, b, r)


def _cc_length(a: float, b: float, r: float) -> float:
    """The CC case of :func:`planar_lower_bound` (point inside the tight turn)."""

    def centre2(alpha):
        # right turn about (0, −r) by α, then the tangent left circle's centre
        ang = 0.5 * math.pi - alpha
        return 0.0 + 2 * r * math.cos(ang), -r + 2 * r * math.sin(ang)

    def f(alpha):
        cx, cy = centre2(alpha)
        return math.hypot(a - cx, b - cy) - r

    grid = np.linspace(0.0, 2 * math.pi, 721)
    vals = np.array([f(x) for x in grid])
    best = math.inf
    for i in np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) <= 0):
        lo, hi = grid[i], grid[i + 1]
        alpha = lo if vals[i] == 0 else (hi if vals[i + 1] == 0 else brentq(f, lo, hi, xtol=1e-13))
        cx, cy = centre2(alpha)
        start_ang = 1.5 * math.pi - alpha               # junction seen from the left centre
        beta = (math.atan2(b - cy, a - cx) - start_ang) % (2 * math.pi)
        best = min(best, r * (alpha + beta))
    return best
