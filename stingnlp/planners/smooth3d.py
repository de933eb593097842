"""A κ-continuous 3-D planner: RG-RRT arcs turned into a curvature-rate-bounded curve.

An arc path (:mod:`.rrt3d`) has, in the rotation-minimising frame (T, M1, M2) of
CONVENTIONS — the body frame of a probe that does not twist — a piecewise-constant
curvature vector u(s) = (κ1, κ2): arc i is u_i = κ_i (cos ψ_i, sin ψ_i) over a length
L_i.  This planner replaces u by its moving average over a window w,

    ū(s) = (1/w) ∫ u(σ) dσ  over [s − w/2, s + w/2]   (u extended by its end values),

which is piecewise linear — clothoid-like ramps in the non-twisting frame — with

* |ū| ≤ max |u_i| ≤ κmax (an average of vectors in the κmax disc stays in it), and
* |ū'| = |u(s + w/2) − u(s − w/2)| / w ≤ D / w ≤ κ'max for w = D / κ'max, where D is the
  largest difference between two pieces' curvature vectors,

so both bounds hold by construction.  The curve is the exact integral of the frame
equations T' = κ1 M1 + κ2 M2, M1' = −κ1 T, M2' = −κ2 T from the start pose.  Averaging
moves the end point, so the arc parameters (κ_i ≤ κmax, ψ_i, L_i) are corrected by a
regularised least-squares fit (scipy) that puts the end on the target (and its
direction in the target's cone, or on its fixed direction: the tree only needs to
arrive within :data:`TREE_CONE`) while keeping clearance; the result goes through
the independent validator with no waiver.  The 3-D counterpart of ``globally-smooth``
in 2-D, and the NLP's warm start.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ..geometry3d import cross
from ..result import Status
from ._common import result
from .arcs3d import perpendicular
from .rrt3d import (CHECK_MARGIN, SAMPLE_MARGIN, _options, begin3d, make_path, no_path_message, search_arcs,
                    validate_path)

METHOD = "smooth3d"

#: Integration step (mm) of the frame equations (ū is piecewise linear; the error of
#: stepping it as constant over a step is O(step²·κ')).
STEP = 0.05
#: Coarser step (mm) while fitting (the end point moves by O(step²·κ') ≪ 1 µm).
FIT_STEP = 0.2
#: Fraction of κ'max the averaging window is sized for (slack for the validator's
#: finite differences).
RATE_SAFETY = 0.95
#: Clearance (mm) the fit tries to keep beyond the entry region (a soft residual).
FIT_CLEARANCE = 0.5
#: Weight of the end-point residual (per mm): the target dominates the soft terms.
END_WEIGHT = 100.0
#: Points along the curve where the fit measures clearance.
FIT_POINTS = 96
#: Weight of the arrival-direction residual (mm per rad).
DIRECTION_WEIGHT = 50.0
#: Arrival cone (rad) the tree accepts when the target's is narrower (see tree_target).
TREE_CONE = math.radians(25.0)
#: Weights of the pull towards the arc parameters in the two fitting passes.
FIT_REGULARISATION = (0.05, 1e-5)


def arcs_to_profile(arcs, t0):
    """Body-frame profile of an arc chain: arrays ``kappa`` (1/mm), ``psi`` (rad) and
    ``length`` (mm) per arc, and the start frame (3, 3) with columns T, M1, M2."""
    f0 = np.column_stack([t0, perpendicular(t0), cross(t0, perpendicular(t0))])
    f = f0.copy()
    kap, psi, lens = [], [], []
    for a in arcs:
        n = np.asarray(a.n, float)
        ang = math.atan2(float(n @ f[:, 2]), float(n @ f[:, 1])) if a.kappa > 0 else 0.0
        kap.append(a.kappa)
        psi.append(ang)
        lens.append(a.length)
        if a.kappa > 0:
            b = cross(f[:, 0], n)
            f = _rotate(f, b / np.linalg.norm(b), a.kappa * a.length)
    return np.array(kap), np.array(psi), np.array(lens), f0


def _rotate(vectors, axis, angle):
    """Rodrigues rotation of the columns of ``vectors`` (3, m) about a unit ``axis``."""
    c, s = math.cos(angle), math.sin(angle)
    return (vectors * c + np.cross(axis, vectors.T).T * s + np.outer(axis, axis @ vectors) * (1 - c))


def window(u, kappa_rate_max: float) -> float:
    """Averaging window w (mm) = D / κ'max (with :data:`RATE_SAFETY`), D the largest
    difference between two pieces' curvature vectors ``u`` (n, 2)."""
    diff = np.linalg.norm(u[:, None, :] - u[None, :, :], axis=-1).max() if len(u) > 1 else 0.0
    return max(float(diff) / (RATE_SAFETY * kappa_rate_max), 1e-6)


