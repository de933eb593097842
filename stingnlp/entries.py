"""Entry-point search in 2-D: the safest entry pose on the brain surface for a target.

:func:`search_entries` works in three steps.

1. **Candidates.**  Every surface pixel of the brain — a pixel that is not ``avoid`` and
   touches the ``avoid`` region connected to the image border (outside the head) — with
   its inward normal (the gradient of the smoothed outside mask) as the entry heading.
   ``region`` (a boolean pixel mask, or a box ``(x0, y0, x1, y1)`` in mm) restricts them;
   ``max_angle`` > 0 adds headings up to that angle either side of the normal (steps of
   at most :data:`ANGLE_STEP`).  Sulci open to the outside are closed first
   (:data:`SULCUS_CLOSING_MM`), so entries are on the outer surface.  Poses that
   :meth:`ConfigurationSpace.check_query` refuses (a heading that leaves through
   ``avoid``) are not planned.
2. **Screening** with a lower bound of the objective W = α·length + γ·∫risk ds (the
   NLP's objective without its clearance term, in weighted mm; α, γ its default
   weights): W ≥ max(T, α·L), where T is the risk-weighted cost-to-go field from the
   target (:func:`stingnlp.planners.cost_to_go.cost_to_go`, one fast-marching
   computation for all candidates) at the cheapest free pixel within ``diameter`` of
   the entry (the entry margin is waived there), and L the length of the shortest
   path under κmax to the target ignoring obstacles (turn on the turning circle, then a
   straight line).  A target inside one of the entry's turning circles cannot be reached
   without turning by more than π: that candidate is not reachable.  The bound is honest
   up to the field's discretisation error (fast marching, a few per cent next to the
   target).  Of candidates closer than ``spacing`` to a better-screened one, only the
   better is kept (a dominated candidate: nearly the same entry and no better bound).
3. **Planning**: the NLP on the best ``top`` candidates, in parallel with
   :func:`stingnlp.batch.plan_many`, each path validated again.  The default method,
   :data:`~stingnlp.entries_plan.ENTRY_METHOD` (:func:`~stingnlp.entries_plan.plan_entry`), is the NLP warm-started only by the
   deterministic lattice-search corridors: a candidate for which the search finds no
   curvature-bounded corridor is not planned further (no random RG-RRT or
   globally-smooth fallbacks), it is ranked out and the next kept candidate is planned
   instead (spares, and at most :data:`~stingnlp.entries_plan.MAX_ROUNDS` rounds;
   :mod:`stingnlp.entries_plan`).  The solved ones are ranked by W; the
   Pareto front is over (∫risk ds, length).  ``certified`` says whether the best planned
   W is no more than the bound of every candidate that was neither planned nor
   dominated (within ``spacing`` of a better-screened one): then no such candidate can
   do better (up to the NLP's local optimality and the field's error).

On a 3-D :class:`~stingnlp.volume.Volume` the same search runs with the volume's surface
voxels (:mod:`stingnlp.entries3d`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

#: Heading step (rad) between the extra headings of a ``max_angle`` search.
ANGLE_STEP = math.radians(5.0)
#: Smoothing (pixels) of the outside mask whose gradient gives the surface normal.
NORMAL_SIGMA_PX = 2.0
#: Radius (mm) of the closing that shuts sulci open to the outside before the surface is taken.
SULCUS_CLOSING_MM = 6.0
#: Default number of candidates planned with the NLP.
DEFAULT_TOP = 20
#: Default minimum distance (mm) between planned candidates.
DEFAULT_SPACING = 2.0
#: A turning angle within this (rad) of 2π is a rounding of 0 (a target straight ahead).
SWEEP_ROUNDING = 1e-9
#: The planner of each candidate (registered for the search's duration, see :func:`plan_entry`).

@dataclass
class EntrySearch:
    """What :func:`search_entries` returns.

    Attributes
    ----------
    candidates : dict of arrays
        Every candidate: ``x, y, theta`` (mm, rad), ``angle`` (to the normal, rad),
        ``bound`` (the screening bound of W, weighted mm; ``inf`` if not reachable),
        ``reachable``, ``kept`` (survived screening), ``planned``.
    ranked : list of dict
        The planned candidates with a valid path, best W first: ``rank``, ``entry``
        ``[x, y, theta]``, ``angle``, ``bound``, ``objective`` (W), ``risk``, ``length``,
        ``max_kappa``, ``min_clearance``, ``record`` (the batch record).
    failed : list of dict
        Planned candidates without a valid path (entry, status, message).
    pareto : list of int
        Ranks (1-based) of the ranked entries on the (risk, length) Pareto front.
    certified : bool
    timings : dict
        Seconds: ``candidates``, ``screen``, ``plan``.
    """

    target: tuple
    weights: tuple
    candidates: dict
    ranked: list
    failed: list
    pareto: list
    certified: bool
    timings: dict = field(default_factory=dict)

    @property
    def best(self):
        return self.ranked[0] if self.ranked else None

    @property
    def dims(self) -> int:
        return len(self.target)

    def to_json_dict(self) -> dict:
        """The ``stingnlp.entries/1`` document.  ``screened`` holds every candidate in 2-D;
        in 3-D (hundreds of thousands of surface voxels) only the kept ones
        (``screened_subset``: ``"kept"``)."""
        c = self.candidates
        keys = ("x", "y", "theta", "angle", "bound") if self.dims == 2 else ("x", "y", "z", "dx", "dy", "dz",
                                                                             "angle", "bound")
        sel = np.ones(len(c["x"]), bool) if self.dims == 2 else c["kept"]
        doc = {"format": "stingnlp.entries/1", "target": list(self.target), "weights": list(self.weights),
               "n_candidates": int(len(c["x"])), "n_reachable": int(np.sum(c["reachable"])),
               "n_kept": int(np.sum(c["kept"])), "n_planned": int(np.sum(c["planned"])),
               "certified": bool(self.certified), "timings": self.timings,
               "ranked": [{k: v for k, v in r.items() if k != "record"} | {"path_file": r["record"].get("path_file")}
                          for r in self.ranked],
               "failed": self.failed, "pareto": self.pareto,
               "screened": {k: [float(v) for v in c[k][sel]] for k in keys}}
        if self.dims == 3:
            doc["screened_subset"] = "kept"
        return doc

    def table(self) -> str:
        """The ranked table, one line per planned entry with a valid path."""
        pos = ("x", "y", "theta") if self.dims == 2 else ("x", "y", "z")
        rows = [" ".join(f"{h:>7}" for h in ("rank",) + pos) + f" {'angle':>6} {'bound':>8} {'objective':>9} "
                f"{'risk':>8} {'length':>8} {'max_k':>7} {'min_clear':>9} {'pareto':>6}"]
        for r in self.ranked:
            rows.append(f"{r['rank']:>7} " + " ".join(f"{v:7.2f}" for v in r["entry"][:3]) +
                        f" {math.degrees(r['angle']):6.1f} {r['bound']:8.3f} {r['objective']:9.3f} {r['risk']:8.3f} "
                        f"{r['length']:8.2f} {r['max_kappa']:7.4f} {r['min_clearance']:9.3f} "
                        f"{'*' if r['rank'] in self.pareto else '':>6}")
        return "\n".join(rows)


# ---------------------------------------------------------------------- candidates
def _outside(cs) -> np.ndarray:
    """``avoid`` pixels connected to the image border (outside the head)."""
    import cv2

    avoid = np.asarray(cs.avoid, np.uint8)
    n, lab = cv2.connectedComponents(avoid, connectivity=4)
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    border = border[border > 0]
    out = np.isin(lab, border) & cs.avoid
    if not out.any():
        raise InputError("map: expected 'avoid' around the brain (outside the head), got a brain that "
                         "touches the image border everywhere")
    return out


def surface(cs):
    """Surface pixels and inward normals: ``(rows, cols, nx, ny)``.

    The surface is that of the brain with its sulci closed (a morphological closing by
    a disc of :data:`SULCUS_CLOSING_MM`): entries are on the outer surface, not on the
    walls of a sulcus open to the outside."""
    import cv2

    out = _outside(cs)
    r = max(1, int(round(SULCUS_CLOSING_MM / cs.resolution)))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    head = cv2.morphologyEx((~out).astype(np.uint8), cv2.MORPH_CLOSE, disc, borderType=cv2.BORDER_CONSTANT,
                            borderValue=0).astype(bool)
    outer = ~head
    grown = cv2.dilate(outer.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    rows, cols = np.nonzero(~cs.avoid & grown)
    smooth = cv2.GaussianBlur(outer.astype(float), (0, 0), NORMAL_SIGMA_PX)
    gy, gx = np.gradient(smooth)                  # d/drow (= y), d/dcol (= x)
    nx, ny = -gx[rows, cols], -gy[rows, cols]     # away from the outside
    norm = np.hypot(nx, ny)
    ok = norm > 1e-9
    return rows[ok], cols[ok], nx[ok] / norm[ok], ny[ok] / norm[ok]


def region_mask(space, region):
    """``region`` (None, a boolean pixel/voxel mask, or a world box ``(x0, y0, x1, y1)``,
    3-D ``(x0, y0, z0, x1, y1, z1)``, in mm) as a mask of ``space``'s shape (or None)."""
    if region is None:
        return None
    dims = len(space.shape)
    names = "xyz"[:dims]
    if isinstance(region, np.ndarray) and region.dtype == bool:
        if region.shape != space.shape:
            noun = "map" if dims == 2 else "volume"
            raise InputError(f"region: expected a mask of the {noun}'s shape {space.shape}, got {region.shape}")
        return region
    spec = ", ".join([f"{a}0" for a in names] + [f"{a}1" for a in names])
    try:
        box = [float(v) for v in region]
    except (TypeError, ValueError):
        raise InputError(f"region: expected a boolean mask or a box ({spec}) in mm, got {region!r}") from None
    if len(box) != 2 * dims or not all(map(math.isfinite, box)) or not all(box[a] < box[a + dims] for a in range(dims)):
        raise InputError(f"region: expected a box ({spec}) with {', '.join(f'{a}0 < {a}1' for a in names)}, "
                         f"got {region!r}")
    idx = np.indices(space.shape).reshape(dims, -1)
    if dims == 2:
        world = np.column_stack(space.pixel_to_world(idx[0], idx[1]))
    else:
        world = space.voxel_to_world(idx.T)
    return np.all((world >= box[:dims]) & (world <= box[dims:]), axis=1).reshape(space.shape)


