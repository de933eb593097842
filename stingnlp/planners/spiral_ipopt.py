"""The spiral IPOPT programs (thesis 2.3.2–2.3.3, 3.1.2): the cubic with |κ|, |κ'| bounds,
and the Thompson–Kagami quartic with the obstacle cost L_eff (eq. 3.3–3.5), whose
window field and solvers are built once per map in the map's cache
(:meth:`~stingnlp.ConfigurationSpace.cache`)."""

from __future__ import annotations

import functools
import math
import time
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError
from .spiral import (
    BOUND_MARGIN, DEFAULT_DC_MM, N_BOUND, N_COST_PANELS, PLANNER_TOLERANCES, Spiral, SpiralSolution, Tolerances,
    _composite, _cubic_residual_function, _end_residual, _errors, _gauss, _kappa_expr, _rate_expr, _scale_down,
    _scale_up, _theta_expr,
)
from .spiral_solve import _buffered, _initial_z, _par, _prepare, solve_cubic

# ----------------------------------------------------------------------------- NLPs (IPOPT)
#: Dimensionless length L̂ = L / D of the bounded cubic: at least the straight line (1),
#: at most 20 chord lengths (a spiral winding further is no path for the probe).
L_HAT_MIN, L_HAT_MAX = 1.0, 20.0
#: Largest inequality residual (dimensionless) of a solution counted as feasible.
G_FEAS_TOL = 1e-9
#: Stand-in for an infinite bound (κ̂max, κ̂'max) in the quartic's parameter vector.
NO_BOUND = 1e9
#: Smallest upper bound of the quartic's L̂ (its upper bound is otherwise
#: QUARTIC_MAX_STRETCH × the initial L̂).
QUARTIC_L_HAT_CAP_MIN = 1.5
#: IPOPT settings of both programs: quiet, 300 iterations, tight tolerances (the
#: boundary conditions must hold to the validator's 1e-3 mm on maps of 100+ mm).
IPOPT_MAX_ITER = 300
_IPOPT = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": IPOPT_MAX_ITER,
          "ipopt.tol": 1e-12, "ipopt.constr_viol_tol": 1e-10, "ipopt.acceptable_tol": 1e-9}


def _bound_rows(z, par_k0, coeffs, degree, kmax, rmax):
    """κ̂ and κ̂' at N_BOUND points, minus/plus their bounds → g in [-inf, 0]."""
    L = z[degree]
    sig = L * ca.DM(np.linspace(0.0, 1.0, N_BOUND))
    kap = _kappa_expr(par_k0, coeffs, sig)
    rate = _rate_expr(coeffs, sig)
    lim_k = kmax * (1 - BOUND_MARGIN)
    lim_r = rmax * (1 - BOUND_MARGIN)
    return ca.vertcat(kap - lim_k, -kap - lim_k, rate - lim_r, -rate - lim_r)


@functools.lru_cache(maxsize=None)
def _bounded_cubic_solver():
    z = ca.SX.sym("z", 4)
    par = ca.SX.sym("par", 7)   # κ̂0, x̂T, ŷT, θT, κ̂T, κ̂max, κ̂'max
    r = _end_residual(z, par[:5], 3)
    coeffs = [z[0], z[1], z[2]]
    g = ca.vertcat(r[:3], _bound_rows(z, par[0], coeffs, 3, par[5], par[6]))
    nlp = {"x": z, "p": par, "f": r[3] ** 2, "g": g}
    solver = ca.nlpsol("bounded_cubic", "ipopt", nlp, _IPOPT)
    n_ineq = 4 * N_BOUND
    lbg = np.concatenate([np.zeros(3), -np.inf * np.ones(n_ineq)])
    ubg = np.zeros(3 + n_ineq)
    return solver, lbg, ubg


