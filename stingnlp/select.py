"""Choosing among candidate paths (thesis 3.5) and running a randomised planner n times.

Each candidate gets the five costs of 3.5 — Cpath (length, mm), Cobstacle (smallest
clearance, mm), Crisk (∫ risk ds, mm), Ca and Ca' — from :func:`stingnlp.path_costs`.
Each cost is normalised relative to the set ("relative normalisation … over all five
paths"): divided by the largest absolute value of that cost over the candidates, so the
candidate with the largest value scores 1 (a cost that is 0 for all stays 0).  The
total of eq. 3.12,

    C_total = α·Cpath^n + β·(1 − Cobstacle^n) + γ·Crisk^n,   α + β + γ = 1,

is lowest for the best path: (1, 0, 0) picks the shortest, (0, 1, 0) the one furthest
from obstacles, (0, 0, 1) the least risky.  Totals within :data:`TIE_TOL` of the best of
their group are ties: they share a rank (``Selection.ranks``) and keep the input order,
so the same path found by several runs (a deterministic optimiser converges to the same
optimum from different warm starts, up to its tolerance) is ranked by run order, not by
solver noise.  :meth:`Selection.same_path` says whether every candidate is one path.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from .errors import InputError
from .geometry import PoseLike, TargetLike
from .path import Path, path_costs
from .result import PlanResult
from .weights import check_weights

if TYPE_CHECKING:   # pragma: no cover
    from .cspace import ConfigurationSpace
    from .probe import Probe

#: Totals (eq. 3.12, dimensionless: costs divided by their largest value) closer than
#: this are ties.  IPOPT's tolerance leaves ~1e-5 between runs that converge to the same
#: optimum (the bundled default case: 6e-6); 1e-4 is 6 µm on a 60 mm path.
TIE_TOL = 1e-4
#: Paths whose points are all closer than this (mm) are "the same path" (well below a
#: pixel and the validator's 0.5 mm target tolerance; IPOPT noise is ~3e-4 mm).
SAME_PATH_TOL = 0.01

#: Cost keys of :func:`stingnlp.path_costs` for the thesis' five costs.
COSTS = {"Cpath": "length", "Cobstacle": "min_clearance", "Crisk": "risk", "Ca": "Ca", "Ca_prime": "Ca_prime"}


@dataclass(frozen=True)
class Candidate:
    """One candidate: ``index`` in the input, its ``path`` (and ``result`` if a PlanResult
    was given), the raw ``costs`` and the ``normalised`` ones (keys of :data:`COSTS`),
    and ``total`` (eq. 3.12)."""

    index: int
    path: Path
    result: PlanResult | None
    costs: dict
    normalised: dict
    total: float


@dataclass(frozen=True)
class Selection:
    """Outcome of :func:`select_paths`.

    ``candidates`` in input order (only those with a path), ``ranking`` their input
    indices best first, ``skipped`` the input indices without a path (failed results),
    ``ranks`` the rank (1 = best) of each entry of ``ranking``: equal for ties
    (:data:`TIE_TOL`), e.g. ``(1, 1, 3)``.
    """

    candidates: tuple
    ranking: tuple
    weights: tuple
    skipped: tuple = ()
    normalisers: dict = field(default_factory=dict)
    ranks: tuple = ()

    def rank_of(self, index: int) -> int | None:
        """The rank of input ``index`` (1 = best; ties share one), or ``None``."""
        ranks = self.ranks or tuple(range(1, len(self.ranking) + 1))
        return dict(zip(self.ranking, ranks)).get(index)

    def same_path(self, tol: float = SAME_PATH_TOL) -> bool:
        """Whether there are several candidates and all are one path: the same number
        of samples and every point within ``tol`` mm of the first candidate's."""
        if len(self.candidates) < 2:
            return False
        p0 = self.candidates[0].path
        for c in self.candidates[1:]:
            p = c.path
            if len(p.s) != len(p0.s):
                return False
            if float(np.max(np.hypot(p.x - p0.x, p.y - p0.y))) > tol:
                return False
        return True

    @property
    def best(self) -> Candidate | None:
        if not self.ranking:
            return None
        return next(c for c in self.candidates if c.index == self.ranking[0])

    def table(self) -> str:
        """A plain-text table, best first."""
        rows = [f"{'rank':>4} {'#':>3} {'C_total':>8} {'Cpath':>8} {'Cobst':>7} {'Crisk':>8} {'Ca':>10} {'Ca_prime':>10}"]
        by = {c.index: c for c in self.candidates}
        for i in self.ranking:
            r = self.rank_of(i)
            c = by[i]
            k = c.costs
            rows.append(f"{r:>4} {i:>3} {c.total:8.4f} {k['Cpath']:8.2f} {k['Cobstacle']:7.2f} {k['Crisk']:8.2f} "
                        f"{k['Ca']:10.3g} {k['Ca_prime']:10.3g}")
        return "\n".join(rows)


