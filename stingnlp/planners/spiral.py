"""Curvature-polynomial spirals between two postures (thesis 2.3.2–2.3.3, 3.1).

A posture is ``(x, y, θ, κ)`` (mm, rad, 1/mm).  A spiral of degree n from a start
posture has

    κ(s) = κ0 + a s + b s² + c s³ (+ d s⁴),   θ(s) = θ0 + ∫₀ˢ κ,   (exact polynomials)
    x(s) = x0 + ∫₀ˢ cos θ,   y(s) = y0 + ∫₀ˢ sin θ                   (quadrature)

and the boundary-value problem finds the coefficients and the length L so that the end
posture is the target's (eq. 2.4, 2.14).

Frames and scaling
------------------
Every solve works in the start's local frame (eq. 2.5), divided by a length S: the
straight-line distance D to the target for the AD Newton solver (so every query is the
same dimensionless problem and the CasADi functions are built once, parametric in the
local target posture), or the map's largest dimension for the thesis' update (3.1.1,
"normalisation of posture coordinates").  Coefficients scale back exactly
(a = â/S², b = b̂/S³, c = ĉ/S⁴, d = d̂/S⁵, L = L̂·S); the thesis' least-squares fit
(eq. 3.2) recovers the same numbers, so we skip it.

Solvers
-------
* :func:`solve_cubic` with ``method="newton"`` — Newton's method on the four boundary
  residuals with the exact Jacobian from CasADi's algorithmic differentiation (one call
  of a cached :class:`casadi.Function` per iteration), a backtracking line search on the
  scaled residual and a fraction-to-boundary guard that keeps L > 0.
* ``method="thesis"`` — the thesis' update (eq. 2.10–2.13): forward-difference Jacobian
  with step h in normalised coordinates, gain µ (p ← p − µ J⁻¹ Δx), same guard on L.
* :func:`solve_bounded_cubic` — IPOPT with |κ| ≤ κmax and |κ'| ≤ κ'max as constraints
  (sampled at :data:`N_BOUND` points); the end curvature κT becomes a soft goal, since
  with it fixed the cubic has no freedom left to satisfy the bounds.
* :func:`solve_quartic` — the Thompson–Kagami quartic with the obstacle cost L_eff
  (eq. 3.3–3.5) as IPOPT: minimise L_eff subject to the four boundary conditions,
  starting from the cubic solution with d = 0.

The heading residual is wrapped (atan2(sin e, cos e)), so a spiral ending at θT + 2π
also counts; the initial guess keeps |θT − θ0| ≤ π.
"""

from __future__ import annotations

import functools
import math
import time
import weakref
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import InputError
from ..geometry import wrap_angle

#: Composite Gauss–Legendre rule for the end posture: panels × nodes per panel.
#: θ is a polynomial, cos θ entire; 8 × 4 nodes integrate a spiral turning by 2π to
#: ~1e-12 of its length (checked in the tests against circular arcs).
N_PANELS, N_NODES = 8, 4
#: Panels (3 nodes each) for positions along the path in the obstacle cost.
N_COST_PANELS = 40
#: Default half width Dc (mm) of the obstacle-cost window (eq. 3.4).
DEFAULT_DC_MM = 5.0
#: Points at which the bounded NLPs constrain κ and κ'.
N_BOUND = 61
#: The bounded NLPs aim this far inside the bounds (relative), so that the
#: curvature between the constraint points and the validator's chord estimate stay
#: within the bound.
BOUND_MARGIN = 2e-3


@dataclass(frozen=True)
class Tolerances:
    """Termination tolerances of a spiral solve (thesis Table 2.1).

    Position errors are measured in the target's frame: ``in_line`` along the target
    heading, ``cross_track`` across it.
    """

    #: mm, across the target heading
    cross_track: float
    #: mm, along the target heading
    in_line: float
    #: rad, wrapped
    heading: float
    #: 1/mm
    curvature: float

    def met(self, err: dict) -> bool:
        return (abs(err["cross_track"]) <= self.cross_track and abs(err["in_line"]) <= self.in_line
                and abs(err["heading"]) <= self.heading and abs(err["curvature"]) <= self.curvature)


