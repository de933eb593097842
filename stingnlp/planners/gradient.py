"""The gradient-method planners (thesis 3.1, 4.2.1): one curvature polynomial from the
start posture to the target posture.

* :func:`plan_cubic` — the Nagy–Kelly cubic spiral (no obstacle term; the validator
  decides whether it is collision free and within the probe's limits);
* :func:`plan_quartic` — the Thompson–Kagami quartic with the obstacle cost L_eff,
  initialised from the cubic (Figure 3.1's flow);
* :func:`heading_sweep` — the cubic for each of a set of target headings (4.2.1), the
  way the thesis makes several candidates for path selection (3.5).

The start curvature is ``kappa_start`` (default 0: the probe leaves a straight
introducer) and the target curvature ``kappa_target`` (default 0; the thesis uses 0.008
for both in 4.2.1).  The arrival heading is ``target.heading`` if set; otherwise, with a
``heading_range``, the circular-arc heading clipped into the range; otherwise the
circular-arc heading 2φ − θ0 (φ the direction from start to target): the heading of the
single arc tangent to the start heading through the target, i.e. the cubic that turns
the least.  ``rng`` is accepted for the common call shape; these planners are
deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..cspace import ConfigurationSpace
from ..errors import InputError
from ..geometry import Pose, PoseLike, Target, TargetLike, wrap_angle
from ..path import Path
from ..probe import Probe
from ..result import PlanResult, Status
from . import spiral as sp
from ._common import Curve, RngLike, Stopwatch, check_call, finish, result
from .options import PlannerOptions, boolean, choice, integer, opt, real, reals

#: The thesis' target headings for the sweep (4.2.1): −0.2 to 1.0 rad in steps of 0.2,
#: absolute (world frame), with start θ = π/4 on the coronal map.
THESIS_HEADINGS = np.arange(-0.2, 1.0001, 0.2)
#: Spacing (mm) at which a spiral is sampled before :func:`Path.from_samples`.
DENSE_STEP = 0.1


def arc_heading(start: Pose, target: Target) -> float:
    """Arrival heading 2φ − θ0 of the circular arc from ``start`` through ``target``
    (unwrapped so that it differs from θ0 by less than 2π)."""
    phi = math.atan2(target.y - start.y, target.x - start.x)
    return start.theta + 2.0 * float(wrap_angle(phi - start.theta))


def target_heading(start: Pose, target: Target) -> tuple[float, str]:
    """The arrival heading the gradient planners aim at, and where it came from."""
    if target.heading is not None:
        return target.heading, "target.heading"
    arc = arc_heading(start, target)
    if target.heading_range is not None:
        lo, hi = target.heading_range
        mid = 0.5 * (lo + hi)
        rel = float(wrap_angle(arc - mid))
        return mid + min(max(rel, lo - mid), hi - mid), "heading_range (arc heading clipped)"
    return arc, "circular-arc heading"


def fit_cubic(path: Path, kappa0: float | None = None) -> tuple:
    """(a, b, c, L) of the cubic whose θ(s) best fits ``path``'s headings (eq. 3.2).

    θ(s) − θ0 − κ0 s = a s²/2 + b s³/3 + c s⁴/4 in the least-squares sense; κ0 is the
    path's first curvature unless given.
    """
    s = path.s
    k0 = float(path.kappa[0]) if kappa0 is None else float(kappa0)
    rhs = np.unwrap(path.theta) - path.theta[0] - k0 * s
    A = np.column_stack([s ** 2 / 2, s ** 3 / 3, s ** 4 / 4])
    coef = np.linalg.lstsq(A, rhs, rcond=None)[0]
    return (float(coef[0]), float(coef[1]), float(coef[2]), path.length)


def _initial(initial, kappa0):
    """A :class:`Spiral`, a PlanResult of these planners, a Path (fitted by eq. 3.2),
    parameters ``(a, b, c[, d], L)`` or None."""
    if initial is None or isinstance(initial, sp.Spiral):
        return initial
    if isinstance(initial, PlanResult):
        spi = initial.info.get("spiral")
        if isinstance(spi, sp.Spiral):
            return spi
        if initial.path is not None:
            return fit_cubic(initial.path, kappa0)
        raise InputError("initial: expected a PlanResult with a path or a spiral, got one with neither")
    if isinstance(initial, Path):
        return fit_cubic(initial, kappa0)
    if isinstance(initial, (str, bytes)):
        raise InputError(f"initial: expected a Spiral, PlanResult, Path or parameters, got {initial!r}")
    try:
        return tuple(float(v) for v in initial)
    except (TypeError, ValueError):
        raise InputError(f"initial: expected a Spiral, PlanResult, Path or parameters, got {initial!r}") from None


def _as_cubic(init):
    if isinstance(init, sp.Spiral) and init.degree == 4:
        return init.coeffs[:3] + (init.length,)
    if isinstance(init, tuple) and len(init) == 5:
        return init[:3] + init[4:]
    return init


def _outcome(sol, cspace, probe, start, target, ds, method, sw, info):
    """PlanResult from a spiral solution: SOLVED only through the validator."""
    spi = sol.spiral
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max
    info = dict(info, spiral=spi, iterations=sol.iterations, errors=dict(sol.errors), solver=sol.method,
                solver_message=sol.message, converged=sol.converged, solve_time=sol.time, **sol.info)
    if spi is None:
        return result(Status.SOLVER_FAILURE, None, None, method, start, target, sw, info,
                      f"{method}: {sol.message}; no iterate with positive length")
    k_ext, r_ext = spi.extremes()
    info.update(max_kappa=k_ext, max_kappa_rate=r_ext, satisfies_kappa_bound=k_ext <= kmax,
                satisfies_kappa_rate_bound=r_ext <= rmax)
    with sw("validate"):
        path, report = finish(Curve(spi.length, spi.sample), cspace, probe, start, target, ds=ds, method=method)
    if not sol.converged and "Infeasible" in sol.message:
        return result(Status.NO_PATH, None, report, method, start, target, sw, info,
                      f"{method}: no spiral of this family meets the constraints (IPOPT: {sol.message})")
    if not sol.converged:
        return result(Status.SOLVER_FAILURE, None, report, method, start, target, sw, info,
                      f"{method}: the spiral solve failed ({sol.message}) after {sol.iterations} iterations")
    if not report.ok:
        kinds = ", ".join(sorted(report.kinds()))
        return result(Status.NO_PATH, None, report, method, start, target, sw, info,
                      f"{method}: the spiral reaches the target but fails the validator ({kinds})")
    return result(Status.SOLVED, path, report, method, start, target, sw, info,
                  f"{method}: valid spiral of {path.length:.1f} mm in {sol.iterations} iterations")


def _beyond_limits(spiral: sp.Spiral | None, probe: Probe) -> bool:
    """Whether a spiral's κ or κ' polynomial exceeds the probe's bound anywhere."""
    if spiral is None:
        return False
    k_ext, r_ext = spiral.extremes()
    return k_ext > probe.kappa_max or r_ext > probe.kappa_rate_max


