"""Entry-point search in 3-D: :func:`stingnlp.entries.search_entries` on a volume.

The same three steps as in 2-D (:mod:`stingnlp.entries`), with the volume's geometry:

1. **Candidates.**  The brain-surface voxels (:func:`surface3d`: non-``avoid`` voxels
   6-adjacent to the ``avoid`` region connected to the outside, after that region's
   sulci and fissures are closed by a ball of
   :data:`~stingnlp.entries.SULCUS_CLOSING_MM`, as in 2-D) with the inward normal (the
   gradient of the smoothed outside mask) as the entry direction.  ``region`` (a boolean voxel mask of
   the volume's shape, or a world box ``(x0, y0, z0, x1, y1, z1)`` in mm) restricts
   them; ``max_angle`` > 0 adds directions on cones around the normal up to that angle
   (rings :data:`CONE_STEP` apart, :data:`RING_DIRECTIONS` directions per ring).
2. **Screening** by the lower bound max((1 − :data:`FIELD_SLACK_3D`)·T, α·L) of
   W = α·length + γ·∫risk ds: T the
   risk-weighted cost-to-go from the target (:func:`stingnlp.planners.cost_to_go.cost_to_go`,
   one fast-marching computation on the voxel grid, the same code as 2-D) at the
   cheapest free voxel within ``diameter`` (+ one voxel) of the entry; L the shortest
   κmax-bounded length to the target ignoring obstacles
   (:func:`stingnlp.entries.point_length` in the plane of the entry direction and the
   target); ``inf`` when the target is inside the turning circle there.  Candidates
   within ``spacing`` of a better-screened one are dominated.
3. **Planning**: the 3-D NLP (:func:`stingnlp.planners.nlp.plan_nlp` on a volume, its
   default options) warm-started only by :func:`turn_line_guess` on the best ``top``, through :func:`stingnlp.batch.plan_many`,
   each path validated again by :func:`stingnlp.validate3d.validate3d`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .errors import InputError

#: Angle (rad) between the rings of extra directions of a ``max_angle`` search.
CONE_STEP = math.radians(10.0)
#: Directions per ring around the normal.
RING_DIRECTIONS = 6
#: Relative overestimate of the 3-D fast-marching field taken off before it bounds W:
#: on a free 40³ grid (1 mm and 1 × 1.5 × 1 mm voxels) T / (α·distance) was 0.99–1.056
#: at 10–14 mm from the target, highest on the diagonals (the grid's error near the
#: source), so (1 − FIELD_SLACK_3D)·T stays a lower bound there.
FIELD_SLACK_3D = 0.06
#: Rounds of planning: one (the best ``top`` and the spares of
#: :data:`stingnlp.entries.SPARE_SHARE`), since a new round's worker processes build the
#: volume's NLP fields and solvers again (several seconds each).
ROUNDS = 1
#: Turning radius of the deterministic warm start, as a multiple of rmin (when the
#: target is outside that circle): the NLP starts with room in its κ bound.
GUESS_RADIUS_FACTOR = 1.25
#: Sample spacing (mm) of the warm start's polyline.
GUESS_STEP_MM = 0.25


def turn_line_guess(start, target, rmin, ds=0.5):
    """The shortest turn-then-line curve from ``start`` (Pose3D) to ``target``'s position
    in the plane of the entry direction and the target, ignoring obstacles: the
    deterministic warm start of an entry candidate (a Path3D; ``None`` when the target
    is inside every turning circle of radius ≥ rmin)."""
    from .entries import turn_sweep
    from .path3d import Path3D
    from .planners.arcs3d import perpendicular

    p, d = start.position, start.direction
    rel = target.position - p
    f = float(rel @ d)
    side = rel - f * d
    lat = float(np.linalg.norm(side))
    e2 = side / lat if lat > 1e-9 else perpendicular(d)
    for r in (GUESS_RADIUS_FACTOR * rmin, rmin):
        ux, uy = f, lat - r
        dist = math.hypot(ux, uy)
        if dist >= r:
            break
    else:
        return None
    sweep = float(turn_sweep(ux, uy, dist, r))
    phi = np.linspace(0.0, sweep, max(2, int(math.ceil(r * sweep / GUESS_STEP_MM)) + 1))
    arc = p + np.outer(r * np.sin(phi), d) + np.outer(r * (1 - np.cos(phi)), e2)
    n_line = max(2, int(math.ceil(np.linalg.norm(target.position - arc[-1]) / GUESS_STEP_MM)) + 1)
    line = arc[-1] + np.linspace(0.0, 1.0, n_line)[1:, None] * (target.position - arc[-1])
    return Path3D.from_positions(np.vstack([arc, line]), ds=ds, method="turn-line")


# ---------------------------------------------------------------------- candidates
def surface3d(volume):
    """Outer brain-surface voxels and inward unit normals, world frame: ``(points, normals)``.

    As :func:`stingnlp.entries.surface` in 2-D: the ``avoid`` region connected to the
    outside of the volume, its complement closed by a ball of
    :data:`~stingnlp.entries.SULCUS_CLOSING_MM` (so deep sulci and fissures open to the
    outside are not entries), then the free voxels 6-adjacent to what is left outside;
    the normal is the world gradient of the outside mask smoothed by
    :data:`~stingnlp.entries.NORMAL_SIGMA_PX` voxels.  Cached on the volume.
    """
    from scipy import ndimage

    from .entries import NORMAL_SIGMA_PX, SULCUS_CLOSING_MM

    cached = volume.__dict__.get("_entry_surface")
    if cached is not None:
        return cached
    r = SULCUS_CLOSING_MM
    pad = int(np.ceil(r / volume.spacing.min())) + 2
    avoid = np.pad(volume.avoid, pad, constant_values=True)
    lab, _ = ndimage.label(avoid)
    outside = lab == lab[0, 0, 0]
    # closing of the head (= not outside) by a ball of radius r, by two distance transforms
    grown = ndimage.distance_transform_edt(outside, sampling=volume.spacing) <= r     # the head dilated
    head = ndimage.distance_transform_edt(grown, sampling=volume.spacing) > r          # and eroded back
    outer = ~head
    near = ndimage.binary_dilation(outer) & ~avoid
    ijk = np.argwhere(near)
    smooth = ndimage.gaussian_filter(outer.astype(np.float32), NORMAL_SIGMA_PX)
    grad = np.stack([(smooth[tuple((ijk + e).T)] - smooth[tuple((ijk - e).T)]) / (2 * h)
                     for e, h in zip(np.eye(3, dtype=int), volume.spacing)], axis=-1)
    gw = -grad @ volume._axes.T                       # into the brain, world frame
    n = np.linalg.norm(gw, axis=-1, keepdims=True)
    ok = n[:, 0] > 1e-9
    out = (volume.voxel_to_world(ijk[ok] - pad), gw[ok] / n[ok])
    volume.__dict__["_entry_surface"] = out
    return out


def _cone(normals, max_angle):
    """Directions on rings around each normal up to ``max_angle``: (N·M, 3) and angles (M,)."""
    from .planners.arcs3d import perpendicular

    n_rings = int(math.ceil(max_angle / CONE_STEP)) if max_angle > 0 else 0
    tilts = [0.0] + [max_angle * (r + 1) / n_rings for r in range(n_rings)]
    dirs, angles = [normals], [0.0]
    if n_rings:
        a = np.array([perpendicular(n) for n in normals])
        b = np.cross(normals, a)
        for ring, t in enumerate(tilts[1:]):
            for q in range(RING_DIRECTIONS):
                phi = 2 * math.pi * (q + 0.5 * (ring % 2)) / RING_DIRECTIONS     # rings staggered
                dirs.append(math.cos(t) * normals + math.sin(t) * (math.cos(phi) * a + math.sin(phi) * b))
                angles.append(t)
    return np.stack(dirs, axis=1), np.array(angles)


def candidates3d(volume, *, region=None, max_angle=0.0) -> dict:
    """Candidate entries (module doc): arrays ``x, y, z, dx, dy, dz, angle`` (mm, unit, rad)."""
    if not (isinstance(max_angle, (int, float)) and math.isfinite(max_angle) and 0 <= max_angle < math.pi / 2):
        raise InputError(f"max_angle: expected a number of radians in [0, π/2), got {max_angle!r}")
    from .entries import region_mask

    pts, normals = surface3d(volume)
    mask = region_mask(volume, region)
    if mask is not None:
        ijk = np.rint(volume.world_to_voxel(pts)).astype(int)
        keep = mask[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
        pts, normals = pts[keep], normals[keep]
    if len(pts) == 0:
        raise InputError("region: expected some brain surface inside it, got none")
    dirs, angles = _cone(normals, float(max_angle))
    m = dirs.shape[1]
    P = np.repeat(pts, m, axis=0)
    D = dirs.reshape(-1, 3)
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    return {"x": P[:, 0], "y": P[:, 1], "z": P[:, 2], "dx": D[:, 0], "dy": D[:, 1], "dz": D[:, 2],
            "angle": np.tile(angles, len(pts))}


# ---------------------------------------------------------------------- screening
def _ball_offsets(volume, radius_mm):
    """Voxel index offsets within ``radius_mm`` (world distance) of the origin, (K, 3)."""
    r = np.ceil(radius_mm / volume.spacing).astype(int)
    g = np.indices(tuple(2 * r + 1)).reshape(3, -1).T - r
    return g[np.linalg.norm(g * volume.spacing, axis=1) <= radius_mm]


def near_min(field, volume, xyz, radius_mm, chunk=20000):
    """The minimum of a voxel ``field`` over the voxels within ``radius_mm`` of each
    point's nearest voxel (``inf`` outside the volume)."""
    offs = _ball_offsets(volume, radius_mm)
    ijk = np.rint(volume.world_to_voxel(xyz)).astype(int)
    shape = np.array(volume.shape)
    out = np.full(len(ijk), np.inf)
    for a in range(0, len(ijk), chunk):
        idx = ijk[a:a + chunk, None, :] + offs[None]
        ok = np.all((idx >= 0) & (idx < shape), axis=-1)
        idx = np.where(ok[..., None], idx, 0)
        vals = np.where(ok, field[idx[..., 0], idx[..., 1], idx[..., 2]], np.inf)
        out[a:a + chunk] = vals.min(axis=1)
    return out


