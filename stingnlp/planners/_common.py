"""Pieces every planner shares: the query check, the rng, and the final validation."""

from __future__ import annotations

import math
import numbers
import time
from contextlib import contextmanager
from dataclasses import replace
from typing import Any, Union

import numpy as np

from ..errors import InputError
from ..geometry import Pose, Target, as_pose, as_target
from ..path import MIN_SPACING_MM, Path, path_costs
from ..probe import Probe
from ..result import PlanResult, Status
from ..validate import KAPPA_RATE_RTOL, KAPPA_RTOL, dense_step, validate


def check_inputs(cspace: Any, probe: Any, start: Any, target: Any, *, entry: bool = True) -> tuple[Pose, Target]:
    """Validate a query; return ``(start, target)`` as Pose, Target (see ``check_query``)."""
    if not callable(getattr(cspace, "check_query", None)):
        raise InputError(f"cspace: expected a stingnlp.ConfigurationSpace, got {type(cspace).__name__}")
    if not isinstance(probe, Probe):
        raise InputError(f"probe: expected a stingnlp.Probe, got {type(probe).__name__}")
    check_distinct(as_pose(start), as_target(target))
    return cspace.check_query(start, target, probe, entry=entry)


def check_call(cspace: Any, probe: Any, start: Any, target: Any, ds: Any, initial: Any, rng: Any,
               allowed: tuple[type, ...] = ()) -> tuple[Pose, Target, float, np.random.Generator]:
    """The per-query arguments every planner checks: ``(start, target, ds, rng)`` as a
    Pose, a Target, a float and a Generator; ``initial`` checked against the common
    guess types and the planner's own ``allowed`` ones (see :func:`.options.check_initial`)."""
    from .options import check_initial

    start, target = check_inputs(cspace, probe, start, target)
    ds = check_ds(ds)
    check_initial(initial, allowed=allowed)
    return start, target, ds, as_rng(rng)


def check_distinct(start, target) -> None:
    """Raise :class:`InputError` when the start already lies within the target's
    tolerance: there is no path to plan (every planner gives this one answer)."""
    d = math.hypot(target.x - start.x, target.y - start.y)
    if d <= target.tolerance:
        raise InputError(f"target: expected a point more than the target tolerance {target.tolerance:g} mm from "
                         f"the start, got ({target.x:g}, {target.y:g}), {d:.3g} mm from the start "
                         f"({start.x:g}, {start.y:g})")


#: Smallest output spacing accepted (mm): finer is no use to a path follower and
#: would only fill the memory.
MIN_DS = MIN_SPACING_MM


def check_ds(ds) -> float:
    """The output spacing bound ``ds`` (mm), checked."""
    try:
        v = float(ds)
    except (TypeError, ValueError):
        raise InputError(f"ds: expected a spacing in mm, got {ds!r}") from None
    if not (math.isfinite(v) and v >= MIN_DS):
        raise InputError(f"ds: expected a finite spacing >= {MIN_DS:g} mm, got {ds!r}")
    return v


#: What the planners accept as ``rng``.
RngLike = Union[np.random.Generator, int, None]


def as_rng(rng: Any) -> np.random.Generator:
    """``rng : numpy.random.Generator | int | None`` (a seed must be >= 0)."""
    check_rng(rng)
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def check_rng(rng: Any) -> Any:
    """``rng`` itself when :func:`as_rng` takes it, else :class:`InputError` (for a caller
    that makes the generator only if it needs one: ``default_rng`` costs 40 µs)."""
    if isinstance(rng, np.random.Generator) or rng is None or (
            isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0):
        return rng
    raise InputError(f"rng: expected a numpy Generator, an int seed or None, got {rng!r}")


class Stopwatch:
    """Accumulates named stage timings: ``with sw("solve"): ...``."""

    def __init__(self):
        self.timings: dict[str, float] = {}

    def __call__(self, name):
        return _Stage(self.timings, name)


class _Stage:
    """One timed stage of a :class:`Stopwatch` (a context manager)."""

    __slots__ = ("timings", "name", "t0")

    def __init__(self, timings: dict, name: str):
        self.timings, self.name = timings, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.timings[self.name] = self.timings.get(self.name, 0.0) + time.perf_counter() - self.t0


#: What a :class:`Deadline`'s note says was cut, by what it limits.
DEADLINE_CUTS = {"replan": "replan time limit of {:g} s reached: fallbacks skipped or cut short",
                 "plan": "time limit of {:g} s reached: warm starts skipped or cut short"}