def select_paths(results_or_paths: Sequence[PlanResult | Path | None], weights: Sequence[float] = (1.0, 0.0, 0.0), *,
                 cspace: "ConfigurationSpace | None" = None, probe: "Probe | None" = None) -> Selection:
    """Rank candidate paths by the thesis' total cost (eq. 3.12).

    Parameters
    ----------
    results_or_paths : sequence of PlanResult or Path
        Results without a path (failures) are skipped and listed in ``skipped``.
    weights : (α, β, γ)
        Non-negative, summing to 1 (else :class:`InputError`).
    cspace, probe : optional
        Needed only for paths without stored costs (e.g. hand-made ones).

    Returns
    -------
    Selection
    """
    w = check_weights(weights)
    items = list(results_or_paths)
    raw, skipped = [], []
    for i, it in enumerate(items):
        res = it if isinstance(it, PlanResult) else None
        path = res.path if res is not None else it
        if path is None:
            skipped.append(i)
            continue
        if not isinstance(path, Path):
            raise InputError(f"results_or_paths[{i}]: expected a PlanResult or a Path, got {type(it).__name__}")
        costs = path.costs
        if not all(k in costs for k in COSTS.values()):
            if cspace is None or probe is None:
                raise InputError(f"results_or_paths[{i}]: the path has no costs; pass cspace= and probe=")
            costs = path_costs(path, cspace, probe)
        raw.append((i, path, res, {name: float(costs[key]) for name, key in COSTS.items()}))
    norms = {name: max((abs(c[name]) for *_, c in raw), default=0.0) for name in COSTS}
    cands = []
    for i, path, res, c in raw:
        n = {name: (c[name] / norms[name] if norms[name] > 0 else 0.0) for name in COSTS}
        total = w[0] * n["Cpath"] + w[1] * (1.0 - n["Cobstacle"]) + w[2] * n["Crisk"]
        cands.append(Candidate(i, path, res, c, n, float(total)))
    ranking, ranks = _rank(cands)
    return Selection(tuple(cands), ranking, w, tuple(skipped), norms, ranks)


def _rank(cands: Sequence[Any]) -> tuple[tuple, tuple]:
    """Input indices best first, and their ranks: sorted by total, a run of totals
    within :data:`TIE_TOL` of its first is one tie group, ordered by input index."""
    order = sorted(cands, key=lambda c: (c.total, c.index))
    groups: list[list[Any]] = []
    for c in order:
        if groups and c.total - groups[-1][0].total <= TIE_TOL:
            groups[-1].append(c)
        else:
            groups.append([c])
    ranking: list[int] = []
    ranks: list[int] = []
    for g in groups:
        rank = len(ranking) + 1
        for c in sorted(g, key=lambda c: c.index):
            ranking.append(c.index)
            ranks.append(rank)
    return tuple(ranking), tuple(ranks)


def _bar(done, n, ok, stream, width=30, unit="runs"):
    fill = int(round(width * done / n)) if n else width
    stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{n} {unit}, {ok} solved")
    if done == n:
        stream.write("\n")
    stream.flush()


def run_many(planner: Callable[..., PlanResult], cspace: "ConfigurationSpace", probe: "Probe", start: PoseLike,
             target: TargetLike, n: int = 5, seed: int = 0, progress: Any = None, **options: Any) -> list[PlanResult]:
    """Run a randomised planner ``n`` times with seeds ``seed … seed + n − 1``.

    Parameters
    ----------
    planner : callable
        A planner with the common call shape; called as
        ``planner(cspace, probe, start, target, rng=seed_k, **options)``.
    progress : bool or None
        Draw a text progress bar on stderr; ``None`` (default) draws it only when
        stderr is a terminal.

    Returns
    -------
    list of PlanResult, in seed order (failures included; :func:`select_paths` skips them).
    """
    try:
        n = int(n)
        seed = int(seed)
    except (TypeError, ValueError):
        raise InputError(f"n, seed: expected integers, got {n!r}, {seed!r}") from None
    if n < 1:
        raise InputError(f"n: expected at least 1 run, got {n}")
    stream = sys.stderr
    if progress is None:
        progress = bool(getattr(stream, "isatty", lambda: False)())
    out = []
    for k in range(n):
        out.append(planner(cspace, probe, start, target, rng=seed + k, **options))
        if progress:
            _bar(k + 1, n, sum(r.ok for r in out), stream)
    return out


__all__ = ["select_paths", "run_many", "check_weights", "Selection", "Candidate", "COSTS", "TIE_TOL", "SAME_PATH_TOL"]
