"""Cheap 3-D reachability check for the bundled volume's cases (``build_volume.py``).

Shoots curvature-bounded paths from an entry pose to a target: a straight segment,
an arc in any plane through the direction, then the planar arc-then-line that turns
towards the target.  Developers only; does not import ``stingnlp``.
"""
from __future__ import annotations

import numpy as np

import build_maps as bm


def arc(p, T, N, kappa, length, ds=0.5):
    """Sample a circular arc (curvature ``kappa``, plane (T, N)) from (p, T).

    Returns points (n, 3), tangents (n, 3) at s = 0, ds, ..., length.
    """
    s = np.r_[np.arange(0.0, length, ds), length] if length > 0 else np.zeros(1)
    if abs(kappa) < 1e-12:
        return p + np.outer(s, T), np.tile(T, (len(s), 1))
    c, sn = np.cos(kappa * s), np.sin(kappa * s)
    pts = p + np.outer(sn / kappa, T) + np.outer((1 - c) / kappa, N)
    tan = np.outer(c, T) + np.outer(sn, N)
    return pts, tan


def arc_line_to(p, T, q, kappa):
    """Planar arc (curvature ``kappa`` > 0) then line from pose (p, T) to point q.

    The arc lies in the plane of T and q - p and turns towards q.  Returns
    ``(arc length, line length, N)`` or None when q lies inside the turning
    circle.
    """
    v = q - p
    a = float(v @ T)
    w = v - a * T
    b = float(np.linalg.norm(w))
    if b < 1e-9:
        return (0.0, a, None) if a > 0 else None
    N = w / b
    R = 1.0 / kappa
    D = np.hypot(a, b - R)
    if D < R:
        return None
    psi = np.arctan2(R - b, a)
    best = None
    for th in (np.arcsin(R / D) - psi, np.pi - np.arcsin(R / D) - psi):
        th = th % (2 * np.pi)
        P = np.array([R * np.sin(th), R * (1 - np.cos(th))])
        t = np.array([np.cos(th), np.sin(th)])
        along = float(t @ (np.array([a, b]) - P))
        if along >= 0 and (best is None or th < best[0]):
            best = (th, along)
    if best is None:
        return None
    return best[0] * R, best[1], N


def perp(T):
    """Two unit vectors completing T to an orthonormal frame."""
    e = np.eye(3)[np.argmin(np.abs(T))]
    m1 = np.cross(T, e)
    m1 /= np.linalg.norm(m1)
    return m1, np.cross(T, m1)


def find_path3d(geo, start, d, target, rmin, ds=0.5):
    """Search the family straight - arc (any plane) - arc - line to ``target``.

    Parameters
    ----------
    geo : VolumeGeometry
    start, d : ndarray (3,)
        Entry position (mm) and unit direction.
    target : ndarray (3,)
    rmin : float
        Minimum radius of curvature (mm); every arc has |kappa| <= 1/rmin.

    Returns
    -------
    dict or None
        The collision-free path with the largest clearance (ties: shortest):
        ``length``, ``clearance``, ``params`` and ``points``.
    """
    kmax = 1.0 / rmin
    q = np.asarray(target, float)
    m1, m2 = perp(d)
    best = None
    for L0 in (0.0, 5.0, 10.0, 20.0, 30.0):
        p0 = start + L0 * d
        for a1 in (0.0, 10.0, 20.0, 30.0, 45.0):
            phis = np.linspace(0, 2 * np.pi, 12, endpoint=False) if a1 > 0 else [0.0]
            for k1 in ((0.5 * kmax, kmax) if a1 > 0 else (0.0,)):
                for phi in phis:
                    N1 = np.cos(phi) * m1 + np.sin(phi) * m2
                    P1, T1 = arc(p0, d, N1, k1, a1, ds)
                    p1, t1 = P1[-1], T1[-1] / np.linalg.norm(T1[-1])
                    for k2 in kmax * np.array([1.0, 0.7, 0.5, 0.3, 0.15]):
                        sol = arc_line_to(p1, t1, q, k2)
                        if sol is None:
                            continue
                        a2, l2, N2 = sol
                        if N2 is None:
                            P2 = p1[None]
                            t2 = t1
                        else:
                            P2, T2 = arc(p1, t1, N2, k2, a2, ds)
                            t2 = T2[-1]
                        P3, _ = arc(P2[-1], t2, t2, 0.0, l2, ds)
                        seg0, _ = arc(start, d, d, 0.0, L0, ds)
                        pts = np.vstack([seg0, P1[1:], P2[1:], P3[1:]])
                        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
                        if not geo.path_ok(pts, s):
                            continue
                        cl = geo.clearance(pts, s)
                        cand = {"length": float(s[-1]), "clearance": cl,
                                "params": {"straight_mm": L0, "arc1_mm": a1,
                                           "kappa1_per_mm": float(k1),
                                           "arc1_plane_angle_rad": float(phi),
                                           "arc2_mm": float(a2),
                                           "kappa2_per_mm": float(k2),
                                           "line_mm": float(l2)},
                                "points": pts}
                        if best is None or (round(cl, 2), -cand["length"]) > \
                                (round(best["clearance"], 2), -best["length"]):
                            best = cand
    # the straight line itself
    pts, s = geo.segment(start, q, ds)
    v = q - start
    if np.linalg.norm(np.cross(d, v)) < bm.TARGET_TOL and v @ d > 0 and geo.path_ok(pts, s):
        cl = geo.clearance(pts, s)
        if best is None or cl >= best["clearance"] - 0.5:
            best = {"length": float(s[-1]), "clearance": cl,
                    "params": {"straight_mm": float(s[-1])}, "points": pts}
    return best
