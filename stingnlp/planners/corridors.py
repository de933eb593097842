"""Warm starts in the k cheapest distinct corridors (homotopy classes).

:func:`corridor_warm_starts` runs the lattice search (:mod:`stingnlp.planners.search`)
once for the cheapest path P, then once per *cut*: the components of the class
generators (:func:`class_generators`: the configuration-space obstacle, and tissue of
risk ≥ :data:`HIGH_RISK`, which the NLP's risk term makes a local optimum's side) that
do not touch the map border are taken nearest to P first; for each, a ray from it
through P to the border is blocked, so that the search must pass that component on the
other side.  The cost-to-go field with the cut blocked (≈ 20 ms on the bundled maps)
tells first whether that class is among the cheap ones (within :data:`CLASS_SLACK` of
the best, curvature ignored); only then does the curvature-aware search run on it, which
also tells whether the class is κ-feasible.  A cut that the cheapest path keeps a pixel
off (one round a component in the start's disc below, which cuts leave free) is not
searched: nothing forces that path to the other side, and the search would find it again
(on the five benchmark cases whose quick solution is not certified, four open cuts were
of this kind: 30–65 ms a query each).  A path is kept when it is in a new class
(no generator pixel between it and every kept path, :func:`same_corridor`).  It stops at
``k`` classes or after ``max_searches`` searches.  The kept paths are ordered by their
cost ∫ (α + γ·risk) ds.  Everything is deterministic for a fixed map and query.

Discs around the start (radius √(2·rmin·tube) + tube: an arc of radius rmin leaving the
start pose is ``tube`` mm off its tangent after √(2·rmin·tube) mm) and the target (2·tube)
are never blocked, so that a path can still leave and arrive.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..path import Path
from ._common import check_ds, check_inputs, finish
from .cost_to_go import DEFAULT_WEIGHTS, cost_per_mm, cost_to_go
from .rgrrt import DENSE_STEP
from .rrt import chain_samples
from .search import _check_options, arcs_to_edges, search_refined

#: Default radius (mm) of the tube kept free of cuts around the start pose (see the module doc).
TUBE_MM = 3.0
#: Thickness (pixels) of a cut: thick enough that no 8-connected chain of free pixels
#: (nor a quarter-pixel sampled arc) slips through it diagonally.
CUT_PX = 3
#: Searches after the first look for alternatives only: at most this many refinements
#: and expansions each (the first search keeps the options given).  A count, not a
#: time: the warm starts, hence the NLP's answer, do not depend on the machine's load.
#: On the 35 non-held-out benchmark cases every later search that found a path took
#: ≤ 500 expansions (about 0.05 s); 3000 is about what the former 0.25 s allowed.
LATER_REFINEMENTS = 0
LATER_MAX_EXPANSIONS = 3000
#: Risk from which tissue components make corridors too (raw risk, level / 5).
HIGH_RISK = 0.6
#: Smaller generator components are ignored (pixels).
MIN_COMPONENT_PX = 8
#: A cut is searched only if its cost-to-go at the start is within this fraction above
#: the unblocked one (the cheapest classes are wanted).
CLASS_SLACK = 0.5


def same_class(cspace, a: Path, b: Path) -> bool:
    """Whether two paths with common end points enclose no obstacle pixel between them.

    The closed curve a + reversed(b) is filled (even–odd) on the pixel grid, its own
    pixels eroded away; the paths are in the same class if no dilated-obstacle pixel is
    inside (exact for the simple loops that arise here).
    """
    inner = _between(cspace, a, b)
    return not bool(np.any(inner & cspace.obstacle))


def _between(cspace, a: Path, b: Path) -> np.ndarray:
    poly = np.concatenate([np.column_stack([a.x, a.y]), np.column_stack([b.x, b.y])[::-1]])
    row, col = cspace.world_to_pixel(poly[:, 0], poly[:, 1])
    mask = np.zeros(cspace.shape, np.uint8)
    pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)
    cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
    return cv2.erode(mask, np.ones((3, 3), np.uint8)).astype(bool)


def path_band(cspace, path: Path, half_px: int = 0) -> np.ndarray:
    """The pixels of ``path``'s polyline drawn 1 + 2·``half_px`` pixels wide (8-connected)."""
    band = np.zeros(cspace.shape, np.uint8)
    row, col = cspace.world_to_pixel(path.x, path.y)
    pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)
    cv2.polylines(band, [pts], False, 1, thickness=1 + 2 * int(half_px), lineType=cv2.LINE_8, shift=4)
    return band.astype(bool)


def _disc(cspace, x, y, radius) -> np.ndarray:
    h, w = cspace.shape
    ii, jj = np.ogrid[0:h, 0:w]
    r, c = cspace.world_to_pixel(x, y)
    return np.hypot(ii - r, jj - c) * cspace.resolution <= radius