#: Table 2.1 converted to mm: 0.001 m, 0.001 m, 0.1 rad, 0.005 1/m.
THESIS_TOLERANCES = Tolerances(cross_track=1.0, in_line=1.0, heading=0.1, curvature=5e-6)
#: What the planners use: Table 2.1's curvature tolerance, but positions and heading
#: tight enough for the validator (target within 0.5 mm, heading within 1e-3 rad);
#: Newton needs one or two more iterations for them.
PLANNER_TOLERANCES = Tolerances(cross_track=1e-6, in_line=1e-6, heading=1e-8, curvature=5e-6)


# ----------------------------------------------------------------------------- the curve
@dataclass(frozen=True)
class Spiral:
    """A curvature-polynomial curve from a start pose (world frame, mm, rad).

    Attributes
    ----------
    start : tuple (x0, y0, θ0)
    kappa0 : float
        κ(0), 1/mm.
    coeffs : tuple of floats
        (a, b, c) for the cubic, (a, b, c, d) for the quartic, in 1/mm², 1/mm³, ...
    length : float
        L in mm.
    """

    start: tuple
    kappa0: float
    coeffs: tuple
    length: float

    @property
    def degree(self) -> int:
        return len(self.coeffs)

    def kappa(self, s):
        s = np.asarray(s, float)
        return self.kappa0 + sum(c * s ** (k + 1) for k, c in enumerate(self.coeffs))

    def kappa_rate(self, s):
        s = np.asarray(s, float)
        return sum((k + 1) * c * s ** k for k, c in enumerate(self.coeffs))

    def theta(self, s):
        s = np.asarray(s, float)
        return self.start[2] + self.kappa0 * s + sum(c * s ** (k + 2) / (k + 2) for k, c in enumerate(self.coeffs))

    def sample(self, s) -> np.ndarray:
        """Rows ``(s, x, y, θ, κ)`` at increasing arc lengths ``s`` (from 0).

        Positions integrate cos θ, sin θ over each gap with 6-point Gauss–Legendre,
        accurate to ~1e-12 mm for gaps ≤ 1 mm.
        """
        s_out = np.asarray(s, float)
        s = np.concatenate([[0.0], s_out]) if s_out[0] != 0.0 else s_out
        gl_t, gl_w = _gauss(6)
        a, b = s[:-1], s[1:]
        h = (b - a)[:, None]
        nodes = a[:, None] + h * gl_t[None, :]
        th = self.theta(nodes)
        dx = np.sum(np.cos(th) * gl_w, axis=1) * h[:, 0]
        dy = np.sum(np.sin(th) * gl_w, axis=1) * h[:, 0]
        x = self.start[0] + np.concatenate([[0.0], np.cumsum(dx)])
        y = self.start[1] + np.concatenate([[0.0], np.cumsum(dy)])
        if s is not s_out:
            x, y = x[1:], y[1:]
        return np.column_stack([s_out, x, y, self.theta(s_out), self.kappa(s_out)])

    def samples(self, step: float = 0.1):
        """``(s, x, y, θ, κ)`` arrays at spacing ≤ ``step`` (for :func:`Path.from_samples`)."""
        n = max(2, int(math.ceil(self.length / step)) + 1)
        r = self.sample(np.linspace(0.0, self.length, n))
        return r[:, 0], r[:, 1], r[:, 2], r[:, 3], r[:, 4]

    def end(self) -> np.ndarray:
        """End posture ``(x, y, θ, κ)``."""
        r = self.sample(np.linspace(0.0, self.length, max(2, int(math.ceil(self.length)) + 1)))[-1]
        return r[1:]

    def extremes(self, n: int = 401) -> tuple[float, float]:
        """max |κ| and max |κ'| over [0, L] (dense sampling of the polynomials)."""
        s = np.linspace(0.0, self.length, n)
        return float(np.max(np.abs(self.kappa(s)))), float(np.max(np.abs(self.kappa_rate(s))))

    def to_dict(self) -> dict:
        return {"start": list(self.start), "kappa0": self.kappa0, "coeffs": list(self.coeffs), "length": self.length}