def averaged(u, lengths, w, s):
    """ū(s) (m, 2): the moving average of the piecewise-constant ``u`` over ``w`` mm."""
    knots = np.concatenate([[0.0], np.cumsum(lengths)])
    total = knots[-1]
    cum = np.vstack([np.zeros(2), np.cumsum(u * lengths[:, None], axis=0)])

    def integral(x):
        inner = np.column_stack([np.interp(np.clip(x, 0, total), knots, cum[:, j]) for j in range(2)])
        return inner + np.minimum(x, 0)[:, None] * u[0] + np.maximum(x - total, 0)[:, None] * u[-1]

    return (integral(s + 0.5 * w) - integral(s - 0.5 * w)) / w


def integrate(p0, f0, ubar_mid, h):
    """Integrate the frame equations with body curvature ``ubar_mid`` (m, 2) constant
    over each step of ``h`` mm: exact arcs per step.

    Returns
    -------
    points : ndarray (m + 1, 3)
    frames : ndarray (m + 1, 3, 3)
        Columns T, M1, M2 at each grid point.
    """
    k = np.linalg.norm(ubar_mid, axis=1)
    safe = np.where(k > 0, k, 1.0)
    nb = np.column_stack([np.zeros(len(k)), ubar_mid / safe[:, None]])     # body normal
    nb[k == 0] = (0.0, 1.0, 0.0)
    x = k * h
    along = h * np.sinc(x / math.pi)
    side = 0.5 * k * h * h * np.sinc(x / (2 * math.pi)) ** 2
    disp = along[:, None] * np.array([1.0, 0.0, 0.0]) + side[:, None] * nb
    c, s = np.cos(x), np.sin(x)
    # body rotation: e_T -> c e_T + s n_b, n_b -> -s e_T + c n_b, binormal fixed
    b = np.cross(np.array([1.0, 0.0, 0.0]), nb)
    e = np.broadcast_to(np.array([1.0, 0.0, 0.0]), nb.shape)
    rot = (np.einsum("mi,mj->mij", e, e) * c[:, None, None] + np.einsum("mi,mj->mij", nb, e) * s[:, None, None]
           - np.einsum("mi,mj->mij", e, nb) * s[:, None, None] + np.einsum("mi,mj->mij", nb, nb) * c[:, None, None]
           + np.einsum("mi,mj->mij", b, b))
    prod = rot.copy()                                     # inclusive prefix products R0 R1 … Rj
    off = 1
    while off < len(prod):
        prod[off:] = prod[:-off] @ prod[off:]
        off *= 2
    frames = np.concatenate([f0[None], f0[None] @ prod], axis=0)
    steps = np.einsum("mij,mj->mi", frames[:-1], disp)
    points = np.vstack([p0, p0 + np.cumsum(steps, axis=0)])
    return points, frames


class Profile:
    """The smoothed curve of a parameter vector ``(κ_i·rmin, ψ_i, L_i/10)``."""

    def __init__(self, start, probe):
        self.p0, self.rmin, self.rate = start.position, probe.rmin, probe.kappa_rate_max

    def unpack(self, x):
        n = len(x) // 3
        kap, psi, lens = x[:n] / self.rmin, x[n:2 * n], 10.0 * x[2 * n:]
        return np.column_stack([kap * np.cos(psi), kap * np.sin(psi)]), lens

    def curve(self, x, f0, n_out=None, step=STEP):
        """``s`` (m+1,), points, frames, ū at the grid points, for parameters ``x``."""
        u, lens = self.unpack(x)
        total = float(lens.sum())
        m = max(8, int(math.ceil(total / step)))
        if n_out is not None:
            m = n_out * max(1, int(math.ceil(m / n_out)))
        h = total / m
        w = window(u, self.rate)
        s = np.linspace(0.0, total, m + 1)
        pts, frames = integrate(self.p0, f0, averaged(u, lens, w, s[:-1] + 0.5 * h), h)
        return s, pts, frames, averaged(u, lens, w, s)

    def dense(self, x, f0, n_out, step):
        """The curve the path is sampled from (its integration grid, every ≤ :data:`STEP`
        mm, or finer when ``step`` asks), as ``(s, points, tangents, curvature)``."""
        return _dense_frames(*self.curve(x, f0, n_out, step=min(STEP, step)))


def _dense_frames(s, pts, frames, ub):
    """``(s, points, tangents, curvature vectors)`` of a :meth:`Profile.curve`."""
    return s, pts, frames[:, :, 0], frames[:, :, 1] * ub[:, :1] + frames[:, :, 2] * ub[:, 1:]


def tree_target(target):
    """The target the arc tree aims at: an arrival direction narrower than
    :data:`TREE_CONE` (a fixed one, say) is widened to it — the fit then turns the
    arrival into the real cone — since single arcs almost never arrive exactly."""
    from ..geometry3d import Target3D

    if target.direction is None or (target.cone or 0.0) >= TREE_CONE:
        return target
    return Target3D(target.x, target.y, target.z, direction=target.direction, cone=TREE_CONE,
                    tolerance=target.tolerance)