def solve_bounded_cubic(start, target, kappa_max: float, kappa_rate_max: float, *, initial=None,
                        tol: Tolerances = PLANNER_TOLERANCES) -> SpiralSolution:
    """The cubic spiral with |κ| ≤ κmax and |κ'| ≤ κ'max as IPOPT constraints.

    Position and heading are hard; the end curvature κT is the objective (κ(L) − κT)²,
    so where the unbounded solution satisfies the bounds the answer is the same, and
    elsewhere the end curvature gives way.  ``errors["curvature"]`` reports how far
    κ(L) ended from κT; convergence requires the position and heading tolerances and
    IPOPT's success, not the curvature tolerance.
    """
    t0 = time.perf_counter()
    start, target, tl, D = _prepare(start, target)
    S = D
    par = np.concatenate([_par(start, tl, S), [kappa_max * S, kappa_rate_max * S * S]])
    if initial is None:
        sol = solve_cubic(start, target)
        initial = sol.spiral if sol.spiral is not None else None
    z0 = _initial_z(initial, start, tl, S)
    solver, lbg, ubg = _bounded_cubic_solver()
    res = solver(x0=z0, p=par, lbg=lbg, ubg=ubg, lbx=[-np.inf] * 3 + [L_HAT_MIN],
                 ubx=[np.inf] * 3 + [L_HAT_MAX])
    stats = solver.stats()
    z = np.asarray(res["x"]).ravel()
    r = _buffered(_cubic_residual_function())(z, par[:5])[0]
    err = _errors(r, S, tl[2])
    pos_tol = Tolerances(tol.cross_track, tol.in_line, tol.heading, math.inf)
    g = np.asarray(res["g"]).ravel()[3:]
    ok = bool(stats["success"]) and pos_tol.met(err) and bool(np.all(g <= G_FEAS_TOL))
    spiral = Spiral(tuple(start[:3]), start[3], tuple(map(float, _scale_up(z, S)[:3])), float(z[3] * S))
    return SpiralSolution(spiral, ok, int(stats["iter_count"]), err, "ipopt", time.perf_counter() - t0,
                          str(stats["return_status"]))


# ----------------------------------------------------------------------------- obstacle cost
def window_field(cspace, dc: float, sigma: float | None = None) -> np.ndarray:
    """O(x, y) of eq. 3.4 on the padded grid of ``cspace``'s interpolants.

    The configuration-space obstacle image I (1 obstacle, 0 free; outside the map is
    obstacle) correlated with a Gaussian G of standard deviation ``sigma`` (default
    Dc/2) truncated to the (2Dc+1)×(2Dc+1) window and normalised to sum 1, so O is the
    Gaussian-weighted obstacle fraction of the window around a point, 0..1.

    Returns
    -------
    ndarray of shape (M + 2·PAD, N + 2·PAD)
    """
    return cspace.window_field(dc, sigma)


def obstacle_cost_integrand(O, dc: float, lam: float = 1.0, o_max: float = 0.95):
    """λ/D − λ/Dc with D = Dc − Dc·O (eq. 3.3, 3.5) = (λ/Dc)·O/(1 − O), O clipped to
    [0, o_max] so that deep inside an obstacle the cost stays finite."""
    Oc: Any
    if isinstance(O, (ca.SX, ca.MX)):
        Oc = ca.fmin(ca.fmax(O, 0), o_max)
    else:
        Oc = np.clip(O, 0.0, o_max)
    return lam / dc * Oc / (1 - Oc)


def l_eff(cspace, x, y, s, *, dc: float = DEFAULT_DC_MM, lam: float = 1.0, sigma: float | None = None,
          skip: tuple = (0.0, 0.0)) -> float:
    """L_eff (eq. 3.5) of a sampled curve, in mm: ∫ (λ/D(s) − λ/Dc) ds by the trapezoid rule.

    Parameters
    ----------
    x, y, s : array_like of shape (n,)
        Positions (mm) at arc lengths s.
    skip : (float, float)
        Arc lengths (mm) at the start and the end left out of the integral: the entry
        through the skull and an approach to a target next to an obstacle cannot keep
        Dc away from it.
    """
    from scipy import ndimage

    from ..cspace import PAD

    O_grid = _window_cached(cspace, float(dc), sigma)
    row, col = cspace.world_to_pixel(np.asarray(x, float), np.asarray(y, float))
    O = ndimage.map_coordinates(O_grid, [row + PAD, col + PAD], order=1, mode="nearest")
    s = np.asarray(s, float)
    g = obstacle_cost_integrand(O, dc, lam) * ((s >= skip[0]) & (s <= s[-1] - skip[1]))
    return float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(s)))


def _window_cached(cspace, dc, sigma):
    """O on the padded pixel grid (eq. 3.4), built once per map and (Dc, σ)."""
    return cspace.cache(("leff_window", dc, sigma), lambda: window_field(cspace, dc, sigma))


