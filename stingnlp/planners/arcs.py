"""Circular-arc geometry shared by the tree planners (thesis 2.3.4): the local frame of a
pose (eq. 2.21–2.22), REACHABLE (eq. 2.19) and SOLVE PARAMETERS (eq. 2.23), and the exact
points of an arc.  Used by :mod:`.rrt` (the tree core), :mod:`.rgrrt` (arc edges) and
:mod:`.bezier` (segments that are the chords of these arcs)."""

from __future__ import annotations

import math

import numpy as np

#: Half turn angles (rad) below which an arc is treated as a straight line in sinc(φ/2).
STRAIGHT_HALF_ANGLE = 1e-12


def to_local(poses, point):
    """A world point in the local frames of poses (eq. 2.21–2.22).

    Parameters
    ----------
    poses : array_like of shape (n, 3) or (3,)
    point : array_like of shape (2,)

    Returns
    -------
    px, py : ndarrays of shape (n,) (or scalars)
        ``px`` ahead along the heading, ``py`` towards θ + π/2 (the side a positive
        curvature turns to).
    """
    poses = np.asarray(poses, float)
    dx = point[0] - poses[..., 0]
    dy = point[1] - poses[..., 1]
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    return c * dx + s * dy, -s * dx + c * dy


def reachable(poses, point, rmin: float):
    """REACHABLE (eq. 2.19): can a single arc of radius ≥ rmin reach ``point`` ahead?

    In a node's local frame the arc through the origin, tangent to +x, through
    p = (px, py) has radius d²/(2|py|) (d = |p|), so it is ≥ rmin exactly when p lies
    outside both circles of radius rmin centred at (0, ±rmin):
    px² + py² ≥ 2·rmin·|py|, i.e. px ≥ sqrt(2·rmin·|py| − py²) for |py| ≤ 2·rmin.
    We also require the point to be ahead (px > 0), so the arc turns by less than π;
    for |py| > 2·rmin every point ahead is outside the circles.

    Parameters
    ----------
    poses : array_like of shape (n, 3) or (3,)
    point : array_like of shape (2,)
    rmin : float

    Returns
    -------
    ndarray of bool, shape (n,) (or a bool)
    """
    px, py = to_local(poses, point)
    return reachable_local(px, py, rmin)


def reachable_local(px, py, rmin: float):
    """:func:`reachable` for points already in the local frame."""
    return (px > 0) & (px * px + py * py >= 2.0 * rmin * np.abs(py))


def solve_arc(pose, point):
    """SOLVE PARAMETERS (eq. 2.23): the arc from ``pose`` through ``point``.

    In the local frame, p = (px, py), d = |p|: the arc tangent to the heading through p
    has signed curvature κ = 2·py/d², turns by φ = 2·atan2(py, px) (β = asin(px/d),
    φ = π − 2β for the left turn) and has length l = r·|φ| = d / sinc(φ/2).

    Parameters
    ----------
    pose : array_like (3,)
        ``(x, y, θ)``.
    point : array_like (2,)

    Returns
    -------
    kappa, phi, length : float
        Curvature (1/mm, signed as dθ/ds), heading change (rad; new heading θ + φ) and
        arc length (mm).
    """
    px, py = to_local(pose, point)
    d2 = float(px * px + py * py)
    phi = 2.0 * math.atan2(float(py), float(px))
    kappa = 2.0 * float(py) / d2
    half = 0.5 * phi
    length = math.sqrt(d2) * (half / math.sin(half) if abs(half) > STRAIGHT_HALF_ANGLE else 1.0)  # d / sinc(φ/2)
    return kappa, phi, length


def solve_arcs(poses, point):
    """:func:`solve_arc` from many poses (n, 3) at once: the curvatures and lengths
    (n,) of the arcs through ``point`` (a length is inf or nan where no arc reaches it)."""
    px, py = to_local(poses, point)
    d2 = px * px + py * py
    half = np.arctan2(py, px)
    with np.errstate(invalid="ignore", divide="ignore"):
        kappa = 2.0 * py / d2
        length = np.sqrt(d2) * np.where(np.abs(half) > STRAIGHT_HALF_ANGLE, half / np.sin(half), 1.0)
    return kappa, length


def arc_points(x0, y0, th0, kappa, s):
    """(x, y) at arc length ``s`` along arcs of curvature ``kappa`` from (x0, y0, θ0)
    (arrays broadcast; exact, stable as κ → 0)."""
    half = 0.5 * kappa * s
    chord = s * np.sinc(half / math.pi)        # 2 sin(κs/2)/κ
    mid = th0 + half
    return x0 + chord * np.cos(mid), y0 + chord * np.sin(mid)


def arc_sampler(pose, kappa: float):
    """``sampler(s) -> (m, 5)`` rows ``(s, x, y, θ, κ)`` along an arc of curvature κ
    from ``pose`` (:func:`arc_points`)."""
    x0, y0, th0 = (float(v) for v in pose)

    def sampler(s):
        s = np.asarray(s, float)
        x, y = arc_points(x0, y0, th0, kappa, s)
        return np.column_stack([s, x, y, th0 + kappa * s, np.full_like(s, kappa)])

    return sampler