def plan_smooth3d(volume, probe, start, target, *, initial=None, rng=None, ds: float = 0.5, options=None):
    """Plan a κ-continuous path: RG-RRT arcs (:func:`~.rrt3d.plan_rgrrt3d`'s tree, grown
    with a radius ``rmin_factor``·rmin), averaged in the non-twisting frame and fitted
    back onto the target (see the module docstring).  Honours κmax and κ'max by
    construction and is validated with no waiver, on its samples and on the curve they
    come from (its integration grid, :meth:`Profile.dense`).

    Parameters
    ----------
    volume, probe, start, target, initial, rng, ds
        As for :func:`~.rrt3d.plan_rgrrt3d`.
    options : dict, optional
        Those of ``plan_rgrrt3d`` (defaults: ``time_limit`` 10 s, ``max_tries`` 6) and
        ``rmin_factor`` (1.25).

    Returns
    -------
    PlanResult
        ``info``: ``arcs`` of the warm start, ``window`` (mm), ``fit`` (residual norm),
        ``tries``, ``iterations``.
    """
    opts = _options(options, {"max_iter": 4000, "time_limit": 10.0, "goal_bias": 0.1, "max_step": 20.0,
                               "shortcut": True, "max_tries": 6, "sample_margin": SAMPLE_MARGIN,
                               "rmin_factor": 1.25})
    sw, ds, start, target, gen, checker, info = begin3d(volume, probe, start, target, rng, ds)
    report = None
    prof = Profile(start, probe)
    for arcs, _ in search_arcs(volume, probe, start, tree_target(target), gen, checker, opts, info, sw,
                               rmin=probe.rmin * float(opts["rmin_factor"])):
        with sw("smooth"):
            kap, psi, lens, f0 = arcs_to_profile(arcs, start.direction)
            x = _fit(prof, volume, probe, target, f0, np.concatenate([kap * probe.rmin, psi, lens / 10.0]), checker)
        info["arcs"] = [(a.kappa, a.length) for a in arcs]
        if x is None:
            continue
        with sw("validate"):
            total = 10.0 * float(x[2 * len(arcs):].sum())
            n_out = max(1, int(math.ceil(total / ds - 1e-9)))
            s, pts, frames, ub = prof.curve(x, f0, n_out)
            q = len(s) // n_out
            s, pts, tan, curv = _dense_frames(s[::q], pts[::q], frames[::q], ub[::q])
            path = make_path(s, pts, tan, curv, METHOD, start, target, probe, volume=volume)
            report = validate_path(path, volume, probe, start, target, ds=ds,
                                   dense=lambda step, x=x, n_out=n_out: prof.dense(x, f0, n_out, step))
        info["window"] = window(prof.unpack(x)[0], probe.kappa_rate_max)
        if report.ok:
            return result(Status.SOLVED, path, report, METHOD, start, target, sw, info,
                          f"{len(arcs)} arc(s) averaged over {info['window']:.1f} mm, {s[-1]:.1f} mm")
    return result(Status.NO_PATH, None, report, METHOD, start, target, sw, info,
                  no_path_message(report, info, "smoothed path"))


def _fit(prof, volume, probe, target, f0, x0, checker):
    """Least-squares correction of the arc parameters; None if it misses the target."""
    n = len(x0) // 3
    lo = np.concatenate([np.zeros(n), np.full(n, -np.inf), np.full(n, 0.01)])
    hi = np.concatenate([np.ones(n), np.full(n, np.inf), np.full(n, np.inf)])
    x0 = np.clip(x0, lo, hi - 1e-12)
    goal = target.position
    entry = float(probe.diameter)

    def residual(x, anchor, lam):
        s, pts, frames, _ = prof.curve(x, f0, step=FIT_STEP)
        r = [END_WEIGHT * (pts[-1] - goal)]
        if target.direction is not None:
            ang = target.arrival_angle(frames[-1][:, 0])
            r.append([DIRECTION_WEIGHT * max(0.0, ang - 0.8 * (target.cone or 0.0))])
        sel = np.linspace(0, len(s) - 1, FIT_POINTS).astype(int)
        c = np.asarray(volume.clearance(pts[sel]))
        r.append(np.where(s[sel] > entry, np.maximum(0.0, FIT_CLEARANCE - c), 0.0) * 10.0)
        r.append(lam * (x - anchor))
        return np.concatenate([np.ravel(v) for v in r])

    def acceptable(x):
        s, pts, frames, _ = prof.curve(x, f0)
        if np.linalg.norm(pts[-1] - goal) > 0.25 * target.tolerance or not target.direction_ok(frames[-1][:, 0]):
            return False
        return bool(checker.free(pts, s).all() and (np.asarray(volume.clearance(pts[s > entry])) >= CHECK_MARGIN).all())

    if acceptable(x0):          # a single arc (or arcs of one curvature vector) needs no correction
        return x0
    x = x0
    for lam in FIT_REGULARISATION:         # stay near the arcs, then land on the target
        sol = least_squares(residual, x, bounds=(lo, hi), args=(x, lam), xtol=1e-9, ftol=1e-9, gtol=1e-9,
                            max_nfev=20 * len(x0))
        x = sol.x
    return x if acceptable(x) else None