def candidates(cs, probe, target, *, region=None, max_angle=0.0) -> dict:
    """Candidate entry poses (see the module doc): arrays ``x, y, theta, angle``."""
    if not (isinstance(max_angle, (int, float)) and math.isfinite(max_angle) and 0 <= max_angle < math.pi / 2):
        raise InputError(f"max_angle: expected a number of radians in [0, π/2), got {max_angle!r}")
    rows, cols, nx, ny = surface(cs)
    mask = region_mask(cs, region)
    if mask is not None:
        keep = mask[rows, cols]
        rows, cols, nx, ny = rows[keep], cols[keep], nx[keep], ny[keep]
    if len(rows) == 0:
        raise InputError("region: expected some brain surface inside it, got none")
    x, y = cs.pixel_to_world(rows, cols)
    normal = np.arctan2(ny, nx)
    n_side = int(math.ceil(max_angle / ANGLE_STEP)) if max_angle > 0 else 0
    offsets = np.linspace(-max_angle, max_angle, 2 * n_side + 1) if n_side else np.zeros(1)
    X = np.repeat(x, len(offsets))
    Y = np.repeat(y, len(offsets))
    A = np.tile(offsets, len(x))
    TH = np.repeat(normal, len(offsets)) + A
    return {"x": X, "y": Y, "theta": np.mod(TH + math.pi, 2 * math.pi) - math.pi, "angle": np.abs(A)}


