"""A risk-weighted cost-to-go field from the target, by fast marching.

The NLP's objective without its clearance term is (planners/nlp.py)::

    J = α · L / D + γ · ∫ risk ds / D  =  (1/D) ∫ (α + γ · risk) ds,

with D = |target − start| a per-query constant.  So the cheapest path that ignores
curvature minimises ∫ c ds with the cost per mm ``c = α + γ · risk`` (raw risk = level/5,
as :func:`stingnlp.path.path_costs` measures it), and the value of that minimum from
every pixel to the target is the viscosity solution of the eikonal equation
|∇T| = c, T = 0 at the target.  It is the heuristic of the lattice search
(:mod:`stingnlp.planners.search`): since c ≥ α > 0 everywhere and a curvature-bounded
path is one of the paths the field minimises over, T is a lower bound of the lattice
search's cost-to-go (up to the discretisation error below).  The values are in
"weighted mm"; divide by D for the NLP's dimensionless J.

Library choice (measured with ``python benchmarks/cost_to_go.py``, one run on this
2-core machine under load): the relative error against the exact Euclidean distance on
a free map (c ≡ 1, points more than 5 mm from the source), and the time:

=============  ==================  ==================  ==========================
grid           scikit-fmm order 2  csgraph.dijkstra 8  csgraph.dijkstra 16
=============  ==================  ==================  ==========================
150² (1 mm)    0.018 s, median     0.013 s, median     0.018 s, median 1.2 %,
               0.28 %, max 5.3 %   6.1 %, max 8.2 %    max 2.8 %
1000²          0.62 s, 0.04 %,     1.02 s, 6.1 %,      1.37 s, 1.2 %, max 2.8 %
               max 0.7 %           max 8.2 %
4000²          8.4 s, 0.01 %,      not run: ~64 M      not run: ~128 M edges
               max 0.17 %          edges (> 1.5 GB)    (> 3 GB)
=============  ==================  ==================  ==========================

Dijkstra on a grid graph measures an octagonal (16-gon) metric whose error does not
shrink with the grid; fast marching converges (its 5 % maximum at 150² is next to the
source, where a point source is resolved by a pixel) and needs no edge list, so it is
faster and lighter on large grids.  We use scikit-fmm (``skfmm.travel_time``, masked
arrays for obstacles), a new core dependency: a small C++ extension with wheels for
every platform numpy supports, maintained since 2010.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..weights import NLP_WEIGHTS as DEFAULT_WEIGHTS
from ..weights import check_weights

#: Cache of fields per map (kept on the map object, so it goes when the map goes).
_CACHE_KEY = ("cost_to_go",)
#: Fields kept per map before the oldest is dropped.
CACHE_SIZE = 16


def cost_per_mm(cspace, weights=None) -> np.ndarray:
    """``α + γ · risk`` per pixel (or voxel; weighted mm per mm), risk = level/5.

    Parameters
    ----------
    cspace : ConfigurationSpace or Volume
    weights : (α, β, γ), optional
        Default :data:`DEFAULT_WEIGHTS`; β (clearance) has no per-mm form and is unused.
    """
    a, _, g = check_weights(DEFAULT_WEIGHTS if weights is None else weights)
    if not a > 0:
        raise InputError(f"weights: expected a length weight α > 0 for the cost-to-go field, got {a!r}")
    risk = cspace.risk if not callable(cspace.risk) else cspace.levels / 5.0    # a Volume: risk = level/5
    return a + g * np.asarray(risk, float)


def cost_to_go(cspace, target, weights=None, *, blocked=None) -> np.ndarray:
    """The risk-weighted cost-to-go to ``target`` from every pixel centre.

    Parameters
    ----------
    cspace : ConfigurationSpace or Volume
    target : Target or (x, y); Target3D or (x, y, z) on a Volume
        Target position in mm (its heading, if any, is ignored).
    weights : (α, β, γ), optional
        See :func:`cost_per_mm`.
    blocked : ndarray (M, N) bool, optional
        Extra pixels to treat as obstacles (used to look for other corridors).  Fields
        with ``blocked`` are not cached.

    Returns
    -------
    ndarray (M, N) float, read-only
        ∫ (α + γ·risk) ds in weighted mm along the cheapest path (any curvature) through
        the free pixels of the configuration space; ``inf`` in obstacles and in free
        pixels not connected to the target.  Cached on the map per (target, weights).
        On a :class:`~stingnlp.volume.Volume` (``target`` a Target3D or (x, y, z)) the
        same field per voxel, in the volume's voxel frame.
    """
    if len(cspace.shape) == 3:                  # a Volume: the target in world mm, any voxel frame
        pos = np.asarray(target.position if hasattr(target, "position") else target, float)
        key = (*(float(v) for v in pos), tuple(float(v) for v in (DEFAULT_WEIGHTS if weights is None else weights)))
        src, spacing = tuple(cspace.world_to_voxel(pos)), tuple(float(h) for h in cspace.spacing)
    else:
        tx, ty = (float(target.x), float(target.y)) if hasattr(target, "x") else (float(target[0]), float(target[1]))
        key = (tx, ty, tuple(float(v) for v in (DEFAULT_WEIGHTS if weights is None else weights)))
        src, spacing = tuple(cspace.world_to_pixel(tx, ty)), (cspace.resolution,) * 2
    w = key[-1]
    cache = cspace.cache(_CACHE_KEY, dict) if hasattr(cspace, "cache") else cspace.__dict__.setdefault("_cost_to_go", {})
    if blocked is None and key in cache:
        return cache[key]
    cost = cost_per_mm(cspace, w)
    free = ~np.asarray(cspace.obstacle, bool)
    if blocked is not None:
        free &= ~np.asarray(blocked, bool)
    field = travel_cost(free, cost, src, spacing)
    field.setflags(write=False)
    if blocked is None:
        if len(cache) >= CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = field
    return field


def travel_cost(free, cost, source, spacing) -> np.ndarray:
    """∫ cost ds along the cheapest path to ``source`` through ``free``, in any dimension.

    Parameters
    ----------
    free : ndarray bool (2-D or 3-D)
    cost : ndarray float, same shape
        Cost per mm (> 0).
    source : sequence of float
        Continuous grid index of the source (the target).
    spacing : sequence of float
        Grid step per axis (mm); the axes are orthogonal.

    Returns
    -------
    ndarray float
        Weighted mm; ``inf`` in ``~free`` and where not connected to the source.
    """
    import skfmm

    spacing = tuple(float(h) for h in spacing)
    grids = np.ogrid[tuple(slice(0, n) for n in free.shape)]
    dist = (grids[0] - source[0]) * spacing[0]
    for g, c, h in zip(grids[1:], source[1:], spacing[1:]):
        dist = np.hypot(dist, (g - c) * h)
    # zero level set: a sphere around the target of half a voxel plus the target's
    # distance to its nearest node, so that node lies well inside it (a half-voxel sphere
    # around a target on a pixel corner, 0.71 px from every node, would hold none, and the
    # field would be all inf); a target on a node keeps the half-voxel sphere
    nearest = float(np.sqrt(sum(((round(c) - c) * h) ** 2 for c, h in zip(source, spacing))))
    r0 = 0.5 * min(spacing) + nearest
    phi = dist - r0
    field = np.full(free.shape, np.inf)
    if _near_free(free, source):
        try:
            t = skfmm.travel_time(np.ma.MaskedArray(phi, ~free), 1.0 / cost,
                                  dx=spacing if len(set(spacing)) > 1 else spacing[0], order=2)
            # inside the circle the value is the (negative) time to the circle; add the
            # circle's own cost so the target pixel gets ≈ 0 and the rest ≈ the integral
            field = np.ma.filled(t.astype(float), np.inf) + r0 * cost[tuple(int(round(c)) for c in source)]
            field[~free] = np.inf
            field = np.maximum(field, 0.0)
        except ValueError:          # no zero level set in the free region: unreachable target
            field = np.full(free.shape, np.inf)
    return field


def _near_free(free, source) -> bool:
    idx = tuple(int(round(c)) for c in source)
    return all(0 <= i < n for i, n in zip(idx, free.shape)) and bool(free[idx])


def lookup(field: np.ndarray, cspace, x, y) -> np.ndarray:
    """Field values at the pixels nearest to world points (``inf`` outside the map)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    row, col = cspace.world_to_pixel(x, y)
    i = np.rint(row).astype(int)
    j = np.rint(col).astype(int)
    h, w = field.shape
    ok = (i >= 0) & (j >= 0) & (i < h) & (j < w)
    out = np.full(np.shape(x), np.inf)
    out[ok] = field[i[ok], j[ok]]
    return out


