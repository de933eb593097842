"""Solve, validate, refine: the loop every NLP front end runs (2-D and 3-D alike).

One solve from a warm start rarely settles it: the validator checks the *dense* path,
and the NLP only holds its constraints at mesh and field points.  So after each solve

- a path that collides between field points gets a larger margin
  (``margin + m``, ``m`` → ``2m + margin_step``), warm-started from the primal and dual
  solution;
- any other violation (or a collision that persists) gets a finer mesh (N → 2N up to
  ``options.n_max``; the solution is resampled, the multipliers dropped);
- a dense extra constraint broken between points is tightened by twice the excess
  (its ``backoff``),

until the path is valid or ``options.refinements`` re-solves are spent.  With
``retry_finer`` (the 2-D front end), a re-solve with a grown margin that IPOPT fails
(the margin does not fit a narrow passage) is replaced by the collided solution refined
on 2N at the margin it was solved with, and where the loop still ends without a valid
path after a collision, the first collided solution is solved once more on 2N at the
first margin (:data:`RETRY_FIRST_COLLISION`).  :func:`solve_or_retry_on_2n` wraps a front
end's whole loop: a warm start on which IPOPT fails is solved once more on 2N.  The front
end supplies what differs between models: how to turn a solution into a validated path.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

#: A solve warm-started from a previous solution's multipliers (a replan) first puts the
#: epigraph variables (c_min) at the smallest of their rows, with the multipliers
#: stationarity asks for (:meth:`~stingnlp.nlp.transcription.Transcription.seat_epigraphs`):
#: the previous c_min may be the clearance of a point already passed.  On the replans of
#: ``benchmarks/compare3d.py`` (its tip on each of the 20 cases that replan validly, run
#: twice): IPOPT iterations 386 -> 288, fewer on 14 cases (r35_01 11 -> 3, r80_01
#: 10 -> 3), 1-2 more on 4.
SEAT_EPIGRAPHS = True
#: Default of ``retry_finer`` (module doc; the 3-D front end passes False: not measured
#: there).  On ``axial/default`` at N = 24 (a 3 mm mesh) the first solve collided between
#: field points, the margin + 0.3 mm did not fit the passage (IPOPT: infeasible), and so
#: did every other warm start's: NO_PATH on a case solved at N = 16 and 40.
RETRY_FINER = True
#: A warm start on which IPOPT fails (e.g. reports local infeasibility) is solved once
#: more on twice the mesh before the next warm start (:func:`solve_or_retry_on_2n`).
#: 3-D: ``compare3d.py``'s replan of r80_04_behind (κ(0)
#: pinned at 0.99 κmax, 47 mm left): IPOPT reported N = 8 infeasible from the previous
#: curve, from the quick arc and from RG-RRT's tree (6.0 s, no path), where N = 16
#: solves from the previous curve in 0.07 s.
RETRY_FAILED_ON_2N = True
#: Where the loop ends without a valid path after a collision (a grown margin that does
#: not fit, or collisions that persist), the first collided solution is solved once more
#: on 2N at the first margin (with ``retry_finer``): the collision was the mesh's, not
#: the margin's.  On the fresh cases' axial held01_detour_r35 (201 mm, 0.88 mm to spare),
#: the replan from the tip moved 1 mm to the −θ side: N = 56 collided, the margin grew
#: to 0.6 and 1.2 mm and collided or did not fit, where N = 112 at 0.3 mm is valid.
#: It runs only where the loop gives no valid path, so every path it gave before is unchanged.
RETRY_FIRST_COLLISION = True


def solve_refined(planner: Any, guess: dict, n: int, query: Callable[[dict], Any],
                  settings: Callable[[float, dict], dict], pinned: Callable[[dict], Any],
                  check: Callable[[Any, Any, Any], tuple], sw: Any, *, margin_step: float,
                  lam: Any = None, transcription: Callable[[int], Any] | None = None,
                  retry_finer: bool = RETRY_FINER) -> tuple:
    """Run the refinement loop (module doc) for one warm start; with ``retry_finer``,
    where it ends without a valid path after a collision, once more from the first
    collided solution on 2N at the first margin (:data:`RETRY_FIRST_COLLISION`).

    Parameters and returns as :func:`_refine`.
    """
    out, first = _refine(planner, guess, n, query, settings, pinned, check, sw, margin_step=margin_step,
                         lam=lam, transcription=transcription, retry_finer=retry_finer)
    if _valid(out) or first is None or not (retry_finer and RETRY_FIRST_COLLISION) \
            or 2 * first[1] > planner.options.n_max:
        return out
    values, n0 = first
    again, _ = _refine(planner, dict(values, **planner.model.resize(values, 2 * n0)), 2 * n0, query, settings,
                       pinned, check, sw, margin_step=margin_step, transcription=transcription,
                       retry_finer=retry_finer)
    return again if _valid(again) else out


def _valid(out) -> bool:
    """Whether a loop's ``(path, report, attempt, broken)`` is a valid path."""
    return out[0] is not None and out[1].ok and not out[3]


