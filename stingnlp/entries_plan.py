"""The planning half of the entry search (:mod:`stingnlp.entries`), shared by 2-D and 3-D:
dominated candidates dropped, the best planned in parallel by
:func:`stingnlp.batch.plan_many` with :func:`plan_entry` (the NLP with deterministic warm
starts only and a per-candidate budget), spares for those without a valid path, the
ranking and its Pareto front.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from functools import lru_cache

import numpy as np

from .errors import InputError

ENTRY_METHOD = "nlp-entry"
#: Rounds of planning at most.  The first plans the best ``top`` and
#: ⌈``top`` · SPARE_SHARE⌉ spares (one process pool: a second round pays the workers'
#: start-up and solver builds again); a later one as many of the next kept candidates as
#: the rounds before fell short of ``top`` valid paths.
MAX_ROUNDS = 3
#: Share of spares planned with the first round (a fifth of the best 20 on the bundled
#: coronal map have no corridor).
SPARE_SHARE = 0.25
#: Kept candidates whose entry pose is checked (as a multiple of ``top``): the spares.
SPARE_FACTOR = 3
#: Lattice-search budget (node expansions per refinement level) of one candidate's
#: corridors: a deterministic per-candidate budget.  On the bundled coronal map the
#: best 20 candidates' first searches take 9–494 expansions; an entry with no corridor
#: spent its 5 s time limit (10 198 expansions) before this budget.
ENTRY_EXPANSIONS = 2000
#: Corridors (homotopy classes) per 2-D candidate.  One: on the bundled coronal map
#: (the default case's target, max angle 0.35) the 20 best entries and the top 8
#: objectives were the same with 1 and 3 (the planner's default), in 3.3 s against 9.0 s
#: in one process; a cheaper class than the first is rare next to the best entries.
ENTRY_CORRIDORS = 1
#: IPOPT iterations and refinements per 3-D candidate: a deterministic budget (a
#: candidate that needs more is ranked out; the spares stand in).  On the bundled volume
#: the candidates without a path cost 16 s each at 200 iterations, 4 of 25, under load 6
#: (64 of 150 worker-seconds); the best entry is the same at 100, 200 and 400.
ENTRY_MAX_ITER_3D = 100
ENTRY_REFINEMENTS_3D = 0
#: The planner, with its default options, for candidates left without a path by their
#: budget although their bound beats the best objective found (at most RESCUE_MAX).
RESCUE_METHOD = "nlp"
RESCUE_MAX = 8


def _keep(positions, bound, spacing, need, pose_ok):
    """Best bound first: a candidate within ``spacing`` of a kept one with a better bound
    is dominated (nearly the same entry, no better bound) and dropped, and so is one of
    the first ``need`` kept whose pose ``pose_ok(k)`` refuses (its heading leaves through
    ``avoid``; it dominates nothing).  Returns the kept mask and the indices of the
    first ``need`` kept, best first (the rest are kept without the pose check: only
    their bounds are used)."""
    from scipy.spatial import cKDTree

    order = np.argsort(bound, kind="stable")
    kept = np.zeros(len(bound), bool)
    dominated = np.zeros(len(bound), bool)
    tree = cKDTree(positions)
    radius = spacing * (1.0 - 1e-9)         # strictly closer than ``spacing``
    chosen: list[int] = []
    for k in order:
        if not math.isfinite(bound[k]):
            break
        if dominated[k] or (len(chosen) < need and not pose_ok(k)):
            continue
        kept[k] = True
        chosen.append(int(k))
        if radius > 0:
            dominated[tree.query_ball_point(positions[k], radius)] = True
    return kept, chosen[:need]


def _pareto(rows):
    front = []
    for r in rows:
        dominated = any(o["risk"] <= r["risk"] and o["length"] <= r["length"] and
                        (o["risk"] < r["risk"] or o["length"] < r["length"]) for o in rows)
        if not dominated:
            front.append(r["rank"])
    return front


# ---------------------------------------------------------------------- planning
def plan_entry(space, probe, start, target, *, rng=None, ds: float = 0.5):
    """The NLP for one entry candidate, without random fallbacks (:data:`ENTRY_METHOD`).

    2-D: the lattice search's :data:`ENTRY_CORRIDORS` cheapest corridors
    (:func:`~stingnlp.planners.corridors.corridor_warm_starts`, deterministic, at most
    :data:`ENTRY_EXPANSIONS` expansions per search) are the only warm starts, each solved
    and the best valid optimum by J kept; without a corridor the
    result is NO_PATH at once.  3-D: the 3-D NLP with :func:`entry_options3d`, warm-started
    only by the deterministic turn-then-line curve
    (:func:`stingnlp.entries3d.turn_line_guess`), no smooth3d trees.  Returns a :class:`~stingnlp.result.PlanResult`.
    """
    from .planners.nlp import plan_nlp
    from .result import PlanResult, Status

    if len(space.shape) == 3:
        from .entries3d import turn_line_guess
        from .planners.rrt3d import check_inputs3d

        start, target = check_inputs3d(space, probe, start, target)
        guess = turn_line_guess(start, target, probe.rmin, ds)
        if guess is None:
            return PlanResult(Status.NO_PATH, None, None, "nlp", start, target,
                              message="the target is inside the entry's turning circles")
        return plan_nlp(space, probe, start, target, initial=guess, rng=rng, ds=ds, options=entry_options3d())
    from .planners._common import check_inputs
    from .planners.corridors import corridor_warm_starts

    start, target = check_inputs(space, probe, start, target)
    t0 = time.perf_counter()
    found = corridor_warm_starts(space, probe, start, target, k=ENTRY_CORRIDORS, ds=ds,
                                 options=_entry_search_options())
    if not found:
        return PlanResult(Status.NO_PATH, None, None, "nlp", start, target,
                          {"warm_start": time.perf_counter() - t0},
                          message="the lattice search found no curvature-bounded corridor from this entry "
                                  "(entry search: no random fallbacks)")
    res = plan_nlp(space, probe, start, target, initial=found, rng=rng, ds=ds, options=entry_options())
    return PlanResult(res.status, res.path, res.report, res.method, res.start, res.target,
                      dict(res.timings, corridors=time.perf_counter() - t0 - res.time), res.info, res.message,
                      res.fallback)


@lru_cache(maxsize=None)
def entry_options():
    """2-D NLP options of :func:`plan_entry`: the defaults with :data:`ENTRY_CORRIDORS`
    corridors, every one solved (``n_solutions``; the warm starts are given, so the
    planner stops at ``n_solutions`` valid ones) and the best by J kept."""
    from .planners.nlp import NLPOptions

    return NLPOptions(corridors=ENTRY_CORRIDORS, n_solutions=ENTRY_CORRIDORS)


@lru_cache(maxsize=None)
def _entry_search_options():
    from .planners.search import SearchOptions

    return SearchOptions(max_expansions=ENTRY_EXPANSIONS)


@lru_cache(maxsize=None)
def entry_options3d():
    """3-D NLP options of :func:`plan_entry`: the 3-D planner's defaults with the
    per-candidate budget :data:`ENTRY_MAX_ITER_3D`, :data:`ENTRY_REFINEMENTS_3D`."""
    from dataclasses import replace

    from .planners.nlp3d import DEFAULT_OPTIONS

    return replace(DEFAULT_OPTIONS, max_iter=ENTRY_MAX_ITER_3D, refinements=ENTRY_REFINEMENTS_3D)


@contextmanager
def _entry_method():
    """:data:`ENTRY_METHOD` registered while the search plans (worker processes get the
    parent's registered methods), and removed afterwards unless it was there before."""
    from .planners import registry

    before = ENTRY_METHOD in registry.methods(None)
    registry.register(ENTRY_METHOD, ("stingnlp.entries_plan",), "plan_entry",
                      "the NLP with deterministic warm starts only, for the entry search", dims=(2, 3))
    try:
        yield ENTRY_METHOD
    finally:
        if not before:
            registry._METHODS.pop(ENTRY_METHOD, None)


def plan_ranked(space, probe, target, position, cand, bound, *, entry, query, top, spacing, weights, method,
                out_dir, workers, progress, timings, rounds=MAX_ROUNDS):
    """Keep the non-dominated candidates, plan the best ``top`` (and spares for those
    without a valid path, up to :data:`MAX_ROUNDS` rounds) and rank them: the part of
    :func:`search_entries` shared by 2-D and 3-D.

    ``target`` is the query's target, ``position`` its coordinates; ``entry(k)`` is
    candidate k's start (a list), ``query(k)`` its plan_many query; ``rounds`` the rounds
    of planning at most.  A candidate whose pose ``space.check_query`` refuses (its
    heading leaves through ``avoid``) is not planned.
    Returns the :class:`EntrySearch`.
    """
    from .batch import plan_many
    from .entries import EntrySearch

    def pose_ok(k):
        try:
            space.check_query(tuple(entry(k)), target, probe)
        except InputError:
            return False
        return True

    t1 = time.perf_counter()
    positions = np.column_stack([cand[a] for a in ("x", "y", "z")[:len(position)]])
    kept, chosen = _keep(positions, bound, spacing, SPARE_FACTOR * top, pose_ok)
    t2 = time.perf_counter()
    queries, records = [], []
    with _entry_method() if method is None else _null(method) as m:
        for _ in range(rounds):
            need = top - sum(1 for r in records if r["ok"])
            need += int(math.ceil(top * SPARE_SHARE)) if not queries else 0
            new = chosen[len(queries):len(queries) + need]
            if need <= 0 or not new:
                break
            queries += [dict(query(k), method=m, name=f"entry{len(queries) + n + 1:02d}") for n, k in enumerate(new)]
            if out_dir is not None:     # earlier rounds' records are read back (resume), not planned again
                records = plan_many(queries, workers=workers, out_dir=out_dir, progress=progress)
            else:
                records += plan_many(queries[len(records):], workers=workers, progress=progress)
        records = _rescue(queries, records, [float(bound[k]) for k in chosen[:len(queries)]], weights, m,
                          out_dir=out_dir, workers=workers, progress=progress)
    t3 = time.perf_counter()
    planned_idx = chosen[:len(queries)]
    rows, failed = [], []
    for k, rec in zip(planned_idx, records):
        if not rec["ok"]:
            failed.append({"entry": entry(k), "bound": float(bound[k]), "status": rec["status"],
                           "message": rec["message"], "time": rec.get("time", {}), "worker": rec.get("worker")})
            continue
        c = rec["costs"]
        rows.append({"entry": entry(k), "angle": float(cand["angle"][k]), "bound": float(bound[k]),
                     "objective": objective(weights, c), "risk": c["risk"],
                     "length": c["length"], "max_kappa": c["max_kappa"],
                     "min_clearance": c["min_clearance"], "record": rec})
    rows.sort(key=lambda r: r["objective"])
    for n, r in enumerate(rows):
        r["rank"] = n + 1
    planned = np.zeros(len(bound), bool)
    planned[planned_idx] = True
    rest = bound[kept & ~planned]
    certified = bool(rows) and (rest.size == 0 or rows[0]["objective"] <= float(np.min(rest)))
    cand.update(bound=bound, reachable=np.isfinite(bound), kept=kept, planned=planned)
    timings = dict(timings, keep=t2 - t1, plan=t3 - t2)
    return EntrySearch(tuple(float(v) for v in position), tuple(weights), cand, rows, failed, _pareto(rows),
                       certified, timings)


def objective(weights, costs) -> float:
    """W = α·length + γ·∫risk ds (weighted mm) of a path's ``costs``: the entries' ranking."""
    return weights[0] * costs["length"] + weights[2] * costs["risk"]


def _rescue(queries, records, bounds, weights, method, *, out_dir, workers, progress):
    """Plan again, with the full default planner (:data:`RESCUE_METHOD`: every warm start,
    the default budgets), the candidates that ``method`` left without a valid path
    although their bound is below the best objective found: the entry search's budget
    must not rank out the entry that may be the best.  Returns ``records`` with those
    that now have a valid path replaced."""
    from .batch import plan_many

    if method != ENTRY_METHOD:
        return records
    best = min((objective(weights, r["costs"]) for r in records if r["ok"]), default=math.inf)
    retry = [i for i, r in enumerate(records) if not r["ok"] and bounds[i] < best][:RESCUE_MAX]
    if not retry:
        return records
    again = plan_many([dict(queries[i], method=RESCUE_METHOD, name=queries[i]["name"] + "-rescue") for i in retry],
                      workers=workers, out_dir=out_dir, progress=progress)
    records = list(records)
    for i, rec in zip(retry, again):
        if rec["ok"]:
            records[i] = rec
    return records


@contextmanager
def _null(value):
    yield value


def check_top(top) -> None:
    if not (isinstance(top, int) and not isinstance(top, bool) and top >= 1):
        raise InputError(f"top: expected an integer >= 1, got {top!r}")


__all__ = ["plan_entry", "plan_ranked", "ENTRY_METHOD", "entry_options", "entry_options3d"]