@dataclass(frozen=True)
class SpiralSolution:
    """Outcome of a spiral solve.

    ``spiral`` is the last iterate (also when ``converged`` is false, for inspection;
    ``None`` only if no iterate had L > 0).  ``errors`` holds the final ``cross_track``,
    ``in_line`` (mm), ``heading`` (rad) and ``curvature`` (1/mm) errors (and ``cost``
    for the quartic).
    """

    spiral: Spiral | None
    converged: bool
    iterations: int
    errors: dict
    method: str
    time: float
    message: str = ""
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- helpers
def _gauss(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def _composite(panels, nodes):
    t, w = _gauss(nodes)
    t = (np.arange(panels)[:, None] + t[None, :]).ravel() / panels
    w = np.tile(w, panels) / panels
    return t, w


def as_posture(p, name="posture") -> tuple:
    """``(x, y, θ)`` or ``(x, y, θ, κ)`` → 4 floats (κ = 0 if missing)."""
    try:
        vals = [float(v) for v in p]
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected (x, y, theta[, kappa]), got {p!r}") from None
    if len(vals) == 3:
        vals.append(0.0)
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{name}: expected 3 or 4 finite numbers (x, y, theta[, kappa]), got {p!r}")
    return tuple(vals)


def local_target(start, target) -> tuple:
    """The target posture in the start's frame (eq. 2.5): ``(x, y, θ, κ)``, θ wrapped."""
    x0, y0, t0, _ = start
    xt, yt, tt, kt = target
    c, s = math.cos(t0), math.sin(t0)
    dx, dy = xt - x0, yt - y0
    return (c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(tt - t0)), kt)


def initial_guess(kappa0: float, target_local, unit: float = 1.0) -> np.ndarray:
    """The thesis' initialisation (eq. 2.6) of p = (a, b, c, L).

    ``d = |(xT, yT)|``, ``Δθ = |θT − θ0|``, ``L = d (Δθ²/5 + 1) + 2Δθ/5 · unit``, c = 0, and
    a, b from the θ and κ end conditions of the c = 0 spiral.  The additive term is a
    length (metres in Nagy and Kelly); ``unit`` is the length it is measured in — the
    solvers evaluate the formula in their normalised coordinates, i.e. unit = S.
    """
    xt, yt, tt, kt = target_local
    d = math.hypot(xt, yt)
    dth = abs(tt)
    L = d * (dth * dth / 5.0 + 1.0) + 2.0 * dth / 5.0 * unit
    a = 6.0 * tt / L ** 2 - 4.0 * kappa0 / L - 2.0 * kt / L
    b = 3.0 * (kappa0 + kt) / L ** 2 - 6.0 * tt / L ** 3
    return np.array([a, b, 0.0, L])


def _scale_down(p, S):
    """World-unit parameters (a, b, c[, d], L) → normalised by S."""
    n = len(p) - 1
    return np.array([p[k] * S ** (k + 2) for k in range(n)] + [p[-1] / S])


def _scale_up(z, S):
    n = len(z) - 1
    return np.array([z[k] / S ** (k + 2) for k in range(n)] + [z[-1] * S])


def _errors(r, S, theta_t):
    """Scaled residual (x̂, ŷ, θ, κ̂) → Table 2.1 errors in world units."""
    ex, ey = r[0] * S, r[1] * S
    c, s = math.cos(theta_t), math.sin(theta_t)
    return {"in_line": c * ex + s * ey, "cross_track": -s * ex + c * ey, "heading": float(r[2]),
            "curvature": float(r[3]) / S}


# ----------------------------------------------------------------------------- CasADi model
def _theta_expr(k0, coeffs, sig):
    th = k0 * sig
    for k, c in enumerate(coeffs):
        th = th + c * sig ** (k + 2) / (k + 2)
    return th


def _kappa_expr(k0, coeffs, sig):
    kap = k0
    for k, c in enumerate(coeffs):
        kap = kap + c * sig ** (k + 1)
    return kap


def _rate_expr(coeffs, sig):
    r = 0
    for k, c in enumerate(coeffs):
        r = r + (k + 1) * c * sig ** k
    return r