def screen3d(volume, probe, target, cand, weights=None) -> np.ndarray:
    """The lower bound max((1 − FIELD_SLACK_3D)·T, α·L) of W for every candidate (weighted mm; module doc)."""
    from .entries import point_length
    from .planners.cost_to_go import DEFAULT_WEIGHTS, cost_to_go

    w = DEFAULT_WEIGHTS if weights is None else weights
    T = cost_to_go(volume, target.position, w)
    P = np.column_stack([cand["x"], cand["y"], cand["z"]])
    D = np.column_stack([cand["dx"], cand["dy"], cand["dz"]])
    # the cheapest free voxel next to each distinct surface point (the entry margin is waived)
    uniq, inv = np.unique(P, axis=0, return_inverse=True)
    t = near_min(T, volume, uniq, probe.diameter + float(volume.spacing.max()))[np.ravel(inv)]
    d = target.position - P
    f = np.einsum("ij,ij->i", d, D)
    lat = np.linalg.norm(np.cross(d, D), axis=1)
    return np.maximum((1.0 - FIELD_SLACK_3D) * t, w[0] * point_length(f, lat, probe.rmin))


# ---------------------------------------------------------------------- the search
def _target3d(volume, target):
    from .geometry3d import as_target3d

    target = as_target3d(target)
    p = target.position
    if not bool(volume.inside(p)):
        lo, hi = volume.bounds
        raise InputError(f"target: expected a point inside the volume (box {np.round(lo, 1).tolist()} .. "
                         f"{np.round(hi, 1).tolist()} mm), got {p.tolist()}")
    if not bool(volume.clearance(p) > 0):
        what = "inside 'avoid'" if bool(volume.in_avoid(p)) else "inside the dilated margin of 'avoid'"
        raise InputError(f"target: expected a point in free space, got {p.tolist()} {what}")
    return target