def _query(cspace, probe, start, target, ds, rng, initial, kappa_start, kappa_target):
    """The checked query of a spiral planner: ``(start, target, ds, heading, heading
    source, initial guess, start posture, target posture)``."""
    # rng is checked, unused: these planners are deterministic; initial is checked by _initial
    start, target, ds, _ = check_call(cspace, probe, start, target, ds, None, rng)
    heading, source = target_heading(start, target)
    st, tg = _postures(start, target, heading, kappa_start, kappa_target)
    return start, target, ds, heading, source, _initial(initial, kappa_start), st, tg


def _postures(start, target, heading, kappa_start, kappa_target):
    return ((start.x, start.y, start.theta, float(kappa_start)), (target.x, target.y, float(heading), float(kappa_target)))


def _tolerances(name, v):
    if not isinstance(v, sp.Tolerances):
        raise InputError(f"{name}: expected a spiral.Tolerances, got {v!r}")
    return v


def _pair(name, v):
    return None if v is None else reals(0.0, n=2)(name, v)


@dataclass(frozen=True)
class CubicOptions(PlannerOptions):
    """Settings of :func:`plan_cubic` (and of each solve of :func:`heading_sweep`)."""

    #: κ at the start and at the target (1/mm)
    kappa_start: float = opt(0.0, real())
    kappa_target: float = opt(0.0, real())
    #: "newton": exact AD Jacobian; "thesis": the thesis' finite-difference update with
    #: normalisation by the map's largest dimension (3.1.1)
    method: str = opt("newton", choice("newton", "thesis"))
    #: solve with |κ| ≤ κmax and |κ'| ≤ κ'max as IPOPT constraints (the end curvature gives way)
    bounded: bool = opt(False, boolean())
    #: termination tolerances (Table 2.1 is spiral.THESIS_TOLERANCES, too loose for the validator)
    tol: sp.Tolerances = opt(sp.PLANNER_TOLERANCES, _tolerances)
    #: iteration limit of the unbounded solve; None: the method's default
    max_iter: int | None = opt(None, integer(1, none=True))


