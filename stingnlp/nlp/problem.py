"""The NLP as a problem description: variables, parameters, constraints and named cost terms.

Everything here is data: a :class:`Problem` lists what the optimisation has and the
functions that make its expressions; :mod:`stingnlp.nlp.transcription` turns it, with a
kinematic model (:mod:`stingnlp.nlp.models`) and a mesh size N, into one ``nlpsol``.
Nothing here knows the layout of the decision vector.

Functions in a problem receive symbolic quantities:

* a :class:`PathConstraint` gets :class:`Points` — the model's states, the arc length
  ``s``, the map's ``clearance`` (smooth signed distance, mm) and smoothed ``risk`` (0..1)
  at every *field point* (the N + 1 nodes, then the N interval midpoints), and the
  per-point parameters — and returns one value per point, bounded by ``lower`` and
  ``upper``.  It is also checked on the dense solved path (``dense=True``), so a
  returned path holds it between the points too;
* a :class:`Constraint` or :class:`CostTerm` gets the :class:`Stage` (decision blocks,
  parameters, the points, and :meth:`Stage.integral` for ∫ f ds by Simpson's rule on
  each interval, with ``kappa_rate`` available to the integrand).

A bound is a number or the name of a solve-time setting (``"margin"``).  A cost term's
weight is a number or the name of a weight parameter (``"alpha"``, ``"beta"``,
``"gamma"``).  Write expressions with operators and ``casadi`` functions (``ca.exp``,
``ca.sqrt``, …), not numpy ones, so that they apply to symbols and numbers alike.

The planar problem of :func:`standard_problem` (weights (α, β, γ), D = |target − start|
floored at 1 mm, C the clearance cap)::

    J = α · L / D  −  β · c_min / C  +  γ · ∫ risk ds / D  +  ε · ∫ (κ'/κ'max)² ds / D

subject to the model's continuity, start pose and target position, clearance ≥ margin at
the field points past the entry (the first ``diameter`` mm, waived), and c_min ≤ clearance
at those past ``clearance_from`` (the epigraph of the clearance reward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Union

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from .transcription import Stage

Bound = Union[float, str]

#: Added (mm) to a clearance value where a constraint is waived (the entry, or the
#: points the clearance reward does not look at): far above any clearance on a map.
WAIVE_PENALTY_MM = 1e3
#: Floor (mm) of the straight-line distance D that normalises the length and the
#: integral terms (a start on the target would otherwise divide by zero).
MIN_DISTANCE_MM = 1.0
#: Smallest path length (mm) the NLP may take.
MIN_LENGTH_MM = 1e-3
#: Largest path length (mm) when the probe sets none: far beyond any map.
MAX_LENGTH_MM = 1e4


class Points:
    """Quantities at the field points, by attribute: ``pt.x``, ``pt.clearance``, …

    Attributes are the model's states, ``s`` (mm), ``clearance`` (mm), ``risk`` (0..1),
    the per-point parameters (e.g. ``waive``), ``kappa_rate`` (only inside
    :meth:`Stage.integral`), and ``var`` / ``param``: the stage's decision blocks and
    parameters by name.  ``lazy`` values (name → function of no arguments) are made on
    first use, so that the NLP holds only the expressions its terms use.
    """

    def __init__(self, values: dict, var: dict | None = None, param: dict | None = None,
                 lazy: dict | None = None):
        self.__dict__.update(values)
        self.var = var or {}
        self.param = param or {}
        self._lazy = dict(lazy or {})

    def __getattr__(self, name):   # only called for a missing attribute
        lazy = self.__dict__.get("_lazy", {})
        if name in lazy:
            v = self.__dict__[name] = lazy[name]()
            return v
        raise AttributeError(f"the NLP's points have no {name!r}; they have {sorted(self.names())}")

    def names(self) -> set:
        return {k for k in self.__dict__ if k not in ("var", "param", "_lazy")} | set(self.__dict__["_lazy"])

    def sliced(self, sl: slice, extra: dict) -> "Points":
        """The points ``sl`` of these (and ``extra`` values), lazily."""
        return Points(dict(extra), self.var, self.param,
                      {k: (lambda k=k: getattr(self, k)[sl]) for k in self.names() if k not in extra})


@dataclass(frozen=True)
class Variable:
    """A decision block besides the model's states and controls (e.g. the length L)."""

    name: str
    lower: Any = -math.inf
    upper: Any = math.inf
    size: int = 1


@dataclass(frozen=True)
class Parameter:
    """A parameter block: set per solve by ``value(query, s)``.

    ``size`` is an int or ``"points"`` (one per field point); ``s`` is the arc length of
    each field point on the initial guess (mm); ``query`` a :class:`Query`.
    """

    name: str
    value: Callable[["Query", np.ndarray], Any]
    size: Union[int, str] = 1


@dataclass(frozen=True)
class Query:
    """What one solve is for: poses, weights, the entry length, the guess's length (mm)."""

    start: Any
    target: Any
    weights: tuple
    entry_length: float
    length: float
    model: Any

    @property
    def distance(self) -> float:
        """D (mm): the straight-line start–target distance, floored at :data:`MIN_DISTANCE_MM`."""
        return max(self.model.distance(self.start, self.target), MIN_DISTANCE_MM)