# ---------------------------------------------------------------------- screening
def shortest_length(x, y, theta, tx, ty, rmin):
    """Length (mm) of the shortest forward path under curvature 1/rmin from each pose to
    the point (tx, ty), ignoring obstacles: the arc on the turning circle on the target's
    side, then the tangent line; ``inf`` when the target is inside that circle."""
    dx, dy = tx - np.asarray(x, float), ty - np.asarray(y, float)
    c, s = np.cos(theta), np.sin(theta)
    return point_length(dx * c + dy * s, np.abs(-dx * s + dy * c), rmin)


def point_length(f, lat, rmin):
    """Length (mm) of the shortest forward path under curvature 1/rmin from a pose to a
    point ``f`` mm ahead and ``lat`` ≥ 0 mm to the side, ignoring obstacles (``inf``
    inside the turning circle).  In 3-D, with f and lat in the plane of the entry
    direction and the target, it is the same bound (the shortest such path to a point
    with a free arrival direction lies in that plane)."""
    f, lat = np.asarray(f, float), np.asarray(lat, float)
    ux, uy = f, lat - rmin                  # target seen from the turning centre (0, rmin)
    d = np.hypot(ux, uy)
    ok = d >= rmin
    dd = np.where(ok, d, rmin)
    sweep = turn_sweep(ux, uy, dd, rmin)
    return np.where(ok, rmin * sweep + np.sqrt(np.maximum(dd * dd - rmin * rmin, 0.0)), np.inf)


def turn_sweep(ux, uy, d, r):
    """Turning angle (rad, in [0, 2π)) on the circle of radius ``r`` before the tangent
    line to a point seen at (ux, uy) from the centre, ``d`` = |(ux, uy)| ≥ r.  A point
    straight ahead gives 0 (not 2π by rounding)."""
    sweep = np.mod(np.arctan2(uy, ux) + np.arcsin(np.clip(r / d, -1.0, 1.0)), 2 * math.pi)
    return np.where(sweep > 2 * math.pi - SWEEP_ROUNDING, 0.0, sweep)


