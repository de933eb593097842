"""Method names → planner functions, and the :func:`plan` front door.

Planner modules are imported lazily, on first use of their method, so a planner that is
missing (or fails to import) only makes its own method unavailable::

    from stingnlp.planners.registry import plan, available_methods
    available_methods()                 # e.g. ['rgrrt', 'globally-smooth', 'nlp']
    result = plan(cspace, probe, start, target, method="globally-smooth", rng=0)
    plan(cspace, probe, start, target, method="rgrrt", waive=("kappa_rate",))  # arcs: κ' not honoured

:func:`plan` never raises for a malformed query: it returns a :class:`PlanResult` with
``Status.BAD_INPUT`` and the error's message (the ``plan_*`` functions raise
:class:`InputError` instead).
"""

from __future__ import annotations

import importlib
import inspect
from types import ModuleType
from typing import TYPE_CHECKING, Any, Sequence
from dataclasses import dataclass

from ..errors import InputError
from ..result import PlanResult, Status
from .options import Planner

if TYPE_CHECKING:   # pragma: no cover
    from ..cspace import ConfigurationSpace
    from ..geometry import PoseLike, TargetLike
    from ..probe import Probe


@dataclass(frozen=True)
class MethodSpec:
    """Where a method's planner lives.

    Attributes
    ----------
    name : str
        The method name (``--method`` on the command line).
    modules : tuple of str
        Candidate modules under ``stingnlp.planners``, tried in order; the first one that
        imports and defines ``function`` wins.
    function : str
        Name of the planner function.
    description : str
        One line for ``--help`` and the README.
    waives : tuple of str
        Validator checks this method's paths are not held to (``"kappa_rate"`` for
        circular-arc paths, whose curvature jumps).
    dims : tuple of int
        The map dimensions the planner accepts: ``(2,)`` for images, ``(3,)`` for volumes.
    """

    name: str
    modules: tuple[str, ...]
    function: str
    description: str = ""
    waives: tuple[str, ...] = ()
    dims: tuple[int, ...] = (2,)


_METHODS: dict[str, MethodSpec] = {}

#: Methods tried, in order, for the default: the first available one is used.
DEFAULT_PREFERENCE = ("nlp", "globally-smooth")


def register(name: str, modules: str | Sequence[str], function: str, description: str = "",
             waives: Sequence[str] = (), dims: Sequence[int] = (2,)) -> MethodSpec:
    """Add (or replace) a method.  ``modules`` is a module name or a sequence of them,
    relative to ``stingnlp.planners`` (``"rrt"``) or absolute (``"mypkg.planner"``);
    ``dims`` the map dimensions it plans on (``(2,)`` or ``(3,)``)."""
    if isinstance(modules, str):
        modules = (modules,)
    spec = MethodSpec(name, tuple(modules), function, description, tuple(waives), tuple(dims))
    _METHODS[name] = spec
    return spec


register("rgrrt", ("rgrrt",), "plan_rgrrt",
         "RG-RRT of circular arcs (thesis 3.2); κ jumps at the arc junctions, so the κ' check is waived",
         waives=("kappa_rate",))
register("locally-smooth", ("locally_smooth",), "plan_locally_smooth",
         "RG-RRT whose edges are cubic spirals (thesis 3.3)")
register("globally-smooth", ("bezier",), "plan_globally_smooth",
         "RG-RRT of line segments smoothed by one Bézier curve (thesis 3.4)")
register("cubic", ("gradient",), "plan_cubic",
         "one cubic curvature spiral from start to target, no obstacle term (thesis 3.1)")
register("quartic", ("gradient",), "plan_quartic",
         "quartic spiral with an obstacle cost, initialised by the cubic (thesis 3.1)")
register("nlp", ("nlp",), "plan_nlp",
         "CasADi/IPOPT risk-optimising NLP with hard κ and κ' bounds, warm-started in the cheapest corridors "
         "(3-D: non-twisting frame, smooth3d warm starts)",
         dims=(2, 3))
register("search", ("search",), "plan_search",
         "risk-weighted lattice search of circular arcs (hybrid A*, fast-marching heuristic); κ' check waived",
         waives=("kappa_rate",))
register("rgrrt3d", ("rrt3d",), "plan_rgrrt3d",
         "3-D RG-RRT of constant-curvature arcs in any plane; κ jumps at the arc junctions, so the κ' check is "
         "waived", waives=("kappa_rate",), dims=(3,))
register("smooth3d", ("smooth3d",), "plan_smooth3d",
         "3-D RG-RRT arcs averaged in the non-twisting frame: continuous κ, κ and κ' bounded", dims=(3,))


def methods(dims: int | None = 2) -> list[str]:
    """Registered method names (available or not), in registration order, of the
    planners for ``dims``-D maps (default 2: images; 3: volumes; None: all)."""
    return [m for m, sp in _METHODS.items() if dims is None or dims in sp.dims]


def spec(method: str) -> MethodSpec:
    try:
        return _METHODS[method]
    except KeyError:
        raise InputError(f"method: expected one of {', '.join(_METHODS)}, got {method!r}") from None


def _import(module: str) -> ModuleType:
    name = module if "." in module else f"{__package__}.{module}"
    return importlib.import_module(name)


