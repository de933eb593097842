"""The reachability-guided RRT core (thesis 2.3.4, Algorithm 2), with a pluggable steer.

The tree grows from the start pose.  Each iteration draws a point (the target with
probability ``goal_bias``, else a uniformly random point of the free configuration
space), keeps the nodes from which the point is :func:`reachable` (eq. 2.19), steers
from the nearest of them towards it (SOLVE PARAMETERS), and adds the new node if the
edge is valid (VALID EDGE, :class:`EdgeChecker`).  After every new node it tries to
connect that node directly to the exact target position, so a found path ends *at* the
target.

The steer is any callable ``steer(pose, point, max_length) -> Edge | None``:

* ``pose`` — ndarray (3,) ``(x, y, θ)`` of the tree node (world frame, mm, rad);
* ``point`` — ndarray (2,) the point to steer to (world mm), already known to be
  reachable from ``pose`` by :func:`reachable` (the core does that test);
* ``max_length`` — ``None`` to reach ``point`` exactly (used for the target), or a
  length in mm at which the steer may stop short (the optional maximum step);
* returns an :class:`Edge` starting at ``pose``, or ``None`` if it cannot steer there.

The circular-arc steer of :mod:`.rgrrt` and the straight-segment steer of
:mod:`.bezier` are examples; a cubic-spiral steer fits the same interface.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import InputError
from ..validate import HEADING_TOL
from .arcs import reachable, reachable_local, to_local  # noqa: F401  (re-exported: the tree core's geometry)


#: Spacing of an edge's collision samples, in pixels (VALID EDGE).
EDGE_CHECK_PIXELS = 0.25
#: Shortest edge (mm) a steer returns; below it the point is where the node is.
MIN_EDGE_MM = 1e-9


@dataclass(frozen=True)
class Edge:
    """One edge of the tree, from a node pose to a new pose.

    Attributes
    ----------
    start, end : tuple of 3 floats
        Poses ``(x, y, θ)`` at the edge's ends (mm, rad; θ unwrapped relative to start).
    length : float
        Arc length in mm (> 0).
    sampler : callable
        ``sampler(s)`` with ``s`` an ndarray (m,) of local arc lengths in [0, length]
        returns an ndarray (m, 5) of rows ``(s, x, y, θ, κ)``.
    kind : str
        E.g. ``"arc"`` or ``"line"``.
    params : dict
        Steer-specific parameters (e.g. ``{"kappa": κ, "phi": φ}`` for an arc).
    """

    start: tuple
    end: tuple
    length: float
    sampler: Callable[[np.ndarray], np.ndarray]
    kind: str = ""
    params: dict = field(default_factory=dict)

    def samples(self, step: float) -> np.ndarray:
        """Rows ``(s, x, y, θ, κ)`` at spacing ≤ ``step``, both ends included."""
        m = max(1, int(math.ceil(self.length / step - 1e-9)))
        return self.sampler(np.linspace(0.0, self.length, m + 1))


def reach_for(rmin: float):
    """The REACHABLE test (eq. 2.19) as the tree core's ``reach(poses, point, max_length)``."""

    def reach(poses, point, max_length=None):
        return reachable(poses, point, rmin)

    return reach


class EdgeChecker:
    """VALID EDGE on the configuration space.

    An edge is valid when its dense samples (every quarter pixel) are free: in the
    dilated configuration space, except that within the first ``probe.diameter`` mm
    of arc length from the start only raw ``avoid`` counts (the entry rule of the README's "Conventions in brief"),
    and when the path up to the edge's end is no longer than ``probe.max_length``.
    """

    def __init__(self, cspace, probe, step: float | None = None):
        self.cspace = cspace
        self.entry = float(probe.diameter)
        self.max_length = probe.max_length
        self.step = float(step) if step is not None else EDGE_CHECK_PIXELS * cspace.resolution
        self.checks = 0

    def __call__(self, edge: Edge, s0: float) -> bool:
        """Whether ``edge``, starting at arc length ``s0`` from the root, is valid."""
        self.checks += 1
        if self.max_length is not None and s0 + edge.length > self.max_length:
            return False
        pts = edge.samples(self.step)
        return bool(self.free(pts[:, 1], pts[:, 2], s0 + pts[:, 0]).all())

    def free(self, x, y, s):
        """Per point: free under the entry rule, given arc lengths ``s`` from the root."""
        cs = self.cspace
        entry = s < self.entry
        out = cs.is_free(x, y)
        if entry.any():
            out = np.where(entry, cs.is_free(x, y, dilated=False), out)
        return out