def _min_filter(field, radius_px):
    """The minimum of ``field`` over a disc of ``radius_px`` around every pixel."""
    import cv2

    r = int(math.ceil(radius_px))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    big = np.where(np.isfinite(field), field, 1e30).astype(np.float64)
    out = cv2.erode(big, k, borderType=cv2.BORDER_CONSTANT, borderValue=1e30)
    return np.where(out >= 1e29, np.inf, out)


def screen(cs, probe, target, cand, weights=None) -> np.ndarray:
    """The lower bound max(T, α·L) of W for every candidate (weighted mm)."""
    from .planners.cost_to_go import DEFAULT_WEIGHTS, cost_to_go

    a = (DEFAULT_WEIGHTS if weights is None else weights)[0]
    T = cost_to_go(cs, target, weights)
    Tmin = _min_filter(T, cs.probe_diameter / cs.resolution + 1.0)
    rows, cols = cs.world_to_pixel(cand["x"], cand["y"])
    t = Tmin[np.rint(rows).astype(int), np.rint(cols).astype(int)]
    L = shortest_length(cand["x"], cand["y"], cand["theta"], target.x, target.y, probe.rmin)
    return np.maximum(t, a * L)


# ---------------------------------------------------------------------- the search
def search_entries(cspace, probe, target, *, region=None, max_angle=0.0, top=DEFAULT_TOP, weights=None,
                   method=None, seed=0, ds=0.5, spacing=DEFAULT_SPACING, workers=None, out_dir=None,
                   progress=False) -> EntrySearch:
    """Find the best entry poses on the brain surface for ``target`` (see the module doc).

    Parameters
    ----------
    cspace : ConfigurationSpace or Volume
        A 3-D volume is searched by :func:`stingnlp.entries3d.search_entries3d` (its
        ``region`` a voxel mask or a box ``(x0, y0, z0, x1, y1, z1)``).
    probe : Probe
    target : Target or (x, y); Target3D or (x, y, z) on a volume
    region : bool ndarray or (x0, y0, x1, y1), optional
        Entry region: a pixel mask, or a box in mm.
    max_angle : float
        Largest angle (rad) between the entry heading and the inward surface normal.
    top : int
        Candidates planned (default 20).
    weights : (α, β, γ), optional
        Of W = α·length + γ·∫risk ds; default the NLP's.
    method : str, optional
        A registered planner for every candidate; default
        :data:`stingnlp.entries_plan.ENTRY_METHOD` (:func:`~stingnlp.entries_plan.plan_entry`).
    seed, ds
        ``plan_many`` query fields.
    spacing : float
        Minimum distance (mm) between planned entries.
    workers, out_dir, progress
        Passed to :func:`stingnlp.batch.plan_many`.
    """
    from .entries_plan import check_top, plan_ranked
    from .geometry import Target
    from .planners.cost_to_go import DEFAULT_WEIGHTS

    if len(getattr(cspace, "shape", ())) == 3:
        from .entries3d import search_entries3d

        return search_entries3d(cspace, probe, target, region=region, max_angle=max_angle, top=top,
                                weights=weights, method=method, seed=seed, ds=ds, spacing=spacing,
                                workers=workers, out_dir=out_dir, progress=progress)
    if not hasattr(target, "x"):
        target = Target(*target)
    w = tuple(DEFAULT_WEIGHTS if weights is None else weights)
    check_top(top)
    cspace.check_probe(probe)
    if not bool(cspace.is_free(target.x, target.y)):
        raise InputError(f"target: expected a point in free space, got ({target.x:g}, {target.y:g})")
    t0 = time.perf_counter()
    cand = candidates(cspace, probe, target, region=region, max_angle=max_angle)
    t1 = time.perf_counter()
    bound = screen(cspace, probe, target, cand, w)
    t2 = time.perf_counter()

    def entry(k):
        return [float(cand["x"][k]), float(cand["y"][k]), float(cand["theta"][k])]

    def query(k):
        return {"map": cspace, "start": entry(k), "target": [target.x, target.y], "target_heading": target.heading,
                "rmin": probe.rmin, "probe_diameter": probe.diameter, "kappa_rate_max": probe.kappa_rate_max,
                "seed": seed, "ds": ds}

    return plan_ranked(cspace, probe, target, (target.x, target.y), cand, bound, entry=entry, query=query, top=top,
                       spacing=spacing, weights=w, method=method, out_dir=out_dir,
                       workers=workers, progress=progress, timings={"candidates": t1 - t0, "screen": t2 - t1})


__all__ = ["search_entries", "EntrySearch", "candidates", "screen", "surface", "shortest_length", "point_length",
           "region_mask"]
