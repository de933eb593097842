"""Settings of the NLP planner (:class:`NLPOptions`), 2-D and 3-D: a frozen,
self-checking dataclass; bad values are :class:`~stingnlp.errors.InputError`."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from ..errors import InputError
from ..nlp.models import GAUSS_POINTS
from ..nlp.problem import Constraint, CostTerm, PathConstraint

#: Values of :attr:`NLPOptions.warm_start`.
WARM_STARTS = ("corridors", "rgrrt", "globally-smooth", "both")


@dataclass(frozen=True)
class NLPOptions:
    """Settings of the NLP planner."""

    #: target mesh spacing (mm); N = clip(ceil(L_guess / spacing), n_min, n_max), rounded up to MESH_BUCKET.
    #: 4 mm and at least 16 intervals (were 2 mm and 24, the first cut's): on the 36
    #: feasible benchmark cases without a long detour, interleaved in one process, all
    #: valid, IPOPT time 0.69x and the query 0.85x (medians per case), J within 4e-4
    #: (median 0.9998x: the coarser mesh's own optimum), risk median 1.000x, at most
    #: 1.032x; 3 mm (N = 24 on axial/default) met a margin that did not fit, which the
    #: refinement loop now survives (:data:`stingnlp.nlp.refine.RETRY_FINER`); 6 mm and
    #: 8: 0.63x and 0.84x, risk up to 1.063x.  The propagation over an interval is exact,
    #: so the mesh only limits the shape of κ(s) and where clearance is held (nodes and
    #: midpoints; the validator and the refinement loop see between them)
    spacing: float = 4.0
    #: smallest and largest N
    n_min: int = 16
    n_max: int = 192
    #: hard clearance margin (mm) from the smooth signed distance at mesh points
    margin: float = 0.3
    #: clearance above which the β term stops rewarding more (mm)
    clearance_cap: float = 8.0
    #: the β term rewards the smallest clearance over s ≥ clearance_from (mm): the
    #: entry region is fixed by the start pose (and the end by the target) and would
    #: otherwise pin c_min whatever the path does in between
    clearance_from: float = 10.0
    #: weight of the ∫(κ'/κ'max)² ds / D regulariser
    regulariser: float = 1e-3
    #: how many refinements (margin × 2 and N × 2) after a dense-check failure
    refinements: int = 2
    #: IPOPT iteration limit and tolerance (1e-5: on the 39 feasible benchmark cases
    #: 0.91x the iterations of 1e-6, J within 1.2e-4 relative (median 4e-6), the same
    #: meshes and refinements, every path valid)
    max_iter: int = 400
    tol: float = 1e-5
    #: further IPOPT settings of the solvers (name → value, over the transcription's
    #: defaults; kept as a sorted tuple of pairs so that the options stay hashable)
    ipopt: object = ()
    #: how the solvers' derivatives are made (:data:`stingnlp.nlp.transcription.DERIVATIVES`):
    #: "taylor" (exact, the fields' Taylor data in one SX graph) took 0.86-0.88x the IPOPT time
    #: of "mx" on the benchmark cases, with the same iterates (J equal to 1e-14)
    derivatives: str = "taylor"
    #: whether the solvers' SX functions run as compiled C (:mod:`stingnlp.nlp.codegen`,
    #: with ``derivatives="taylor"``; the same results bit for bit): "cached" (the
    #: default) uses what the per-installation cache holds, "compile" compiles what it
    #: lacks first (seconds per mesh, once per installation), "off" never
    codegen: str = "cached"
    #: which planner makes the warm starts when none is given: "corridors" (the
    #: default: the lattice search's ``corridors`` cheapest distinct homotopy classes,
    #: deterministic; every one is solved and the best valid optimum by J kept; only
    #: when none gives a valid optimum, RG-RRT and globally-smooth guesses follow),
    #: "rgrrt", "globally-smooth", or "both" (alternating, RG-RRT first)
    warm_start: str = "corridors"
    #: with "corridors": first solve from the single arc through the target (where no arc
    #: is clear, from the lattice search's cheapest path) and skip the corridor search,
    #: or its cuts round the components settled, when no other class can be cheaper
    #: (:mod:`~stingnlp.planners.nlp_quick`)
    quick: bool = True
    #: solve the quick route's arc with the warm solver (zero multipliers): the barrier
    #: starts at 1e-4 and the arc is kept 1e-6 off the bounds (fewer IPOPT iterations)
    quick_warm: bool = True
    #: homotopy classes (corridors) asked of :func:`~stingnlp.planners.corridors.corridor_warm_starts`
    corridors: int = 3
    #: lattice-search settings for the corridors (:class:`~stingnlp.planners.search.SearchOptions`;
    #: None: its defaults)
    search: object = None
    #: random warm-start guesses (seeds) tried at most: guesses are drawn one at a time
    #: and a further one is only drawn while fewer than ``n_solutions`` valid solutions
    #: exist (with "corridors": after the corridors, only while none is valid)
    n_guesses: int = 3
    #: valid solutions to collect before keeping the best (by J).  1 (the default)
    #: returns the first valid optimum, which is what every extra guess in the same
    #: homotopy class converges to anyway (measured on the regression cases); raise it
    #: for a best-of-k over guesses that find other classes (other sides of an obstacle)
    n_solutions: int = 1
    #: warm-start :meth:`NLPPlanner.replan` with the previous solution's multipliers too
    replan_duals: bool = True
    #: :meth:`NLPPlanner.replan` re-solves only this much (mm) of the previous path from
    #: the tip and splices the rest on (:mod:`~stingnlp.planners.nlp_replan`); 0: the
    #: whole remainder every time
    replan_window: float = 30.0
    #: when the warm replan fails, plan again from new warm-start trees
    replan_fresh: bool = True
    #: :meth:`NLPPlanner.replan` first bends the previous optimum to start at the tip
    #: (:mod:`~stingnlp.planners.nlp_project`: feasibility restored, not re-optimised) and
    #: returns it when it is valid; False: IPOPT re-optimises every replan
    replan_project: bool = True
    #: curvature kept in reserve for the path follower, a fraction r of κmax: a plan's
    #: curvature is held to (1 - r)·κmax so that a replan from a tip off the path, whose
    #: κ(0) is the probe's (it cannot jump), has r·κmax to correct with; replans use the
    #: full κmax, and where no plan keeps the reserve the plan is made at the full κmax
    #: (``info["kappa_reserve"]`` says which).  None: the planner's default, 3-D
    #: :data:`stingnlp.planners.nlp3d.KAPPA_RESERVE`; the 2-D planner, whose replans leave
    #: κ(0) free, takes None or 0 only
    kappa_reserve: float | None = None
    #: Gauss–Legendre points per interval for the position quadrature
    quadrature: int = GAUSS_POINTS
    #: extra named cost terms (:class:`stingnlp.nlp.CostTerm`, e.g. from
    #: :func:`stingnlp.nlp.integral`), added to J with their weights
    extra_costs: tuple = ()
    #: extra constraints (:class:`stingnlp.nlp.PathConstraint` at every field point,
    #: also checked on the dense path, or :class:`stingnlp.nlp.Constraint` on the stage)
    extra_constraints: tuple = ()

    def __post_init__(self):
        if self.warm_start not in WARM_STARTS:
            raise InputError(f"warm_start: expected one of {', '.join(map(repr, WARM_STARTS))}, "
                             f"got {self.warm_start!r}")
        for name, lo in (("spacing", 0.0), ("clearance_cap", 0.0), ("tol", 0.0)):
            _real(name, getattr(self, name), lo, strict=True)
        for name in ("margin", "clearance_from", "regulariser", "replan_window"):
            _real(name, getattr(self, name), 0.0)
        for name, lo in (("n_min", 1), ("n_max", 1), ("max_iter", 1), ("n_guesses", 1), ("n_solutions", 1), ("corridors", 1),
                         ("quadrature", 1), ("refinements", 0)):
            v = getattr(self, name)
            if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < lo:
                raise InputError(f"{name}: expected an integer >= {lo}, got {v!r}")
        if self.kappa_reserve is not None:
            _real("kappa_reserve", self.kappa_reserve, 0.0)
            if not self.kappa_reserve < 1.0:
                raise InputError(f"kappa_reserve: expected a fraction of κmax in [0, 1), got {self.kappa_reserve!r}")
        if self.n_min > self.n_max:
            raise InputError(f"n_min, n_max: expected n_min <= n_max, got {self.n_min}, {self.n_max}")
        from ..nlp.transcription import DERIVATIVES

        if self.derivatives not in DERIVATIVES:
            raise InputError(f"derivatives: expected one of {', '.join(map(repr, DERIVATIVES))}, "
                             f"got {self.derivatives!r}")
        from ..nlp.codegen import MODES

        if self.codegen not in MODES:
            raise InputError(f"codegen: expected one of {', '.join(map(repr, MODES))}, got {self.codegen!r}")
        ip = dict(self.ipopt) if isinstance(self.ipopt, (dict, tuple, list)) else None
        if ip is None or not all(isinstance(k, str) for k in ip):
            raise InputError(f"ipopt: expected a dict of IPOPT settings, got {self.ipopt!r}")
        object.__setattr__(self, "ipopt", tuple(sorted(ip.items())))
        if self.search is not None:
            from .search import SearchOptions

            if not isinstance(self.search, SearchOptions):
                raise InputError(f"search: expected a SearchOptions or None, got {self.search!r}")
        for name, kinds in (("extra_costs", (CostTerm,)), ("extra_constraints", (PathConstraint, Constraint))):
            v = getattr(self, name)
            items = tuple(v) if isinstance(v, (list, tuple)) else None
            if items is None or not all(isinstance(c, kinds) for c in items):
                want = " or ".join(k.__name__ for k in kinds)
                raise InputError(f"{name}: expected a list of {want}, got {v!r}")
            object.__setattr__(self, name, items)   # a tuple, so that the options stay hashable


def _real(name, v, lo, strict=False):
    ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and (v > lo if strict else v >= lo)
    if not ok:
        raise InputError(f"{name}: expected a finite number {'>' if strict else '>='} {lo:g}, got {v!r}")


