"""Warm starts in the k cheapest distinct corridors (homotopy classes).

:func:`corridor_warm_starts` runs the lattice search (:mod:`stingnlp.planners.search`)
repeatedly.  After each path it *blocks* a tube of radius ``tube`` mm around it (and,
when the path fell in a class already kept, the region between the two paths as well,
which contains no obstacle by definition), leaving discs around the start and the target
free so that the next path can still leave and arrive; the cost-to-go field is computed
again with the blocked pixels as obstacles, and the search runs again.  A path is kept
when it is in a new class: the closed curve made of it and each kept path encloses an
obstacle pixel (:func:`same_class`).  It stops at ``k`` classes, after ``max_searches``
searches, or when the search finds nothing more.  The kept paths are ordered by their
cost ∫ (α + γ·risk) ds.  Everything is deterministic for a fixed map and query.

The start's disc has the radius √(2·rmin·tube) + tube: an arc of radius rmin leaving the
start pose is ``tube`` mm off its tangent after √(2·rmin·tube) mm, so a new path can get
out of the previous one's tube before the tube starts.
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
from .cost_to_go import DEFAULT_WEIGHTS, cost_per_mm
from .rgrrt import DENSE_STEP
from .rrt import chain_samples
from .search import _check_options, arcs_to_edges, search_refined

#: Default radius (mm) of the tube blocked around a found path.
TUBE_MM = 3.0
#: Thickness (pixels) of a cut: thick enough that no 8-connected chain of free pixels
#: (nor a quarter-pixel sampled arc) slips through it diagonally.
CUT_PX = 3
#: Searches after the first look for alternatives only: at most this many refinements
#: and seconds each (the first search keeps the options given).
LATER_REFINEMENTS = 1
LATER_TIME_LIMIT = 2.0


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


def _tube(cspace, p: Path, radius: float) -> np.ndarray:
    row, col = cspace.world_to_pixel(p.x, p.y)
    mask = np.zeros(cspace.shape, np.uint8)
    pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)
    thick = max(1, int(round(2 * radius / cspace.resolution)))
    cv2.polylines(mask, [pts], False, 1, thickness=thick, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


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
                         ds: float = 0.5, tube: float = TUBE_MM, max_searches: int | None = None) -> list[Path]:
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
        Radius (mm) blocked around each found path for the next search.
    max_searches : int, optional
        Searches at most (default 3·k).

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
                    time_limit=min(first.time_limit, LATER_TIME_LIMIT))
    kept: list[Path] = []

    def run(blocked, opts):
        arcs, _ = search_refined(cspace, probe, start, target, weights=weights, options=opts, blocked=blocked)
        if arcs is None:
            return None
        path, report = finish(chain_samples(arcs_to_edges(start, arcs), DENSE_STEP), cspace, probe, start,
                              target, ds=ds, method="search", check_kappa_rate=False)
        if report.ok and not any(same_class(cspace, path, q) for q in kept):
            kept.append(path.with_costs(dict(path.costs, search_cost=path_cost(path, cspace, weights))))
        return path

    best = run(None, first)
    if best is not None:
        # one cut per interior obstacle component, nearest to the cheapest path first
        for cut in _cuts(cspace, best, max_searches - 1):
            if len(kept) >= k:
                break
            run(cut & ~keep_free, later)
    kept.sort(key=lambda p: p.costs["search_cost"])
    return kept


def _cuts(cspace, path: Path, limit: int):
    """Blocked masks that force a path onto the other side of an obstacle component.

    For each obstacle component not touching the map border (only those make homotopy
    classes: the map box is a constraint), nearest to ``path`` first: the ray from the
    component's pixel nearest to the path through the path's nearest point, out to the
    border, :data:`CUT_PX` pixels thick.  The path crosses it; a path that may not cross
    it passes the component on the other side (the loop of the two encloses it).
    """
    obst = np.asarray(cspace.obstacle, np.uint8)
    n, labels = cv2.connectedComponents(obst, connectivity=8)
    if n <= 1:
        return
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    mask = np.ones(cspace.shape, np.uint8)
    row, col = cspace.world_to_pixel(path.x, path.y)
    pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)
    cv2.polylines(mask, [pts], False, 0, thickness=1, lineType=cv2.LINE_8, shift=4)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
    ids = np.arange(1, n)
    ids = ids[~np.isin(ids, border)]
    if ids.size == 0:
        return
    near = ndimage.minimum(dist, labels, ids)
    h, w = cspace.shape
    reach = 2.0 * math.hypot(h, w)
    for lab in ids[np.argsort(near, kind="stable")][:max(limit, 0)]:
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
