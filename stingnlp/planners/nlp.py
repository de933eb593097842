"""The risk-optimising NLP planner: the front end of :mod:`stingnlp.nlp`.

The problem (variables, constraints, named cost terms) is declared in
:mod:`stingnlp.nlp.problem`, the planar kinematic model (state (x, y, θ, κ), control κ',
exact per-interval propagation) in :mod:`stingnlp.nlp.models`, and the multiple-shooting
transcription that lays them out and builds one IPOPT solver per mesh size in
:mod:`stingnlp.nlp.transcription`.  This module plans with them: warm starts, the
refinement loop gated by the validator, the choice among solutions, replanning.

Cost (weights ``(α, β, γ)``; D = |target − start|, C = ``clearance_cap``)::

    J = α · L / D − β · c_min / C + γ · ∫ risk ds / D + ε · ∫ (κ'/κ'max)² ds / D
        + the terms of ``options.extra_costs``

The same J ranks solutions (``n_solutions > 1``) and fallback warm starts.
Constraints: start pose fixed (κ(0) = ``entry_curvature``, or free within ±κmax); target
position fixed; target heading free, fixed or in a range; the map box; κ, κ' bounds
everywhere (exact propagation); clearance ≥ margin at nodes and interval midpoints past
the entry; ``options.extra_constraints``.  After the solve the validator checks the dense
path (and every ``dense`` extra constraint is checked on it); where it fails the margin
grows by :data:`MARGIN_STEP_MM` (doubling) and the mesh is refined, and the NLP is solved
again, warm-started from the previous primal and dual solution.

Warm starts (``options.warm_start``), by default: arcs to the target (or, where none is
clear, the lattice search's cheapest path), kept when no other corridor can be cheaper
(:mod:`~stingnlp.planners.nlp_quick`), else the lattice search's cheapest corridors round
the components that the certificate left open (:mod:`~stingnlp.planners.corridors`), each solved, the lowest valid J
kept (deterministic); RG-RRT and globally-smooth guesses (``rng``) when no corridor gives one.

Solvers are built once per (map, probe, options, N) with start, target, weights and the
entry masks as NLP parameters, so a second query or :meth:`NLPPlanner.replan` builds
nothing.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import Target
from ..nlp.models import PlanarModel
from ..nlp.problem import Query, standard_problem
from ..nlp.refine import record_attempt, solve_or_retry_on_2n, solve_refined
from ..nlp.transcription import Attempt, Transcription
from ..path import Path, path_costs
from ..result import PlanResult, Status
from ..validate import validate
from ..weights import NLP_WEIGHTS, check_weights
from ._common import (Deadline, Stopwatch, TimeLimited, as_rng, check_ds, check_inputs, check_rng, finish, result,
                      starts_with)
from .nlp_options import WARM_STARTS, NLPOptions  # noqa: F401  (re-exported: the public options)
from .nlp_paths import _as_paths, _remainder, _with_corridors, exact_curve, same_homotopy
from .nlp_project import projected_replan

#: Mesh sizes are rounded up to a multiple of this many intervals, so that nearby
#: queries share a solver.
MESH_BUCKET = 8
#: First increase (mm) of the hard margin after the validator found a collision; each
#: further one doubles the increase and adds this again.
MARGIN_STEP_MM = 0.3
#: Evaluate the fields' Taylor data (values, gradients, Hessians at the iterate's field
#: points) in numpy (:attr:`~stingnlp.cspace.ConfigurationSpace.fields_data`, one
#: callback per iterate) rather than by CasADi's mapped derivative B-splines five times
#: per iterate, with ``derivatives="taylor"`` (as the 3-D NLP does).  Same iterates (J
#: to 1e-8); on coronal-straight (N = 32, 9 iterations) IPOPT's function evaluations
#: 12.9 -> 8.6 ms of a 23.4 -> 18.2 ms solve.
FIELD_DATA_NUMPY = True
#: Marks the end of the deterministic (corridor) warm starts in the candidate stream.
_END_GLOBAL = object()


@dataclass
class _QuickRoute:
    """The quick route of one query: its warm start (the arc, or the uncut search path)
    and, once its solution is certified or not, where other classes may still be cheaper."""

    guess: Any = None
    open_pixels: Any = None


class NLPPlanner(TimeLimited):
    """The NLP planner for one map and one probe, with its solvers cached by N.

    Parameters
    ----------
    cspace : ConfigurationSpace
    probe : Probe
    weights : (α, β, γ)
        Length, clearance and risk weights (non-negative, summing to 1).
    options : NLPOptions
    """

    def __init__(self, cspace, probe, *, weights=NLP_WEIGHTS, options: NLPOptions | None = None):
        if abs(probe.diameter - cspace.probe_diameter) > 1e-9:
            raise InputError(
                f"probe: expected the configuration space's diameter {cspace.probe_diameter:g} mm, "
                f"got {probe.diameter:g} mm"
            )
        self.cspace = cspace
        self.probe = probe
        self.weights = check_weights(weights)
        self.options = o = _check_options(options)
        self.model = PlanarModel(probe, cspace.extent, o.quadrature)
        try:
            self.problem = standard_problem(
                self.model, clearance_cap=o.clearance_cap, clearance_from=o.clearance_from, regulariser=o.regulariser,
                kappa_rate_max=probe.kappa_rate_max, max_length=probe.max_length,
            ).extended(o.extra_costs, o.extra_constraints)
        except ValueError as exc:
            raise InputError(f"options: expected extra terms with new names, got {exc}") from None
        self._solvers: dict[int, Transcription] = {}
        self._capped: dict[int, dict[int, Transcription]] = {}

    # ------------------------------------------------------------------ internals
    def _n_for(self, length: float) -> int:
        o = self.options
        n = int(np.clip(int(math.ceil(length / o.spacing)), o.n_min, o.n_max))
        return int(MESH_BUCKET * math.ceil(n / MESH_BUCKET))

    def transcription(self, n: int, max_iter: int | None = None) -> Transcription:
        """The (cached) transcription and solvers for N = ``n`` intervals; with IPOPT's
        iterations capped at ``max_iter`` rather than ``options.max_iter`` when given
        (the replan window's, cached apart)."""
        cache = self._solvers if max_iter is None else self._capped.setdefault(max_iter, {})
        if n not in cache:
            cache[n] = Transcription(self.problem, self.model, self.cspace.fields_function, n,
                                     max_iter=self.options.max_iter if max_iter is None else max_iter,
                                     tol=self.options.tol, derivatives=self.options.derivatives,
                                     ipopt=dict(self.options.ipopt), field_data=self._field_data(),
                                     stop=self.deadline_over, codegen=self.options.codegen)
        return cache[n]

    def _field_data(self):
        """The fields' numpy Taylor data for the transcriptions (:data:`FIELD_DATA_NUMPY`)."""
        return self.cspace.fields_data if FIELD_DATA_NUMPY and self.options.derivatives == "taylor" else None

    def _query(self, start, target, weights, length):
        return Query(start, target, tuple(weights), self.probe.diameter, float(length), self.model)

    def solve_window(self, start, join, guess, n, weights, kappa0, check, sw, lam, extra_pins, max_iter):
        """:func:`~stingnlp.nlp.refine.solve_refined` from ``start`` to the pose ``join``
        (a Target with a heading) with ``extra_pins`` too, the caller's ``check`` and
        IPOPT's iterations capped at ``max_iter``."""
        return solve_refined(
            self, guess, n, lambda g: self._query(start, join, weights, float(np.ravel(g["L"])[0])),
            lambda margin, backoff: {"margin": margin, "backoff": backoff},
            lambda g: self.model.pinned(join, kappa0, g) + list(extra_pins), check, sw, margin_step=MARGIN_STEP_MM,
            lam=lam, transcription=lambda n: self.transcription(n, max_iter=max_iter),
            retry_finer=False)      # a window that fails falls back to the whole remainder at once

    def _optimise(self, start, target, guess, n, weights, kappa0, ds, sw, lam=None):
        """Solve from ``guess`` (block values), then refine until the dense path passes
        the validator and the dense extra constraints (:func:`~stingnlp.nlp.refine.solve_refined`).

        Returns ``(path, report, attempt, broken)``: ``path`` is None when IPOPT failed;
        ``broken`` maps the dense extra constraints the path still breaks to how much.
        """
        def check(att, tr, query):
            path, report = finish(exact_curve(self.model.curve(att.values)), self.cspace, self.probe, start,
                                  target, ds=ds, method="nlp")
            dense = {k: getattr(path, k) for k in (*self.model.states, "s")}
            return path, report, tr.dense_violations(att, query, dense, self.cspace.fields_function)

        return solve_refined(
            self, guess, n, lambda g: self._query(start, target, weights, float(np.ravel(g["L"])[0])),
            lambda margin, backoff: {"margin": margin, "backoff": backoff},
            lambda g: self.model.pinned(target, kappa0, g), check, sw, margin_step=MARGIN_STEP_MM, lam=lam)

    def _score(self, path, start, target, weights) -> float:
        """J of a (warm-start) path: its mesh guess, c_min its smallest clearance (from
        its costs, computed here for a path without them, as the quick route's arc)."""
        tr = self.transcription(self._n_for(path.length))
        guess = self.model.guess(path, tr.n)
        cap = self.options.clearance_cap
        clear = (path.costs or path_costs(path, self.cspace, self.probe))["min_clearance"]
        guess["cmin"] = float(np.clip(clear, -cap, cap))
        return tr.terms(tr.pack(guess), tr.params(self._query(start, target, weights, path.length)))[0]

    # ------------------------------------------------------------------ public
    def plan(self, start, target, *, initial=None, rng=None, ds: float = 0.5, weights=None,
             entry_curvature: float | None = None, time_limit: float | None = None) -> PlanResult:
        """Plan from ``start`` to ``target``.

        Parameters
        ----------
        initial : PlanResult, Path or list of them, optional
            Warm starts.  Without one, the planner named by ``options.warm_start``
            (RG-RRT by default; seeds from ``rng``) provides up to ``options.n_guesses``.
        weights : (α, β, γ), optional
            Overrides the planner's weights for this query.
        entry_curvature : float or None
            κ(0); ``None`` leaves it free within ±κmax.
        time_limit : float or None
            Seconds for the query (None: no limit).  Each warm start is made and solved
            only while time is left, the trees get at most the time left, and IPOPT and
            the lattice search stop once it is spent
            (:class:`~stingnlp.planners._common.Deadline`); the best valid solution found
            by then is returned.  ``info["time_limited"]`` says whether anything was
            skipped or cut short (the message too).  A stage under way (the quick
            route's certificate, a validation, a solver's first build for a new mesh)
            runs to its end, so the query can overrun by one stage.
        """
        sw = Stopwatch()
        start, target = check_inputs(self.cspace, self.probe, start, target)
        weights = self.weights if weights is None else check_weights(weights)
        check_ds(ds)
        self._check_kappa0(entry_curvature)
        guesses = _as_paths(initial)
        with self.time_limited(time_limit, "plan") as deadline:
            return deadline.note(self._run(start, target, guesses, bool(guesses), as_rng(rng), ds, weights,
                                           entry_curvature, sw=sw, deadline=deadline))

    def _check_kappa0(self, k):
        if k is not None and not (isinstance(k, numbers.Real) and math.isfinite(k) and abs(k) <= self.probe.kappa_max):
            raise InputError(f"entry_curvature: expected |κ0| <= {self.probe.kappa_max:g}, got {k!r}")

    def replan(self, previous: PlanResult, new_start, *, rng=None, ds: float | None = None,
               entry_curvature: float | None = None, time_limit: float | None = None) -> PlanResult:
        """Replan from a new tip pose during insertion, warm-started from ``previous``.

        First the previous optimum is projected onto the tip (``options.replan_project``,
        :mod:`~stingnlp.planners.nlp_project`: bent the least to start there, not
        re-optimised, ``info["projected"]``) and returned if valid.  Else IPOPT:
        the previous solution's remaining part (from the point nearest the new tip)
        is the initial guess, with the multipliers of its :class:`Attempt`
        (``previous.info["attempt"]``); the solver is reused.  The tip is already inside
        the tissue, so its heading is not checked as an entry; the first ``diameter`` mm
        keep the entry rule (a perturbed tip may sit in the dilated margin), and κ(0) is
        free unless ``entry_curvature`` is given (e.g. the tip's measured curvature).
        First only ``options.replan_window`` mm are re-solved (the rest spliced on) where
        a junction qualifies.  When the warm replan fails, the previous query's other
        corridors are tried from the tip, then (``options.replan_fresh``) the tip is planned
        from as a fresh query, trees seeded from ``rng``.  ``time_limit`` (s), for a
        controller's loop: those fallbacks start only while time is left, the trees get
        at most the time left, and IPOPT and the lattice search stop once it is spent
        (:class:`~stingnlp.planners._common.Deadline`); ``info["time_limited"]`` says
        whether anything was skipped or cut short."""
        with self.time_limited(time_limit) as deadline:
            return deadline.note(self._replan(previous, new_start, rng, ds, entry_curvature, deadline))

    def _replan(self, previous, new_start, rng, ds, entry_curvature, deadline) -> PlanResult:
        sw = Stopwatch()
        if not isinstance(previous, PlanResult) or previous.path is None:
            raise InputError("previous: expected a result with a path to replan from, got none")
        start, target = check_inputs(self.cspace, self.probe, new_start, previous.target, entry=False)
        ds = previous.path.ds if ds is None else check_ds(ds)
        self._check_kappa0(entry_curvature)
        check_rng(rng)                      # (the generator only for fresh trees)
        weights = previous.info.get("weights", self.weights)
        plain = not (self.options.extra_costs or self.options.extra_constraints)
        if self.options.replan_project and plain:
            projected = projected_replan(self, previous, start, target, ds, entry_curvature, sw)
            if projected is not None:
                return projected
        if self.options.replan_window > 0 and plain:
            from .nlp_replan import local_replan

            local = local_replan(self, previous, start, target, ds, weights, entry_curvature, sw)
            if local is not None:
                return local
        att = previous.info.get("attempt")
        guess_path = _remainder(previous.path, start)
        lam = n = None
        if isinstance(att, Attempt) and self.options.replan_duals:
            n = att.n
            tr = self.transcription(n)
            if (att.lam_x.size, att.lam_g.size) == (tr.x.size, tr.g.size):   # the same problem
                from .nlp_replan import moved_duals_2d      # moved along s onto the remainder's mesh

                lam = moved_duals_2d(self, att, tr, previous.info.get("dual_path", previous.path), start, target)
        res = self._run(start, target, [guess_path], True, None, ds, weights, entry_curvature, sw=sw,
                        n_fixed=n, lam=lam)
        if res.ok:
            return _with_corridors(res, previous)
        # the neighbouring corridors of the previous query, from the tip on
        others = [_remainder(q, start) for q in previous.info.get("corridors", ())]
        if others and not deadline.over():
            near = self._run(start, target, others, True, None, ds, weights, entry_curvature, sw=sw,
                             deadline=deadline)
            near = replace(near, info=dict(near.info, attempts=res.info["attempts"] + near.info["attempts"]),
                           timings=dict(sw.timings))
            if near.ok:
                return _with_corridors(near, previous)
            res = near
        if not self.options.replan_fresh or deadline.over():
            return _with_corridors(res, previous)
        # the previous solution led nowhere from this tip: start over from new trees
        fresh = self._run(start, target, [], False, as_rng(rng), ds, weights, entry_curvature, sw=sw,
                          deadline=deadline)
        attempts = res.info["attempts"] + fresh.info["attempts"]
        if fresh.status is Status.NO_PATH and res.status is not Status.NO_PATH:
            fresh = res
        info = dict(fresh.info, attempts=attempts)
        return _with_corridors(replace(fresh, info=info, timings=dict(sw.timings)), previous)

    def _run(self, start, target, guesses, provided, rng, ds, weights, kappa0, sw, n_fixed=None, lam=None,
             deadline=None):
        """Optimise from each guess in turn; keep the best valid solution (lowest J).

        A generated guess in the same homotopy class as a solution already found (no
        obstacle pixel between the two curves) is skipped: IPOPT would only find the
        same local optimum again.  With a :class:`Deadline` (a replan's fallbacks), a
        guess is made and solved only while time is left.
        """
        deadline = deadline or Deadline(None)
        opts = self.options
        attempts = []
        solutions = []          # (path, report, attempt, initial)
        fallbacks = []          # valid warm starts for this query
        failures = set()
        last = None             # the last IPOPT attempt, for inspection when nothing was found

        global_ok = False
        corridors = []          # the corridor warm starts, kept for replanning
        quick = _QuickRoute()   # filled by _candidates (the guess) and _certified (the open pixels)
        for g in self._candidates(guesses, provided, rng, start, target, weights, ds, sw, attempts, corridors,
                                  quick, deadline):
            if deadline.over():
                attempts.append("time limit reached")
                break
            if g is _END_GLOBAL:
                if solutions:     # a valid optimum in some corridor: no random guesses
                    break
                global_ok = True  # later guesses are random: stop at n_solutions again
                continue
            gpath = g.path if isinstance(g, PlanResult) else g
            if (isinstance(g, PlanResult) and g.ok and not g.report.waived
                    and starts_with(g.path.kappa[0], kappa0, self.probe, g.path.ds)):
                # a warm start is a fallback only if it is valid for *this* query (and
                # starts with the pinned κ(0), if any)
                rep = validate(g.path, self.cspace, self.probe, start, target, ds=ds)
                if rep.ok:
                    fallbacks.append(replace(g, report=rep))
            # corridor warm starts are distinct by construction (also around high-risk tissue)
            random_guess = global_ok or opts.warm_start != "corridors"
            if not provided and random_guess and any(same_homotopy(self.cspace, gpath, s[0]) for s in solutions):
                attempts.append("skipped: same homotopy class as a solution")
                continue
            n = n_fixed or self._n_for(gpath.length)
            guess = self.model.guess(gpath, n)
            lam0 = lam
            if g is quick.guess and g.method == "arcs" and opts.quick_warm and lam is None:
                # the arc is close to the optimum: start the barrier small, on the warm solver
                with sw("build"):
                    tr = self.transcription(n)
                lam0 = (np.zeros(tr.x.size), np.zeros(tr.g.size))
            # a replan's fixed mesh (its multipliers) is not refined: its fallback is a fresh query
            n_max = opts.n_max if n_fixed is None else n
            path, report, att, broken = solve_or_retry_on_2n(
                lambda guess, m, lam: self._optimise(start, target, guess, m, weights, kappa0, ds, sw, lam),
                lambda m, gpath=gpath: self.model.guess(gpath, m), n, n_max, attempts, lam0, guess)
            last = att
            if not record_attempt(path, report, att, broken, attempts, failures):
                continue
            solutions.append((path, report, att, g))
            if g is quick.guess and self._certified(path, att, start, target, weights, sw, attempts, quick,
                                                                 g.method == "arcs"):
                break
            if len(solutions) >= opts.n_solutions and (global_ok or opts.warm_start != "corridors" or provided):
                break
        base_info = {"attempts": attempts, "weights": tuple(weights), "corridors": tuple(corridors)}
        if solutions:
            path, report, att, g = min(solutions, key=lambda s: s[2].objective)
            info = dict(base_info, ipopt_status=att.status, iterations=att.iterations, n_intervals=att.n,
                        margin=att.margin, solve_time=att.solve_time, objective=att.objective,
                        terms=self.transcription(att.n).terms(att.w, att.p)[1],
                        initial=g, solutions=len(solutions), attempt=att, curve=self.model.curve(att.values))
            return result(Status.SOLVED, path, report, "nlp", start, target, sw, info,
                          f"IPOPT {att.status} in {att.iterations} iterations")
        if last is not None:
            base_info["last_attempt"] = last
        if fallbacks:
            g = min(fallbacks, key=lambda f: self._score(f.path, start, target, weights))
            return result(Status.SOLVER_FAILURE, g.path, g.report, "nlp", start, target, sw, base_info,
                          f"IPOPT found no valid solution ({'; '.join(attempts)}); returning the valid "
                          f"{g.method} warm start as a fallback", fallback=True)
        if failures == {"failed"}:
            return result(Status.SOLVER_FAILURE, None, None, "nlp", start, target, sw, base_info,
                          f"IPOPT failed from every warm start ({'; '.join(attempts)}) and no valid fallback exists")
        what = ("IPOPT found the problem locally infeasible" if failures else
                "the time limit was reached first" if deadline.reached else "no warm start was found")
        return result(Status.NO_PATH, None, None, "nlp", start, target, sw, base_info,
                      f"no valid path: {what} ({'; '.join(attempts) or 'no attempts'})")

    def _certified(self, path, att, start, target, weights, sw, attempts, quick, path_is_arc=True) -> bool:
        """Whether the quick route's solution needs no corridor search (its J beats
        every other class's lower bound, :func:`~stingnlp.planners.nlp_quick.certify`);
        the pixels where other classes may still be cheaper go to ``quick.open_pixels``."""
        from .nlp_quick import certify

        with sw("certificate"):
            ok, open_pixels = certify(self.cspace, path, att.objective, target, weights,
                                      self._query(start, target, weights, path.length).distance)
        quick.open_pixels = open_pixels
        what = "arc" if path_is_arc else "search path"
        attempts.append(f"{what}: certified, no cheaper corridor" if ok else f"{what}: not certified, corridor search")
        return ok

    def _candidates(self, guesses, provided, rng, start, target, weights, ds, sw, attempts, corridors, quick,
                    deadline):
        yield from guesses
        if provided:
            return
        from .bezier import BezierOptions, plan_globally_smooth
        from .corridors import corridor_warm_starts
        from .rgrrt import RGRRTOptions, plan_rgrrt

        tree_time_limit = {plan_rgrrt: RGRRTOptions().time_limit, plan_globally_smooth: BezierOptions().time_limit}

        o = self.options
        quick_ok = o.warm_start == "corridors" and o.quick and not (o.extra_costs or o.extra_constraints) and weights[0] > 0
        if quick_ok:
            from .nlp_quick import arc_guess

            with sw("warm_start"):
                arc = arc_guess(self.cspace, self.probe, start, target, ds)
            if arc is not None:
                quick.guess = arc
                yield arc
        if self.options.warm_start == "corridors" and not deadline.over():
            uncut = None
            try:
                if quick_ok and quick.guess is None:
                    # no clear arc: the lattice search's cheapest path starts the quick route instead
                    with sw("warm_start"):
                        one = corridor_warm_starts(self.cspace, self.probe, start, target, k=1, weights=weights,
                                                   options=self.options.search, ds=ds, max_searches=1,
                                                   deadline=deadline)
                    if one:
                        uncut = one[0]
                        quick.guess = uncut
                        corridors.append(uncut)
                        yield uncut
                with sw("warm_start"):
                    # with a valid quick solution, only round the components its certificate left open
                    open_pixels = quick.open_pixels
                    found = [] if deadline.over() else corridor_warm_starts(
                        self.cspace, self.probe, start, target, k=self.options.corridors, weights=weights,
                        options=self.options.search, ds=ds, open_pixels=open_pixels, uncut=uncut, deadline=deadline)
            except InputError as exc:  # a replanning tip rejected as an entry
                attempts.append(f"no corridor warm start: {exc}")
                found = []
            attempts.append(f"corridors:{len(found)}")
            found = [f for f in found if f is not uncut]      # the uncut path was solved already
            corridors.extend(found)
            yield from found
            yield _END_GLOBAL
        order = {"rgrrt": [plan_rgrrt], "globally-smooth": [plan_globally_smooth],
                 "both": [plan_rgrrt, plan_globally_smooth],
                 "corridors": [plan_rgrrt, plan_globally_smooth]}[self.options.warm_start]
        # the guesses need not meet a target heading: the NLP imposes it
        free = Target(target.x, target.y, tolerance=target.tolerance)
        for k in range(self.options.n_guesses):
            if deadline.over():
                return
            seed = int(rng.integers(2**31))
            plan_tree = order[k % len(order)]
            try:
                with sw("warm_start"):     # the tree's own budget, or the time left when less
                    g = plan_tree(self.cspace, self.probe, start, free, rng=seed, ds=ds,
                                  time_limit=deadline.budget(tree_time_limit[plan_tree]))
            except InputError as exc:  # a replanning tip that the tree planners reject as an entry
                attempts.append(f"no warm start: {exc}")
                return
            attempts.append(f"{g.method}:{g.status.value}")
            if g.path is not None:
                yield g


def _check_options(options) -> NLPOptions:
    """``options`` as an :class:`NLPOptions` (None: the defaults)."""
    if options is None:
        return NLPOptions()
    if not isinstance(options, NLPOptions):
        raise InputError(f"options: expected a NLPOptions or None, got {type(options).__name__}")
    if options.kappa_reserve not in (None, 0, 0.0):
        raise InputError(f"kappa_reserve: the 2-D planner keeps no curvature reserve (its replans leave κ(0) "
                         f"free), expected None or 0, got {options.kappa_reserve!r}")
    return options


def planner_for(cspace, probe, options: NLPOptions | None = None) -> NLPPlanner:
    """The cached :class:`NLPPlanner` of a map and probe (solvers built once)."""
    # in the map's own cache (stingnlp.mapcache), so that the solvers go when the map
    # goes; no options and NLPOptions() are the same planner
    opts = _check_options(options)
    return cspace.cache(("nlp_planner", probe, opts), lambda: NLPPlanner(cspace, probe, options=opts))


def plan_nlp(cspace, probe, start, target, *, initial=None, rng=None, ds: float = 0.5,
             weights=NLP_WEIGHTS, entry_curvature: float | None = None,
             options: NLPOptions | None = None, time_limit: float | None = None) -> PlanResult:
    """Plan a risk-optimised, curvature- and curvature-rate-bounded path (see module doc).

    The solvers are cached per (cspace, probe, options), so repeated calls on one map
    reuse them.  Returns SOLVED with a validated path, SOLVER_FAILURE with a valid
    warm start as ``fallback`` when IPOPT found nothing valid, or NO_PATH.
    ``result.info`` holds the solve's :class:`~stingnlp.nlp.Attempt` (``"attempt"``),
    J and its named terms (``"objective"``, ``"terms"``) and the dense evaluator of the
    solved curve (``"curve"``: s ↦ (x, y, θ, κ)).  ``time_limit`` (s) bounds the query
    (:meth:`NLPPlanner.plan`).  On a 3-D ``Volume`` it plans with
    :func:`stingnlp.planners.nlp3d.plan_nlp3d` (the same problem, the spatial model).
    """
    if len(getattr(cspace, "shape", ())) == 3:      # a Volume: the same NLP with the spatial model
        from .nlp3d import plan_nlp3d

        if entry_curvature is not None:
            raise InputError(f"entry_curvature: expected None for a 3-D volume, got {entry_curvature!r}")
        return plan_nlp3d(cspace, probe, start, target, initial=initial, rng=rng, ds=ds, weights=weights,
                          options=options, time_limit=time_limit)
    check_inputs(cspace, probe, start, target)
    return planner_for(cspace, probe, options).plan(start, target, initial=initial, rng=rng, ds=ds,
                                                    weights=weights, entry_curvature=entry_curvature,
                                                    time_limit=time_limit)