class NodeArrays:
    """Per-node arrays that double when full, and the parent links: the bookkeeping
    shared by :class:`Tree` and the 3-D :class:`~stingnlp.planners.rrt3d.Tree3D`.

    A subclass names its arrays in :attr:`ARRAYS` (all of one length, ``parents``
    among them) and calls :meth:`_make_room` before writing node ``n``.
    """

    ARRAYS: tuple[str, ...] = ("parents",)
    parents: np.ndarray
    n: int

    def _make_room(self) -> None:
        if self.n == len(self.parents):
            for name in self.ARRAYS:
                old = getattr(self, name)
                new = np.empty((2 * len(old),) + old.shape[1:], dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)

    def branch(self, i: int) -> list[int]:
        """Node indices from the root to node ``i``."""
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parents[i])
        return out[::-1]


class Tree(NodeArrays):
    """Node poses, parents, arc lengths from the root and the edges into each node."""

    ARRAYS = ("poses", "parents", "s_root")

    def __init__(self, root, capacity: int = 1024):
        self.poses = np.empty((capacity, 3))
        self.parents = np.empty(capacity, dtype=np.int64)
        self.s_root = np.empty(capacity)
        self.edges: list[Edge | None] = []
        self.n = 0
        self.add(np.asarray(root, float), -1, None, 0.0)

    def add(self, pose, parent: int, edge: Edge | None, s_root: float) -> int:
        self._make_room()
        i = self.n
        self.poses[i] = pose
        self.parents[i] = parent
        self.s_root[i] = s_root
        self.edges.append(edge)
        self.n += 1
        return i

    def as_info(self, step: float = 1.0) -> dict:
        """Plain arrays for plotting: ``poses`` (n, 3), ``parents`` (n,) (-1 at the root),
        ``edges`` (list of (m, 2) polylines, one per non-root node, in node order)."""
        return {
            "poses": self.poses[: self.n].copy(),
            "parents": self.parents[: self.n].copy(),
            "edges": [e.samples(step)[:, 1:3] for e in self.edges[1:] if e is not None],
        }


@dataclass
class SearchResult:
    """Outcome of :func:`grow`.

    ``goal`` is the index of the node at the target (None if not reached); ``nodes``
    the branch from root to it; ``edges`` the edges along that branch.
    """

    tree: Tree
    goal: int | None
    iterations: int
    stopped: str  # "reached", "max_iter" or "time_limit"

    @property
    def nodes(self) -> list[int]:
        return self.tree.branch(self.goal) if self.goal is not None else []

    @property
    def edges(self) -> list[Edge]:
        return [e for e in (self.tree.edges[i] for i in self.nodes[1:]) if e is not None]


class FreeSampler:
    """Uniform random points of the free configuration space (world mm)."""

    def __init__(self, cspace, rng):
        free = np.flatnonzero(~np.asarray(cspace.obstacle).ravel())
        self.rows, self.cols = np.divmod(free, cspace.shape[1])
        self.res = cspace.resolution
        self.rng = rng

    def __call__(self, n: int) -> np.ndarray:
        k = self.rng.integers(0, len(self.rows), n)
        jitter = self.rng.uniform(-0.5, 0.5, (n, 2))
        return np.column_stack([self.cols[k] + jitter[:, 0], self.rows[k] + jitter[:, 1]]) * self.res