def descent(field: np.ndarray, cspace, start, *, max_steps: int | None = None):
    """The lowest-cost corridor ignoring curvature: steepest descent of ``field``
    from ``start`` to the target, as (K, 2) world points (mm); ``None`` if the start's
    pixel is not connected.  For plots and diagnostics (a polyline, not a probe path)."""
    h, w = field.shape
    i, j = (int(round(v)) for v in cspace.world_to_pixel(start[0], start[1]))
    if not (0 <= i < h and 0 <= j < w):
        return None
    # start inside the dilated margin (an entry point): begin at the best neighbour
    if not math.isfinite(field[i, j]):
        r = max(1, int(math.ceil(cspace.probe_diameter / cspace.resolution)) + 1)
        win = field[max(0, i - r): i + r + 1, max(0, j - r): j + r + 1]
        if not np.isfinite(win).any():
            return None
        a, b = np.unravel_index(np.argmin(win), win.shape)
        i, j = max(0, i - r) + a, max(0, j - r) + b
    pts = [(i, j)]
    for _ in range(max_steps or h * w):
        best = (field[i, j], i, j)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                if 0 <= a < h and 0 <= b < w and field[a, b] < best[0]:
                    best = (field[a, b], a, b)
        if best[1:] == (i, j):
            break
        i, j = best[1:]
        pts.append((i, j))
    x, y = cspace.pixel_to_world(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return np.column_stack([x, y])
