"""RG-RRT in 3-D: a reachability-guided RRT over constant-curvature arcs in any plane.

The 3-D form of the thesis' RG-RRT (section 3.2, Algorithm 2) and of the 2-D
:mod:`.rrt` core + :mod:`.rgrrt` steer.  A node is a position and a unit tangent.  Each
iteration draws a point (the target with probability ``goal_bias``, else a uniform free
point of the query's region), keeps the nodes from which it is REACHABLE (one arc of
radius ≥ rmin, outside the node's horn torus, see :mod:`.arcs3d`), steers from the
nearest of them by the arc through it in the plane of the node's tangent and the point
(SOLVE PARAMETERS, truncated to ``max_step``), and adds the new node if the edge is
collision free (VALID EDGE, :class:`EdgeChecker3D`).  Every new node tries the arc to
the exact target; a target with an arrival direction (fixed or cone) accepts only arcs
arriving within it (rejection — a fixed direction is then met only by chance; use
:mod:`.smooth3d`, whose fit turns the arrival onto it).  The branch is greedily shortcut.

Curvature is piecewise constant with |k| ≤ 1/rmin, so it jumps at the arc junctions and
the κ' bound cannot hold there: paths are validated with ``kappa_rate`` waived, as
``rgrrt`` in 2-D.  :mod:`.smooth3d` turns them into κ-continuous paths.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geometry3d import as_pose3d, as_target3d
from ..probe import Probe
from ..result import Status
from ._common import Stopwatch, as_rng, check_ds, result
from .arcs3d import Arc, arc_to, reachable
from .rrt import Draws, NodeArrays, attempts

METHOD = "rgrrt3d"

#: Collision sampling step along edges (mm); the validator samples at ≤ 0.1 mm too.
CHECK_STEP = 0.1
#: Clearance (mm) an edge sample must keep, so the trilinear field between samples
#: (slope ≤ √3 per voxel side) stays ≥ 0: ≥ √3·CHECK_STEP/2.
CHECK_MARGIN = 0.09
#: Default margin (mm) around the start–target box in which points are drawn.
SAMPLE_MARGIN = 40.0


def check_inputs3d(volume, probe, start, target):
    """Validate a 3-D query; return ``(Pose3D, Target3D)`` or raise :class:`InputError`.

    The start must be inside the volume and not in raw ``avoid`` and its first
    ``diameter`` mm straight ahead must stay out of raw ``avoid`` (an entry into the
    brain); the target must be inside the volume with clearance ≥ 0 (free in the dilated
    configuration space)."""
    if not isinstance(probe, Probe):
        raise InputError(f"probe: expected a stingnlp.Probe, got {type(probe).__name__}")
    if len(getattr(volume, "shape", ())) != 3 or not hasattr(volume, "clearance"):
        raise InputError(f"volume: expected a 3-D stingnlp Volume, got {type(volume).__name__}")
    start, target = as_pose3d(start), as_target3d(target)
    if hasattr(volume, "check_query"):
        return volume.check_query(start, target, probe)
    for name, p in (("start", start.position), ("target", target.position)):
        if not bool(np.all(volume.inside(p[None]))):
            lo, hi = volume.bounds
            raise InputError(f"{name}: expected a point inside the volume {np.round(lo, 2).tolist()} .. "
                             f"{np.round(hi, 2).tolist()} mm, got {p.tolist()}")
    if bool(np.any(volume.in_avoid(start.position[None]))):
        raise InputError(f"start: expected a point outside 'avoid', got {start.position.tolist()} inside it")
    ahead = start.position + np.linspace(0.0, probe.diameter, 9)[:, None] * start.direction
    if bool(np.any(volume.in_avoid(ahead))):
        raise InputError(f"start: expected a direction into the brain, got {start.direction.tolist()}, which "
                         f"leaves through 'avoid' within {probe.diameter:g} mm")
    if not float(volume.clearance(target.position[None])[0]) >= 0.0:
        raise InputError(f"target: expected a point in free space, got {target.position.tolist()} inside "
                         "'avoid' or its dilated margin")
    return start, target


class EdgeChecker3D:
    """VALID EDGE on a :class:`~stingnlp.volume.Volume`.

    An arc is valid when its samples every :data:`CHECK_STEP` mm keep a clearance ≥
    :data:`CHECK_MARGIN` from the dilated ``avoid`` set — except within the first
    ``probe.diameter`` mm of the path, where only raw ``avoid`` counts (the entry rule)
    — and the path up to its end is no longer than ``probe.max_length``.
    """

    def __init__(self, volume, probe, step: float = CHECK_STEP, margin: float = CHECK_MARGIN):
        self.volume, self.step, self.margin = volume, float(step), float(margin)
        self.entry = float(probe.diameter)
        self.max_length = probe.max_length
        self.checks = 0

    def free(self, points, s) -> np.ndarray:
        """Per point (n, 3) at path arc lengths ``s`` (n,): free under the entry rule."""
        out = np.asarray(self.volume.clearance(points)) >= self.margin
        entry = np.asarray(s) < self.entry
        if entry.any():
            out = np.where(entry, ~np.asarray(self.volume.in_avoid(points), bool), out)
        return out

    def __call__(self, arc: Arc, s0: float) -> bool:
        self.checks += 1
        if self.max_length is not None and s0 + arc.length > self.max_length:
            return False
        m = max(1, int(math.ceil(arc.length / self.step)))
        s = np.linspace(0.0, arc.length, m + 1)
        pts, _, _ = arc.frames(s)
        return bool(self.free(pts, s0 + s).all())


class Tree3D(NodeArrays):
    """Node positions, tangents, parents, arc lengths from the root, and the arc into
    each node."""

    ARRAYS = ("p", "t", "parents", "s_root")

    def __init__(self, p, t, capacity: int = 1024):
        self.p = np.empty((capacity, 3))
        self.t = np.empty((capacity, 3))
        self.parents = np.empty(capacity, dtype=np.int64)
        self.s_root = np.empty(capacity)
        self.arcs: list[Arc | None] = []
        self.n = 0
        self.add(p, t, -1, None, 0.0)

    def add(self, p, t, parent: int, arc: Arc | None, s_root: float) -> int:
        self._make_room()
        i = self.n
        self.p[i], self.t[i], self.parents[i], self.s_root[i] = p, t, parent, s_root
        self.arcs.append(arc)
        self.n += 1
        return i

    def as_info(self, step: float = 2.0) -> dict:
        """Plain arrays for plotting: ``points`` (n, 3), ``parents`` (n,), ``edges``
        (list of (m, 3) polylines, one per non-root node)."""
        edges = []
        for a in self.arcs[1:]:
            m = max(1, int(math.ceil(a.length / step)))
            edges.append(a.frames(np.linspace(0.0, a.length, m + 1))[0])
        return {"points": self.p[: self.n].copy(), "parents": self.parents[: self.n].copy(), "edges": edges}


class RegionSampler:
    """Uniform points of the volume's free (not raw ``avoid``) region inside the
    start–target bounding box grown by ``margin`` mm (rejection sampling)."""

    def __init__(self, volume, start, target, rng, margin: float = SAMPLE_MARGIN):
        lo, hi = (np.asarray(b, float) for b in volume.bounds)
        ends = np.vstack([start.position, target.position])
        self.lo = np.maximum(lo, ends.min(axis=0) - margin)
        self.hi = np.minimum(hi, ends.max(axis=0) + margin)
        self.volume, self.rng = volume, rng

    def __call__(self, n: int) -> np.ndarray:
        out = np.empty((0, 3))
        for _ in range(50):
            pts = self.rng.uniform(self.lo, self.hi, (4 * n, 3))
            pts = pts[~np.asarray(self.volume.in_avoid(pts), bool)]
            out = np.vstack([out, pts])
            if len(out) >= n:
                return out[:n]
        raise InputError("volume: expected free tissue around the query, got (almost) only 'avoid'")


@dataclass
class Search3D:
    """Outcome of :func:`grow3d`: the tree, the target node (None if not reached), the
    iterations used and why it stopped (``reached``, ``max_iter``, ``time_limit``)."""

    tree: Tree3D
    goal: int | None
    iterations: int
    stopped: str

    @property
    def arcs(self) -> list[Arc]:
        return [self.tree.arcs[i] for i in self.tree.branch(self.goal)[1:]] if self.goal is not None else []


def grow3d(volume, probe, start, target, *, rng, rmin: float | None = None, goal_bias: float = 0.1,
           max_iter: int = 4000, time_limit: float = 2.0, max_step: float | None = 20.0,
           checker: EdgeChecker3D | None = None, sample_margin: float = SAMPLE_MARGIN) -> Search3D:
    """Grow a reachability-guided RRT of arcs from ``start`` until an arc reaches ``target``.

    Parameters
    ----------
    volume : Volume
    probe : Probe
    start : Pose3D
    target : Target3D
        Exact target position; a direction (fixed or cone) is met by rejection.
    rng : numpy.random.Generator
    rmin : float, optional
        Radius bound for REACHABLE (mm); default ``probe.rmin`` (the smooth planner
        passes a larger one to leave room for its corrections).
    goal_bias, max_iter, time_limit, max_step
        As in the 2-D :func:`stingnlp.planners.rrt.grow` (mm, s).
    checker : EdgeChecker3D, optional
    sample_margin : float
        See :class:`RegionSampler` (mm).
    """
    if not 0.0 <= goal_bias <= 1.0:
        raise InputError(f"goal_bias: expected a probability in [0, 1], got {goal_bias!r}")
    if max_step is not None and not max_step > 0:
        raise InputError(f"max_step: expected a length > 0 mm or None, got {max_step!r}")
    rmin = float(probe.rmin if rmin is None else rmin)
    checker = checker or EdgeChecker3D(volume, probe)
    goal = target.position
    tree = Tree3D(start.position, start.direction)
    t0 = time.perf_counter()

    def add(i, arc):
        p, t = arc.end()
        return tree.add(p, t, i, arc, tree.s_root[i] + arc.length)

    def try_goal(i):
        if not bool(reachable(tree.p[i], tree.t[i], goal, rmin)):
            return None
        arc = arc_to(tree.p[i], tree.t[i], goal)
        if arc is None or not target.direction_ok(arc.end()[1]) or not checker(arc, tree.s_root[i]):
            return None
        return add(i, arc)

    g = try_goal(0)
    if g is not None:
        return Search3D(tree, g, 0, "reached")
    draws = Draws(RegionSampler(volume, start, target, rng, sample_margin), goal, rng, goal_bias, max_iter,
                  time_limit, t0)
    for q in draws:
        n = tree.n
        ok = reachable(tree.p[:n], tree.t[:n], q, rmin)
        if not ok.any():
            continue
        d2 = np.where(ok, np.sum((tree.p[:n] - q) ** 2, axis=1), np.inf)
        near = int(np.argmin(d2))
        arc = arc_to(tree.p[near], tree.t[near], q, max_step)
        if arc is None or not checker(arc, tree.s_root[near]):
            continue
        g = try_goal(add(near, arc))
        if g is not None:
            return Search3D(tree, g, draws.it, "reached")
        if draws.late():
            break
    return Search3D(tree, None, draws.it, draws.stopped)


def shortcut3d(points, start, checker: EdgeChecker3D, rmin: float, target=None, budget: int = 400) -> list[Arc] | None:
    """Prune a branch: from each kept pose, one arc to the furthest later node position
    (the last one the target) that is reachable and valid, backtracking to a nearer
    node when the rest cannot be completed from the new tangent.

    Parameters
    ----------
    points : ndarray (k, 3)
        The branch's node positions after the root; the last one is the target.
    start : Pose3D
    checker : EdgeChecker3D
    rmin : float
    target : Target3D, optional
        Its direction requirement applies to the final arc.
    budget : int
        Largest number of arcs tried (the search is depth-first, furthest first).

    Returns
    -------
    list of Arc, or None if no chain was found within the budget (keep the branch).
    """
    k = len(points)
    left = [int(budget)]

    def solve(p, t, s0, i):
        if i == k - 1:
            return []
        for j in range(k - 1, i, -1):
            if left[0] <= 0:
                return None
            if not bool(reachable(p, t, points[j], rmin)):
                continue
            arc = arc_to(p, t, points[j])
            if arc is None or (j == k - 1 and target is not None and not target.direction_ok(arc.end()[1])):
                continue
            left[0] -= 1
            if not checker(arc, s0):
                continue
            rest = solve(*arc.end(), s0 + arc.length, j)
            if rest is not None:
                return [arc] + rest
        return None

    return solve(start.position, start.direction, 0.0, -1)


def chain_frames(arcs, ds: float):
    """Uniform samples (spacing ≤ ``ds``) of a chain of arcs: ``s`` (n,), ``points``,
    ``tangents``, ``curvature`` (n, 3), exact on each arc; at a junction the curvature
    is the following arc's."""
    ends = np.cumsum([0.0] + [a.length for a in arcs])
    total = float(ends[-1])
    m = max(1, int(math.ceil(total / ds - 1e-9)))
    s = np.linspace(0.0, total, m + 1)
    idx = np.clip(np.searchsorted(ends, s, side="right") - 1, 0, len(arcs) - 1)
    pts, tan, cur = np.empty((m + 1, 3)), np.empty((m + 1, 3)), np.empty((m + 1, 3))
    for j, a in enumerate(arcs):
        sel = idx == j
        pts[sel], tan[sel], cur[sel] = a.frames(s[sel] - ends[j])
    return s, pts, tan, cur