class Draws:
    """The points a tree grows towards (thesis Algorithm 2's SAMPLE), shared by
    :func:`grow` and the 3-D :func:`~stingnlp.planners.rrt3d.grow3d`.

    Iterating yields, up to ``max_iter`` times, ``goal`` with probability
    ``goal_bias`` else the next point of ``sampler`` (drawn ``batch`` at a time, then
    ``batch`` coins from ``rng``), and stops early once ``time_limit`` seconds from
    ``t0`` are used up (checked before every batch, and by :meth:`late`).  ``it`` counts
    the draws; ``stopped`` says why the loop ended (``max_iter`` or ``time_limit``).
    """

    BATCH = 256          #: points drawn at a time
    LATE_EVERY = 16      #: draws between the time checks of :meth:`late`

    def __init__(self, sampler: Callable[[int], np.ndarray], goal: np.ndarray, rng: np.random.Generator,
                 goal_bias: float, max_iter: int, time_limit: float, t0: float):
        self.sampler, self.goal, self.rng = sampler, goal, rng
        self.goal_bias, self.max_iter, self.time_limit, self.t0 = goal_bias, max_iter, time_limit, t0
        self.it = 0
        self.stopped = "max_iter"

    def _over(self) -> bool:
        return time.perf_counter() - self.t0 > self.time_limit

    def __iter__(self) -> Iterator[np.ndarray]:
        pts: Any = None
        coins: Any = None
        while self.it < self.max_iter:
            k = self.it % self.BATCH
            if k == 0:
                if self._over():
                    self.stopped = "time_limit"
                    return
                pts = self.sampler(self.BATCH)
                coins = self.rng.random(self.BATCH) < self.goal_bias
            self.it += 1
            yield self.goal if coins[k] else pts[k]

    def late(self) -> bool:
        """After a new node: every :attr:`LATE_EVERY` draws, whether the time is up
        (then ``stopped`` is ``time_limit`` and the caller stops)."""
        if self.it % self.LATE_EVERY == 0 and self._over():
            self.stopped = "time_limit"
            return True
        return False


def attempts(max_tries: int, time_limit: float) -> Iterator[tuple[int, float]]:
    """``(attempt, seconds left)`` for up to ``max_tries`` trees sharing ``time_limit`` s
    (stops when the time is used up): the retry loop of the tree planners."""
    t0 = time.perf_counter()
    for attempt in range(max_tries):
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0:
            return
        yield attempt, left


