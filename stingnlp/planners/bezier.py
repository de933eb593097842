"""Globally smooth planner (thesis 3.4): RG-RRT of line segments, smoothed by one Bézier curve.

The RG-RRT core (:mod:`.rrt`) grows a tree whose edges are straight segments, with
REACHABLE taken relative to the node's heading.  By default that heading is the end
tangent of the REACHABLE arc whose chord the segment is (``heading="chord"``); the
thesis' rule, heading = segment direction, is ``heading="segment"`` (it cannot turn
tightly enough for the bundled default case, see :func:`plan_globally_smooth`).
The branch to the target is the Bézier control polygon; one Bézier curve
over it (eq. 3.6) is evaluated with numpy, reparametrised by arc length, with θ from the
tangent and the signed curvature of eq. 3.9.

The thesis assumes the curvature is then bounded because the polygon came from
RG-RRT; that is not guaranteed (nor is the κ' bound, nor collision, since the curve
cuts the polygon's corners), so every candidate goes through the full validator and
the planner refines and retries (see :func:`plan_globally_smooth`).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import comb

from ..cspace import ConfigurationSpace
from ..errors import InputError
from ..geometry import PoseLike, TargetLike
from ..probe import Probe
from ..result import PlanResult, Status
from ..validate import HEADING_TOL
from ._common import RngLike, Stopwatch, check_call, finish, result
from .arcs import arc_sampler, reachable_local, solve_arc, to_local
from .options import PlannerOptions, boolean, choice, integer, opt, real, reals, unit_interval
from .rrt import Edge, EdgeChecker, attempts, grow
from .rrt import shortcut as prune_branch

METHOD = "globally-smooth"

#: Largest Bézier degree evaluated (the Bernstein basis in float64 is accurate far
#: beyond it; high degrees only flatten the curve).
MAX_DEGREE = 60
#: Default longest tree segment (mm), also the spacing of the control polygon's vertices.
MAX_SEGMENT_MM = 10.0
#: Default control-point counts tried after the branch polygon itself.
RESAMPLE_COUNTS = (12, 16, 20, 25, 30)


# ---------------------------------------------------------------------- Bézier maths
def bernstein(n: int, t) -> np.ndarray:
    """Bernstein basis b_{i,n}(t) = C(n, i) tⁱ (1 − t)ⁿ⁻ⁱ.

    Parameters
    ----------
    n : int
        Degree (≥ 0).
    t : array_like of shape (m,)
        Parameters in [0, 1].

    Returns
    -------
    ndarray of shape (m, n + 1)
        All terms are non-negative and sum to 1, so evaluating a curve as
        ``bernstein(n, t) @ P`` is a convex combination: no cancellation, stable for
        the degrees used here.
    """
    t = np.asarray(t, float).ravel()
    u = 1.0 - t
    # powers by running products, column by column (far cheaper than ** on large
    # arrays; relative error n·eps)
    tp = np.empty((n + 1, len(t)))
    up = np.empty((n + 1, len(t)))
    tp[0] = up[0] = 1.0
    for j in range(1, n + 1):
        np.multiply(tp[j - 1], t, out=tp[j])
        np.multiply(up[j - 1], u, out=up[j])
    return (comb(n, np.arange(n + 1))[:, None] * tp * up[::-1]).T


def bezier(points, t, derivative: int = 0) -> np.ndarray:
    """A Bézier curve (eq. 3.6) or its derivative with respect to t.

    The k-th derivative is the degree n−k Bézier of the k-th forward differences of the
    control points times n!/(n−k)! (the hodograph).

    Parameters
    ----------
    points : array_like of shape (n + 1, 2)
    t : array_like of shape (m,)
    derivative : int

    Returns
    -------
    ndarray of shape (m, 2)
    """
    p = np.asarray(points, float)
    n = len(p) - 1
    if derivative > n:
        return np.zeros((len(np.atleast_1d(t)), p.shape[1]))
    d = np.diff(p, n=derivative, axis=0) * math.perm(n, derivative)
    return bernstein(n - derivative, t) @ d


def bezier_curvature(points, t) -> np.ndarray:
    """Signed curvature (eq. 3.9 without the absolute value), 1/mm.

    κ = (x′y″ − y′x″) / (x′² + y′²)^{3/2}, which is dθ/ds for θ = atan2(y′, x′): positive
    when θ increases (README "Conventions in brief"; in the y-down picture a clockwise turn).
    """
    d1 = bezier(points, t, 1)
    d2 = bezier(points, t, 2)
    return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3


_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


def bezier_samples(points, n_samples: int | None = None):
    """Dense ``(s, x, y, θ, κ)`` of a Bézier curve, s its arc length from 0.

    The curve is evaluated at ``n_samples`` uniform parameters; arc length between
    consecutive ones is integrated with 4-point Gauss–Legendre on the speed |B′(t)|,
    so s agrees with the chord lengths to far below the validator's tolerance.
    Evaluated in chunks, so large ``n_samples`` stay within a few MB.

    Returns
    -------
    s, x, y, theta, kappa : ndarrays of shape (n_samples,)
        θ unwrapped, from the tangent; κ signed (eq. 3.9).
    """
    p = np.asarray(points, float)
    poly = float(np.sum(np.hypot(*np.diff(p, axis=0).T)))
    m = n_samples or max(2000, int(40 * poly))
    t = np.linspace(0.0, 1.0, m)
    h = t[1] - t[0]
    xy, d1, kap, ds_ = [], [], [], []
    for a in range(0, m, _CHUNK):
        tc = t[a: a + _CHUNK]
        xy.append(bezier(p, tc))
        d1.append(bezier(p, tc, 1))
        kap.append(bezier_curvature(p, tc))
        tq = (tc[:, None] + 0.5 * h * (1.0 + _GL_X[None, :])).ravel()
        speed = np.hypot(*bezier(p, tq, 1).T).reshape(len(tc), len(_GL_X))
        ds_.append(0.5 * h * speed @ _GL_W)
    pts, tangents = np.vstack(xy), np.vstack(d1)
    s = np.concatenate([[0.0], np.cumsum(np.concatenate(ds_)[:-1])])
    theta = np.unwrap(np.arctan2(tangents[:, 1], tangents[:, 0]))
    return s, pts[:, 0], pts[:, 1], theta, np.concatenate(kap)


#: Parameters per chunk in :func:`bezier_samples`.
_CHUNK = 8192

#: κ(0) aimed at when a short first control leg is lengthened (fraction of κmax):
#: below 1 to leave room for the κ' ramp from it.
START_KAPPA_FRACTION = 0.5


def dense_bezier(points):
    """``dense(step) -> (s, x, y, θ, κ)``: the Bézier curve sampled at arc-length
    spacing ≤ ``step`` (mm), for the validator's dense check (the parameter count
    follows the largest speed |B′(t)|, measured on 2000 parameters, +10 %)."""
    p = np.asarray(points, float)

    def dense(step):
        speed = np.hypot(*bezier(p, np.linspace(0.0, 1.0, 2001), 1).T).max()
        m = int(min(max(2000, math.ceil(1.1 * speed / step) + 1), 400_000))
        return bezier_samples(p, m)

    return dense


def fix_start_leg(points, heading: float, kappa_max: float, fraction: float = START_KAPPA_FRACTION):
    """Lengthen a too-short first control leg along the start ray.

    A Bézier's curvature at t = 0 is κ(0) = (n−1)/n · d / a², with a = |P0P1| and d the
    distance of P2 from the start ray: a first leg of 0.04–0.2 mm (a tree edge along
    the ray that barely advanced, or a ray segment kept by :func:`control_polygons`)
    gives κ(0) of order 1–30 1/mm, a kink at s = 0.  P1 is moved along the ray to the
    a that gives κ(0) = ``fraction``·κmax when it is shorter.

    Returns
    -------
    ndarray or None
        The control points (a copy if changed), or None when the needed P1 would not
        stay before P2's projection on the ray (no such curve; the candidate is dropped).
    """
    p = np.asarray(points, float)
    n = len(p) - 1
    if n < 2:
        return p
    u = np.array([math.cos(heading), math.sin(heading)])
    a = float(np.dot(p[1] - p[0], u))
    rel = p[2] - p[0]
    d = abs(float(u[0] * rel[1] - u[1] * rel[0]))
    a_req = math.sqrt((n - 1) / n * d / (fraction * kappa_max))
    if a >= a_req:
        return p
    if a_req >= float(np.dot(rel, u)):
        return None
    q = p.copy()
    q[1] = p[0] + a_req * u
    return q


# ---------------------------------------------------------------------- line steer
def line_edge(pose, length: float, heading: float) -> Edge:
    """The straight segment of ``length`` from ``pose[:2]`` in direction ``heading``.

    Its samples carry θ = heading (the node's own heading only matters for
    REACHABLE) and κ = 0."""
    x0, y0 = float(pose[0]), float(pose[1])
    c, s_ = math.cos(heading), math.sin(heading)

    def sampler(s):
        s = np.asarray(s, float)
        return np.column_stack([s, x0 + s * c, y0 + s * s_, np.full_like(s, heading), np.zeros_like(s)])

    end = (x0 + length * c, y0 + length * s_, heading)
    return Edge((x0, y0, float(pose[2])), end, float(length), sampler, "line",
                {"turn": float(heading - pose[2])})


def make_line_steer(rmin: float, start=None, *, heading: str = "chord"):
    """A straight-segment steer for :func:`.rrt.grow`; use it with :func:`make_line_reach`.

    heading : {"chord", "segment"}
        ``"segment"`` — the thesis' rule: the new node's heading is the segment's
        direction.  A segment clipped to ``max_length`` has its turn α clamped to what
        REACHABLE allows at that length (|sin α| ≤ length / (2·rmin)).  A polygon of
        such segments turns by at most ≈ length/(2·rmin) per length: it can only follow
        curves of radius ≥ 2·rmin.
        ``"chord"`` (default) — the segment is the chord of the REACHABLE arc towards
        the point (eq. 2.23, truncated after ``max_length`` of arc), and the new node's
        heading is that arc's end tangent θ + φ.  The polygon is then inscribed in a
        chain of arcs of radius ≥ rmin, so it can follow curves as tight as the probe.

    With ``start`` (a Pose), edges *from the start pose itself* run along the start
    ray, to the drawn point's projection on it (clipped to ``max_length``): the
    polygon's first segment lies on the start heading, so the Bézier curve leaves the
    start exactly along it.  Exact requests (``max_length=None``, the target) from the
    start succeed only for a point on the ray.
    """
    if heading not in ("chord", "segment"):
        raise InputError(f"heading: expected 'chord' or 'segment', got {heading!r}")
    root = None if start is None else np.array([start.x, start.y, start.theta])

    def steer(pose, point, max_length=None):
        dx, dy = float(point[0] - pose[0]), float(point[1] - pose[1])
        d = math.hypot(dx, dy)
        if d <= 1e-9:
            return None
        if root is not None and np.array_equal(pose, root):
            c, s = math.cos(root[2]), math.sin(root[2])
            along, off = c * dx + s * dy, -s * dx + c * dy
            if along <= 0 or (max_length is None and abs(off) > 1e-9 * d):
                return None
            length = along if max_length is None else min(along, float(max_length))
            return line_edge(pose, length, float(root[2]))
        if heading == "chord":
            kappa, phi, arc = solve_arc(pose, point)
            if max_length is not None and arc > max_length:
                arc = float(max_length)
            end = arc_sampler(pose, kappa)(np.array([arc]))[0]
            cx, cy = end[1] - pose[0], end[2] - pose[1]
            e = line_edge(pose, math.hypot(cx, cy), float(pose[2]) + 0.5 * kappa * arc)
            return Edge(e.start, (float(end[1]), float(end[2]), float(end[3])), e.length, e.sampler, "chord",
                        {"kappa": kappa, "arc_length": arc})
        turn = math.atan2(math.sin(math.atan2(dy, dx) - pose[2]), math.cos(math.atan2(dy, dx) - pose[2]))
        length = d
        if max_length is not None and d > max_length:
            length = float(max_length)
            cap = math.asin(min(1.0, length / (2.0 * rmin))) * (1 - 1e-9)
            turn = max(-cap, min(cap, turn))
        return line_edge(pose, length, float(pose[2]) + turn)

    return steer


def make_line_reach(rmin: float, start=None, *, heading: str = "chord"):
    """REACHABLE (eq. 2.19) matching :func:`make_line_steer`.

    ``"chord"``: plain eq. 2.19 (truncating an arc keeps its radius).  ``"segment"``:
    the segment of at most ``max_length`` towards the point must end outside the two
    rmin circles, i.e. min(d, max_length) ≥ 2·rmin·|sin α|.  From the start pose itself
    (the start-ray edges) any point ahead qualifies.
    """
    root = None if start is None else np.array([start.x, start.y, start.theta])

    def reach(poses, point, max_length=None):
        poses = np.asarray(poses, float)
        px, py = to_local(poses, point)
        if heading == "segment" and max_length is not None:
            d = np.hypot(px, py)
            scale = np.divide(np.minimum(d, max_length), d, out=np.zeros_like(d), where=d > 0)
            px, py = px * scale, py * scale
        ok = reachable_local(px, py, rmin)
        if root is not None:
            ok = np.where(np.all(poses == root, axis=-1), px > 0, ok)
        return ok

    return reach


# ---------------------------------------------------------------------- control polygons
def resample_polygon(points, n_points: int) -> np.ndarray:
    """``n_points`` points evenly spaced in arc length along a polygon (ends kept).

    A Bézier over polygon points evenly spaced in arc length is the Bernstein
    approximation of the polygon parametrised by arc length: its speed is nearly
    uniform, and it follows the polygon more closely as ``n_points`` grows (near a
    corner within ≈ turn·L·√(t(1−t)/n)), at the price of larger curvature there.
    """
    p = np.asarray(points, float)
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    su = np.linspace(0.0, s[-1], int(n_points))
    out = np.column_stack([np.interp(su, s, p[:, 0]), np.interp(su, s, p[:, 1])])
    out[0], out[-1] = p[0], p[-1]
    return out


def control_polygons(polygon, resample):
    """Control polygons to try for one branch polygon (its first segment on the start
    ray): the polygon itself, then resampled to each size in ``resample``, keeping the
    start ray (if the ray segment is shorter than the new spacing, its end is kept)."""
    p = np.asarray(polygon, float)
    yield p, None
    seg = np.hypot(*np.diff(p, axis=0).T)
    total = seg.sum()
    for n in resample:
        n = int(n)
        if n <= len(p) or n > MAX_DEGREE + 1:
            continue
        if seg[0] >= total / (n - 1):
            cp = resample_polygon(p, n)
        else:
            cp = np.vstack([p[:1], resample_polygon(p[1:], n - 1)])
        yield cp, n


def subdivide_chords(edges, max_chord: float) -> np.ndarray:
    """Vertices after the root of a chain of chord/segment edges, each chord edge
    replaced by chords of at most ``max_chord`` along its arc (all on the same arc,
    so the polygon stays inscribed in it)."""
    out = []
    for e in edges:
        arc = e.params.get("arc_length")
        if e.kind != "chord" or arc is None or arc <= max_chord:
            out.append(e.end[:2])
            continue
        m = int(math.ceil(arc / max_chord))
        pts = arc_sampler(e.start, e.params["kappa"])(np.linspace(0.0, arc, m + 1)[1:])
        out.extend(pts[:, 1:3])
    return np.asarray(out, float)


@dataclass(frozen=True)
class BezierOptions(PlannerOptions):
    """Settings of :func:`plan_globally_smooth`."""

    #: points drawn per tree
    max_iter: int = opt(3000, integer(1))
    #: seconds for all tries together (s)
    time_limit: float = opt(3.0, real(0.0, strict=True))
    #: probability of drawing the target
    goal_bias: float = opt(0.1, unit_interval())
    #: longest segment (mm); also the target spacing of the polygon's vertices
    max_step: float = opt(MAX_SEGMENT_MM, real(0.0, strict=True))
    #: how a segment sets its node's heading, "chord" or "segment" (see make_line_steer)
    heading: str = opt("chord", choice("chord", "segment"))
    #: shortcut the branch before smoothing
    prune: bool = opt(True, boolean())
    #: control-point counts tried after the polygon itself
    resample: tuple = opt(RESAMPLE_COUNTS, reals(2, integers=True, empty=True))
    #: trees grown at most
    max_tries: int = opt(30, integer(1))


def plan_globally_smooth(cspace: ConfigurationSpace, probe: Probe, start: PoseLike, target: TargetLike, *,
                         options: BezierOptions | None = None, initial: Any = None, rng: RngLike = None, ds: float = 0.5,
                         **kw: Any) -> PlanResult:
    """Plan a globally smooth path: RG-RRT of line segments, then one Bézier curve.

    1. Grow an RG-RRT (:func:`.rrt.grow`) whose edges are straight segments of at most
       ``max_step`` mm (:func:`make_line_steer`).  Edges from the start run along the
       start ray, so the control polygon's first segment lies on the start heading and
       the curve leaves the start exactly along it (no inserted control point needed).
    2. The branch to the exact target is the control polygon; with ``prune`` it is
       first shortcut greedily and the long chords subdivided again into chords of at
       most ``max_step`` on the same arcs (a shorter, less wiggly polygon).
    3. One Bézier curve over the polygon (the thesis' curve), and if that fails, over
       the polygon resampled evenly in arc length to each size in ``resample``; each
       candidate is resampled and checked by the FULL validator (|κ|, |κ'|, collision,
       start, target).  The first valid one is returned.
    4. Otherwise a new tree is grown, up to ``max_tries`` trees or ``time_limit`` s.

    Deviation from the thesis (measured on ``maps/coronal.png``'s default case):
    with the thesis' rule that a node's heading is its segment's direction
    (``heading="segment"``), REACHABLE lets the polygon turn only about half as tightly
    as the probe (radius ≈ 2·rmin for equal segments) and no tree reached the target
    (0 of 40 trees in 2 s each); unclipped segments reach further but give polygons
    whose corners no bounded-κ' curve follows.  The default ``heading="chord"`` makes
    each segment the chord of the REACHABLE arc (eq. 2.23) and the node heading that
    arc's end tangent: the polygon is inscribed in arcs of radius ≥ rmin, and the
    Bézier over evenly spaced vertices (≈ its Bernstein smoothing) stays within the
    curvature and curvature-rate bounds on the first try for nearly every tree.

    The curvature bound is *not* assumed (thesis 3.4.3): it, κ' and collision are
    checked, and failing candidates are discarded.

    Parameters
    ----------
    cspace, probe, start, target, ds
        As for every planner.
    options : BezierOptions, optional
        The settings; keyword arguments of its field names (``max_iter``,
        ``time_limit``, ``goal_bias``, ``max_step``, ``heading``, ``prune``,
        ``resample``, ``max_tries``) replace its fields; any other is an InputError.
    initial : None, PlanResult or Path
        Checked and ignored.
    rng : numpy.random.Generator | int | None

    Returns
    -------
    PlanResult
        SOLVED only with a fully valid path (κ' checked).  ``info``: ``tree``
        (``poses``, ``parents``, ``edges``), ``tree_path`` (node indices root →
        target), ``polygon`` (k, 2) (the branch after pruning), ``control_points``
        (m, 2), ``resampled`` (None or the count), ``tries``, ``iterations``,
        ``candidates``, ``failures`` (failed checks counted over all candidates).
    """
    o = BezierOptions.from_call(options, kw)
    max_iter, time_limit, goal_bias, max_step, heading, prune, resample, max_tries = (
        o.max_iter, o.time_limit, o.goal_bias, o.max_step, o.heading, o.prune, o.resample, o.max_tries)
    sw = Stopwatch()
    start, target, ds, gen = check_call(cspace, probe, start, target, ds, initial, rng)
    checker = EdgeChecker(cspace, probe)
    steer = make_line_steer(probe.rmin, start, heading=heading)
    reach = make_line_reach(probe.rmin, start, heading=heading)
    heading_ok = (lambda th: target.heading_ok(th, HEADING_TOL)) if target.has_heading else None

    info: dict[str, Any] = {"tries": 0, "iterations": 0, "candidates": 0}
    failures: Counter = Counter()
    report = None
    for attempt, left in attempts(max_tries, time_limit):
        info["tries"] = attempt + 1
        with sw("tree"):
            res = grow(cspace, probe, start, target, steer, rng=gen, goal_bias=goal_bias, max_iter=max_iter,
                       time_limit=left, max_step=max_step, checker=checker, reach=reach)
        info["iterations"] += res.iterations
        info["tree"] = res.tree.as_info()
        if res.goal is None:
            failures["no_branch"] += 1
            continue
        nodes = res.nodes
        info["tree_path"] = nodes
        edges = res.edges
        polygons = []
        if prune and len(edges) > 2:
            with sw("prune"):
                pr = prune_branch(res.tree.poses[nodes[1:], :2], res.tree.poses[0], steer, checker, reach,
                                  heading_ok=heading_ok)
            if pr is not None and len(pr) < len(edges):
                polygons.append(np.vstack([start.xy, subdivide_chords(pr, max_step)]))
        polygons.append(np.vstack([start.xy, subdivide_chords(edges, max_step)]))
        for poly in polygons:
            for cp, n in control_polygons(poly, resample):
                cp = fix_start_leg(cp, start.theta, probe.kappa_max)
                if cp is None:
                    failures["degenerate_first_leg"] += 1
                    continue
                info["candidates"] += 1
                with sw("smooth"):
                    samples = bezier_samples(cp)
                with sw("validate"):
                    path, report = finish(samples, cspace, probe, start, target, ds=ds, method=METHOD,
                                          dense=dense_bezier(cp))
                if report.ok:
                    info.update(control_points=cp, polygon=poly, resampled=n, failures=dict(failures))
                    return result(Status.SOLVED, path, report, METHOD, start, target, sw, info,
                                  f"Bézier curve of degree {len(cp) - 1}, {path.length:.1f} mm, after "
                                  f"{attempt + 1} tree(s) and {info['candidates']} candidate curve(s)")
                failures.update(report.kinds())
    info["failures"] = dict(failures)
    if failures:
        worst, count = failures.most_common(1)[0]
        msg = (f"no valid Bézier path in {info['tries']} tree(s), {info['candidates']} candidate curve(s); "
               f"most frequent failure: {worst} ({count}x)")
    else:
        msg = "no tree was grown within the time limit"
    return result(Status.NO_PATH, None, report, METHOD, start, target, sw, info, msg)