def _end_residual(z, par, degree):
    """Scaled residual of the end posture.  ``par = (κ̂0, x̂T, ŷT, θT, κ̂T)``."""
    coeffs = [z[k] for k in range(degree)]
    L = z[degree]
    t, w = _composite(N_PANELS, N_NODES)
    th = _theta_expr(par[0], coeffs, L * ca.DM(t))
    xe = L * ca.dot(ca.DM(w), ca.cos(th))
    ye = L * ca.dot(ca.DM(w), ca.sin(th))
    te = _theta_expr(par[0], coeffs, L)
    ke = _kappa_expr(par[0], coeffs, L)
    eth = te - par[3]
    return ca.vertcat(xe - par[1], ye - par[2], ca.atan2(ca.sin(eth), ca.cos(eth)), ke - par[4])


def build_cubic_function() -> ca.Function:
    """``F(z, par) -> (r, J)``: scaled residual of the cubic and its exact Jacobian.

    z = (â, b̂, ĉ, L̂); par = (κ̂0, x̂T, ŷT, θT, κ̂T) in the start's frame divided by S.
    Not cached: :func:`cubic_function` is the cached one (this is for measuring).
    """
    z = ca.SX.sym("z", 4)
    par = ca.SX.sym("par", 5)
    r = _end_residual(z, par, 3)
    return ca.Function("cubic_spiral", [z, par], [r, ca.densify(ca.jacobian(r, z))], ["z", "par"], ["r", "J"])


@functools.lru_cache(maxsize=None)
def cubic_function() -> ca.Function:
    """The module's one cached :func:`build_cubic_function`."""
    return build_cubic_function()


@functools.lru_cache(maxsize=None)
def _cubic_residual_function() -> ca.Function:
    z = ca.SX.sym("z", 4)
    par = ca.SX.sym("par", 5)
    return ca.Function("cubic_spiral_r", [z, par], [_end_residual(z, par, 3)])


# ----------------------------------------------------------------------------- cubic solve
def _prepare(start, target):
    start = as_posture(start, "start")
    target = as_posture(target, "target")
    tl = local_target(start, target)
    D = math.hypot(tl[0], tl[1])
    if not D > 1e-9:
        raise InputError(f"target: expected a position distinct from the start, got distance {D:g} mm")
    return start, target, tl, D


def _par(start, tl, S):
    return np.array([start[3] * S, tl[0] / S, tl[1] / S, tl[2], tl[3] * S])


def _initial_z(initial, start, tl, S):
    if initial is None:
        return initial_guess(start[3] * S, (tl[0] / S, tl[1] / S, tl[2], tl[3] * S), 1.0)
    p = np.asarray(initial.coeffs + (initial.length,) if isinstance(initial, Spiral) else initial, float)
    if p.shape != (4,) or not np.all(np.isfinite(p)) or p[-1] <= 0:
        raise InputError(f"initial: expected a Spiral or (a, b, c, L) with L > 0, got {initial!r}")
    return _scale_down(p, S)


def solve_cubic(start, target, *, method: str = "newton", initial=None, tol: Tolerances = PLANNER_TOLERANCES,
                max_iter: int | None = None, mu: float = 0.2, h: float = 0.01, scale: float | None = None,
                function: ca.Function | None = None) -> SpiralSolution:
    """Solve the cubic spiral between two postures (Nagy–Kelly, thesis 2.3.2).

    Parameters
    ----------
    start, target : (x, y, θ[, κ])
        Postures in the world frame (mm, rad, 1/mm; κ = 0 if omitted).
    method : {"newton", "thesis"}
        Exact AD Jacobian with line search, or the thesis' finite differences with gain µ.
    initial : Spiral or (a, b, c, L), optional
        Starting parameters (world units); default the thesis' eq. 2.6.
    tol : Tolerances
        Termination (default :data:`PLANNER_TOLERANCES`; :data:`THESIS_TOLERANCES` is
        Table 2.1).
    max_iter : int, optional
        Default 40 for Newton, 400 for the thesis' update.
    mu, h : float
        Thesis' gain (0.1–0.3) and difference step in normalised coordinates (0.01).
    scale : float, optional
        Normalisation length S in mm; default the start–target distance D.  The thesis
        normalises by the map's largest dimension (3.1.1).
    function : casadi.Function, optional
        For ``"newton"`` a residual/Jacobian function as made by
        :func:`build_cubic_function`, for ``"thesis"`` any function whose first output
        is the residual (default the cached ones); for measuring the cost of rebuilding.

    Returns
    -------
    SpiralSolution
    """
    t0 = time.perf_counter()
    start, target, tl, D = _prepare(start, target)
    if method not in ("newton", "thesis"):
        raise InputError(f"method: expected 'newton' or 'thesis', got {method!r}")
    S = float(scale) if scale is not None else D
    if not S > 0:
        raise InputError(f"scale: expected a length > 0 mm, got {scale!r}")
    par = _par(start, tl, S)
    z = _initial_z(initial, start, tl, S)
    if method == "newton":
        f = _buffered(cubic_function()) if function is None else _Buffered(function)
        z, it, r, ok, msg = _newton(f, z, par, S, tl[2], tol, max_iter or 40)
    else:
        f = _buffered(_cubic_residual_function()) if function is None else _Buffered(function)
        z, it, r, ok, msg = _thesis_update(f, z, par, S, tl[2], tol, max_iter or 400, mu, h)
    spiral = Spiral(tuple(start[:3]), start[3], tuple(map(float, _scale_up(z, S)[:3])), float(z[3] * S)) if z[3] > 0 else None
    return SpiralSolution(spiral, ok, it, _errors(r, S, tl[2]), method, time.perf_counter() - t0, msg)