def path_cost(path: Path, cspace, weights=None) -> float:
    """∫ (α + γ·risk) ds of a path (weighted mm), on the raw risk map."""
    c = cost_per_mm(cspace, DEFAULT_WEIGHTS if weights is None else weights)
    i = np.clip(np.rint(path.y / cspace.resolution).astype(int), 0, cspace.shape[0] - 1)
    j = np.clip(np.rint(path.x / cspace.resolution).astype(int), 0, cspace.shape[1] - 1)
    v = c[i, j]
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(path.s)))


def corridor_warm_starts(cspace, probe, start, target, *, k: int = 3, weights=None, options=None,
                         ds: float = 0.5, tube: float = TUBE_MM, max_searches: int | None = None,
                         log: list | None = None, open_pixels: np.ndarray | None = None,
                         uncut: Path | None = None, deadline=None) -> list[Path]:
    """Warm starts in the ``k`` cheapest distinct homotopy classes found (module doc).

    Parameters
    ----------
    cspace, probe, start, target
        As for every planner (a target heading, if any, is imposed on the arcs).
    k : int
        Classes wanted.
    weights : (α, β, γ), optional
        The NLP's default if omitted.
    options : SearchOptions, optional
        Lattice settings.
    ds : float
        Output spacing bound (mm).
    tube : float
        Sets the discs around the start and target that cuts leave free (module doc).
    max_searches : int, optional
        Searches at most (default 3·k).
    log : list, optional
        Receives each search's ``info`` dict (expansions, levels, why it stopped), with
        ``"cut"`` (None for the first search, else the index of the cut).
    open_pixels : ndarray of bool, optional
        Where other classes may still be cheaper (the NLP's certificate,
        :func:`~stingnlp.planners.nlp_quick.certify`): a cut round a component with no
        such pixel is not searched (of the ``max_searches`` − 1 nearest cuts, only
        those that meet them are).  None: every cut is searched.
    uncut : Path, optional
        The first (uncut) search's path, from an earlier call with the same query
        (``max_searches=1``): not searched again, and kept first.
    deadline : Deadline, optional
        A time-limited replan's (:class:`~stingnlp.planners._common.Deadline`): no search
        starts, and a search stops, once it is over.

    Returns
    -------
    list of Path
        Chains of circular arcs (|κ| ≤ 1/rmin, κ jumps: the κ' check is waived), each valid
        for the query with that waiver, cheapest first; empty when the search finds none.
        ``Path.costs`` holds the usual costs plus ``search_cost`` (∫(α+γ·risk) ds).
    """
    start, target = check_inputs(cspace, probe, start, target)
    ds = check_ds(ds)
    if not (isinstance(k, int) and k >= 1):
        raise InputError(f"k: expected an integer >= 1, got {k!r}")
    if not (math.isfinite(tube) and tube > 0):
        raise InputError(f"tube: expected a radius > 0 mm, got {tube!r}")
    max_searches = 3 * k if max_searches is None else int(max_searches)
    weights = DEFAULT_WEIGHTS if weights is None else weights
    keep_free = _disc(cspace, start.x, start.y, math.sqrt(2 * probe.rmin * tube) + tube) | \
        _disc(cspace, target.x, target.y, 2 * tube)
    first = _check_options(options)
    later = replace(first, refinements=min(first.refinements, LATER_REFINEMENTS),
                    max_expansions=min(first.max_expansions, LATER_MAX_EXPANSIONS))
    generators = class_generators(cspace, weights)
    kept: list[Path] = []
    searches: list[dict] = [] if log is None else log

    def run(blocked, opts, field=None, cut=None):
        arcs, info = search_refined(cspace, probe, start, target, weights=weights, options=opts, blocked=blocked,
                                    field=field, deadline=deadline)
        searches.append(dict(info, cut=cut))
        if arcs is None:
            return None
        path, report = finish(chain_samples(arcs_to_edges(start, arcs), DENSE_STEP), cspace, probe, start,
                              target, ds=ds, method="search", check_kappa_rate=False)
        if report.ok and not any(same_corridor(cspace, path, q, generators) for q in kept):
            kept.append(path.with_costs(dict(path.costs, search_cost=path_cost(path, cspace, weights))))
        return path

    if uncut is None:
        best = run(None, first)
    else:
        best = uncut
        kept.append(uncut)
    if best is not None and max_searches > 1:
        base = _start_cost(cost_to_go(cspace, target, weights), cspace, start)
        near_best = path_band(cspace, best, 1)
        # one cut per generator component, nearest to the cheapest path first; a cut
        # whose cost-to-go (curvature ignored) is far above the best is not searched,
        # nor one that the cheapest path keeps a pixel off (its part outside the start's
        # and the target's discs; the search would find that path again)
        for n_cut, cut in enumerate(_cuts(cspace, best, generators, max_searches - 1, open_pixels)):
            if len(kept) >= k or (deadline is not None and deadline.over()):
                break
            blocked = cut & ~keep_free
            if not np.any(blocked & near_best):
                searches.append({"cut": n_cut, "skipped": "the cheapest path keeps off the cut"})
                continue
            field = cost_to_go(cspace, target, weights, blocked=blocked)
            if not _start_cost(field, cspace, start) <= base * (1.0 + CLASS_SLACK):
                continue
            run(blocked, later, field, n_cut)
    kept.sort(key=lambda p: p.costs["search_cost"])
    return kept