def search_entries3d(volume, probe, target, *, region=None, max_angle=0.0, top=20, weights=None, method=None,
                     seed=0, ds=0.5, spacing=2.0, workers=None, out_dir=None, progress=False):
    """:func:`stingnlp.entries.search_entries` on a :class:`~stingnlp.volume.Volume`
    (module doc; the same parameters, ``target`` a Target3D or (x, y, z), ``region`` a
    voxel mask or a world box ``(x0, y0, z0, x1, y1, z1)``)."""
    from .entries_plan import check_top, plan_ranked
    from .planners.cost_to_go import DEFAULT_WEIGHTS

    w = tuple(DEFAULT_WEIGHTS if weights is None else weights)
    check_top(top)
    volume.check_probe(probe)
    target = _target3d(volume, target)
    t0 = time.perf_counter()
    cand = candidates3d(volume, region=region, max_angle=max_angle)
    t1 = time.perf_counter()
    bound = screen3d(volume, probe, target, cand, w)
    t2 = time.perf_counter()

    def entry(k):
        return [float(cand[a][k]) for a in ("x", "y", "z", "dx", "dy", "dz")]

    def query(k):
        q = {"map": volume, "start": entry(k), "target": target.to_list(), "rmin": probe.rmin,
             "probe_diameter": probe.diameter, "kappa_rate_max": probe.kappa_rate_max, "seed": seed, "ds": ds}
        if target.direction is not None:
            q["target_direction"] = [float(v) for v in target.direction]
        if target.cone is not None:
            q["target_cone"] = float(target.cone)
        return q

    return plan_ranked(volume, probe, target, target.to_list(), cand, bound, entry=entry, query=query, top=top,
                       spacing=spacing, weights=w, method=method, out_dir=out_dir,
                       workers=workers, progress=progress, timings={"candidates": t1 - t0, "screen": t2 - t1},
                       rounds=ROUNDS)


__all__ = ["search_entries3d", "surface3d", "candidates3d", "screen3d", "turn_line_guess", "near_min"]