def plan_cubic(cspace: ConfigurationSpace, probe: Probe, start: PoseLike, target: TargetLike, *,
               options: CubicOptions | None = None, initial: Any = None, rng: RngLike = None, ds: float = 0.5,
               **kw: Any) -> PlanResult:
    """The cubic-spiral planner (thesis 3.1, 2.3.2).

    Parameters
    ----------
    cspace, probe, start, target, initial, rng, ds
        The common planner call shape; ``initial`` may be a Spiral, a PlanResult, a Path
        (fitted by eq. 3.2) or (a, b, c, L); default the thesis' eq. 2.6.
    options : CubicOptions, optional
        The settings; keyword arguments of its field names (``kappa_start``,
        ``kappa_target``, ``method``, ``bounded``, ``tol``, ``max_iter``) replace its
        fields, any other is an InputError.

    Returns
    -------
    PlanResult
        ``info`` has ``spiral``, ``iterations``, ``errors``, ``target_heading``,
        ``heading_source``, ``max_kappa``, ``max_kappa_rate``, ``satisfies_kappa_bound``,
        ``satisfies_kappa_rate_bound``.
    """
    o = CubicOptions.from_call(options, kw)
    kappa_start, kappa_target, method, bounded, tol, max_iter = (
        o.kappa_start, o.kappa_target, o.method, o.bounded, o.tol, o.max_iter)
    sw = Stopwatch()
    with sw("check"):
        start, target, ds, heading, source, init, st, tg = _query(cspace, probe, start, target, ds, rng, initial,
                                                                  kappa_start, kappa_target)
        init = _as_cubic(init)
    name = "cubic-bounded" if bounded else "cubic"
    with sw("solve"):
        if bounded:
            sol = sp.solve_bounded_cubic(st, tg, probe.kappa_max, probe.kappa_rate_max, initial=init, tol=tol)
        else:
            scale = max(cspace.shape) * cspace.resolution if method == "thesis" else None
            sol = sp.solve_cubic(st, tg, method=method, initial=init, tol=tol, max_iter=max_iter, scale=scale)
    info = {"target_heading": heading, "heading_source": source, "kappa_start": kappa_start,
            "kappa_target": kappa_target, "method": method}
    return _outcome(sol, cspace, probe, start, target, ds, name, sw, info)