def _window_interpolant(cspace, dc, sigma):
    """The B-spline of :func:`_window_cached`, built once per map and (Dc, σ)."""
    return cspace.cache(("leff_window_bspline", dc, sigma),
                        lambda: cspace.pixel_field_function("leff_window", _window_cached(cspace, dc, sigma)))


def _quartic_solver(cspace, dc, lam, sigma, field_kind, bounded):
    """The quartic's IPOPT solver, built once per map and setting."""
    return cspace.cache(("quartic_solver", dc, lam, sigma, field_kind, bounded),
                        lambda: _build_quartic_solver(cspace, dc, lam, sigma, field_kind, bounded))


def _build_quartic_solver(cspace, dc, lam, sigma, field_kind, bounded):
    # MX: the map's B-spline interpolants are MX-only functions
    z = ca.MX.sym("z", 5)
    # κ̂0, x̂T, ŷT, θT, κ̂T, κ̂max, κ̂'max, x0, y0, θ0, S, skip0, skip1
    par = ca.MX.sym("par", 13)
    coeffs = [z[k] for k in range(4)]
    L = z[4]
    r = _end_residual(z, par[:5], 4)
    # positions at panel ends by composite 3-point Gauss–Legendre
    t, w = _gauss(3)
    P = N_COST_PANELS
    ends = np.linspace(0.0, 1.0, P + 1)
    sig = L * ca.DM((ends[:-1, None] + t[None, :] / P).ravel())
    th = _theta_expr(par[0], coeffs, sig)
    wq = ca.DM(np.kron(np.eye(P), w[None, :]) / P)          # (P, 3P): per-panel weights
    dx = L * ca.mtimes(wq, ca.cos(th))
    dy = L * ca.mtimes(wq, ca.sin(th))
    xh = ca.vertcat(0, ca.cumsum(dx))
    yh = ca.vertcat(0, ca.cumsum(dy))
    x0, y0, t0, S = par[7], par[8], par[9], par[10]
    X = x0 + S * (ca.cos(t0) * xh - ca.sin(t0) * yh)
    Y = y0 + S * (ca.sin(t0) * xh + ca.cos(t0) * yh)
    if field_kind == "window":
        f_O = _window_interpolant(cspace, dc, sigma)
        O = f_O.map(P + 1)(ca.horzcat(X, Y).T).T
        g_int = obstacle_cost_integrand(O, dc, lam)
    else:   # Thompson's D = min(distance, Dc) on the signed clearance field (eq. 2.17–2.18)
        f_c = cspace.clearance_function
        C = f_c.map(P + 1)(ca.horzcat(X, Y).T).T
        Dd = ca.fmin(ca.fmax(C, 0.05 * dc), dc)
        g_int = lam / Dd - lam / dc
    s_k = S * L * ca.DM(ends)
    width = 0.5
    mask = 0.25 * (1 + ca.tanh((s_k - par[11]) / width)) * (1 + ca.tanh((S * L - par[12] - s_k) / width))
    gm = g_int * mask
    cost = S * L / P * (ca.sum1(gm) - 0.5 * (gm[0] + gm[P]))
    g = r
    if bounded:
        g = ca.vertcat(g, _bound_rows(z, par[0], coeffs, 4, par[5], par[6]))
    # a small ∫κ̂'² dσ keeps the family of zero-cost quartics from drifting into loops
    tr, wr = _composite(8, 4)
    reg = L * ca.dot(ca.DM(wr), _rate_expr(coeffs, L * ca.DM(tr)) ** 2)
    nlp = {"x": z, "p": par, "f": cost / S + QUARTIC_REGULARISER * reg, "g": g}
    solver = ca.nlpsol("quartic_spiral", "ipopt", nlp, _IPOPT)
    n_ineq = g.numel() - 4
    lbg = np.concatenate([np.zeros(4), -np.inf * np.ones(n_ineq)])
    ubg = np.zeros(4 + n_ineq)
    cost_f = ca.Function("quartic_cost", [z, par], [cost])
    return solver, lbg, ubg, cost_f


#: Weight of the dimensionless ∫(dκ̂/dσ)² dσ regulariser of the quartic NLP.
QUARTIC_REGULARISER = 1e-4
#: The quartic's length may grow to this multiple of the initial cubic's.
QUARTIC_MAX_STRETCH = 2.0

#: The thesis' additional termination check for the quartic: L_eff below this (mm).
COST_TOL = 0.005