def make_path(s, pts, tan, cur, method, start, target, probe, waived=(), volume=None):
    """A :class:`~stingnlp.path3d.Path3D` from exact frames (imported lazily), with its
    costs on ``volume`` stored (so ``PlanResult.costs`` works as in 2-D)."""
    from ..path3d import Path3D

    path = Path3D.from_frames(s, pts, tan, cur, method=method, start=start, target=target, probe=probe,
                              waived=tuple(waived))
    return path.with_costs(path.costs(volume, probe)) if volume is not None else path


def validate_path(path, volume, probe, start, target, waive=(), ds=None, dense=None):
    """The independent 3-D validator's report (samples at most ``ds`` mm apart).

    ``dense``, if given, is a callable ``dense(step) -> (s, points, tangents, curvature)``
    sampling the planner's own curve at spacing ≤ ``step``; that curve is validated too,
    at :func:`~stingnlp.validate.dense_step` (as 2-D's ``finish(dense=...)``), in the
    same call, and the report is of both.
    """
    from ..validate3d import dense_step, validate3d

    curve = None if dense is None else dense(dense_step(probe, path.length))
    return validate3d(path, volume, probe, start, target, waive=tuple(waive), ds=ds, dense=curve)


def plan_rgrrt3d(volume, probe, start, target, *, initial=None, rng=None, ds: float = 0.5, options=None):
    """Plan with a reachability-guided RRT of 3-D arcs (thesis Algorithm 2 in 3-D).

    The path is a chain of arcs (each in its own plane, |k| ≤ 1/rmin) ending exactly at
    the target, validated by :func:`~stingnlp.validate3d.validate3d` with
    ``kappa_rate`` waived (the curvature jumps at arc junctions), on its samples and on
    the exact arcs at :func:`~stingnlp.validate.dense_step`.  A warm start, not a
    path the probe can follow as is.

    Parameters
    ----------
    volume : Volume
    probe : Probe
    start : Pose3D or (x, y, z, dx, dy, dz)
    target : Target3D or (x, y, z)
    initial : ignored
        Accepted for the common call shape.
    rng : numpy.random.Generator | int | None
    ds : float
        Output spacing bound (mm).
    options : dict, optional
        ``max_iter`` (4000 per tree), ``time_limit`` (5 s, all trees), ``goal_bias``
        (0.1), ``max_step`` (20 mm), ``shortcut`` (True), ``max_tries`` (3),
        ``sample_margin`` (40 mm).

    Returns
    -------
    PlanResult
        ``info``: ``tree``, ``arcs`` (list of (κ, length)), ``tries``, ``iterations``,
        ``tree_nodes``.
    """
    opts = _options(options, {"max_iter": 4000, "time_limit": 5.0, "goal_bias": 0.1, "max_step": 20.0,
                               "shortcut": True, "max_tries": 3, "sample_margin": SAMPLE_MARGIN})
    sw, ds, start, target, gen, checker, info = begin3d(volume, probe, start, target, rng, ds)
    report = None
    for arcs, res in search_arcs(volume, probe, start, target, gen, checker, opts, info, sw):
        with sw("validate"):
            path = make_path(*chain_frames(arcs, ds), METHOD, start, target, probe, ("kappa_rate",), volume)
            report = validate_path(path, volume, probe, start, target, ("kappa_rate",), ds,
                                   dense=lambda step, arcs=arcs: chain_frames(arcs, step))
        info["arcs"] = [(a.kappa, a.length) for a in arcs]
        if report.ok:
            return result(Status.SOLVED, path, report, METHOD, start, target, sw, info,
                          f"{len(arcs)} arc(s), {sum(a.length for a in arcs):.1f} mm; κ' bound waived "
                          "(κ jumps at arc junctions)")
    return result(Status.NO_PATH, None, report, METHOD, start, target, sw, info,
                  no_path_message(report, info, "arc path"))


