"""The locally smooth planner (thesis 3.3): an RG-RRT whose SOLVE PARAMETERS is the
cubic spiral between postures.

Every node has a curvature from ``kappa_node`` (default 0; a sequence of values is
drawn from at random for each new node, the root has ``kappa_start``), and each edge is
the cubic from its node's (x, y, θ, κ) to the new node's, so κ is continuous along the
whole path; κ' is continuous within an edge and may jump at nodes ("locally
smooth").  Steering from a node pose (x, y, θ) to a drawn point p, the arrival heading is
drawn from a set of ``n_headings`` values spread ±``heading_spread`` around the
circular-arc heading 2φ − θ (φ the direction from the node to p) — the thesis draws it
from "the set of orientations defined during initialization", a fixed absolute range,
which only suits one query; centring it on the arc heading works for any.  For the
final edge to the target its heading or heading range is used if it has one.  An edge
is kept only if the Newton solve converged and max|κ| ≤ κmax, max|κ'| ≤ κ'max over it
(the tree core then checks collisions, :class:`rrt.EdgeChecker`).

All edges are solved by the one cached CasADi function of :mod:`.spiral`
(``reuse_solver=False`` builds a new one per edge, to measure what reuse saves).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..cspace import ConfigurationSpace
from ..errors import InputError
from ..geometry import PoseLike, TargetLike, wrap_angle
from ..probe import Probe
from ..result import PlanResult, Status
from ..validate import HEADING_TOL
from . import rrt
from . import spiral as sp
from ._common import Curve, RngLike, Stopwatch, check_call, finish, result
from .options import PlannerOptions, boolean, integer, opt, real, reals, unit_interval

#: Relative margin below κmax and κ'max that an edge must keep (the validator allows
#: 1e-3 on κ and 1e-2 on κ'; keeping inside absorbs its chord estimates).
EDGE_MARGIN = 2e-3
#: Default node curvatures as fractions of κmax.
NODE_KAPPA_FRACTIONS = (-0.7, -0.35, 0.0, 0.35, 0.7)
#: Default spread of the arrival headings around the arc heading (rad).
HEADING_SPREAD_RAD = 0.3
#: Default longest edge towards a drawn point (mm).
MAX_EDGE_MM = 40.0


class SpiralSteer:
    """SOLVE PARAMETERS with cubic spirals: ``steer(pose, point, max_length) -> Edge | None``.

    Each call tries up to ``tries`` (arrival heading, end curvature) pairs drawn at random
    without replacement from the sets and returns the first edge within the bounds.
    Counts ``calls``, ``solves``, ``converged`` and ``accepted`` and the solve time.
    """

    def __init__(self, probe, rng, target, *, kappa_node=0.0, kappa_start=0.0, heading_spread=0.3, n_headings=7,
                 reuse_solver=True, tries=4):
        self.tries = int(tries)
        self.solves = 0
        self.kmax = probe.kappa_max * (1 - EDGE_MARGIN)
        self.rmax = probe.kappa_rate_max * (1 - EDGE_MARGIN)
        self.rng = rng
        self.target = target
        self.kappas = np.atleast_1d(np.asarray(kappa_node, float))
        self.kappa_start = float(kappa_start)
        #: κ of each tree node, by its pose (the core stores poses only)
        self.node_kappa: dict = {}
        self.offsets = np.linspace(-heading_spread, heading_spread, n_headings) if n_headings > 1 else np.zeros(1)
        self.reuse = bool(reuse_solver)
        self.calls = self.converged = self.accepted = 0
        self.solve_time = 0.0

    def _candidates(self, pose, point, to_target):
        """(heading, κ_end) pairs to try, in random order (at most ``tries``, except
        towards the target)."""
        phi = math.atan2(point[1] - pose[1], point[0] - pose[0])
        arc = pose[2] + 2.0 * float(wrap_angle(phi - pose[2]))
        if to_target and self.target.heading is not None:
            heads = np.array([self.target.heading])
        elif to_target and self.target.heading_range is not None:
            heads = self.rng.uniform(*self.target.heading_range, size=len(self.offsets))
        else:
            heads = arc + self.offsets
        pairs = [(float(h), float(k)) for h in heads for k in self.kappas]
        # a connection to the target is worth every pair; other steers try a few
        order = self.rng.permutation(len(pairs))[: None if to_target else self.tries]
        return [pairs[i] for i in order]

    def __call__(self, pose, point, max_length):
        self.calls += 1
        pose = np.asarray(pose, float)
        point = np.asarray(point, float)
        d = math.hypot(point[0] - pose[0], point[1] - pose[1])
        if d < 1e-6:
            return None
        if max_length is not None and d > max_length:
            point = pose[:2] + (point - pose[:2]) * (max_length / d)
        k0 = self.node_kappa.get(tuple(pose), self.kappa_start)
        for heading, k1 in self._candidates(pose, point, max_length is None and self._is_target(point)):
            fn = None if self.reuse else sp.build_cubic_function()
            sol = sp.solve_cubic((pose[0], pose[1], pose[2], k0), (point[0], point[1], heading, k1), function=fn)
            self.solves += 1
            self.solve_time += sol.time
            if not sol.converged:
                continue
            self.converged += 1
            spi = sol.spiral
            k_ext, r_ext = spi.extremes(201)
            if k_ext > self.kmax or r_ext > self.rmax:
                continue
            self.accepted += 1
            end = spi.sample(np.array([0.0, spi.length]))[-1]
            end_pose = (float(end[1]), float(end[2]), float(end[3]))
            self.node_kappa[end_pose] = k1
            return rrt.Edge(tuple(pose), end_pose, spi.length, spi.sample, "spiral",
                            {"coeffs": spi.coeffs, "kappa0": spi.kappa0, "iterations": sol.iterations})
        return None

    def _is_target(self, point):
        return abs(point[0] - self.target.x) < 1e-9 and abs(point[1] - self.target.y) < 1e-9


@dataclass(frozen=True)
class LocallySmoothOptions(PlannerOptions):
    """Settings of :func:`plan_locally_smooth`."""

    #: curvatures at the nodes (1/mm), each |κ| < κmax, drawn from at random; None:
    #: NODE_KAPPA_FRACTIONS × κmax.  A single 0 is the thesis' "κ fixed" variant
    kappa_node: tuple | None = opt(None, reals(none=True))
    #: curvature at the start, the root (1/mm)
    kappa_start: float = opt(0.0, real())
    #: arrival headings are drawn from n_headings values in arc heading ± heading_spread (rad)
    heading_spread: float = opt(HEADING_SPREAD_RAD, real(0.0))
    n_headings: int = opt(7, integer(1))
    #: (heading, κ) pairs a steer tries before giving up
    tries: int = opt(6, integer(1))
    #: probability of drawing the target
    goal_bias: float = opt(0.1, unit_interval())
    #: points drawn for the tree
    max_iter: int = opt(3000, integer(1))
    #: seconds for the tree (s)
    time_limit: float = opt(10.0, real(0.0, strict=True))
    #: longest edge towards a drawn point (mm); None steers all the way
    max_step: float | None = opt(MAX_EDGE_MM, real(0.0, strict=True, none=True))
    #: shortcut the found branch with the same spiral steer
    prune: bool = opt(True, boolean())
    #: one cached CasADi function for every edge (False: one per edge, for measuring)
    reuse_solver: bool = opt(True, boolean())


def plan_locally_smooth(cspace: ConfigurationSpace, probe: Probe, start: PoseLike, target: TargetLike, *,
                        options: LocallySmoothOptions | None = None, initial: Any = None, rng: RngLike = None, ds: float = 0.5,
                        **kw: Any) -> PlanResult:
    """RG-RRT with cubic-spiral edges (thesis 3.3, 4.2.3).

    Parameters
    ----------
    cspace, probe, start, target, rng, ds
        The common call shape (``initial`` is checked and ignored: the tree needs no guess).
    options : LocallySmoothOptions, optional
        The settings; keyword arguments of its field names replace its fields (any
        other keyword is an InputError).  A single ``kappa_node`` of 0 rarely reaches
        targets that need near-κmax turns, because every edge must then ramp its
        curvature up from 0 and back down within |κ'| ≤ κ'max.

    Returns
    -------
    PlanResult
        ``info``: ``iterations``, ``nodes`` (tree size), ``edges`` (on the path),
        ``steer_calls``, ``steer_converged``, ``steer_accepted``, ``stopped``, ``tree``.
    """
    o = LocallySmoothOptions.from_call(options, kw)
    kappa_node, kappa_start, heading_spread, n_headings, tries, goal_bias, max_iter, time_limit, max_step, \
        prune, reuse_solver = (o.kappa_node, o.kappa_start, o.heading_spread, o.n_headings, o.tries, o.goal_bias,
                               o.max_iter, o.time_limit, o.max_step, o.prune, o.reuse_solver)
    sw = Stopwatch()
    with sw("check"):
        start, target, ds, gen = check_call(cspace, probe, start, target, ds, initial, rng)
        nodes = probe.kappa_max * np.asarray(NODE_KAPPA_FRACTIONS) if kappa_node is None else kappa_node
        kn = np.atleast_1d(np.asarray(nodes, float))
        if kn.ndim != 1 or kn.size == 0 or not np.all(np.abs(kn) < probe.kappa_max) or \
                not abs(kappa_start) < probe.kappa_max:
            raise InputError(f"kappa_node, kappa_start: expected curvatures |κ| < κmax = {probe.kappa_max:g} 1/mm, "
                             f"got {kappa_node!r}, {kappa_start!r}")
        if not (heading_spread >= 0 and math.isfinite(heading_spread)) or int(n_headings) < 1:
            raise InputError(f"heading_spread, n_headings: expected >= 0 and >= 1, got {heading_spread!r}, "
                             f"{n_headings!r}")
    steer = SpiralSteer(probe, gen, target, kappa_node=kn, kappa_start=kappa_start, heading_spread=heading_spread,
                        n_headings=int(n_headings), reuse_solver=reuse_solver, tries=tries)
    checker = rrt.EdgeChecker(cspace, probe)
    method = "locally-smooth"
    with sw("tree"):
        found = rrt.grow(cspace, probe, start, target, steer, rng=gen, goal_bias=goal_bias, max_iter=max_iter,
                         time_limit=time_limit, max_step=max_step, checker=checker)
    info = {"iterations": found.iterations, "nodes": found.tree.n, "stopped": found.stopped,
            "tree": found.tree.as_info()}
    if found.goal is None:
        info.update(steer_calls=steer.calls, steer_solves=steer.solves, steer_converged=steer.converged, steer_accepted=steer.accepted,
                    steer_solve_time=steer.solve_time)
        return result(Status.NO_PATH, None, None, method, start, target, sw, info,
                      f"{method}: no path after {found.iterations} iterations ({found.stopped})")
    edges = found.edges
    if prune and len(edges) > 1:
        with sw("prune"):
            pts = np.array([e.end[:2] for e in edges])
            pts[-1] = (target.x, target.y)
            short = rrt.shortcut(pts, (start.x, start.y, start.theta), steer, checker, rrt.reach_for(probe.rmin),
                                 heading_ok=lambda th: target.heading_ok(th, HEADING_TOL))
            info["pruned"] = short is not None and len(short) < len(edges)
            if short is not None and len(short) < len(edges):
                edges = short
    info.update(edges=len(edges), steer_calls=steer.calls, steer_solves=steer.solves, steer_converged=steer.converged,
                steer_accepted=steer.accepted, steer_solve_time=steer.solve_time)
    with sw("validate"):
        path, report = finish(Curve.chain(edges), cspace, probe, start, target, ds=ds, method=method)
    if not report.ok:
        return result(Status.NO_PATH, None, report, method, start, target, sw, info,
                      f"{method}: the tree's path fails the validator ({', '.join(sorted(report.kinds()))})")
    return result(Status.SOLVED, path, report, method, start, target, sw, info,
                  f"{method}: {len(edges)} spiral edges, {path.length:.1f} mm, {found.iterations} iterations")