class Deadline:
    """A query's or a replan's wall-clock budget (``time_limit`` s from now; None: no
    limit); ``what`` (a key of :data:`DEADLINE_CUTS`) names it in the result's message.

    The planners check it between their stages: each warm start of a query, and the
    fallbacks after a failed warm replan (the neighbouring corridors, then fresh warm
    starts, one at a time), start only while time is left, and a tree planner gets at
    most the time left.  Within a stage, IPOPT asks it after every iteration
    (:class:`~stingnlp.nlp.transcription.Transcription`'s ``stop``) and the lattice
    search every few hundred expansions; the rest of a stage (a projection, a
    certificate, a validation, a solver's first build) runs to its end."""

    def __init__(self, time_limit: float | None, what: str = "replan"):
        if time_limit is not None and not (isinstance(time_limit, numbers.Real) and math.isfinite(time_limit)
                                           and time_limit > 0):
            raise InputError(f"time_limit: expected a positive number of seconds or None, got {time_limit!r}")
        self.limit = None if time_limit is None else float(time_limit)
        self._end = math.inf if time_limit is None else time.perf_counter() + float(time_limit)
        self.reached = False        # set once a stage was skipped or cut for time
        self._cut = DEADLINE_CUTS[what]

    def left(self) -> float:
        """Seconds left (inf without a limit)."""
        return self._end - time.perf_counter()

    def over(self) -> bool:
        """Whether the time is used up (noted in :attr:`reached`)."""
        if self.left() <= 0:
            self.reached = True
        return self.reached

    def budget(self, seconds: float) -> float:
        """``seconds``, or the time left when less (a tree planner's ``time_limit``;
        ``seconds`` itself without a limit)."""
        left = self.left()
        if left < seconds:
            self.reached = True
        return max(min(float(seconds), left), 1e-3)

    def note(self, result):
        """``result`` with ``info["time_limited"]`` and, when a stage was skipped or cut
        for time, its message saying so."""
        info = dict(result.info, time_limited=self.reached)
        if not self.reached:
            return replace(result, info=info)
        return replace(result, info=info, message=f"{result.message} ({self._cut.format(self.limit)})")


class TimeLimited:
    """A planner whose queries and replans take a ``time_limit``: its IPOPT solves ask
    :meth:`deadline_over` after every iteration (the transcriptions' ``stop``)."""

    _deadline = Deadline(None)          # none outside a time-limited query or replan

    def deadline_over(self) -> bool:
        """Whether a time-limited query's or replan's time is spent."""
        return self._deadline.limit is not None and self._deadline.over()

    @contextmanager
    def time_limited(self, time_limit: float | None, what: str = "replan"):
        """The :class:`Deadline` of one query (``what="plan"``) or replan, asked by the
        solves while it runs."""
        self._deadline = deadline = Deadline(time_limit, what)
        try:
            yield deadline
        finally:
            del self._deadline


#: A path has at least this many steps: a ``ds`` longer than L / MIN_STEPS is capped
#: (``ds`` is an upper bound on the spacing, README "Conventions in brief"), so that a coarse ``ds`` never
#: gives a two-point "path" the curvature checks cannot see into.
MIN_STEPS = 10


class Curve:
    """A planner's curve given exactly: ``curve(s) -> (m, 5)`` rows ``(s, x, y, θ, κ)``
    for increasing arc lengths ``s`` in [0, ``length``] (mm); optionally also
    ``columns(s) -> (s, x, y, θ, κ)``, the same values as five arrays.

    Planners with an analytic curve (chains of arcs or spirals) hand one to
    :func:`finish`: the path is then evaluated on it exactly at s_k = k·ds, and the
    curve is validated densely at :func:`stingnlp.validate.dense_step`.
    """

    def __init__(self, length: float, evaluate, columns=None):
        self.length = float(length)
        self._evaluate = evaluate
        self._columns = columns

    def __call__(self, s) -> np.ndarray:
        return np.asarray(self._evaluate(np.asarray(s, float)), float)

    def samples(self, step: float):
        """``(s, x, y, θ, κ)`` at a uniform spacing ≤ ``step`` (by ``columns(s)`` when
        the curve was given it: the five arrays without the rows between)."""
        n = max(1, int(math.ceil(self.length / step - 1e-9)))
        s = np.linspace(0.0, self.length, n + 1)
        if self._columns is not None:
            return tuple(np.asarray(c, float) for c in self._columns(s))
        r = self(s)
        return r[:, 0], r[:, 1], r[:, 2], r[:, 3], r[:, 4]

    @classmethod
    def chain(cls, edges) -> "Curve":
        """The concatenation of tree edges (each with ``length`` and ``sampler(s)``
        giving rows ``(s, x, y, θ, κ)`` in its own arc length); at a junction κ is the
        following edge's."""
        edges = list(edges)
        lengths = np.array([e.length for e in edges], float)
        ends = np.cumsum(lengths)
        starts = ends - lengths

        def evaluate(s):
            i = np.minimum(np.searchsorted(ends, s, side="right"), len(edges) - 1)
            out = np.empty((len(s), 5))
            for j in np.unique(i):
                sel = i == j
                local = np.clip(s[sel] - starts[j], 0.0, lengths[j])
                rows = edges[j].sampler(local)
                out[sel] = rows
                out[sel, 0] = s[sel]
            out[:, 3] = np.unwrap(out[:, 3])
            return out

        return cls(float(ends[-1]), evaluate)


def output_ds(ds: float, length: float) -> float:
    """The spacing bound actually used for a path of ``length`` mm: ``ds``, capped at
    ``length / MIN_STEPS``."""
    return min(float(ds), float(length) / MIN_STEPS) if length > 0 else float(ds)