def _refine(planner: Any, guess: dict, n: int, query: Callable[[dict], Any],
            settings: Callable[[float, dict], dict], pinned: Callable[[dict], Any],
            check: Callable[[Any, Any, Any], tuple], sw: Any, *, margin_step: float,
            lam: Any = None, transcription: Callable[[int], Any] | None = None,
            retry_finer: bool = RETRY_FINER) -> tuple:
    """The refinement loop (module doc) for one warm start.

    Parameters
    ----------
    planner
        Has ``options`` (``refinements``, ``margin``, ``n_max``), ``model`` (``resize``)
        and ``transcription(n)``.
    guess : dict
        Block values of the warm start; ``n`` its mesh size.
    query : callable ``guess -> Query``
        The query's parameters for a guess (its length sets the scale).
    settings : callable ``(margin, backoff) -> dict``
        The bound settings of the transcription for this margin and these backoffs.
    pinned : callable ``guess -> dict``
        The pinned node values (boundary conditions) for a guess.
    check : callable ``(attempt, transcription, query) -> (path, report, broken)``
        The dense path of a solution, its validation report and the dense extra
        constraints it breaks (name → excess).
    sw : Stopwatch
    margin_step : float
        Margin added on the first collision (mm).
    lam : optional
        Multipliers to warm-start the first solve.
    retry_finer : bool
        Where a re-solve with a grown margin fails, refine the collided solution on 2N
        at its own margin instead (module doc).
    transcription : callable ``n -> Transcription``, optional
        Where the solvers come from; default ``planner.transcription``.

    Returns
    -------
    (path, report, attempt, broken), first
        ``path`` and ``report`` are None when IPOPT failed (``attempt`` says why);
        ``first``: the first solution that collided and its N (None when none did).
    """
    opts = planner.options
    transcription = planner.transcription if transcription is None else transcription
    margin_extra = 0.0
    backoff: dict[str, float] = {}
    last = None
    grown = None            # (the solution, its margin) before the margin grew
    first = None            # (the first collided solution, its N)
    for k in range(opts.refinements + 1):
        with sw("build"):
            tr = transcription(n)
        q = query(guess)
        st = settings(opts.margin + margin_extra, dict(backoff))
        p = tr.params(q)
        if k == 0 and SEAT_EPIGRAPHS and lam is not None and np.any(lam[1]):
            guess, lam = tr.seat_epigraphs(guess, p, lam)
        with sw("solve"):
            att = tr.solve(tr.pack(guess), p, tr.bounds(st, pinned(guess)), st, lam)
        if not att.success:
            if grown is None or not retry_finer or k == opts.refinements or n >= opts.n_max:
                return (None, None, att, {}), first
            # the grown margin does not fit: refine the collided solution at its own margin
            values, margin_extra = grown
            grown = None
            n = min(2 * n, opts.n_max)
            guess, lam = dict(values, **planner.model.resize(values, n)), None
            continue
        with sw("validate"):
            path, report, broken = check(att, tr, q)
        last = (path, report, att, broken)
        if report.ok and not broken:
            return last, first
        for name, v in broken.items():          # broken between the field points: tighten twice as much
            backoff[name] = backoff.get(name, 0.0) + 2.0 * v
        kinds = report.kinds()
        grown = None
        if "collision" in kinds:
            if first is None:
                first = (att.values, n)
            grown = (att.values, margin_extra)
            margin_extra = 2 * margin_extra + margin_step
        values = att.values
        if kinds - {"collision"} or (k >= 1 and not report.ok):
            n = max(n, min(2 * n, opts.n_max))
            values = dict(values, **planner.model.resize(values, n))
            lam = None
        else:
            lam = att.duals
        guess = values
    return last, first


def solve_or_retry_on_2n(optimise: Callable[[dict, int, Any], tuple], guess_at: Callable[[int], dict], n: int,
                         n_max: int, attempts: list, lam: Any = None, guess: dict | None = None) -> tuple:
    """``optimise(guess, n, lam) -> (path, report, attempt, broken)`` from one warm
    start; where IPOPT failed (``path`` None: its local infeasibility is no proof), once
    more on 2N from ``guess_at(2n)`` with ``lam`` dropped (:data:`RETRY_FAILED_ON_2N`,
    up to ``n_max``), noted in ``attempts``.  ``guess`` is the first solve's warm start
    (default ``guess_at(n)``)."""
    out = optimise(guess_at(n) if guess is None else guess, n, lam)
    stopped = out[2] is not None and out[2].status == "User_Requested_Stop"    # a replan's deadline
    if out[0] is None and RETRY_FAILED_ON_2N and 2 * n <= n_max and not stopped:
        attempts.append(f"{out[2].status} on N = {n}, again on {2 * n}")
        out = optimise(guess_at(2 * n), 2 * n, None)
    return out


def record_attempt(path: Any, report: Any, att: Any, broken: dict, attempts: list, failures: set) -> bool:
    """Note one :func:`solve_refined` outcome in ``attempts`` (a line each) and
    ``failures`` (``"infeasible"`` / ``"failed"``); True when it gave a valid path."""
    bad = sorted(report.kinds() | set(broken)) if path is not None else []
    attempts.append(f"{att.status} but invalid ({', '.join(bad)})" if bad else att.status)
    if path is None or bad:
        failures.add("infeasible" if "Infeasible" in att.status else "failed")
        return False
    return True