def solve_quartic(cspace, start, target, *, initial=None, dc: float = DEFAULT_DC_MM, lam: float = 1.0,
                  sigma: float | None = None, field: str = "window", skip: tuple = (0.0, 0.0),
                  bounded: bool = False, kappa_max: float = np.inf, kappa_rate_max: float = np.inf,
                  tol: Tolerances = PLANNER_TOLERANCES) -> SpiralSolution:
    """The Thompson–Kagami quartic: reach the target posture with obstacle cost L_eff → 0.

    Solved as IPOPT: minimise L_eff(a, b, c, d, L) (eq. 3.5, world mm) subject to the
    four boundary conditions (and, with ``bounded``, |κ| ≤ κmax, |κ'| ≤ κ'max).  The
    fifth "state" L of the thesis is thus driven to its minimum instead of being a
    fifth Newton equation, whose Jacobian row vanishes at every zero of the non-negative
    cost.  ``converged`` means IPOPT succeeded and the boundary tolerances hold;
    ``info["clear"]`` that L_eff ≤ :data:`COST_TOL` (the thesis' extra check).

    Parameters
    ----------
    cspace : ConfigurationSpace
    start, target : (x, y, θ[, κ])
    initial : Spiral (cubic or quartic) or (a, b, c, L) or (a, b, c, d, L), optional
        Default: the cubic solution (thesis), with d = 0.
    dc, lam, sigma : float
        Clearance distance Dc (mm, the window half-size), repulsion λ, Gaussian σ
        (default Dc/2).
    field : {"window", "clearance"}
        The thesis' Gaussian window (eq. 3.3–3.4) or Thompson's D = min(distance, Dc)
        on the configuration space's signed clearance B-spline.
    skip : (float, float)
        Arc length (mm) at the start and before the end left out of L_eff.
    """
    t0 = time.perf_counter()
    start, target, tl, D = _prepare(start, target)
    if field not in ("window", "clearance"):
        raise InputError(f"field: expected 'window' or 'clearance', got {field!r}")
    if not dc > 0:
        raise InputError(f"dc: expected a clearance distance > 0 mm, got {dc!r}")
    S = D
    if initial is None:
        cub = solve_cubic(start, target)
        if cub.spiral is None:
            return SpiralSolution(None, False, cub.iterations, cub.errors, "ipopt", time.perf_counter() - t0,
                                  "the initialising cubic failed: " + cub.message)
        initial = cub.spiral
    if isinstance(initial, Spiral):
        p = np.array(list(initial.coeffs) + [0.0] * (4 - initial.degree) + [initial.length])
    else:
        p = np.asarray(initial, float)
        if p.shape == (4,):
            p = np.array([p[0], p[1], p[2], 0.0, p[3]])
    if p.shape != (5,) or not p[-1] > 0:
        raise InputError(f"initial: expected a Spiral or 4/5 parameters with L > 0, got {initial!r}")
    z0 = _scale_down(p, S)
    km = kappa_max * S if math.isfinite(kappa_max) else NO_BOUND
    kr = kappa_rate_max * S * S if math.isfinite(kappa_rate_max) else NO_BOUND
    par = np.concatenate([_par(start, tl, S), [km, kr, start[0], start[1], start[2], S, skip[0], skip[1]]])
    solver, lbg, ubg, cost_f = _quartic_solver(cspace, float(dc), float(lam), sigma, field, bool(bounded))
    res = solver(x0=z0, p=par, lbg=lbg, ubg=ubg, lbx=[-np.inf] * 4 + [L_HAT_MIN],
                 ubx=[np.inf] * 4 + [max(QUARTIC_MAX_STRETCH * z0[4], QUARTIC_L_HAT_CAP_MIN)])
    stats = solver.stats()
    z = np.asarray(res["x"]).ravel()
    g = np.asarray(res["g"]).ravel()
    err = _errors(g[:4], S, tl[2])
    cost = float(cost_f(z, par))
    cost0 = float(cost_f(z0, par))
    err["cost"] = cost
    ok = bool(stats["success"]) and tol.met(err) and bool(np.all(g[4:] <= G_FEAS_TOL))
    spiral = Spiral(tuple(start[:3]), start[3], tuple(map(float, _scale_up(z, S)[:4])), float(z[4] * S))
    return SpiralSolution(spiral, ok, int(stats["iter_count"]), err, "ipopt", time.perf_counter() - t0,
                          str(stats["return_status"]), {"clear": cost <= COST_TOL, "cost_initial": cost0})