@dataclass(frozen=True)
class QuarticOptions(PlannerOptions):
    """Settings of :func:`plan_quartic`."""

    #: κ at the start and at the target (1/mm)
    kappa_start: float = opt(0.0, real())
    kappa_target: float = opt(0.0, real())
    #: window half width Dc of the obstacle cost (mm)
    dc: float = opt(sp.DEFAULT_DC_MM, real(0.0, strict=True))
    #: weight λ of the obstacle cost
    lam: float = opt(1.0, real(0.0, strict=True))
    #: the window Gaussian's standard deviation (mm); None: Dc/2
    sigma: float | None = opt(None, real(0.0, strict=True, none=True))
    #: the distance model of L_eff, see spiral.solve_quartic
    field: str = opt("window", choice("window", "clearance"))
    #: arc lengths (mm) left out of L_eff at the start and the end; None: (probe diameter + Dc, Dc)
    skip: tuple | None = opt(None, _pair)
    #: True: κ, κ' bounds as constraints; False: the thesis' unconstrained quartic; None:
    #: unconstrained first, constrained only when that spiral exceeds the bounds
    bounded: bool | None = opt(None, boolean(none=True))
    #: termination tolerances
    tol: sp.Tolerances = opt(sp.PLANNER_TOLERANCES, _tolerances)


def plan_quartic(cspace: ConfigurationSpace, probe: Probe, start: PoseLike, target: TargetLike, *,
                 options: QuarticOptions | None = None, initial: Any = None, rng: RngLike = None, ds: float = 0.5,
                 **kw: Any) -> PlanResult:
    """The quartic spiral with the obstacle cost L_eff (thesis 2.3.3, 3.1.2).

    Parameters
    ----------
    initial
        As for :func:`plan_cubic`; default the cubic solution (thesis), d = 0.
    options : QuarticOptions, optional
        The settings; keyword arguments of its field names replace its fields, any
        other is an InputError.
    dc, lam, sigma, field
        Dc (mm), λ, the Gaussian's σ (default Dc/2) and the distance model, see
        :func:`spiral.solve_quartic`.
    skip : (float, float), optional
        Arc length left out of L_eff at the start and at the end; default
        (probe diameter + Dc, Dc): the entry through the skull and the last approach to
        a target near an obstacle cannot stay Dc away from it.
    bounded : bool or None
        ``True``: |κ| ≤ κmax and |κ'| ≤ κ'max as constraints; ``False``: the thesis'
        unconstrained quartic (the validator then rejects a spiral beyond the
        probe's limits).  ``None`` (default): the unconstrained quartic first and, only
        when its spiral exceeds κmax or κ'max, the constrained one started from it
        (``info["bounded_retry"]``).  On the bundled default case the unconstrained
        quartic turns at 0.0321 1/mm > κmax = 0.0286 1/mm; the retry is valid.

    Returns
    -------
    PlanResult
        ``info`` as for :func:`plan_cubic`, plus ``cost`` (L_eff, mm), ``clear``
        (L_eff ≤ 0.005), ``cost_initial`` (L_eff of the initial cubic) and
        ``bounded_retry``.
    """
    o = QuarticOptions.from_call(options, kw)
    kappa_start, kappa_target, dc, lam, sigma, field, skip, bounded, tol = (
        o.kappa_start, o.kappa_target, o.dc, o.lam, o.sigma, o.field, o.skip, o.bounded, o.tol)
    sw = Stopwatch()
    with sw("check"):
        start, target, ds, heading, source, init, st, tg = _query(cspace, probe, start, target, ds, rng, initial,
                                                                  kappa_start, kappa_target)
        if skip is None:
            skip = (probe.diameter + dc, dc)
    with sw("solve"):
        if init is None:
            cub = sp.solve_cubic(st, tg)
            init = cub.spiral
            if init is None:
                sol = sp.SpiralSolution(None, False, cub.iterations, cub.errors, "newton", cub.time,
                                        "the initialising cubic failed: " + cub.message)
        retry = False
        if init is not None:
            def solve(initial, with_bounds):
                return sp.solve_quartic(cspace, st, tg, initial=initial, dc=dc, lam=lam, sigma=sigma, field=field,
                                        skip=tuple(skip), bounded=with_bounds, kappa_max=probe.kappa_max,
                                        kappa_rate_max=probe.kappa_rate_max, tol=tol)

            sol = solve(init, bool(bounded))
            if bounded is None and _beyond_limits(sol.spiral, probe):
                retry = True
                bounded_sol = solve(sol.spiral, True)
                if bounded_sol.spiral is not None:
                    sol, bounded = bounded_sol, True
    info = {"target_heading": heading, "heading_source": source, "kappa_start": kappa_start,
            "kappa_target": kappa_target, "dc": dc, "lam": lam, "field": field, "skip": tuple(skip),
            "bounded_retry": retry}
    if "cost" in sol.errors:
        info["cost"] = sol.errors["cost"]
    return _outcome(sol, cspace, probe, start, target, ds, "quartic-bounded" if bounded else "quartic", sw, info)


