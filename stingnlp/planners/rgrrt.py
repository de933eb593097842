"""RG-RRT with circular-arc edges (thesis 2.3.4 and 3.2).

SOLVE PARAMETERS (eq. 2.23) joins a node pose to a point by the one circular arc that
leaves the pose tangentially; the path is the concatenation of the arcs along the tree
branch.  Curvature is piecewise constant with |κ| ≤ 1/rmin (REACHABLE guarantees it),
so κ jumps at the junctions and the |κ'| bound cannot hold there: these paths are
validated with the κ' check *waived* (``check_kappa_rate=False``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..cspace import ConfigurationSpace
from ..geometry import PoseLike, TargetLike
from ..probe import Probe
from ..result import PlanResult, Status
from ..validate import HEADING_TOL
from ._common import Curve, RngLike, Stopwatch, check_call, finish, result
from .arcs import arc_sampler, solve_arc  # noqa: F401  (re-exported)
from .options import PlannerOptions, boolean, integer, opt, real, unit_interval
from .rrt import MIN_EDGE_MM, Edge, EdgeChecker, attempts, grow, reach_for
from .rrt import shortcut as prune_branch

METHOD = "rgrrt"

#: Default longest arc towards a drawn point (mm).
MAX_ARC_MM = 20.0
#: Spacing (mm) of the dense samples handed to :func:`finish` (exact arc points).
DENSE_STEP = 0.05


def arc_edge(pose: Any, kappa: float, length: float) -> Edge:
    """The arc of curvature ``kappa`` and ``length`` from ``pose``."""
    sampler = arc_sampler(pose, kappa)
    end = sampler(np.array([length]))[0]
    return Edge(tuple(float(v) for v in pose), (float(end[1]), float(end[2]), float(end[3])), float(length),
                sampler, "arc", {"kappa": kappa, "phi": kappa * length})


def arc_steer(pose, point, max_length=None):
    """Steer by one circular arc (eq. 2.23), stopping after ``max_length`` mm if given.

    Truncating the arc (rather than pulling the point towards the node along the
    chord) keeps the radius, so the edge stays within the curvature bound."""
    kappa, phi, length = solve_arc(pose, point)
    if not length > MIN_EDGE_MM or not math.isfinite(length):
        return None
    if max_length is not None and length > max_length:
        length = float(max_length)
    return arc_edge(pose, kappa, length)


@dataclass(frozen=True)
class RGRRTOptions(PlannerOptions):
    """Settings of :func:`plan_rgrrt`."""

    #: points drawn per tree
    max_iter: int = opt(3000, integer(1))
    #: seconds for all tries together (s)
    time_limit: float = opt(2.0, real(0.0, strict=True))
    #: probability of drawing the target
    goal_bias: float = opt(0.1, unit_interval())
    #: longest arc towards a drawn point (mm); None for no limit
    max_step: float | None = opt(MAX_ARC_MM, real(0.0, strict=True, none=True))
    #: greedily prune the branch (one arc to the furthest reachable, free later node)
    shortcut: bool = opt(True, boolean())
    #: trees grown until one gives a valid path
    max_tries: int = opt(3, integer(1))


def plan_rgrrt(cspace: ConfigurationSpace, probe: Probe, start: PoseLike, target: TargetLike, *,
               options: RGRRTOptions | None = None, initial: Any = None, rng: RngLike = None, ds: float = 0.5,
               **kw: Any) -> PlanResult:
    """Plan with a reachability-guided RRT of circular arcs (thesis Algorithm 2).

    The path is a chain of circular arcs, each with |κ| ≤ 1/rmin, ending exactly at the
    target.  Its curvature is piecewise constant, so the |dκ/ds| bound *cannot* hold at
    the arc junctions: the path is validated with ``check_kappa_rate=False`` and the
    report lists ``kappa_rate`` as waived.  It is meant as a baseline and as a warm
    start, not as a path the probe can follow as is.

    Parameters
    ----------
    cspace : ConfigurationSpace
    probe : Probe
    start : Pose or (x, y, θ)
    target : Target or (x, y)
    options : RGRRTOptions, optional
        The settings (below); keyword arguments of the same names replace its fields.
    initial : None, PlanResult or Path
        Checked and ignored (accepted for the common call shape).
    rng : numpy.random.Generator | int | None
    ds : float
        Output spacing bound (mm).
    **kw
        Fields of :class:`RGRRTOptions` (``max_iter``, ``time_limit``, ``goal_bias``,
        ``max_step``, ``shortcut``, ``max_tries``); any other keyword is an InputError.

    Returns
    -------
    PlanResult
        ``info``: ``tree`` (``poses`` (n, 3), ``parents`` (n,), ``edges`` polylines),
        ``tree_path`` (node indices root → target), ``arcs`` (list of (κ, length)),
        ``tries``, ``iterations``, ``tree_nodes``.
    """
    o = RGRRTOptions.from_call(options, kw)
    max_iter, time_limit, goal_bias, max_step, shortcut, max_tries = (
        o.max_iter, o.time_limit, o.goal_bias, o.max_step, o.shortcut, o.max_tries)
    sw = Stopwatch()
    start, target, ds, gen = check_call(cspace, probe, start, target, ds, initial, rng)
    checker = EdgeChecker(cspace, probe)
    reach = reach_for(probe.rmin)

    def heading_ok(th):
        return target.heading_ok(th, HEADING_TOL)

    info: dict[str, Any] = {"tries": 0, "iterations": 0}
    report = None
    for attempt, left in attempts(max_tries, time_limit):
        info["tries"] = attempt + 1
        with sw("tree"):
            res = grow(cspace, probe, start, target, arc_steer, rng=gen, goal_bias=goal_bias, max_iter=max_iter,
                       time_limit=left, max_step=max_step, checker=checker)
        info["iterations"] += res.iterations
        info["tree"] = res.tree.as_info()
        info["tree_nodes"] = res.tree.n
        if res.goal is None:
            info["stopped"] = res.stopped
            continue
        nodes = res.nodes
        edges = res.edges
        info["tree_path"] = nodes
        if shortcut and len(edges) > 1:
            with sw("shortcut"):
                pts = res.tree.poses[nodes[1:], :2]
                pruned = prune_branch(pts, res.tree.poses[0], arc_steer, checker, reach,
                                               heading_ok=heading_ok if target.has_heading else None)
            if pruned is not None and sum(e.length for e in pruned) <= sum(e.length for e in edges) + 1e-9:
                edges = pruned
        with sw("validate"):
            path, report = finish(Curve.chain(edges), cspace, probe, start, target, ds=ds,
                                  method=METHOD, check_kappa_rate=False)
        info["arcs"] = [(e.params["kappa"], e.length) for e in edges]
        if report.ok:
            return result(Status.SOLVED, path, report, METHOD, start, target, sw, info,
                          f"{len(edges)} circular arc(s), {path.length:.1f} mm; κ' bound waived (κ jumps at arc junctions)")
    if report is None:
        msg = f"no tree branch reached the target ({info.get('stopped', 'budget')}, {info['iterations']} iterations)"
    else:
        msg = f"arc path failed validation: {', '.join(sorted(report.kinds()))}"
    return result(Status.NO_PATH, None, report, METHOD, start, target, sw, info, msg)
