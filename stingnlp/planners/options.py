"""One planner interface: frozen, self-checking options and the :class:`Planner` protocol.

Every planner takes its settings as one frozen dataclass (``options=``), a subclass of
:class:`PlannerOptions` whose fields each carry a checker (:func:`opt`), so a wrong
type or value is an :class:`~stingnlp.errors.InputError` when the options are made,
never a silently changed setting.  Keyword arguments remain a convenience: they
populate the options (:meth:`PlannerOptions.from_call`), and an unknown keyword is an
``InputError`` naming the allowed ones::

    plan_rgrrt(cs, probe, start, target, options=RGRRTOptions(max_tries=5), rng=0)
    plan_rgrrt(cs, probe, start, target, max_tries=5, rng=0)       # the same
    plan_rgrrt(cs, probe, start, target, max_tris=5)               # InputError

The per-query arguments ``initial``, ``rng`` and ``ds`` are not options (they change
with every query of one planner); :func:`check_initial` checks ``initial``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import TYPE_CHECKING, Any, Callable, Protocol, TypeVar

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:   # pragma: no cover
    from ..cspace import ConfigurationSpace
    from ..probe import Probe
    from ..result import PlanResult

Check = Callable[[str, Any], Any]
O = TypeVar("O", bound="PlannerOptions")


def opt(default: Any, check: Check) -> Any:
    """A dataclass field with ``default`` whose value ``check(name, value)`` validates
    (raising :class:`InputError`) and may normalise (e.g. a list to a tuple)."""
    return dataclasses.field(default=default, metadata={"check": check})


def real(lo: float | None = None, *, strict: bool = False, none: bool = False) -> Check:
    """A finite real number ≥ ``lo`` (> with ``strict``); ``None`` allowed with ``none``."""

    def check(name: str, v: Any) -> Any:
        if v is None and none:
            return None
        ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if strict else v >= lo
        if not ok:
            bound = "" if lo is None else f" {'>' if strict else '>='} {lo:g}"
            raise InputError(f"{name}: expected a finite number{bound}{' or None' if none else ''}, got {v!r}")
        return float(v)

    return check


def unit_interval() -> Check:
    """A probability in [0, 1]."""

    def check(name: str, v: Any) -> Any:
        f = real(0.0)(name, v)
        if f > 1.0:
            raise InputError(f"{name}: expected a number in [0, 1], got {v!r}")
        return f

    return check


def integer(lo: int = 0, *, none: bool = False) -> Check:
    """An integer ≥ ``lo`` (not a bool); ``None`` allowed with ``none``."""

    def check(name: str, v: Any) -> Any:
        if v is None and none:
            return None
        if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < lo:
            raise InputError(f"{name}: expected an integer >= {lo}{' or None' if none else ''}, got {v!r}")
        return int(v)

    return check


def boolean(*, none: bool = False) -> Check:
    """``True`` or ``False`` (``None`` too with ``none``)."""

    def check(name: str, v: Any) -> Any:
        if v is None and none:
            return None
        if not isinstance(v, (bool, np.bool_)):
            raise InputError(f"{name}: expected True or False{' or None' if none else ''}, got {v!r}")
        return bool(v)

    return check


def choice(*values: Any) -> Check:
    """One of ``values``."""

    def check(name: str, v: Any) -> Any:
        if not isinstance(v, str) or v not in values:
            raise InputError(f"{name}: expected one of {', '.join(map(repr, values))}, got {v!r}")
        return v

    return check


def reals(lo: float | None = None, *, strict: bool = False, n: int | None = None, integers: bool = False,
          none: bool = False, empty: bool = False) -> Check:
    """A non-empty (or, with ``empty``, possibly empty) sequence of finite numbers (each
    ≥ ``lo``), as a tuple; exactly ``n`` of them if given; integers with ``integers``."""
    each = integer(int(lo or 0)) if integers else real(lo, strict=strict)

    def check(name: str, v: Any) -> Any:
        if v is None and none:
            return None
        if isinstance(v, (numbers.Real, str, bytes)) or not hasattr(v, "__iter__"):
            if isinstance(v, numbers.Real) and not isinstance(v, bool) and n is None and not integers:
                return (each(name, v),)
            raise InputError(f"{name}: expected a sequence of numbers, got {v!r}")
        out = tuple(each(name, x) for x in v)
        if (not out and not empty) or (n is not None and len(out) != n):
            raise InputError(f"{name}: expected {n if n is not None else 'one or more'} number(s), got {v!r}")
        return out

    return check


@dataclasses.dataclass(frozen=True)
class PlannerOptions:
    """Base of every planner's options: each field is checked (and normalised) by the
    checker given to :func:`opt` when the options are made."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check = f.metadata.get("check")
            if check is not None:
                object.__setattr__(self, f.name, check(f.name, getattr(self, f.name)))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_call(cls: type[O], options: Any, kw: dict[str, Any]) -> O:
        """The options of one call: ``options`` (an instance of this class, or None for
        the defaults) with the keyword arguments ``kw`` replacing fields.

        Raises
        ------
        InputError
            ``options`` of another type, a keyword that is no option, or a bad value.
        """
        if options is None:
            options = cls()
        elif not isinstance(options, cls):
            raise InputError(f"options: expected a {cls.__name__} or None, got {type(options).__name__}")
        unknown = sorted(set(kw) - set(cls.names()))
        if unknown:
            raise InputError(f"{', '.join(unknown)}: expected keyword arguments among initial, rng, ds, options, "
                             f"{', '.join(cls.names())}; got unknown {', '.join(map(repr, unknown))}")
        return dataclasses.replace(options, **kw) if kw else options


def check_initial(initial: Any, *, allowed: tuple[type, ...] = ()) -> Any:
    """``initial`` checked: None, a :class:`~stingnlp.PlanResult`, a
    :class:`~stingnlp.Path` or a list of those, or one of the planner's own ``allowed``
    types.  Planners that need no guess accept (and ignore) these too."""
    from ..path import Path
    from ..result import PlanResult

    ok_types = (PlanResult, Path) + tuple(allowed)
    items = initial if isinstance(initial, (list, tuple)) and not isinstance(initial, allowed) else [initial]
    for g in items:
        if g is not None and not isinstance(g, ok_types):
            names = ", ".join(t.__name__ for t in ok_types)
            raise InputError(f"initial: expected None or one of {names} (or a list of them), got {type(g).__name__}")
    return initial


class Planner(Protocol):
    """The call shape of every registered planner (``plan_x``)."""

    def __call__(self, cspace: "ConfigurationSpace", probe: "Probe", start: Any, target: Any, *,
                 options: Any = None, initial: Any = None, rng: Any = None, ds: float = 0.5,
                 **kw: Any) -> "PlanResult":
        ...