def _guard(z, step, iL):
    """Largest α ≤ 1 keeping L ≥ L/2 (fraction to the boundary L > 0)."""
    if step[iL] < 0 and z[iL] + step[iL] < 0.5 * z[iL]:
        return 0.5 * z[iL] / -step[iL]
    return 1.0


class _Buffered:
    """A :class:`casadi.Function` evaluated through its C buffers (≈ 8 µs a call
    instead of ≈ 50 µs through the Python call path)."""

    def __init__(self, F: ca.Function):
        self.F = F
        self.args = [np.zeros(F.nnz_in(i)) for i in range(F.n_in())]
        self.outs = [np.zeros(F.nnz_out(i)) for i in range(F.n_out())]
        self.buf, self.eval = F.buffer()
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self.outs):
            self.buf.set_res(i, memoryview(o))

    def __call__(self, *args):
        for a, v in zip(self.args, args):
            a[:] = v
        self.eval()
        return [o.copy() for o in self.outs]


@functools.lru_cache(maxsize=None)
def _buffered(F):
    """The one :class:`_Buffered` of a cached module function."""
    return _Buffered(F)


def _newton(F, z, par, S, theta_t, tol, max_iter, alpha0=0.25, eta=0.25):
    """Damped Newton with Deuflhard's natural monotonicity test.

    A step α·Δ (Δ = −J⁻¹r) is accepted when the simplified correction
    Δ̄ = −J⁻¹ r(z + αΔ) satisfies ‖Δ̄‖ ≤ (1 − η α)‖Δ‖; otherwise α is halved.  After an
    accepted step α grows fourfold (to 1).  The test is affine invariant, so it does not
    depend on how the residuals are weighted; a merit-function line search on ‖r‖²
    stalled on about 5 % of the envelope grid.  α starts at ``alpha0`` (the thesis damps
    every step by µ = 0.2).
    """
    f = F
    r, J = f(z, par)
    J = J.reshape(4, 4, order="F")
    alpha = alpha0
    for it in range(max_iter + 1):
        if tol.met(_errors(r, S, theta_t)):
            return z, it, r, True, "converged"
        if it == max_iter:
            break
        try:
            step = -np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            return z, it, r, False, "singular Jacobian"
        if not np.all(np.isfinite(step)):
            return z, it, r, False, "singular Jacobian"
        nd = np.linalg.norm(step)
        while True:
            a = min(alpha, _guard(z, step, 3))
            zn = z + a * step
            rn, Jn = f(zn, par)
            if np.all(np.isfinite(rn)):
                nbar = np.linalg.norm(np.linalg.solve(J, rn))
                if nbar <= (1.0 - eta * a) * nd or nbar < 1e-15:
                    break
            alpha *= 0.5
            if alpha < 1e-8:
                return z, it, r, False, "damping failed (no acceptable step)"
        z, r, J = zn, rn, Jn.reshape(4, 4, order="F")
        alpha = min(1.0, 4.0 * a)
    return z, max_iter, r, False, f"no convergence in {max_iter} iterations"