def finish(samples, cspace, probe, start, target, *, ds, method, check_kappa_rate=True, dense=None):
    """Resample a planner's curve, cost and validate it.

    Parameters
    ----------
    samples : tuple (s, x, y, theta, kappa) of arrays, or Curve
        The curve densely sampled (resampled by :meth:`Path.from_samples`) or given
        exactly (evaluated at s_k = k·ds).
    ds : float
        Upper bound on the output spacing; capped by :func:`output_ds`.
    dense : callable ``dense(step) -> (s, x, y, theta, kappa)``, optional
        The analytic curve sampled at spacing ≤ ``step`` (non-uniform allowed), which
        is validated too, at :func:`~stingnlp.validate.dense_step`.  Default: a
        :class:`Curve`'s own samples at that step, else the ``samples`` themselves
        (the planner's dense description).

    Returns
    -------
    path : Path with costs
    report : ValidationReport
        Of the path and of the dense curve; a capped spacing is in its
        ``measured["ds_capped"]`` (mm).
    """
    if isinstance(samples, Curve):
        use = output_ds(ds, samples.length)
        n = max(1, int(math.ceil(samples.length / use - 1e-9)))
        rows = samples(np.linspace(0.0, samples.length, n + 1))
        path = Path(rows[:, 0], rows[:, 1:], method)
        if dense is None:
            dense = samples.samples
    else:
        length = float(np.asarray(samples[0], float)[-1] - np.asarray(samples[0], float)[0])
        use = output_ds(ds, length)
        path = Path.from_samples(*samples, ds=use, method=method)
    path = path.with_costs(path_costs(path, cspace, probe))
    if isinstance(samples, Curve):
        # an exact curve, valid as a rule (but for a refinement's collision): the path
        # and the curve in one pass, each check run once
        report = validate(path, cspace, probe, start, target, ds=ds, check_kappa_rate=check_kappa_rate,
                          dense=dense(dense_step(probe, path.length)))
    else:
        report = validate(path, cspace, probe, start, target, ds=ds, check_kappa_rate=check_kappa_rate)
        if report.ok:
            # the coarse checks passed: now the planner's own curve, finely
            curve = dense(dense_step(probe, path.length)) if dense is not None else samples
            report = validate(path, cspace, probe, start, target, ds=ds, check_kappa_rate=check_kappa_rate,
                              dense=curve)
    if use < ds:
        report = replace(report, measured=dict(report.measured, ds_capped=use))
    return path, report


def starts_with(kappa_first, kappa0, probe, ds: float) -> bool:
    """Whether a path whose first curvature sample is ``kappa_first`` (a number in 2-D,
    a vector in 3-D) can be followed by a probe whose curvature is ``kappa0`` (None:
    any): the two differ by no more than the κ' bound allows over one step ``ds``, with
    the validator's slack on κ and κ'.  A fallback path of a query with κ(0) pinned
    must pass it (else the probe's curvature would jump at the tip)."""
    from ..validate import KAPPA_RATE_RTOL, KAPPA_RTOL

    if kappa0 is None:
        return True
    jump = float(np.linalg.norm(np.subtract(kappa_first, kappa0)))
    return jump <= probe.kappa_rate_max * ds * (1 + KAPPA_RATE_RTOL) + KAPPA_RTOL * probe.kappa_max


def _over_bounds(path, report) -> str:
    """Why a path's own costs (``max_kappa``, ``max_kappa_rate``, as the CLI prints
    them) break the bounds its report was checked against, or ``""``."""
    c, lim = path.costs, getattr(report, "limits", None) or {}
    why = []
    if "kappa" in lim and c.get("max_kappa", 0.0) > lim["kappa"] * (1 + KAPPA_RTOL):
        why.append(f"max_kappa {c['max_kappa']:.6g} > {lim['kappa']:.6g} 1/mm")
    if ("kappa_rate" in lim and "kappa_rate" not in report.waived
            and c.get("max_kappa_rate", 0.0) > lim["kappa_rate"] * (1 + KAPPA_RATE_RTOL)):
        why.append(f"max_kappa_rate {c['max_kappa_rate']:.6g} > {lim['kappa_rate']:.6g} 1/mm²")
    return "; ".join(why)


def result(status, path, report, method, start, target, sw, info=None, message="", fallback=False):
    """The :class:`PlanResult`.  SOLVED needs a path with a passing report; a path
    whose own costs break a bound it was validated against is never returned as a
    success (status NO_PATH, the path dropped, the reason in the message)."""
    if status is Status.SOLVED and (path is None or report is None or not report.ok):
        raise AssertionError("internal error: a SOLVED result must carry a validated path")
    if path is not None and report is not None and report.ok:
        why = _over_bounds(path, report)
        if why:
            status, path, fallback = Status.NO_PATH, None, False
            message = f"{method}: the path's own costs break a bound ({why}); not returned"
    return PlanResult(status, path, report, method, start, target, dict(sw.timings), dict(info or {}),
                      message, fallback)
