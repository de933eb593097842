"""Pieces every planner shares: the query check, the rng, and the final validation."""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import InputError
from ..geometry import as_pose, as_target
from ..path import Path, path_costs
from ..probe import Probe
from ..result import PlanResult, Status
from ..validate import validate


def check_inputs(cspace, probe, start, target, *, entry=True):
    """Validate a query; return ``(start, target)`` as Pose, Target (see ``check_query``)."""
    if not isinstance(probe, Probe):
        raise InputError(f"probe: expected a stingnlp.Probe, got {type(probe).__name__}")
    check_distinct(as_pose(start), as_target(target))
    return cspace.check_query(start, target, probe, entry=entry)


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
MIN_DS = 1e-3


def check_ds(ds) -> float:
    """The output spacing bound ``ds`` (mm), checked."""
    try:
        v = float(ds)
    except (TypeError, ValueError):
        raise InputError(f"ds: expected a spacing in mm, got {ds!r}") from None
    if not (math.isfinite(v) and v >= MIN_DS):
        raise InputError(f"ds: expected a finite spacing >= {MIN_DS:g} mm, got {ds!r}")
    return v


def as_rng(rng) -> np.random.Generator:
    """``rng : numpy.random.Generator | int | None`` (a seed must be >= 0)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0):
        return np.random.default_rng(rng)
    raise InputError(f"rng: expected a numpy Generator, an int seed or None, got {rng!r}")


class Stopwatch:
    """Accumulates named stage timings: ``with sw("solve"): ...``."""

    def __init__(self):
        self.timings: dict[str, float] = {}

    def __call__(self, name):
        sw = self

        class _Stage:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                sw.timings[name] = sw.timings.get(name, 0.0) + time.perf_counter() - self.t0

        return _Stage()


def finish(samples, cspace, probe, start, target, *, ds, method, check_kappa_rate=True):
    """Resample dense curve samples, cost and validate them.

    Parameters
    ----------
    samples : tuple (s, x, y, theta, kappa) of arrays
    Returns
    -------
    path : Path with costs
    report : ValidationReport
    """
    path = Path.from_samples(*samples, ds=ds, method=method)
    path = path.with_costs(path_costs(path, cspace, probe))
    report = validate(path, cspace, probe, start, target, ds=ds, check_kappa_rate=check_kappa_rate)
    return path, report


def result(status, path, report, method, start, target, sw, info=None, message="", fallback=False):
    if status is Status.SOLVED and (path is None or report is None or not report.ok):
        raise AssertionError("internal error: a SOLVED result must carry a validated path")
    return PlanResult(status, path, report, method, start, target, dict(sw.timings), dict(info or {}),
                      message, fallback)