@dataclass(frozen=True)
class PathConstraint:
    """``lower ≤ fn(points) ≤ upper`` at every field point (see the module docstring).

    ``dense`` also checks it on the dense solved path (with ``tol``); a violation there
    refines the mesh like a validator failure.  ``epigraph`` names a variable that the
    rows bound from above (``fn = f(points) − var ≥ 0``: at an optimum the variable is
    the smallest f, :meth:`~.transcription.Transcription.seat_epigraphs`).
    """

    name: str
    fn: Callable[[Points], Any]
    lower: Bound = 0.0
    upper: Bound = math.inf
    dense: bool = True
    tol: float = 1e-6
    epigraph: str | None = None


@dataclass(frozen=True)
class Constraint:
    """``lower ≤ fn(stage) ≤ upper``: a vector expression of the whole stage."""

    name: str
    fn: Callable[["Stage"], Any]
    lower: Bound = 0.0
    upper: Bound = 0.0


@dataclass(frozen=True)
class CostTerm:
    """``weight · fn(stage)``, one named term of the objective (dimensionless)."""

    name: str
    weight: Union[float, str]
    fn: Callable[["Stage"], Any]


def integral(name: str, weight, integrand: Callable[[Points], Any]) -> CostTerm:
    """The cost term ``weight · ∫ integrand ds / D``: a mean along the path per mm of the
    straight-line distance, so that it behaves the same on maps of any size."""
    return CostTerm(name, weight, lambda st: st.integral(integrand) / st.param["D"])


@dataclass(frozen=True)
class Problem:
    """Variables, parameters, constraints and cost terms, in their vector order.

    The decision vector is ``variables``, then the model's states (N + 1 each) and
    controls (N each); the constraints are the model's continuity, then
    ``constraints`` in order, then ``path_constraints``.
    """

    variables: tuple
    parameters: tuple
    constraints: tuple
    path_constraints: tuple
    costs: tuple

    def extended(self, costs=(), constraints=()) -> "Problem":
        """This problem with extra cost terms and (path) constraints appended."""
        pc = tuple(c for c in constraints if isinstance(c, PathConstraint))
        gc = tuple(c for c in constraints if not isinstance(c, PathConstraint))
        names = [c.name for c in self.costs + tuple(costs)]
        names += [c.name for c in self.constraints + self.path_constraints + pc + gc]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"problem: names used twice: {sorted(dup)}")
        return Problem(self.variables, self.parameters, self.constraints + gc, self.path_constraints + pc,
                       self.costs + tuple(costs))


def _entry_mask(q: Query, s):
    return (s < q.entry_length).astype(float)


def standard_problem(model, *, clearance_cap: float, clearance_from: float, regulariser: float,
                     kappa_rate_max: float, max_length: float | None) -> Problem:
    """The NLP of the module docstring (units: mm, 1/mm²) for a kinematic ``model``
    (which sets the sizes of the ``start`` and ``target`` parameters)."""
    cap = clearance_cap

    def unrewarded(q: Query, s):
        # the first clearance_from mm are fixed by the entry pose and would pin c_min;
        # the last point is the target, whose clearance no path can change
        return ((s < max(q.entry_length, clearance_from)) | (s >= q.length - 1e-9)).astype(float)

    return Problem(
        variables=(Variable("L", MIN_LENGTH_MM, max_length if max_length is not None else MAX_LENGTH_MM),
                   Variable("cmin", -cap, cap)),
        parameters=(
            Parameter("start", lambda q, s: q.model.start_values(q.start), model.start_size),
            Parameter("target", lambda q, s: q.model.target_values(q.target), model.target_size),
            Parameter("alpha", lambda q, s: q.weights[0]),
            Parameter("beta", lambda q, s: q.weights[1]),
            Parameter("gamma", lambda q, s: q.weights[2]),
            Parameter("D", lambda q, s: q.distance),
            Parameter("waive", _entry_mask, "points"),
            Parameter("unrewarded", unrewarded, "points"),
        ),
        constraints=(
            Constraint("start", lambda st: st.model.start_residual(st.nodes, st.param["start"])),
            Constraint("target", lambda st: st.model.target_residual(st.nodes, st.param["target"])),
        ),
        path_constraints=(
            # the hard margin past the entry; the validator checks it densely
            PathConstraint("margin", lambda pt: pt.clearance + WAIVE_PENALTY_MM * pt.waive, lower="margin",
                           dense=False),
            # c_min is the smallest rewarded clearance
            PathConstraint("reward", lambda pt: pt.clearance + WAIVE_PENALTY_MM * pt.unrewarded - pt.var["cmin"],
                           dense=False, epigraph="cmin"),
        ),
        costs=(
            CostTerm("length", "alpha", lambda st: st.var["L"] / st.param["D"]),
            CostTerm("clearance", "beta", lambda st: -st.var["cmin"] / cap),
            integral("risk", "gamma", lambda pt: pt.risk),
            # ∫ (κ'/κ'max)² ds / D, exact for the piecewise-constant control
            CostTerm("regulariser", regulariser,
                     lambda st: st.h * ca.sumsqr(st.model.rates(st.controls)["kappa_rate"] / kappa_rate_max)
                     / st.param["D"]),
        ),
    )