def begin3d(volume, probe, start, target, rng, ds):
    """The set-up of the 3-D tree planners: ``(stopwatch, checked ds, Pose3D, Target3D,
    generator, EdgeChecker3D, info)``; raises :class:`InputError` for a bad query."""
    sw = Stopwatch()
    ds = check_ds(ds)
    start, target = check_inputs3d(volume, probe, start, target)
    return sw, ds, start, target, as_rng(rng), EdgeChecker3D(volume, probe), {"tries": 0, "iterations": 0}


def no_path_message(report, info, what: str) -> str:
    """Why a 3-D tree planner found no path: no branch reached the target (``report`` is
    None), or the last ``what`` failed validation."""
    if report is None:
        return f"no tree branch reached the target ({info.get('stopped', 'budget')}, {info['iterations']} iterations)"
    return f"{what} failed validation: {', '.join(sorted(report.kinds()))}"


def search_arcs(volume, probe, start, target, gen, checker, opts, info, sw, rmin=None):
    """Yield ``(arcs, search)`` for each tree (of up to ``opts['max_tries']``, within
    ``opts['time_limit']`` s) whose branch reached the target, shortcut if asked."""
    rmin = float(probe.rmin if rmin is None else rmin)
    for attempt, left in attempts(max(1, int(opts["max_tries"])), opts["time_limit"]):
        info["tries"] = attempt + 1
        with sw("tree"):
            res = grow3d(volume, probe, start, target, rng=gen, rmin=rmin, goal_bias=opts["goal_bias"],
                         max_iter=opts["max_iter"], time_limit=left, max_step=opts["max_step"], checker=checker,
                         sample_margin=opts["sample_margin"])
        info["iterations"] += res.iterations
        info["tree_nodes"] = res.tree.n
        info["tree"] = res.tree.as_info()
        if res.goal is None:
            info["stopped"] = res.stopped
            continue
        arcs = res.arcs
        if opts["shortcut"] and len(arcs) > 1:
            with sw("shortcut"):
                nodes = res.tree.branch(res.goal)[1:]
                pruned = shortcut3d(res.tree.p[nodes], start, checker, rmin, target)
            if pruned is not None and sum(a.length for a in pruned) <= sum(a.length for a in arcs) + 1e-9:
                arcs = pruned
        yield arcs, res


def _options(options, defaults: dict) -> dict:
    """``options`` merged over ``defaults``; unknown keys are bad input."""
    opts = dict(defaults)
    if options is None:
        return opts
    if not isinstance(options, dict):
        raise InputError(f"options: expected a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise InputError(f"options: expected keys among {', '.join(sorted(defaults))}, got {', '.join(unknown)}")
    opts.update(options)
    return opts
