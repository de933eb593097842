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
from dataclasses import dataclass, field
from typing import Any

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


# ----------------------------------------------------------------------------- the solvers
#: Solvers live in their own modules (:mod:`.spiral_solve`: the two root finders;
#: :mod:`.spiral_ipopt`: the two IPOPT programs and the obstacle cost); they are
#: importable from here too, on first use.
_SOLVERS = {
    "solve_cubic": "spiral_solve",
    "solve_bounded_cubic": "spiral_ipopt", "solve_quartic": "spiral_ipopt", "l_eff": "spiral_ipopt",
    "window_field": "spiral_ipopt", "obstacle_cost_integrand": "spiral_ipopt",
    "QUARTIC_REGULARISER": "spiral_ipopt", "QUARTIC_MAX_STRETCH": "spiral_ipopt", "COST_TOL": "spiral_ipopt",
}


def __getattr__(name: str) -> Any:
    if name in _SOLVERS:
        import importlib

        return getattr(importlib.import_module(f"{__package__}.{_SOLVERS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