def grow(cspace, probe, start, target, steer, *, rng, goal_bias: float = 0.1, max_iter: int = 3000,
         time_limit: float = 2.0, max_step: float | None = None, checker: EdgeChecker | None = None,
         reach: Callable | None = None, connect_radius: float | None = None) -> SearchResult:
    """Grow a reachability-guided RRT from ``start`` until it connects to ``target``.

    Parameters
    ----------
    cspace : ConfigurationSpace
    probe : Probe
        ``rmin`` for REACHABLE; ``diameter`` and ``max_length`` for VALID EDGE.
    start : Pose
    target : Target
        The exact target position; if it has a heading or heading range, only a final
        edge arriving with an allowed heading connects.
    steer : callable
        ``steer(pose, point, max_length) -> Edge | None`` (see the module docstring).
    rng : numpy.random.Generator
    goal_bias : float
        Probability of drawing the target instead of a random free point.
    max_iter : int
        Points drawn (each one an iteration, whether or not any node can reach it).
    time_limit : float
        Seconds; the search stops after it (checked every few iterations).
    max_step : float or None
        Largest edge length towards a drawn point (passed to ``steer``); ``None`` steers
        all the way.  Connections to the target are never clipped.
    checker : EdgeChecker, optional
        VALID EDGE; by default one on ``cspace`` and ``probe``.
    reach : callable, optional
        ``reach(poses (n, 3), point (2,), max_length) -> bool (n,)``: which nodes the
        steer can reach ``point`` from by an edge of at most ``max_length`` (None: all
        the way).  Default :func:`reachable` with ``probe.rmin`` (max_length ignored:
        truncating an arc keeps its radius).  A steer that clips differently (e.g.
        straight segments) passes the matching test.
    connect_radius : float or None
        Only nodes within this distance (mm) of the target try the direct connection;
        ``None``: every new node tries.  (A planner that wants edges of similar lengths,
        like the Bézier smoother, sets it.)

    Returns
    -------
    SearchResult
    """
    if not 0.0 <= goal_bias <= 1.0:
        raise InputError(f"goal_bias: expected a probability in [0, 1], got {goal_bias!r}")
    if max_step is not None and not max_step > 0:
        raise InputError(f"max_step: expected a length > 0 mm or None, got {max_step!r}")
    checker = checker or EdgeChecker(cspace, probe)
    if reach is None:
        reach = reach_for(probe.rmin)
    goal = np.array([target.x, target.y])
    need_heading = target.has_heading
    tree = Tree([start.x, start.y, start.theta])
    t0 = time.perf_counter()

    def try_goal(i):
        pose = tree.poses[i]
        if connect_radius is not None and math.hypot(pose[0] - goal[0], pose[1] - goal[1]) > connect_radius:
            return None
        if not bool(reach(pose, goal, None)):
            return None
        e = steer(pose, goal, None)
        if e is None or (need_heading and not target.heading_ok(e.end[2], HEADING_TOL)):
            return None
        if not checker(e, tree.s_root[i]):
            return None
        return tree.add(np.asarray(e.end), i, e, tree.s_root[i] + e.length)

    g = try_goal(0)
    if g is not None:
        return SearchResult(tree, g, 0, "reached")
    draws = Draws(FreeSampler(cspace, rng), goal, rng, goal_bias, max_iter, time_limit, t0)
    for p in draws:
        n = tree.n
        ok = reach(tree.poses[:n], p, max_step)
        if not ok.any():
            continue
        d2 = np.where(ok, (tree.poses[:n, 0] - p[0]) ** 2 + (tree.poses[:n, 1] - p[1]) ** 2, np.inf)
        near = int(np.argmin(d2))
        e = steer(tree.poses[near], p, max_step)
        if e is None or not checker(e, tree.s_root[near]):
            continue
        j = tree.add(np.asarray(e.end), near, e, tree.s_root[near] + e.length)
        g = try_goal(j)
        if g is not None:
            return SearchResult(tree, g, draws.it, "reached")
        if draws.late():
            break
    return SearchResult(tree, None, draws.it, draws.stopped)


def shortcut(points, start, steer, checker: EdgeChecker, reach, *, heading_ok=None):
    """Greedy pruning of a tree branch: from each kept point, jump to the furthest later
    point that one reachable, valid edge of ``steer`` connects to.

    Parameters
    ----------
    points : ndarray of shape (k, 2)
        The branch's node positions after the root, the last one the target.
    start : array_like (3,)
        The root pose.
    steer, checker, reach
        As for :func:`grow` (``reach(poses, point, max_length) -> bool``).
    heading_ok : callable, optional
        ``heading_ok(theta) -> bool`` for the final edge's arrival heading.

    Returns
    -------
    list of Edge or None
        The pruned chain of edges (ending exactly at ``points[-1]``), or ``None`` if the
        greedy pass got stuck (a node's original edge no longer fits once the heading
        into it changed); the caller then keeps the unpruned branch.
    """
    pose = np.asarray(start, float)
    s0 = 0.0
    i = -1
    k = len(points)
    out = []
    while i < k - 1:
        for j in range(k - 1, i, -1):
            p = points[j]
            if not bool(reach(pose, p, None)):
                continue
            e = steer(pose, p, None)
            if e is None:
                continue
            if j == k - 1 and heading_ok is not None and not heading_ok(e.end[2]):
                continue
            if checker(e, s0):
                break
        else:
            return None
        out.append(e)
        pose = np.asarray(e.end, float)
        s0 += e.length
        i = j
    return out


def chain_samples(edges, step: float):
    """Dense ``(s, x, y, θ, κ)`` arrays of a chain of edges, s from 0, duplicate
    junction points dropped (κ takes the value of the following edge there)."""
    rows = []
    s0 = 0.0
    for n, e in enumerate(edges):
        r = e.samples(step).copy()
        r[:, 0] += s0
        rows.append(r if n == len(edges) - 1 else r[:-1])
        s0 += e.length
    a = np.vstack(rows)
    return a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4]
