"""Curvature-aware, risk-aware global search: a hybrid-A* lattice of circular arcs.

The search runs over poses (x, y, θ).  From a pose it applies ``options.curvatures``
arc primitives of length ``options.step`` with curvatures evenly spaced in
[−κmax, κmax] (so every path it returns holds |κ| ≤ 1/rmin exactly; κ jumps between
arcs, so the κ' bound is waived as for RG-RRT).  An edge costs ∫ (α + γ·risk) ds along
its samples — the NLP's objective without the clearance term, in weighted mm (see
:mod:`stingnlp.planners.cost_to_go`) — and must be free on a quarter-pixel sampling,
with CONVENTIONS' entry rule for the first ``diameter`` mm.  The heuristic is the
risk-weighted cost-to-go field of the target (fast marching), which ignores curvature
and so bounds the remaining cost from below.  From every expanded pose within
``options.shot_radius`` of the target, the one arc through the target tangent to the
pose (RG-RRT's SOLVE PARAMETERS) is tried as a goal edge if its |κ| ≤ κmax and it is
free; goal edges enter the queue like any other node, so the first goal popped is the
cheapest goal in the graph.

What "resolution-complete" covers here
--------------------------------------
Poses are kept continuous; two poses are the same *class* when they fall in the same
``cell`` × ``cell`` square and the same 2π/``headings`` heading bin, and only the
cheapest pose found of each class is expanded (hybrid A*).  The graph G searched is
therefore: classes as nodes, each represented by its cheapest pose found, edges the
free primitives and goal arcs.  The search is *exhaustive over G*: it returns NO_PATH
only after every class reachable in G with a finite heuristic (pixels connected to the
target) has been expanded, so whenever G holds a κ-feasible path to the target, it
returns one — the cheapest in G.  This is weaker than the resolution completeness of a
state lattice with exact end points (Pivtoraiko & Kelly): which pose represents a class
depends on the search order, so a path of primitive sequences that passes through a
class by a pose other than its representative may be missed; refining ``cell``,
``headings`` and ``step`` refines G.  A budget of expanded poses (``max_expansions``,
shared by the refinement levels) ends the search with NO_PATH and says so in the
message.  The budget is a count, never a clock: the same query gives the same path on
an idle and on a loaded machine.

Budget and defaults: ``cell`` = step/1.5 = 2 mm and 64 headings first, refined twice
(1 mm / 128, 0.5 mm / 256) only while the graph is exhausted without a path, all within
100 000 expansions; on the 41 benchmark cases every feasible one is solved (the first
level is enough except on two narrow corridors and the two longest detours, ~190 mm
round a ventricle, which take 43 000 and 54 000 expansions; about 35 µs of CPU each).
The collision test is conservative (a square of ±0.15 px around each quarter-pixel
sample), so a returned path always passes the validator; it reads four entries per
sample of a bad-pixel grid padded by one pixel of "bad" (so no bounds test).  A goal arc
is first checked at one sample per pixel against that sample's own pixel (a necessary
condition), which rejects most of them cheaply.  Primitives are precomputed once per
(probe, options) in the local frame and rotated per expansion, and the children of an
expansion (cost, heuristic, class key) are computed all at once in numpy.

Two shortcuts that change no decision (checked: the same arcs, expansions and costs on
the 41 benchmark cases, and the same corridor paths bit for bit): an expansion from a
pose whose pixel is farther than the primitive length + 1.8 px from every bad pixel (one
distance transform per blocked mask) takes all its primitives as free without testing
them (:meth:`LatticeSearch._clear_around`, a sufficient condition of the test), and a
goal arc is first looked at in :data:`SHOT_PREPASS` points
(:meth:`LatticeSearch._shot_blocked`, a necessary condition of passing it).  On the two longest detours an
expansion took about 60 µs before them; the corridor warm starts take a median 0.73×
the time they took without them (13 cases that search, interleaved in one process, Dec
2026; 0.58× on the slowest).

Tried and not kept (Dec 2026): a heuristic of at least α × the shortest turn-then-line
length to the target (obstacles ignored: the U-turn a pose heading away needs, which the
field does not see).  The two longest detours took 27 000 and 33 000 expansions instead
of 43 000 and 54 000, at the same or a lower cost, and 37 of the 39 feasible benchmark
cases kept theirs; but on ``test_search``'s maze the chain it found instead (as cheap)
left the NLP at N = 192 with κ' 2-3 % over its bound on the dense check (chord turning),
and no valid path.

Not done: a continuous-κ version (clothoid transitions between the arcs).  The NLP takes
the arc chains as warm starts as it does RG-RRT's.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..errors import InputError
from ..result import Status
from ._common import Stopwatch, check_call, finish, result
from .options import PlannerOptions, integer, opt, real
from .cost_to_go import DEFAULT_WEIGHTS, cost_per_mm, cost_to_go
from .rgrrt import DENSE_STEP, arc_edge, solve_arc
from .rrt import chain_samples

METHOD = "search"
#: Half-side (pixels) of the square checked around each quarter-pixel sample: above half
#: the sample spacing (0.125 px), with room for the resampled path's chord and
#: interpolation error (≤ 0.002 px at ds = 0.5 mm, rmin ≥ 15 mm).
CHECK_MARGIN_PX = 0.15
#: Span of the (shifted) cell row index in a class key, which is one integer per class:
#: more than any map's rows of cells (a 0.5 mm cell on a 1 m map: 2000).
KEY_SPAN = 1 << 24
#: Margin (pixels) of the far-pose test (:meth:`LatticeSearch._clear_around`) past the
#: primitive's length: √2/2 (pose to its pixel's centre) + (½ + CHECK_MARGIN_PX)·√2
#: (a sample to the pixels checked round it) + 0.01 (the float32 distance transform).
FAR_SLACK_PX = 0.5 * math.sqrt(2.0) + (0.5 + CHECK_MARGIN_PX) * math.sqrt(2.0) + 0.01
#: Points of a goal arc looked at before its coarse pass (:meth:`LatticeSearch._shot_blocked`).
SHOT_PREPASS = 6
#: Largest field (pixels) copied to nested Python lists for the heuristic look-ups (8 MB).
LIST_FIELD_MAX = 1_000_000


def _odd_at_least_3(name, v):
    v = integer(3)(name, v)
    if v % 2 != 1:
        raise InputError(f"{name}: expected an odd integer >= 3, got {v!r}")
    return v


#: A time-limited search (a replan's fallback) looks at its deadline every this many
#: expansions.
DEADLINE_EVERY = 256


@dataclass(frozen=True)
class SearchOptions(PlannerOptions):
    """Settings of the lattice search (:func:`plan_search`)."""

    #: arc primitive length (mm)
    step: float = opt(3.0, real(0.0, strict=True))
    #: number of primitive curvatures, evenly spaced in [−κmax, κmax] (odd: includes 0)
    curvatures: int = opt(5, _odd_at_least_3)
    #: heading bins of the class grid
    headings: int = opt(64, integer(8))
    #: side of the class grid's cells (mm); None: step / 1.5 (a primitive always leaves its cell)
    cell: float | None = opt(None, real(0.0, strict=True, none=True))
    #: goal arcs are tried from poses closer than this to the target (mm); None: 3·rmin
    shot_radius: float | None = opt(None, real(0.0, strict=True, none=True))
    #: weight ε on the heuristic (weighted A*): the path costs at most ε × the cheapest in the
    #: graph; 1.2 was 20× faster than 1.0 on a 1 m maze at 1 % more cost, but on the
    #: benchmark cases it returns the first goal arc where 1.0 finds half the risk
    heuristic_weight: float = opt(1.0, real(1.0))
    #: when G holds no path (every class expanded), search again this many times, each
    #: time with half the cell and twice the heading bins
    refinements: int = opt(2, integer(0))
    #: budget of a search, over all its refinement levels: poses expanded (a count, not a
    #: time, so that a query's answer does not depend on the machine's load)
    max_expansions: int = opt(100_000, integer(1))


def _check_options(options) -> SearchOptions:
    """``options`` as :class:`SearchOptions` (None: the defaults)."""
    return SearchOptions.from_call(options, {})


def _arc_points(pose, kappa, t):
    """Points at arc lengths ``t`` along the arc of curvature ``kappa`` from ``pose``."""
    x0, y0, th0 = pose
    if abs(kappa) < 1e-12:
        return x0 + t * math.cos(th0), y0 + t * math.sin(th0)
    th = th0 + kappa * t
    return x0 + (np.sin(th) - math.sin(th0)) / kappa, y0 - (np.cos(th) - math.cos(th0)) / kappa


class _Primitives:
    """Local-frame samples of the arc primitives: ``t`` (m,), ``dx, dy`` (P, m), end ``dth`` (P,)."""

    def __init__(self, kappas, step, spacing):
        m = max(2, int(math.ceil(step / spacing)) + 1)
        t = np.linspace(0.0, step, m)
        k = np.asarray(kappas, float)[:, None]
        half = 0.5 * k * t
        chord = t * np.sinc(half / math.pi)
        self.kappas = np.asarray(kappas, float)
        self.t = t
        self.dx = chord * np.cos(half)
        self.dy = chord * np.sin(half)
        self.dth = self.kappas * step
        self.step = step


class LatticeSearch:
    """The search on one map and probe; reusable across queries (primitives built once)."""

    def __init__(self, cspace, probe, options: SearchOptions | None = None):
        self.cspace, self.probe = cspace, probe
        self.options = opts = _check_options(options)
        km = probe.kappa_max
        self.kappas = np.linspace(-km, km, opts.curvatures)
        self.prims = _Primitives(self.kappas, opts.step, 0.25 * cspace.resolution)
        self.cell = opts.cell if opts.cell is not None else opts.step / 1.5
        self.shot_radius = opts.shot_radius if opts.shot_radius is not None else 3.0 * probe.rmin
        self._grid_key: tuple | None = None
        # a circular arc inside the map box is at most π × its diagonal long (more than a
        # half circle: diameter ≤ diagonal; less: length ≤ π/2 × chord)
        self.longest_arc = math.pi * math.hypot(*cspace.shape) * cspace.resolution

    # ------------------------------------------------------------------ geometry
    def _grids(self, blocked):
        """Padded (one pixel of ``True`` all round) bad-pixel grids, flattened: away from
        the entry and within it (CONVENTIONS' entry rule), with ``blocked`` added; cached
        for the last ``blocked`` mask seen (the corridor search reuses one per cut)."""
        if self._grid_key is not None and self._grid_key[0] is blocked:
            return self._grid_key[1]
        cs = self.cspace

        def pad(grid):
            g = np.asarray(grid, bool)
            if blocked is not None:
                g = g | np.asarray(blocked, bool)
            return np.pad(g, 1, constant_values=True).ravel()

        obst = pad(cs.obstacle)
        # the pixels whose every checked pixel of every primitive from a pose in them is free
        # (:meth:`_clear_around`): farther than the step + FAR_SLACK_PX from any bad pixel
        h, w = cs.shape
        dist = cv2.distanceTransform((~obst).reshape(h + 2, w + 2).astype(np.uint8), cv2.DIST_L2,
                                     cv2.DIST_MASK_PRECISE)
        far = (dist > self.prims.step / cs.resolution + FAR_SLACK_PX).ravel()
        grids = (obst, pad(cs.avoid), far)
        self._grid_key = (blocked, grids)
        return grids

    def _clear_around(self, x, y, s0, blocked) -> bool:
        """Whether every primitive from the pose at (x, y), arc length ``s0``, passes
        :meth:`_free` (a sufficient condition, one look-up): past the entry and the
        length limit, and the pose's pixel farther than the primitive length + FAR_SLACK_PX
        from every bad pixel.  Each sample lies within the step (mm) of the pose, the
        pose within √2/2 px of its pixel's centre, and the pixels :meth:`_free` reads for
        a sample within (½ + CHECK_MARGIN_PX)·√2 px of the sample: none is bad then."""
        if s0 < self.probe.diameter:
            return False
        if self.probe.max_length is not None and s0 + self.prims.step > self.probe.max_length:
            return False
        res = self.cspace.resolution
        i, j = round(y / res), round(x / res)
        h, w = self.cspace.shape
        if not (0 <= i < h and 0 <= j < w):
            return False
        return bool(self._grids(blocked)[2][(i + 1) * (w + 2) + j + 1])

    def _free(self, x, y, s, blocked):
        """Per point: free under the entry rule (and not in ``blocked``), conservatively.

        A point is free only if every pixel touched by the square of half-side
        :data:`CHECK_MARGIN_PX` pixels around it is free (and inside the map).  The
        samples are a quarter pixel apart, so every point of the curve lies within that
        square of a sample: a curve passed by the search has no point in an obstacle pixel
        (the validator's own quarter-pixel samples, of the resampled path, cannot find one
        it missed).

        Returns ``free, i, j`` (the nearest pixel's indices, for the cost lookup).
        """
        cs = self.cspace
        h, w = cs.shape
        wp = w + 2
        fy = y / cs.resolution
        fx = x / cs.resolution
        d = CHECK_MARGIN_PX
        # indices in the padded grid, clipped into its border ring (which is bad): the
        # same test as "inside the map and no touched pixel bad"
        i0 = np.minimum(np.maximum(np.rint(fy - d) + 1, 0), h + 1).astype(np.intp) * wp
        i1 = np.minimum(np.maximum(np.rint(fy + d) + 1, 0), h + 1).astype(np.intp) * wp
        j0 = np.minimum(np.maximum(np.rint(fx - d) + 1, 0), w + 1).astype(np.intp)
        j1 = np.minimum(np.maximum(np.rint(fx + d) + 1, 0), w + 1).astype(np.intp)
        a, b, c, e = i0 + j0, i0 + j1, i1 + j0, i1 + j1
        obst, avoid = self._grids(blocked)[:2]

        def hit(grid):
            return grid[a] | grid[b] | grid[c] | grid[e]

        bad = hit(obst)
        entry = s < self.probe.diameter
        if entry.any():
            bad = np.where(entry, hit(avoid), bad)
        if self.probe.max_length is not None:
            bad |= s > self.probe.max_length
        i = np.minimum(np.maximum(np.rint(fy), 0), h - 1).astype(np.intp)
        j = np.minimum(np.maximum(np.rint(fx), 0), w - 1).astype(np.intp)
        return ~bad, i, j

    def _pixels(self, x, y):
        """The nearest pixel's indices of points inside the map (:meth:`_free`'s ``i, j``)."""
        res = self.cspace.resolution
        return np.rint(y / res).astype(np.intp), np.rint(x / res).astype(np.intp)

    def _shot(self, pose, s0, target, cost, blocked):
        """The goal arc from ``pose`` through the target: (κ, length, cost) or None."""
        kappa, phi, length = solve_arc(pose, (target.x, target.y))
        if not (math.isfinite(length) and length > 1e-9) or abs(kappa) > self.probe.kappa_max * (1 - 1e-9):
            return None
        if target.has_heading and not target.heading_ok(pose[2] + phi, 1e-3):
            return None
        if length > self.longest_arc:
            return None                     # it leaves the map (e.g. a target just behind the pose)
        cs = self.cspace
        if self._shot_blocked(pose, s0, kappa, length, blocked):
            return None
        # a coarse pass rejects most shots cheaply: one sample per pixel, its own pixel only
        # (a necessary condition of the full test), past the entry margin
        t = np.linspace(0.0, length, max(2, int(math.ceil(length / cs.resolution)) + 1))
        t = t[s0 + t >= self.probe.diameter]
        x, y = _arc_points(pose, kappa, t)
        h, w = cs.shape
        pi = np.minimum(np.maximum(np.rint(y / cs.resolution) + 1, 0), h + 1).astype(np.intp)
        pj = np.minimum(np.maximum(np.rint(x / cs.resolution) + 1, 0), w + 1).astype(np.intp)
        if self._grids(blocked)[0][pi * (w + 2) + pj].any():
            return None
        t = np.linspace(0.0, length, max(2, int(math.ceil(length / (0.25 * cs.resolution))) + 1))
        x, y = _arc_points(pose, kappa, t)
        ok, i, j = self._free(x, y, s0 + t, blocked)
        if not ok.all():
            return None
        return kappa, length, float(np.mean(cost[i, j])) * length

    def _shot_blocked(self, pose, s0, kappa, length, blocked) -> bool:
        """Whether the goal arc fails a necessary condition of the full test, looked at
        first: one of :data:`SHOT_PREPASS` points along it (plain floats, past the entry
        by a quarter pixel) in a bad pixel.  Each of them lies within ⅛ px of one of
        :meth:`_free`'s quarter-pixel samples past the entry, whose checked square
        (± CHECK_MARGIN_PX) holds its pixel: the full test rejects that arc too."""
        res = self.cspace.resolution
        t0 = max(0.0, self.probe.diameter + 0.25 * res - s0)
        if t0 >= length:
            return False
        x0, y0, th0 = pose
        h, w = self.cspace.shape
        obst = self._grids(blocked)[0]
        c0, s_0 = math.cos(th0), math.sin(th0)
        for k in range(SHOT_PREPASS):
            t = t0 + (length - t0) * (k + 0.5) / SHOT_PREPASS
            if abs(kappa) < 1e-12:
                x, y = x0 + t * c0, y0 + t * s_0
            else:
                th = th0 + kappa * t
                x, y = x0 + (math.sin(th) - s_0) / kappa, y0 - (math.cos(th) - c0) / kappa
            i = min(max(round(y / res) + 1, 0), h + 1)
            j = min(max(round(x / res) + 1, 0), w + 1)
            if obst[i * (w + 2) + j]:
                return True
        return False

    # ------------------------------------------------------------------ search
    def search(self, start, target, *, weights=None, blocked=None, field=None, max_expansions=None,
               deadline=None):
        """Cheapest κ-feasible chain of arcs in the graph G (module doc).

        ``max_expansions`` (default ``options.max_expansions``) bounds the poses expanded;
        nothing else (no clock) ends the search early, so the answer is the same on any
        machine and load.

        Returns
        -------
        arcs : list of (κ, length) or None
        info : dict
            ``expansions``, ``cost`` (weighted mm), ``stopped`` (why it ended without a path).
        """
        opts = self.options
        cs = self.cspace
        cost = cost_per_mm(cs, weights)
        if field is None:
            field = cost_to_go(cs, target, weights, blocked=blocked)
        alpha = float(np.min(cost))
        eps = opts.heuristic_weight
        budget = opts.max_expansions if max_expansions is None else int(max_expansions)
        P = self.prims
        nbin = opts.headings
        binw = 2 * math.pi / nbin
        res = cs.resolution
        h, w = cs.shape
        tx, ty = target.x, target.y
        n_prims = len(P.kappas)
        dth, kappas = P.dth.tolist(), P.kappas.tolist()
        all_good, n_samples = [True] * n_prims, P.t.size

        # Python floats are faster to index one by one (on maps of up to LIST_FIELD_MAX pixels)
        field_rows = field.tolist() if field.size <= LIST_FIELD_MAX else field

        def heur(x, y, entry=False):
            i, j = round(y / res), round(x / res)
            v = field_rows[i][j] if 0 <= i < h and 0 <= j < w else math.inf
            if math.isinf(v) and entry:
                return alpha * math.hypot(tx - x, ty - y)   # in the entry margin: a weaker bound
            return v

        def key(x, y, th):
            return ((int(math.floor(x / self.cell)) * KEY_SPAN + int(math.floor(y / self.cell)) + 1) * nbin
                    + int(math.floor((th % (2 * math.pi)) / binw + 0.5)) % nbin)

        poses = [(start.x, start.y, start.theta)]
        parent = [-1]
        via = [None]                         # (κ, length) of the arc into the node
        s = [0.0]
        goal = [False]
        node_key = [key(*poses[0])]
        best = {node_key[0]: 0.0}
        heap = [(eps * heur(start.x, start.y, True), 0.0, 0)]
        expansions = 0
        stopped = "every reachable class expanded"
        while heap:
            f, gn, n = heapq.heappop(heap)
            if goal[n]:
                return self._arcs(n, parent, via), {"expansions": expansions, "cost": gn, "nodes": len(poses)}
            if gn > best[node_key[n]]:
                continue                    # its class has a cheaper pose now
            if expansions >= budget:
                stopped = f"budget of {budget} expansions spent"
                break
            if deadline is not None and expansions % DEADLINE_EVERY == 0 and deadline.over():
                stopped = "time limit reached"
                break
            expansions += 1
            x, y, th = poses[n]
            s0 = s[n]
            # goal arc
            if math.hypot(tx - x, ty - y) <= self.shot_radius:
                sh = self._shot(poses[n], s0, target, cost, blocked)
                if sh is not None:
                    poses.append((tx, ty, th + sh[0] * sh[1]))
                    parent.append(n)
                    via.append((sh[0], sh[1]))
                    s.append(s0 + sh[1])
                    goal.append(True)
                    node_key.append(-1)
                    heapq.heappush(heap, (gn + sh[2], gn + sh[2], len(poses) - 1))
            c, sn_ = math.cos(th), math.sin(th)
            X = x + c * P.dx - sn_ * P.dy
            Y = y + sn_ * P.dx + c * P.dy
            if self._clear_around(x, y, s0, blocked):
                I, J = self._pixels(X, Y)
                good = all_good
            else:
                ok, I, J = self._free(X, Y, s0 + P.t[None, :], blocked)
                good = ok.all(axis=1).tolist()
                if not any(good):
                    continue
            # the children: few, so plain Python floats beat numpy calls per child
            ecost = (np.add.reduce(cost[I, J], axis=1) / n_samples * P.step).tolist()
            xs, ys = X[:, -1].tolist(), Y[:, -1].tolist()
            entry = s0 + P.step < self.probe.diameter
            for q in range(n_prims):
                if not good[q]:
                    continue
                xe, ye, the = xs[q], ys[q], th + dth[q]
                hv = heur(xe, ye, entry)
                if hv == math.inf:
                    continue                # not connected to the target even ignoring curvature
                gc = gn + ecost[q]
                k = key(xe, ye, the)
                if best.get(k, math.inf) <= gc:
                    continue
                best[k] = gc
                poses.append((xe, ye, the))
                parent.append(n)
                via.append((kappas[q], P.step))
                s.append(s0 + P.step)
                goal.append(False)
                node_key.append(k)
                heapq.heappush(heap, (gc + eps * hv, gc, len(poses) - 1))
        return None, {"expansions": expansions, "stopped": stopped, "nodes": len(poses)}

    @staticmethod
    def _arcs(n, parent, via):
        out = []
        while parent[n] >= 0:
            out.append(via[n])
            n = parent[n]
        out.reverse()
        merged = []                         # consecutive primitives of one curvature: one arc
        for k, L in out:
            if merged and merged[-1][0] == k:
                merged[-1] = (k, merged[-1][1] + L)
            else:
                merged.append((k, L))
        return merged


def searcher_for(cspace, probe, options: SearchOptions | None = None) -> LatticeSearch:
    """The cached :class:`LatticeSearch` of a map and probe."""
    opts = _check_options(options)
    return cspace.cache(("lattice_search", probe, opts), lambda: LatticeSearch(cspace, probe, opts))


def search_refined(cspace, probe, start, target, *, weights=None, options=None, blocked=None, field=None,
                   deadline=None):
    """:meth:`LatticeSearch.search`, refined (cell / 2, headings × 2) up to
    ``options.refinements`` times while the graph is exhausted without a path; the
    levels share one budget of ``options.max_expansions`` expansions.  With a
    ``deadline`` (:class:`~stingnlp.planners._common.Deadline`, a time-limited replan)
    the search also stops when it is over (checked every :data:`DEADLINE_EVERY`
    expansions).

    Returns ``(arcs, info)`` as :meth:`LatticeSearch.search`, with ``levels`` searched.
    """
    opts = _check_options(options)
    cell = opts.cell if opts.cell is not None else opts.step / 1.5
    if field is None:
        field = cost_to_go(cspace, target, weights, blocked=blocked)
    expansions = 0
    for level in range(opts.refinements + 1):
        o = replace(opts, cell=cell / 2 ** level, headings=opts.headings * 2 ** level)
        arcs, info = searcher_for(cspace, probe, o).search(start, target, weights=weights, blocked=blocked,
                                                           field=field,
                                                           max_expansions=opts.max_expansions - expansions,
                                                           deadline=deadline)
        expansions += info["expansions"]
        info = dict(info, levels=level + 1, expansions=expansions, cell=o.cell, headings=o.headings)
        if arcs is not None or not info["stopped"].startswith("every"):
            if arcs is None and info["stopped"] != "time limit reached":
                info["stopped"] = f"budget of {opts.max_expansions} expansions spent"
            break
    return arcs, info


def arcs_to_edges(start, arcs):
    """Chain (κ, length) arcs from the start pose into exact arc edges."""
    pose = (start.x, start.y, start.theta)
    edges = []
    for k, L in arcs:
        e = arc_edge(pose, k, L)
        edges.append(e)
        pose = e.end
    return edges


def plan_search(cspace, probe, start, target, *, options: SearchOptions | None = None, initial=None, rng=None,
                ds: float = 0.5, weights=None, **kw):
    """Plan the cheapest chain of circular arcs on the lattice (see module doc).

    Deterministic: ``rng`` is accepted for the common call shape and unused.  The path's
    curvature is piecewise constant with |κ| ≤ 1/rmin; the κ' bound is waived.

    Parameters
    ----------
    cspace, probe, start, target
        As for every planner.
    initial : ignored
    rng : ignored
    ds : float
        Output spacing bound (mm).
    weights : (α, β, γ), optional
        Cost weights (default: the NLP's); β is unused.
    options : SearchOptions, optional
    **kw
        Fields of :class:`SearchOptions`; any other keyword is an InputError.

    Returns
    -------
    PlanResult
        ``info``: ``arcs`` [(κ, length)], ``expansions``, ``cost`` (∫(α+γ·risk) ds, weighted mm).
    """
    options = SearchOptions.from_call(options, kw)
    sw = Stopwatch()
    start, target, ds, _ = check_call(cspace, probe, start, target, ds, initial, rng)
    weights = DEFAULT_WEIGHTS if weights is None else weights
    with sw("field"):
        field = cost_to_go(cspace, target, weights)
    with sw("search"):
        arcs, info = search_refined(cspace, probe, start, target, weights=weights, options=options, field=field)
    if arcs is None:
        return result(Status.NO_PATH, None, None, METHOD, start, target, sw, info,
                      f"no κ-feasible chain of arcs in the search graph ({info['stopped']}, "
                      f"{info['expansions']} expansions over {info['levels']} refinement level(s))")
    with sw("validate"):
        path, report = finish(chain_samples(arcs_to_edges(start, arcs), DENSE_STEP), cspace, probe, start,
                              target, ds=ds, method=METHOD, check_kappa_rate=False)
    info["arcs"] = arcs
    if not report.ok:
        return result(Status.NO_PATH, None, report, METHOD, start, target, sw, info,
                      f"arc path failed validation: {', '.join(sorted(report.kinds()))}")
    return result(Status.SOLVED, path, report, METHOD, start, target, sw, info,
                  f"{len(arcs)} arc(s), {path.length:.1f} mm, cost {info['cost']:.1f}; κ' bound waived")


__all__ = ["SearchOptions", "LatticeSearch", "plan_search", "searcher_for", "search_refined", "arcs_to_edges"]