def get(method: str) -> Planner:
    """The planner function of ``method``.

    Raises
    ------
    InputError
        Unknown method, or its planner module is missing / does not import.
    """
    sp = spec(method)
    errors = []
    for mod in sp.modules:
        try:
            m = _import(mod)
        except ModuleNotFoundError as exc:
            missing = exc.name or ""
            if missing.split(".")[-1] == mod.split(".")[-1]:
                continue            # the candidate module simply is not there
            errors.append(f"{mod}: {exc}")
            continue
        except Exception as exc:    # a broken planner module must not break the others
            errors.append(f"{mod}: {type(exc).__name__}: {exc}")
            continue
        fn = getattr(m, sp.function, None)
        if callable(fn):
            return fn
    why = "; ".join(errors) if errors else f"no module {' or '.join(sp.modules)} defines {sp.function}"
    raise InputError(f"method: {method!r} is not available ({why})")


def is_available(method: str) -> bool:
    """Whether ``method`` is registered and its planner imports."""
    try:
        get(method)
    except InputError:
        return False
    return True


def available_methods(dims: int | None = 2) -> list[str]:
    """Registered methods for ``dims``-D maps (as :func:`methods`) whose planners import."""
    return [m for m in methods(dims) if is_available(m)]


def default_method() -> str:
    """The first available method of :data:`DEFAULT_PREFERENCE` (``nlp`` once it imports).

    Raises
    ------
    InputError
        None of them is available (the message says why).
    """
    for m in DEFAULT_PREFERENCE:
        if is_available(m):
            return m
    try:
        get(DEFAULT_PREFERENCE[-1])
    except InputError as exc:
        raise InputError(f"method: expected one of {', '.join(DEFAULT_PREFERENCE)} to be available for the "
                         f"default, got none ({exc}); choose one of {', '.join(available_methods())}") from None
    raise AssertionError("unreachable")


#: Validator checks a caller may waive (``waive=`` of :func:`plan`; ``--waive`` on the
#: command line).
WAIVABLE = ("kappa_rate",)


def check_waive(waive: str | Sequence[str] | None) -> tuple[str, ...]:
    """``waive`` (a name or a sequence of names from :data:`WAIVABLE`) as a tuple."""
    if waive is None:
        return ()
    names = (waive,) if isinstance(waive, str) else tuple(waive)
    bad = [w for w in names if w not in WAIVABLE]
    if bad:
        raise InputError(f"waive: expected names from {', '.join(WAIVABLE)}, got {', '.join(map(repr, bad))}")
    return names


def unmet_bounds(method: str, waive: str | Sequence[str] | None = ()) -> tuple[str, ...]:
    """The bounds ``method`` cannot honour (its :attr:`MethodSpec.waives`) that the
    caller has not waived explicitly."""
    waive = check_waive(waive)
    return tuple(w for w in spec(method).waives if w not in waive)


def _check_call(name: str, fn: Planner, args: tuple, kw: dict) -> None:
    """Raise :class:`InputError` when ``fn(*args, **kw)`` does not fit ``fn``'s
    signature (a planner whose options take no ``**kw`` would raise TypeError)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):     # pragma: no cover - builtins only
        return
    try:
        sig.bind(*args, **kw)
    except TypeError as exc:
        allowed = [p.name for p in list(sig.parameters.values())[4:] if p.kind is not p.VAR_KEYWORD]
        raise InputError(f"{name}: expected keyword arguments among {', '.join(allowed)}, got {exc}") from None


def plan(cspace: "ConfigurationSpace", probe: "Probe", start: "PoseLike", target: "TargetLike",
         method: str | None = None, *, waive: str | Sequence[str] | None = (), **kw: Any) -> PlanResult:
    """Plan with a method by name.

    Parameters
    ----------
    cspace, probe, start, target
        As for every ``plan_*`` function.
    method : str, optional
        A name from :func:`methods`; default :func:`default_method`.
    waive : sequence of str
        Bounds the caller accepts the method will not honour.  A method that cannot
        honour one (``rgrrt``: ``"kappa_rate"``, its curvature jumps at arc junctions)
        is refused as bad input unless it is waived here; its result's report then
        lists it under ``waived``.
    **kw
        Passed on to the planner (``rng=``, ``ds=``, ``initial=``, options).

    Returns
    -------
    PlanResult
        The planner's result, or ``Status.BAD_INPUT`` with the message of the
        :class:`InputError` that a malformed query (or an unavailable method, or an
        unwaived bound the method cannot honour) raised.
    """
    name = method if method is not None else None
    try:
        name = method if method is not None else default_method()
        fn = get(name)
        unmet = unmet_bounds(name, waive)
        if unmet:
            from ._common import check_inputs

            check_inputs(cspace, probe, start, target)   # a malformed query is said first
            raise InputError(f"method: {name!r} cannot honour the {', '.join(unmet)} bound (its curvature jumps "
                             f"at arc junctions); use globally-smooth or nlp, or waive it explicitly "
                             f"(waive={unmet!r}, --waive {' --waive '.join(unmet)})")
        _check_call(name, fn, (cspace, probe, start, target), kw)
        return fn(cspace, probe, start, target, **kw)
    except InputError as exc:
        return PlanResult(Status.BAD_INPUT, None, None, name or "", message=str(exc))