def class_generators(cspace, weights=None) -> np.ndarray:
    """Pixels whose components make corridors: the configuration-space obstacle and the
    tissue of risk ≥ :data:`HIGH_RISK` (a path can cross that, but passing it on one side
    or the other are distinct local optima of the NLP's risk term)."""
    w = DEFAULT_WEIGHTS if weights is None else weights
    high = np.asarray(cspace.risk, float) >= HIGH_RISK if w[2] > 0 else np.zeros(cspace.shape, bool)
    return np.asarray(cspace.obstacle, bool) | high


def same_corridor(cspace, a: Path, b: Path, generators: np.ndarray) -> bool:
    """Whether no ``generators`` pixel lies between two paths with common end points."""
    return not bool(np.any(_between(cspace, a, b) & generators))


def _start_cost(field, cspace, start) -> float:
    """The field at the start (the best value next to it when the entry pixel is in the margin)."""
    h, w = field.shape
    i, j = (int(round(v)) for v in cspace.world_to_pixel(start.x, start.y))
    r = max(1, int(math.ceil(cspace.probe_diameter / cspace.resolution)) + 1)
    win = field[max(0, i - r): min(h, i + r + 1), max(0, j - r): min(w, j + r + 1)]
    return float(win.min()) if win.size else math.inf


def _cuts(cspace, path: Path, generators: np.ndarray, limit: int, open_pixels=None):
    """Blocked masks that force a path onto the other side of a generator component.

    For each component of ``generators`` not touching the map border (only those make
    classes: the map box is a constraint) and of at least :data:`MIN_COMPONENT_PX`
    pixels, nearest to ``path`` first: the ray from the component's pixel nearest to the
    path through the path's nearest point, out to the border, :data:`CUT_PX` pixels
    thick.  The path crosses it; a path that may not cross it passes the component on
    the other side (the loop of the two encloses it).  With ``open_pixels``, only the
    components that meet them.
    """
    # obstacle and high-risk tissue apart: a risky band along the border must not join
    # an interior obstacle to the border
    obst = np.asarray(cspace.obstacle, bool)
    n1, lab1 = cv2.connectedComponents(obst.astype(np.uint8), connectivity=8)
    n2, lab2 = cv2.connectedComponents((generators & ~obst).astype(np.uint8), connectivity=8)
    labels = np.where(lab2 > 0, lab2 + n1 - 1, lab1).astype(np.int32)
    n = n1 + n2 - 1
    if n <= 1:
        return
    area = np.bincount(labels.ravel(), minlength=n)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    row, col = cspace.world_to_pixel(path.x, path.y)
    dist = cv2.distanceTransform((~path_band(cspace, path)).astype(np.uint8), cv2.DIST_L2, 3)
    ids = np.arange(1, n)
    ids = ids[~np.isin(ids, border) & (area[ids] >= MIN_COMPONENT_PX)]
    if ids.size == 0:
        return
    near = ndimage.minimum(dist, labels, ids)
    h, w = cspace.shape
    reach = 2.0 * math.hypot(h, w)
    order = ids[np.argsort(near, kind="stable")][:max(limit, 0)]
    if open_pixels is not None and order.size:
        order = order[np.asarray(ndimage.maximum(open_pixels.astype(np.uint8), labels, order), bool)]
    for lab in order:
        rr, cc = np.nonzero(labels == lab)
        m = int(np.argmin(dist[rr, cc]))
        r0, c0 = float(rr[m]), float(cc[m])
        q = int(np.argmin(np.hypot(row - r0, col - c0)))
        dr, dc = row[q] - r0, col[q] - c0
        norm = math.hypot(dr, dc)
        if norm < 1e-9:
            continue
        r1, c1 = r0 + dr / norm * reach, c0 + dc / norm * reach
        cut = np.zeros(cspace.shape, np.uint8)
        cv2.line(cut, (int(round(c0 * 16)), int(round(r0 * 16))), (int(round(c1 * 16)), int(round(r1 * 16))), 1,
                 thickness=CUT_PX, lineType=cv2.LINE_8, shift=4)
        yield cut.astype(bool)
