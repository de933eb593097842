"""Replanning at control rate: re-solve only the next stretch of the previous solution.

A tip moved by a millimetre or turned by a few hundredths of a radian needs a new path
near the tip only; further on, the previous optimum is still the optimum (the risk and
clearance there have not changed).  :func:`local_replan` re-solves the NLP on the
window from the tip to the point :attr:`~stingnlp.planners.nlp.NLPOptions.replan_window`
mm further along the previous path, with that point's position, heading and curvature
pinned (so the curvature stays continuous and the κ' bound holds at the junction),
splices the rest of the previous solution on (its exact curve, :class:`SplicedCurve`,
where the previous result has one: the path is sampled on it and validated on it at the
validator's dense step, as a whole solve is; else the previous path's samples), and
validates the whole path from the tip to the target with the usual refinement loop
(:func:`~stingnlp.nlp.refine.solve_refined`).
The window's mesh has a fixed size (a multiple of the planner's mesh bucket), so its
solver is built once per planner.  Where the window reaches the target, or the local
solve gives no valid path, the caller replans the whole remainder as before, from the
previous multipliers moved along s onto the remainder's mesh (:func:`moved_duals_2d`):
on the 20 feasible replans of ``benchmarks/nlp.py`` (five coronal cases × four tips)
IPOPT takes 5-9 iterations instead of 7-12 with the multipliers reused index by index,
10-15 % less time, all valid.

Tried and not kept (Dec 2026, measured): a few full SQP steps (CasADi ``sqpmethod``,
exact Hessian, qpOASES) from the moved solution converge in 3 steps in 2-D and 4 in 3-D,
but one QP costs 3.6 ms on the 2-D window (166 variables, 263 rows), more than an IPOPT
iteration (1.7-2.5 ms), and 0.2-1.3 s in 3-D, where full steps also diverge on the
ball-volume test case: replan / fresh built query 0.49 (2-D) and 4.1 (3-D) against
IPOPT's warm replan's 0.42 and 0.73.  Convexification ("regularize") stalls on the
linear c_min direction; qrqp, ipqp, OSQP, DAQP, HiGHS and proxqp fail on these
indefinite QPs or are slower.  IPOPT's monotone barrier from μ = 1e-5 for every solve
started from a solution's multipliers (the replans, a refinement's re-solves), on a
third solver: on the five coronal regression cases' 20 replans the median replan fell
from 23.3 to 18.5 ms (adaptive μ's quality function is 8 of a replan's 18 ms in IPOPT),
but on the 36 feasible benchmark cases without a long detour (133 valid replans, best
of 3, twice interleaved) it rose from 20.4 to 21.7 ms (iterations 7 -> 8, one replan
10x slower), fresh queries 1.02x: not kept.  Nor was CasADi's JIT (gcc -O1) of the
four SX oracles: 138 s of compilation for the 44 functions of the regression cases,
and the replan median 21.0 ms against 17.8 ms without it.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import Target
from ..path import Path
from ..result import PlanResult, Status
from ._common import finish, result
from .nlp_paths import _remainder, exact_curve

#: IPOPT's iteration limit on the window.  Of the replans of ``benchmarks/nlp.py`` only
#: coronal-around-ventricle's qualify for a window: two converge there in 12-13
#: iterations, two do not (tip moved +1 mm: the barrier parameter climbs and the dual
#: infeasibility reaches 1e20) and took 100 iterations, 0.13 s, before the whole
#: remainder was re-solved in 8 (with this limit: 0.05 s in all).
WINDOW_MAX_ITER = 30
#: The junction must leave at least this much of the previous path (mm); else the
#: whole remainder is re-solved.
MIN_TAIL_MM = 5.0
#: The previous path must have this much clearance beyond the margin (mm) ...
JOIN_CLEARANCE_MM = 1.0
#: ... and at most this fraction of κmax (a path arriving beside an arc at κmax with
#: its pose and κ would have to turn tighter) ...
JOIN_KAPPA = 0.5
#: ... for this far either side of the junction (mm).
JOIN_FREE_MM = 5.0


class SplicedCurve:
    """A window replan's exact curve: the window's solved curve ``head`` over
    [0, head.length], then the previous path's exact curve ``tail`` from its arc length
    ``s_join`` on, moved rigidly onto the head's end pose (which IPOPT met only to its
    tolerance; 2e-11 mm and 1e-14 rad on the test case): the junction is exact.
    ``curve(s) -> (x, y, θ, κ)``, as
    :class:`~stingnlp.nlp.models.PlanarCurve`; ``length`` in mm."""

    def __init__(self, head, tail, s_join: float):
        self.head, self.tail, self.s_join = head, tail, float(s_join)
        self.length = head.length + max(tail.length - self.s_join, 0.0)
        xe, ye, te, _ = (float(v[0]) for v in head(np.array([head.length])))
        xt, yt, tt, _ = (float(v[0]) for v in tail(np.array([self.s_join])))
        self._move = (xe, ye, xt, yt, te - tt)

    def __call__(self, s):
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        out = [np.empty_like(s) for _ in range(4)]
        a = s <= self.head.length
        for sel, rows in ((a, self.head), (~a, self._tail)):
            if sel.any():
                for o, v in zip(out, rows(s[sel])):
                    o[sel] = v
        return tuple(out)

    def _tail(self, s):
        x, y, th, k = self.tail(s - self.head.length + self.s_join)
        xe, ye, xt, yt, d = self._move
        c, si = math.cos(d), math.sin(d)
        return xe + c * (x - xt) - si * (y - yt), ye + si * (x - xt) + c * (y - yt), th + d, k


def moved_duals_2d(planner, att, tr, path, start, target):
    """The previous attempt's multipliers moved onto the mesh of the remainder of
    ``path`` from its point nearest ``start`` (same N), scaled by D_old / D_new (J's
    terms are per mm of D = |target - start|, which the tip shortens)."""
    from ..nlp.warm import moved_duals

    i = int(np.argmin(np.hypot(path.x - start.x, path.y - start.y)))
    s0 = float(path.s[i])
    d_old = float(tr.p.unpack(att.p)["D"][0])
    d_new = planner._query(start, target, planner.weights, 1.0).distance
    return moved_duals(att, tr, tr, s0, float(path.length) - s0, scale=d_old / max(d_new, 1e-9))


def window_intervals(planner, length: float) -> int:
    """Mesh intervals of a window of ``length`` mm: the planner's spacing, rounded up
    to its mesh bucket (at least one bucket)."""
    from .nlp import MESH_BUCKET

    n = max(1, int(math.ceil(length / planner.options.spacing)))
    return int(MESH_BUCKET * math.ceil(n / MESH_BUCKET))


def local_replan(planner, previous: PlanResult, start, target, ds: float, weights, kappa0, sw) -> PlanResult | None:
    """The previous path re-solved from ``start`` over the next window and spliced on
    (module doc).

    Parameters
    ----------
    planner : NLPPlanner
    previous : PlanResult
        The result replanned from (its path and, for a chain of window replans, its
        ``info["local_attempt"]`` multipliers).
    start, target
        The tip pose and the target (checked by the caller).
    ds : float
        Output spacing bound (mm).
    weights : (α, β, γ)
    kappa0 : float or None
        κ at the tip, or free.
    sw : Stopwatch

    Returns
    -------
    PlanResult or None
        SOLVED with the validated spliced path (``info["window"]`` the window in mm),
        or None when no junction qualifies or the window gives no valid path.
    """
    p = previous.path
    if p is None:
        return None
    window = planner.options.replan_window
    i = int(np.argmin(np.hypot(p.x - start.x, p.y - start.y)))
    # the junction: the first point one to two windows on where the previous path keeps clear of
    # its margin and of κmax for JOIN_FREE_MM either side (where it touches either, a
    # path arriving from the side with the same pose and κ cannot stay within it)
    free = (np.asarray(planner.cspace.clearance_at(p.x, p.y), dtype=float) >= planner.options.margin + JOIN_CLEARANCE_MM) \
        & (np.abs(p.kappa) <= JOIN_KAPPA * planner.probe.kappa_max)
    run = max(1, int(math.ceil(JOIN_FREE_MM / max(p.ds, 1e-9))))
    ok = np.convolve(free.astype(int), np.ones(2 * run + 1, int), mode="same") == 2 * run + 1
    cand = np.nonzero(ok & (p.s >= p.s[i] + window) & (p.s <= min(p.s[i] + 2 * window, p.length - MIN_TAIL_MM)))[0]
    if cand.size == 0:
        return None
    j = int(cand[0])
    head = Path(p.s[:j + 1], p.points[:j + 1], "replan-window")
    guess_path = _remainder(head, start)
    join = Target(float(p.x[j]), float(p.y[j]), heading=float(p.theta[j]))
    k_join = float(p.kappa[j])
    n = window_intervals(planner, guess_path.length)
    model = planner.model
    guess = model.guess(guess_path, n)
    tail = tuple(np.asarray(v)[j + 1:] for v in (p.s, p.x, p.y, p.theta, p.kappa))

    before = previous.info.get("curve")     # the previous path's exact curve, if known
    spliced: list = []

    def check(att, tr, query):
        head = model.curve(att.values)
        if before is not None:
            # exact: the window's curve, then the previous one from the junction on
            spliced[:] = [SplicedCurve(head, before, float(p.s[j]))]
            path, report = finish(exact_curve(spliced[0]), planner.cspace, planner.probe, start, target, ds=ds,
                                  method="nlp")
            return path, report, {}
        s, x, y, th, k = head.samples()
        rows = (np.concatenate([s, tail[0] - p.s[j] + s[-1]]),
                *(np.concatenate([a, b]) for a, b in zip((x, y, th, k), tail[1:])))
        path, report = finish(rows, planner.cspace, planner.probe, start, target, ds=ds, method="nlp")
        return path, report, {}

    local = previous.info.get("local_attempt")
    lam = local.duals if local is not None and local.n == n else None
    path, report, att, _ = planner.solve_window(
        start, join, guess, n, weights, kappa0, check, sw, lam,
        extra_pins=[("kappa", -1, k_join, k_join)], max_iter=WINDOW_MAX_ITER)
    attempts = [f"window {window:g} mm: {att.status}" + ("" if path is not None and report.ok else " but invalid")]
    if path is None or not report.ok:
        return None
    info = {k: v for k, v in previous.info.items() if k in ("weights", "corridors", "attempt", "initial")}
    info.update(attempts=attempts, local_attempt=att, ipopt_status=att.status, iterations=att.iterations,
                n_intervals=att.n, margin=att.margin, solve_time=att.solve_time, window=window)
    if spliced:
        info["curve"] = spliced[0]
    return result(Status.SOLVED, path, report, "nlp", start, target, sw, info,
                  f"IPOPT {att.status} in {att.iterations} iterations on the {window:g} mm window")
