"""The quick route of the 2-D NLP: one arc as the warm start, and a certificate that
no other corridor can be cheaper, so that the corridor search can be skipped.

The default warm start of :class:`~stingnlp.planners.nlp.NLPPlanner` enumerates the
cheapest homotopy classes with the lattice search (:mod:`stingnlp.planners.corridors`):
one search per class, 20–450 ms per query on the bundled maps, against 20–50 ms for the
NLP solve itself.  Most queries do not need it:

1. :func:`arc_guess`: the circular arc from the start pose through the target (what
   the lattice search tries from every node, its "shot"), or else the cheapest clear
   chain of two arcs, when it is clear of the obstacle.  On the straight and gently
   curved cases the NLP converges from it in the same iterations as from a searched
   corridor.
2. :func:`certified`: after the NLP has solved from that arc, with objective J*, a
   lower bound of J over every *other* class.  A path Q in another class than the
   solution P encloses, with P, some generator component c
   (:func:`~stingnlp.planners.corridors.class_generators`, the components that the
   corridor search cuts: not touching the border, ≥ ``MIN_COMPONENT_PX`` pixels), so Q
   crosses every ray from a pixel p of c to the map border that P does not cross.  If
   Q crosses such a ray at r, its cost ∫(α + γ·risk) ds is at least S(r) + T(r), S
   and T the cost-to-go fields from the start and to the target (fast marching,
   curvature ignored, so lower bounds of the κ-feasible paths too; each cached per
   end and weights, :class:`_End`: T serves every query to its target, S a query
   again from its start; the first marching of an end keeps to the ellipse where the
   two ends' straight-line bounds sum to less than the bound that settles, past which
   no path costs less, :meth:`_End.field`).  The best ray over the directions tried bounds the class around c from
   below; J of Q is at least that bound / D − β (the clearance reward is at most β; the
   regulariser is ≥ 0).  When every component's bound, less :data:`BOUND_SLACK` for the
   field's discretisation and the smoothed risk, is at least J*, no other class can beat
   the solution and the corridor search is skipped.  S is first replaced by the straight
   line, α·|start − r| at the least cost per mm (:func:`_line_from`, a weaker lower
   bound), and the start's fast marching runs only when that does not settle every
   component (on the 45 certificates of the benchmark cases: 16 settled by the line, the
   same decisions and open pixels as with S on all 45).  Both fast marchings stop at
   the bound that settles (a narrow band, marched again when a later query from the
   same end needs more): the same decisions and open pixels on the 39 feasible
   benchmark cases (also for J* ×0.9 and ×1.1), each marching 0.3–0.7x its time.
   When the solution is not certified, the planner runs the corridor search, the quick solution kept
   among the candidates, so the best corridor still wins; its cuts go only round the
   components whose bound fell short (:func:`certify`'s open pixels): a class round
   only settled components cannot beat J* either.

Where no arc is clear, the lattice search's cheapest (uncut) path takes the arc's place:
solved first, then certified the same way (the certificate holds for any valid solution).
The arc is solved on the warm solver with zero multipliers (barrier from 1e-4; the arc is
close to the optimum: 0.79x the IPOPT iterations on 33 benchmark cases, J within 1e-5).

Everything is deterministic for a fixed map and query.

Tried and not kept (Dec 2026): the two fast marchings on a worker thread while IPOPT
solves from the arc.  The certificate stage fell from about 30 to 10 ms a query (36
benchmark cases, the target's field recomputed each time) but the solve slowed by as
much: the query 0.98x (median), the GIL held by one or the other throughout.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from ..path import Path
from ._common import Curve, output_ds
from .arcs import arc_points, solve_arc, solve_arcs
from .corridors import MIN_COMPONENT_PX, class_generators, path_band
from .cost_to_go import cost_per_mm
from .rgrrt import arc_edge

#: Fraction taken off each class's lower bound before it is compared with J*: the
#: fast-marching error (≤ 5 % next to the source, 0.3 % median on the bundled maps)
#: and the NLP's smoothed risk field, which lies below the raw risk on thin peaks.
BOUND_SLACK = 0.15
#: First arcs of the two-arc guesses: curvatures (odd: includes 0) and lengths (mm).
FIRST_KAPPAS = 9
FIRST_LENGTHS_MM = (5.0, 10.0, 20.0, 30.0, 45.0)
#: Cache (on the map) of the ends' relaxed free masks and fast-marching fields (per
#: point and weights: a target's serves every query to it, a start's a query again from
#: it), and how many ends are kept.
_CACHE_KEY = ("nlp_quick_end_fields",)
CACHE_SIZE = 16
#: Fields kept per end (the whole map's, or within the ellipse with another end).
FIELDS_PER_END = 8
#: Ray directions tried from each generator component.
RAY_DIRECTIONS = 24
#: Half width (pixels) of the band round the solution's polyline that a ray may not
#: enter (it would cross the path) and that splits the tissue the path crosses.
PATH_GUARD_PX = 1
#: Distance (pixels) from the band above that a ray's origin keeps where its component
#: has such a pixel (:func:`_nearest_pixels`).
ORIGIN_OFF_GUARD_PX = 1.0


def arc_guess(cspace, probe, start, target, ds: float) -> Path | None:
    """The cheapest one- or two-arc path from ``start`` through the target, or None.

    First the single arc through the target; if it is not clear, the chains of a first
    arc (κ ∈ :data:`FIRST_KAPPAS` steps of [−κmax, κmax], length ∈ :data:`FIRST_LENGTHS_MM`)
    and the arc from its end through the target, the cheapest by ∫(α + γ·risk) ds
    (default weights) among those that keep |κ| ≤ κmax and stay in the free pixels of the configuration space past the entry (the first probe
    diameter, as the validator's entry rule) at quarter-pixel samples.  It is only a
    warm start: a target heading is not imposed (the NLP imposes it, as for the other
    warm starts), and the NLP's solution is validated.

    Parameters
    ----------
    cspace, probe, start, target
        The query (checked by the caller).
    ds : float
        Output spacing bound (mm).

    Returns
    -------
    Path or None
        Method ``"arcs"``, the arcs sampled exactly, without costs (it is a warm start);
        κ jumps between the arcs (κ' not held).
    """
    pose0 = (start.x, start.y, start.theta)
    step = min(ds, 0.25 * cspace.resolution)
    one = _chain(cspace, probe, target, [pose0], step)
    if one is not None:
        return _as_path(one[1], ds)
    k1, l1, cost = _two_arc_costs(cspace, probe, target, pose0, step)
    for b in np.argsort(cost, kind="stable"):
        if not np.isfinite(cost[b]):
            break
        # the chain rebuilt as edges (and checked again: the batch's rounding may differ)
        chain = _chain(cspace, probe, target, [pose0, arc_edge(pose0, float(k1[b]), float(l1[b]))], step)
        if chain is not None:
            return _as_path(chain[1], ds)
    return None


def _two_arc_costs(cspace, probe, target, pose0, step):
    """Every two-arc chain of :func:`arc_guess` at once: the first arcs' curvatures and
    lengths, and each chain's ∫(α + γ·risk) ds (default weights) on its samples
    ``step`` apart (inf where the second arc is not feasible or the chain not clear)."""
    kmax = probe.kappa_max
    k1, l1 = (a.ravel() for a in np.meshgrid(np.linspace(-kmax, kmax, FIRST_KAPPAS),
                                             np.asarray(FIRST_LENGTHS_MM, float), indexing="ij"))
    x0, y0, th0 = pose0
    ends = np.column_stack(arc_points(x0, y0, th0, k1, l1) + (th0 + k1 * l1,))
    k2, l2 = solve_arcs(ends, (target.x, target.y))     # the arc from each end through the target
    ok = np.isfinite(l2) & (l2 > 1e-9) & (np.abs(k2) <= kmax * (1 - 1e-9))
    cost = np.full(k1.size, np.inf)
    c = np.flatnonzero(ok)
    if c.size == 0:
        return k1, l1, cost
    # samples: the first arc's without its end, then the second arc's with both ends
    n1 = np.maximum(1, np.ceil(l1[c] / step - 1e-9)).astype(int)
    n2 = np.maximum(1, np.ceil(l2[c] / step - 1e-9)).astype(int)
    sizes = n1 + n2 + 1
    chain = np.repeat(np.arange(c.size), sizes)
    j = np.arange(chain.size) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    second = j >= n1[chain]
    jj = np.where(second, j - n1[chain], j)
    local = np.where(second, jj * (l2[c] / n2)[chain], jj * (l1[c] / n1)[chain])
    e = ends[c][chain]
    kx = np.where(second, k2[c][chain], k1[c][chain])
    bx = np.where(second, e[:, 0], x0)
    by = np.where(second, e[:, 1], y0)
    bt = np.where(second, e[:, 2], th0)
    x, y = arc_points(bx, by, bt, kx, local)
    s_glob = local + np.where(second, l1[c][chain], 0.0)
    bad, pixels = _blocked(cspace, probe, x, y, s_glob)
    per_mm = cost_per_mm(cspace, None)[pixels]
    ds_next = np.append(np.diff(s_glob), 0.0)
    ds_next[np.cumsum(sizes) - 1] = 0.0                          # each chain's last sample
    total = np.bincount(chain, weights=per_mm * ds_next, minlength=c.size)
    blocked = np.bincount(chain, weights=bad, minlength=c.size) > 0
    cost[c] = np.where(blocked, np.inf, total)
    return k1, l1, cost


def _pixels(cspace, x, y):
    row, col = cspace.world_to_pixel(x, y)
    return np.rint(row).astype(int), np.rint(col).astype(int)


def _chain(cspace, probe, target, legs, step):
    """The rows (s, x, y, θ, κ) ``step`` apart and the Edges of the arcs ``legs[1:]``
    from ``legs[0]`` and then the arc through the target, or None when that is not
    feasible or not clear."""
    pose = legs[-1].end if len(legs) > 1 else legs[0]
    kappa, phi, length = solve_arc(pose, (target.x, target.y))
    if not (math.isfinite(length) and length > 1e-9) or abs(kappa) > probe.kappa_max * (1 - 1e-9):
        return None
    edges = list(legs[1:]) + [arc_edge(pose, kappa, length)]
    rows, s0 = [], 0.0
    for e in edges:
        r = e.samples(step).copy()
        r[:, 0] += s0
        rows.append(r[:-1] if e is not edges[-1] else r)
        s0 += e.length
    out = np.vstack(rows)
    if _blocked(cspace, probe, out[:, 1], out[:, 2], out[:, 0])[0].any():
        return None
    return out, edges


def _blocked(cspace, probe, x, y, s):
    """Per sample at (x, y), arc length s: whether it is off the map or in the
    configuration space's obstacle past the entry (the first probe diameter, as the
    validator's entry rule); and the samples' (row, column) pixels (0, 0 off the map)."""
    i, j = _pixels(cspace, x, y)
    h, w = cspace.shape
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    i, j = np.where(inside, i, 0), np.where(inside, j, 0)
    return ~inside | (np.asarray(cspace.obstacle, bool)[i, j] & (s > probe.diameter)), (i, j)


def _as_path(edges, ds) -> Path:
    """The chain of ``edges`` at the output spacing (:func:`~._common.output_ds`)."""
    curve = Curve.chain(edges)
    n = max(1, int(math.ceil(curve.length / output_ds(ds, curve.length) - 1e-9)))
    rows = curve(np.linspace(0.0, curve.length, n + 1))
    return Path(rows[:, 0], rows[:, 1:], "arcs")


def class_bounds(cspace, path: Path, target, weights, *, components: bool = False, need: float | None = None):
    """Lower bounds of ∫(α + γ·risk) ds over the paths that go round a whole generator
    component on the other side than ``path`` (module doc).

    Parameters
    ----------
    cspace : ConfigurationSpace
    path : Path
        A path from the query's start to ``target``.
    target : Target
    weights : (α, β, γ)

    components : bool
        Also return the components' labels.
    need : float, optional
        The bound that settles a component (the certificate's test: bound ≥ need).
        Given, the start's side is first bounded by the straight line,
        α·(|start − r| − one pixel) with α the least cost per mm; when that settles every
        component, those (weaker, still lower) bounds are returned and the start's fast
        marching is skipped.  And both fast marchings stop at ``need`` (a narrow band:
        0.3–0.7x the time on the benchmark cases; :func:`_cost_from`), their fields capped
        there: a sum with a capped term is ≥ need exactly where the uncapped sum is, so
        each component is settled or not as with the whole fields, and its bound is
        exact where it is below need.

    Returns
    -------
    ndarray
        One bound (weighted mm) per component; empty when the map has none, ``-inf``
        for a component with no ray clear of ``path``.
    (labels, ids) : (ndarray, ndarray), with ``components``
        The label image and the label of each bound's component (None when there are none).
    """
    # a lower bound of the cheapest path from the start through each pixel to the target
    band = _band(need)
    start_end = _End.of(cspace, float(path.x[0]), float(path.y[0]), weights)
    target_end = _End.of(cspace, float(target.x), float(target.y), weights)
    to_target, free_target = target_end.field(cspace, band, start_end), target_end.free
    free_start = start_end.free
    # in the other end's disc a field may be inf (margin): 0 is a lower bound there
    to_target_bound = np.where(free_start & ~np.isfinite(to_target), 0.0, to_target)
    gen = class_generators(cspace, weights)
    obst = np.asarray(cspace.obstacle, bool)
    h, w = cspace.shape
    guard = path_band(cspace, path, PATH_GUARD_PX)
    # obstacle and high-risk tissue apart, as the corridor search cuts them; tissue that
    # the path crosses is split by it (passing a piece on either side is one corridor)
    n1, lab1 = cspace.cache(("nlp_quick_obstacle_labels",),
                            lambda: cv2.connectedComponents(obst.astype(np.uint8), connectivity=8))
    n2, lab2 = cv2.connectedComponents((gen & ~obst & ~guard).astype(np.uint8), connectivity=8)
    labels = np.where(lab2 > 0, lab2 + n1 - 1, lab1).astype(np.int32)
    n = n1 + n2 - 1
    if n <= 1:
        return (np.zeros(0), None) if components else np.zeros(0)
    area = np.bincount(labels.ravel(), minlength=n)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    ids = np.arange(1, n)
    ids = ids[~np.isin(ids, border) & (area[ids] >= MIN_COMPONENT_PX)]
    if ids.size == 0:
        return (np.zeros(0), None) if components else np.zeros(0)
    dist = cv2.distanceTransform((~guard).astype(np.uint8), cv2.DIST_L2, 3)
    # every component at once: (component, direction, sample) along the rays from the
    # component's pixel nearest the path, a sample per pixel out to the farthest corner
    # (past it every sample is off the map)
    rows, cols = _nearest_pixels(dist, labels, ids, n)
    ri, ci = _rays_from(rows, cols, h, w)
    # flat pixel indices, one gather each; samples off the map read one more entry (h·w),
    # which is no guard, no component and no bound (negative indices, seen unsigned, are
    # past the map too)
    flat = ri * w + ci
    np.putmask(flat, (ri.view(np.uintp) >= h) | (ci.view(np.uintp) >= w), h * w)
    crosses = np.any(np.take(np.append(guard.ravel(), False), flat), axis=2)
    # a path round the whole component crosses the ray past its last pixel there: the
    # samples before it read the no-bound entry
    own = np.take(np.append(labels.ravel(), 0), flat) == ids[:, None, None]
    m = own.shape[2]
    last = np.where(own.any(axis=2), m - 1 - np.argmax(own[:, :, ::-1], axis=2), 0)
    np.putmask(flat, np.arange(m)[None, None, :] <= last[:, :, None], h * w)

    def ray_bounds(both):
        best = np.min(np.take(np.append(both.ravel(), np.inf), flat), axis=2)
        best[crosses] = -np.inf                           # a ray across the path bounds nothing
        return np.max(best, axis=1)

    if need is not None and not start_end.marched(band, target_end):
        # (a start marched already gives the tighter bounds at no cost: no line first)
        bounds = ray_bounds(to_target_bound + start_end.line(cspace))
        if np.all(bounds >= need):
            return (bounds, (labels, ids)) if components else bounds
    from_start = start_end.field(cspace, band, target_end)
    near_target = free_target & ~np.isfinite(from_start)
    bounds = ray_bounds(to_target_bound + np.where(near_target, 0.0, from_start))
    return (bounds, (labels, ids)) if components else bounds


class _End:
    """One end of the queries (a start or a target) on a map: its relaxed free mask,
    its straight-line bound and its fast-marching fields, each marched to the widest
    band asked for so far: over the whole map, or within the ellipse of a band round
    this end and another (cached on the map per point and weights, :data:`CACHE_SIZE`
    ends, :data:`FIELDS_PER_END` fields each)."""

    def __init__(self, cspace, x: float, y: float, weights):
        self.x, self.y, self.weights = x, y, weights
        self.key = (x, y, tuple(float(v) for v in weights))
        self.free = _relaxed_free(cspace, [(x, y)])
        self._fields: dict = {}         # other end's key (None: the whole map) -> (field, band)
        self._line: np.ndarray | None = None

    @classmethod
    def of(cls, cspace, x: float, y: float, weights) -> "_End":
        cache = cspace.cache(_CACHE_KEY, dict)
        key = (x, y, tuple(float(v) for v in weights))
        if key not in cache:
            if len(cache) >= CACHE_SIZE:
                cache.pop(next(iter(cache)))
            cache[key] = cls(cspace, x, y, weights)
        return cache[key]

    def _at_hand(self, band: float, other: "_End | None") -> np.ndarray | None:
        for key in {None, None if other is None else other.key}:
            got = self._fields.get(key)
            if got is not None and _covers(got[1], band):
                return got[0]
        return None

    def marched(self, band: float, other: "_End | None" = None) -> bool:
        """Whether :meth:`field` over ``band`` (with ``other``) is at hand (marched before)."""
        return self._at_hand(band, other) is not None

    def line(self, cspace) -> np.ndarray:
        """:func:`_line_from` this end (cached)."""
        if self._line is None:
            self._line = _line_from(cspace, self.x, self.y, self.weights)
        return self._line

    def field(self, cspace, band: float, other: "_End | None" = None) -> np.ndarray:
        """:func:`_cost_from` this end on its map, over at least ``band`` (0: the whole map).

        With a band and the query's ``other`` end, the marching stays within the
        ellipse where the two ends' straight-line bounds sum to less than the band:
        a path through a pixel past it, or one that leaves the ellipse on its way to
        this end, costs at least the band (each part of it at least its line bound), so
        the field is still a lower bound of every path that costs less, and it is
        capped at the band past the ellipse as past the band (the first certificates of
        four straight benchmark cases: 0.55x the time).  Once this end has served another end so, its
        field is marched over the whole band instead, which serves every other end (a
        target's later queries from other starts)."""
        out = self._at_hand(band, other)
        if out is None:
            key = None
            within = None
            if other is not None and band and all(k in (None, other.key) for k in self._fields):
                key, within = other.key, self.line(cspace) + other.line(cspace) < band
            out = _cost_from(cspace, self.x, self.y, self.weights, self.free, band, within)
            self._fields.pop(key, None)
            if len(self._fields) >= FIELDS_PER_END:
                self._fields.pop(next(iter(self._fields)))
            self._fields[key] = (out, band)
        return out


def _band(need: float | None) -> float:
    """The fast marchings' narrow band for ``need`` (0: the whole map): at least need."""
    if need is None or not math.isfinite(need):
        return 0.0
    return max(float(need), 1e-9)


def _covers(band: float, wanted: float) -> bool:
    """Whether a field marched to ``band`` serves a query that wants ``wanted``."""
    return band == 0.0 or (wanted != 0.0 and band >= wanted)


def _rays_from(rows, cols, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """The (row, column) pixels (origins, directions, samples) of the
    :data:`RAY_DIRECTIONS` rays from each origin pixel (``rows``, ``cols``), a sample
    a pixel apart, out to the map corner farthest from any origin (past it every
    sample is off an h × w map)."""
    r0, c0 = (np.asarray(v, float)[:, None, None] for v in (rows, cols))
    reach = float(np.max(np.hypot(np.maximum(r0, h - 1 - r0), np.maximum(c0, w - 1 - c0)), initial=0.0))
    dr, dc = _ray_steps(int(math.ceil(reach)) + 2)
    return np.rint(r0 + dr).astype(np.intp), np.rint(c0 + dc).astype(np.intp)


@functools.lru_cache(maxsize=8)
def _ray_steps(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column offsets (pixels) of the first ``m`` samples, one a pixel apart,
    along each of the :data:`RAY_DIRECTIONS` rays: (directions, m) each."""
    t = np.arange(m, dtype=float)
    ang = np.linspace(0.0, 2 * math.pi, RAY_DIRECTIONS, endpoint=False)
    dr = np.sin(ang)[:, None] * t
    dc = np.cos(ang)[:, None] * t
    dr.flags.writeable = dc.flags.writeable = False
    return dr, dc


def _nearest_pixels(dist, labels, ids, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of each component ``ids`` (labels < ``n``)'s pixel of the least
    ``dist`` off the guard (``dist`` ≥ :data:`ORIGIN_OFF_GUARD_PX`; on it only when the
    component has no other pixel), the first in raster order among equals (what a
    stable sort of the components' pixels by (label, on the guard, dist) puts first,
    found in one pass instead).

    Any pixel of a component that the solution does not cross serves as the rays'
    origin (module doc); one under the guard band (an obstacle within a pixel of the
    path) would have every ray start on the band, "cross the path" and bound nothing."""
    valid = np.zeros(n, bool)
    valid[ids] = True
    idx = np.flatnonzero(valid[labels.ravel()])
    lab = labels.ravel()[idx]
    d = dist.ravel()[idx]
    # dist (pixels, < 2^11 on any map this holds in memory), 2^11 more on the guard
    # (in dist's own precision, then as float64: ufunc.at's fast loop wants one dtype)
    key = np.where(d < ORIGIN_OFF_GUARD_PX, d + 2048.0, d).astype(np.float64)
    # each component's least key (one pass), then the first of its pixels (raster order,
    # as idx is) at it: what a stable sort by (label, key) puts first
    least = np.full(n, np.inf)
    np.minimum.at(least, lab, key)
    at_least = np.flatnonzero(key == least[lab])
    labs, first = np.unique(lab[at_least], return_index=True)
    at = np.zeros(n, np.intp)
    at[labs] = idx[at_least[first]]
    rows, cols = np.unravel_index(at[ids], labels.shape)
    return rows, cols


def _relaxed_free(cspace, points) -> np.ndarray:
    """The free pixels, and every pixel within a probe diameter (+ 2 pixels) of the
    ``points`` (mm): an entry and a target may lie in the dilated margin."""
    res = cspace.resolution
    h, w = cspace.shape
    radius = cspace.probe_diameter + 2 * res
    free = ~np.asarray(cspace.obstacle, bool)
    for x, y in points:
        row, col = cspace.world_to_pixel(x, y)
        # the disc's bounding box (a pixel wider), clipped to the map
        r0, r1 = (int(np.clip(math.floor(row + k * radius / res) + k, 0, h - 1)) for k in (-1, 1))
        c0, c1 = (int(np.clip(math.floor(col + k * radius / res) + k, 0, w - 1)) for k in (-1, 1))
        ii, jj = np.ogrid[r0:r1 + 1, c0:c1 + 1]
        free[r0:r1 + 1, c0:c1 + 1] |= np.hypot((ii - row) * res, (jj - col) * res) <= radius
    return free


def _past_source(cspace, x: float, y: float) -> np.ndarray:
    """Per pixel, the distance (mm) from (x, y) less a pixel: past the fast marching's
    source, a disc one pixel round the point (negative inside it)."""
    row, col = cspace.world_to_pixel(x, y)
    h, w = cspace.shape
    res = cspace.resolution
    # (the squares per row and per column, summed: hypot over the grid costs 4x)
    di = np.square((np.arange(h) - row) * res)
    dj = np.square((np.arange(w) - col) * res)
    return np.sqrt(di[:, None] + dj[None, :]) - res


def _line_from(cspace, x: float, y: float, weights) -> np.ndarray:
    """A lower bound of the cost (weighted mm) of any path from (x, y) (mm) to every
    pixel: the straight line at the least cost per mm, from the fast marching's source
    (:func:`_cost_from`)."""
    alpha = float(np.min(cost_per_mm(cspace, weights)))
    return alpha * np.maximum(_past_source(cspace, x, y), 0.0)


def _cost_from(cspace, x: float, y: float, weights, free: np.ndarray, band: float = 0.0,
               within: np.ndarray | None = None) -> np.ndarray:
    """A lower bound of the cost (weighted mm) of the cheapest path from (x, y) (mm)
    through ``free`` to every pixel, by fast marching (``inf`` where not connected;
    0 everywhere when the point is not in ``free``).  With a ``band`` (not 0) the
    marching stops there and the field is capped at it: ``band`` where the whole
    map's would be more, on the pixels the whole marching reaches (the 4-connected
    components of ``free`` that hold its source pixels); a pocket it cannot reach
    stays inf.  ``within`` (with a band): the pixels to march on (the others are
    capped as past the band; :meth:`_End.field`)."""
    import skfmm  # type: ignore[import-untyped]

    cost = cost_per_mm(cspace, weights)
    # zero level set a pixel round the point, so that it passes between pixel centres
    # wherever the point is; the field is 0 inside and short by at most α·res·(1+γ/α)
    phi = _past_source(cspace, x, y)
    try:
        marched = free if within is None or not band else free & within
        out = skfmm.travel_time(np.ma.MaskedArray(phi, ~marched), 1.0 / cost, dx=cspace.resolution, order=2,
                                narrow=band)
    except ValueError:
        return np.zeros(cspace.shape)            # no bound from this side
    out = np.maximum(np.ma.filled(out.astype(float), np.inf), 0.0)
    if band:
        count, comp = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
        comp = np.asarray(comp, np.intp)
        reached = np.zeros(count, bool)             # the components that hold a source pixel
        reached[comp[(phi < 0) & free]] = True
        reached[0] = False
        out[reached[comp] & ~np.isfinite(out)] = band
    out[~free] = np.inf
    return out


def certified(cspace, path: Path, objective: float, target, weights, distance: float) -> bool:
    """Whether no other homotopy class than ``path``'s can reach an NLP objective
    below ``objective`` (module doc).

    Parameters
    ----------
    cspace, path, target, weights
        As for :func:`class_bounds`.
    objective : float
        J of the NLP's solution along ``path``.
    distance : float
        The query's D (mm), J's length scale.

    Returns
    -------
    bool
        True when every component's bound, less :data:`BOUND_SLACK`, divided by D and
        less β (the most the clearance term can take off), is at least ``objective``.
    """
    return certify(cspace, path, objective, target, weights, distance)[0]


def certify(cspace, path: Path, objective: float, target, weights, distance: float):
    """:func:`certified`, and where the corridor search need not look when it is not.

    Returns
    -------
    (bool, ndarray or None)
        Whether certified, and the pixels of the components whose class is *not*
        certified (None when there is no component).  A corridor cut that sends a path
        round none of them cannot give a lower J
        (:func:`~stingnlp.planners.corridors.corridor_warm_starts`, ``open_pixels``).
    """
    # (1 − slack)·bound / D − β ≥ J
    need = (float(objective) + float(weights[1])) * distance / (1.0 - BOUND_SLACK)
    bounds, comp = class_bounds(cspace, path, target, weights, components=True, need=need)
    if bounds.size == 0:
        return True, None
    good = bounds >= need
    labels, ids = comp
    return bool(np.all(good)), np.isin(labels, ids[~good])