def _thesis_update(F, z, par, S, theta_t, tol, max_iter, mu, h):
    fb = F

    def f(zz):
        return fb(zz, par)[0]

    r = f(z)
    for it in range(max_iter + 1):
        if tol.met(_errors(r, S, theta_t)):
            return z, it, r, True, "converged"
        if it == max_iter:
            break
        J = np.empty((4, 4))
        for j in range(4):   # eq. 2.11, forward differences of step h
            zj = z.copy()
            zj[j] += h
            J[:, j] = (f(zj) - r) / h
        try:
            dp = -np.linalg.solve(J, r)   # eq. 2.10 with Δx = x(p) − xT (sign folded in)
        except np.linalg.LinAlgError:
            return z, it, r, False, "singular Jacobian"
        if not np.all(np.isfinite(dp)):
            return z, it, r, False, "singular Jacobian"
        step = mu * dp                     # eq. 2.13
        z = z + _guard(z, step, 3) * step
        r = f(z)
        if not np.all(np.isfinite(r)):
            return z, it + 1, r, False, "diverged"
    return z, max_iter, r, False, f"no convergence in {max_iter} iterations"


# ----------------------------------------------------------------------------- NLPs (IPOPT)
_IPOPT = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 300,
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
    res = solver(x0=z0, p=par, lbg=lbg, ubg=ubg, lbx=[-np.inf] * 3 + [1.0], ubx=[np.inf] * 3 + [20.0])
    stats = solver.stats()
    z = np.asarray(res["x"]).ravel()
    r = _buffered(_cubic_residual_function())(z, par[:5])[0]
    err = _errors(r, S, tl[2])
    pos_tol = Tolerances(tol.cross_track, tol.in_line, tol.heading, math.inf)
    g = np.asarray(res["g"]).ravel()[3:]
    ok = bool(stats["success"]) and pos_tol.met(err) and bool(np.all(g <= 1e-9))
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


_WINDOWS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _window_cached(cspace, dc, sigma):
    d = _WINDOWS.setdefault(cspace, {})
    key = ("grid", dc, sigma)
    if key not in d:
        d[key] = window_field(cspace, dc, sigma)
    return d[key]


def _window_interpolant(cspace, dc, sigma):
    d = _WINDOWS.setdefault(cspace, {})
    key = ("bspline", dc, sigma)
    if key not in d:
        d[key] = cspace.pixel_field_function("leff_window", _window_cached(cspace, dc, sigma))
    return d[key]


def _quartic_solver(cspace, dc, lam, sigma, field_kind, bounded):
    d = _WINDOWS.setdefault(cspace, {})
    key = ("quartic", dc, lam, sigma, field_kind, bounded)
    if key in d:
        return d[key]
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
    d[key] = (solver, lbg, ubg, cost_f)
    return d[key]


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
    km = kappa_max * S if math.isfinite(kappa_max) else 1e9
    kr = kappa_rate_max * S * S if math.isfinite(kappa_rate_max) else 1e9
    par = np.concatenate([_par(start, tl, S), [km, kr, start[0], start[1], start[2], S, skip[0], skip[1]]])
    solver, lbg, ubg, cost_f = _quartic_solver(cspace, float(dc), float(lam), sigma, field, bool(bounded))
    res = solver(x0=z0, p=par, lbg=lbg, ubg=ubg, lbx=[-np.inf] * 4 + [1.0],
                 ubx=[np.inf] * 4 + [max(QUARTIC_MAX_STRETCH * z0[4], 1.5)])
    stats = solver.stats()
    z = np.asarray(res["x"]).ravel()
    g = np.asarray(res["g"]).ravel()
    err = _errors(g[:4], S, tl[2])
    cost = float(cost_f(z, par))
    cost0 = float(cost_f(z0, par))
    err["cost"] = cost
    ok = bool(stats["success"]) and tol.met(err) and bool(np.all(g[4:] <= 1e-9))
    spiral = Spiral(tuple(start[:3]), start[3], tuple(map(float, _scale_up(z, S)[:4])), float(z[4] * S))
    return SpiralSolution(spiral, ok, int(stats["iter_count"]), err, "ipopt", time.perf_counter() - t0,
                          str(stats["return_status"]), {"clear": cost <= COST_TOL, "cost_initial": cost0})