@dataclass(frozen=True)
class SweepOptions(PlannerOptions):
    """Settings of :func:`heading_sweep`."""

    #: arrival headings (rad); default the thesis' absolute −0.2, 0.0, …, 1.0
    headings: tuple = opt(tuple(float(h) for h in THESIS_HEADINGS), reals())
    #: read headings as offsets from the circular-arc heading (carries over to other queries)
    relative: bool = opt(False, boolean())
    #: the options of each cubic solve (CubicOptions' fields)
    kappa_start: float = opt(0.0, real())
    kappa_target: float = opt(0.0, real())
    method: str = opt("newton", choice("newton", "thesis"))
    bounded: bool = opt(False, boolean())


def heading_sweep(cspace: ConfigurationSpace, probe: Probe, start: PoseLike, target: TargetLike, headings: Any = None, *,
                  options: SweepOptions | None = None, rng: RngLike = None, ds: float = 0.5,
                  **kw: Any) -> list[PlanResult]:
    """The cubic spiral for each of a set of target headings (thesis 4.2.1).

    Parameters
    ----------
    headings : array_like of float, optional
        Arrival headings in rad (also an option, ``SweepOptions.headings``); default the
        thesis' −0.2, 0.0, …, 1.0, which are
        absolute (world frame) headings in 4.2.1 ("the target posture θ in the range
        −0.2 to 1.0 rad" next to the start's θ = π/4).
    relative : bool
        Read ``headings`` as offsets from the circular-arc heading
        (:func:`arc_heading`) instead, which carries over to other queries.
    bounded : bool
        Solve each with |κ| ≤ κmax and |κ'| ≤ κ'max as IPOPT constraints
        (:func:`spiral.solve_bounded_cubic`) instead of the unbounded Newton solve.

    Returns
    -------
    list of PlanResult
        One per heading, in order; each ``info`` has ``target_heading``,
        ``satisfies_kappa_bound`` and ``satisfies_kappa_rate_bound`` (from the spiral's
        polynomials) and ``converged``.  SOLVED ones passed the validator with the
        heading as a required arrival heading; unbounded solutions beyond κmax come back
        as NO_PATH with the validator's report.
    """
    if headings is not None:
        if "headings" in kw:
            raise InputError("headings: expected it once, got it both positionally and as a keyword")
        kw["headings"] = np.asarray(headings, float).ravel() if np.ndim(headings) else headings
    o = SweepOptions.from_call(options, kw)
    start, target, ds, _ = check_call(cspace, probe, start, target, ds, None, rng)
    cubic = CubicOptions(kappa_start=o.kappa_start, kappa_target=o.kappa_target, method=o.method, bounded=o.bounded)
    base = arc_heading(start, target) if o.relative else 0.0
    out = []
    for h in o.headings:
        tg = Target(target.x, target.y, heading=float(base + h), tolerance=target.tolerance)
        out.append(plan_cubic(cspace, probe, start, tg, ds=ds, options=cubic))
    return out
