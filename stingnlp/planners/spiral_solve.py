"""The cubic spiral's two root finders (thesis 2.3.2, 3.1.1): Newton's method with the
exact AD Jacobian, and the thesis' finite-difference update (see :mod:`.spiral`)."""

from __future__ import annotations

import functools
import math
import time

import casadi as ca
import numpy as np

from ..errors import InputError
from .spiral import (
    PLANNER_TOLERANCES, THESIS_TOLERANCES, Spiral, SpiralSolution, Tolerances, _cubic_residual_function, _errors,
    _scale_down, _scale_up, as_posture, build_cubic_function, cubic_function, initial_guess, local_target,
)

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
        # casadi's stubs want (index, buffer, size); the SWIG wrapper takes the size from the buffer
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, o in enumerate(self.outs):
            self.buf.set_res(i, memoryview(o))  # type: ignore[call-arg, arg-type]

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
