"""Pictures of 3-D plans: orthogonal slices, curvature profiles and a 3-D view.

Like :mod:`stingnlp.plot`, every function draws on ``ax`` (a new figure's axes when
``ax=None``) and returns it; :func:`figure3d` puts everything in one figure and
:func:`save_figure3d` writes it headless (Agg canvas, no pyplot).

Slices are planes of the world frame (RAS+ mm), whatever the volume's affine: sagittal
(x fixed; y to the right = anterior, z up), coronal (y fixed; x to the right = patient
right, z up) and axial (z fixed; x to the right, y up = anterior).  The levels are
sampled at the nearest voxel on a grid of the smallest voxel spacing, so world
coordinates plot directly on every slice (``ax.plot(y, z)`` on the sagittal one).
"""

from __future__ import annotations

import numpy as np

from .plot import LEVEL_GREYS, MARGIN_RGBA, PATH_STYLE, _axes, _bound_lines

#: Axis names and the two in-plane world axes (horizontal, vertical) of each slice.
PLANES = {0: ("sagittal", 1, 2), 1: ("coronal", 0, 2), 2: ("axial", 0, 1)}
AXIS_NAMES = ("x (R) [mm]", "y (A) [mm]", "z (S) [mm]")
#: Avoid-surface points within this distance (mm) of the path are shown in the 3-D view.
NEAR_MM = 10.0
#: At most this many surface points in the 3-D view (subsampled evenly), to stay fast.
MAX_SURFACE_POINTS = 6000
START_STYLE = {"color": "tab:green", "marker": "o", "ms": 6, "ls": "none"}
TARGET_STYLE = {"color": "tab:red", "marker": "*", "ms": 10, "ls": "none"}


def _path_of(item):
    """A Path3D from a Path3D or a PlanResult (or None)."""
    return getattr(item, "path", item)


def _plane_grid(volume, axis: int, value: float, step=None):
    """World sample points of the slice ``x[axis] = value`` over the volume's box."""
    lo, hi = volume.bounds
    h = float(step or np.min(volume.spacing))
    _, a, b = PLANES[axis]
    u = np.arange(lo[a] + 0.5 * h, hi[a], h)
    v = np.arange(lo[b] + 0.5 * h, hi[b], h)
    U, V = np.meshgrid(u, v)                     # rows: v (vertical), columns: u
    xyz = np.empty(U.shape + (3,))
    xyz[..., axis] = value
    xyz[..., a] = U
    xyz[..., b] = V
    extent = (u[0] - 0.5 * h, u[-1] + 0.5 * h, v[0] - 0.5 * h, v[-1] + 0.5 * h)
    return xyz, extent


def slice_plane(volume, axis: int, value: float, ax=None, *, margin: bool = True, labels: bool = True):
    """The risk levels on the world plane ``x[axis] = value`` (mm), in grey.

    Parameters
    ----------
    volume : Volume
    axis : {0, 1, 2}
        0 sagittal (x fixed), 1 coronal (y fixed), 2 axial (z fixed).
    value : float
        World coordinate of the plane (mm).
    margin : bool
        Overlay the configuration-space obstacle's margin (dilated minus raw ``avoid``).
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    ax = _axes(ax)
    name, a, b = PLANES[axis]
    xyz, extent = _plane_grid(volume, axis, value)
    lv = volume.level_at(xyz)
    cmap = ListedColormap([(g, g, g) for g in LEVEL_GREYS])
    norm = BoundaryNorm(np.arange(-0.5, 6.0, 1.0), cmap.N)
    ax.imshow(lv, cmap=cmap, norm=norm, origin="lower", extent=extent, interpolation="nearest")
    if margin:
        over = np.zeros(lv.shape + (4,))
        over[(volume.clearance(xyz) <= 0) & (lv != 5)] = MARGIN_RGBA
        ax.imshow(over, origin="lower", extent=extent, interpolation="nearest")
    ax.set_aspect("equal")
    if labels:
        ax.set_xlabel(AXIS_NAMES[a])
        ax.set_ylabel(AXIS_NAMES[b])
        ax.set_title(f"{name}, {'xyz'[axis]} = {value:.1f} mm")
    return ax


def projection(item, axis: int, ax=None, *, query: bool = True, **style):
    """The path projected along world ``axis`` onto a slice drawn by :func:`slice_plane`."""
    ax = _axes(ax)
    p = _path_of(item)
    _, a, b = PLANES[axis]
    ax.plot(p.points[:, a], p.points[:, b], **dict(PATH_STYLE, **style))
    if query:
        ax.plot(p.points[0, a], p.points[0, b], **START_STYLE)
        ax.plot(p.points[-1, a], p.points[-1, b], **TARGET_STYLE)
    return ax


def slice_point(item, volume=None, where: str = "min_clearance") -> np.ndarray:
    """The world point the three slices pass through.

    ``where``: ``"min_clearance"`` (the path's sample closest to ``avoid`` after the entry,
    needs ``volume``), ``"target"`` (the last sample) or ``"middle"`` (half the length).
    """
    p = _path_of(item)
    if where == "target" or (where == "min_clearance" and volume is None):
        return p.points[-1].copy()
    if where == "middle":
        return p.points[int(np.searchsorted(p.s, 0.5 * p.s[-1]))].copy()
    dia = p.probe.diameter if p.probe is not None else volume.probe_diameter
    held = np.nonzero(p.s >= dia)[0]
    held = held if len(held) else np.arange(len(p.s))
    k = held[int(np.argmin(volume.clearance(p.points[held])))]
    return p.points[k].copy()


def slices(item, volume, axes=None, *, point=None, where: str = "min_clearance", margin: bool = True):
    """Three orthogonal slices through ``point`` with the path projected on each.

    Parameters
    ----------
    item : Path3D or PlanResult
    volume : Volume
    axes : sequence of three Axes, optional
        Sagittal, coronal, axial (new figure when None).
    point : array_like (3,), optional
        World point of the three planes; default :func:`slice_point` (``where``).

    Returns
    -------
    list of Axes
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 3, figsize=(14, 4.8), layout="constrained")
    c = slice_point(item, volume, where) if point is None else np.asarray(point, float)
    for axis, ax in zip((0, 1, 2), axes):
        slice_plane(volume, axis, float(c[axis]), ax, margin=margin)
        projection(item, axis, ax)
        _, a, b = PLANES[axis]
        ax.plot(c[a], c[b], "+", color="tab:orange", ms=10, mew=1.5)
    return list(axes)


def _profile(ax, s, values, bound, bound_label: str, ylabel: str, bounds: bool, style: dict):
    """A non-negative profile along ``s`` with its upper ``bound`` line (``bounds``)."""
    ax = _axes(ax)
    ax.plot(s, values, **dict(PATH_STYLE, **style))
    if bounds:
        ax.axhline(bound, color="tab:red", ls="--", lw=1, label=bound_label)
        ax.legend(loc="best", fontsize="small")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("s [mm]")
    ax.set_ylabel(ylabel)
    return ax


def curvature3d(item, probe, ax=None, *, bounds: bool = True, **style):
    """|k|(s) (1/mm) with the κmax = 1/rmin line."""
    p = _path_of(item)
    return _profile(ax, p.s, p.kappa, probe.kappa_max, r"$\kappa_{max} = 1/r_{min}$",
                    r"$|\mathbf{k}|$ [1/mm]", bounds, style)


def curvature_rate3d(item, probe, ax=None, *, bounds: bool = True, **style):
    """The normal-plane curvature rate |(I − T Tᵀ) dk/ds| (1/mm²) with its bound line."""
    p = _path_of(item)
    return _profile(ax, 0.5 * (p.s[1:] + p.s[:-1]), p.kappa_rate, probe.kappa_rate_max, r"$\kappa'_{max}$",
                    r"$\kappa'$ [1/mm$^2$]", bounds, style)


def avoid_surface_near(volume, points, radius: float = NEAR_MM, max_points: int = MAX_SURFACE_POINTS):
    """World points of ``avoid`` voxels bordering free voxels within ``radius`` mm of ``points``.

    Only the voxel box around the points (± radius) is examined; the result is
    subsampled evenly to at most ``max_points``.

    Returns
    -------
    xyz : ndarray (M, 3)
    dist : ndarray (M,)
        Distance (mm) of each to the nearest of ``points``.
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree

    pts = np.asarray(points, float)
    v = volume.world_to_voxel(pts)
    r_vox = radius / np.min(volume.spacing) + 1
    lo = np.maximum(np.floor(v.min(axis=0) - r_vox).astype(int), 0)
    hi = np.minimum(np.ceil(v.max(axis=0) + r_vox).astype(int) + 1, np.asarray(volume.shape))
    if np.any(hi <= lo):
        return np.zeros((0, 3)), np.zeros(0)
    sub = np.asarray(volume.avoid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]])
    border = sub & ~ndimage.binary_erosion(sub, border_value=1)
    ijk = np.argwhere(border) + lo
    xyz = volume.voxel_to_world(ijk)
    if len(xyz) == 0:
        return xyz, np.zeros(0)
    dist, _ = cKDTree(pts).query(xyz, distance_upper_bound=radius)
    keep = np.isfinite(dist)
    xyz, dist = xyz[keep], dist[keep]
    if len(xyz) > max_points:
        sel = np.linspace(0, len(xyz) - 1, max_points).astype(int)
        xyz, dist = xyz[sel], dist[sel]
    return xyz, dist


def view3d(item, volume, ax=None, *, radius: float = NEAR_MM, max_points: int = MAX_SURFACE_POINTS,
           elev: float = 20.0, azim: float = -60.0, **style):
    """The path in 3-D with the ``avoid`` surface near it (a scatter coloured by distance).

    ``ax`` must be a 3-D axes (``projection="3d"``); a new one is made when None.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        ax = plt.figure().add_subplot(projection="3d")
    p = _path_of(item)
    xyz, dist = avoid_surface_near(volume, p.points, radius, max_points)
    if len(xyz):
        sc = ax.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2], c=dist, cmap="autumn", vmin=0, vmax=radius,
                        s=4, alpha=0.5, depthshade=False, linewidths=0)
        ax.figure.colorbar(sc, ax=ax, shrink=0.6, pad=0.1, label="'avoid' within [mm]")
    P = p.points
    ax.plot(P[:, 0], P[:, 1], P[:, 2], **dict(PATH_STYLE, lw=2.5, **style))
    ax.plot([P[0, 0]], [P[0, 1]], [P[0, 2]], **START_STYLE)
    ax.plot([P[-1, 0]], [P[-1, 1]], [P[-1, 2]], **TARGET_STYLE)
    allp = np.vstack([P, xyz]) if len(xyz) else P
    c, half = 0.5 * (allp.min(axis=0) + allp.max(axis=0)), 0.5 * np.max(np.ptp(allp, axis=0)) + 1.0
    for setlim, ci in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), c):
        setlim(ci - half, ci + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (R)")
    ax.set_ylabel("y (A)")
    ax.set_zlabel("z (S)")
    ax.view_init(elev=elev, azim=azim)
    ax.set_title(f"path and 'avoid' within {radius:g} mm")
    return ax


def _fill(fig, result, volume, probe, point=None, where="min_clearance"):
    gs = fig.add_gridspec(2, 3)
    ax_s = [fig.add_subplot(gs[0, k]) for k in range(3)]
    ax_k = fig.add_subplot(gs[1, 0])
    ax_r = fig.add_subplot(gs[1, 1])
    ax_3 = fig.add_subplot(gs[1, 2], projection="3d")
    p = _path_of(result)
    if p is None:
        c = 0.5 * np.add(*volume.bounds) if point is None else np.asarray(point, float)
        for axis, ax in zip((0, 1, 2), ax_s):
            slice_plane(volume, axis, float(c[axis]), ax)
        return fig
    slices(p, volume, ax_s, point=point, where=where)
    curvature3d(p, probe, ax_k)
    curvature_rate3d(p, probe, ax_r)
    ax_k.set_title("curvature")
    ax_r.set_title("curvature rate (normal plane)")
    view3d(p, volume, ax_3)
    method = getattr(result, "method", None) or p.method
    fig.suptitle(f"{method or 'path'}: length {p.length:.1f} mm" + (f" — {volume.name}" if volume.name else ""))
    return fig


def figure3d(result, volume, probe, fig=None, *, point=None, where: str = "min_clearance"):
    """One figure of a 3-D plan: sagittal, coronal and axial slices through the path's
    closest approach to ``avoid`` (or ``point``/``where``) with the path projected on
    each (top), κ(s), κ'(s) with their bounds and a 3-D view with the ``avoid`` surface
    near the path (bottom).  ``result`` is a PlanResult or a Path3D.  Returns the figure."""
    if fig is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(15, 9.5), layout="constrained")
    return _fill(fig, result, volume, probe, point, where)


def save_figure3d(result, volume, probe, file, *, point=None, where: str = "min_clearance", dpi: int = 100) -> None:
    """Write :func:`figure3d` to ``file`` (format by extension) without pyplot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 9.5), layout="constrained")
    FigureCanvasAgg(fig)
    _fill(fig, result, volume, probe, point, where)
    fig.savefig(file, dpi=dpi)


def entries3d(search, volume, file=None, *, top: int = 5, dpi: int = 100):
    """A 3-D entry search (:func:`stingnlp.entries.search_entries` on a volume): three
    orthogonal slices through the target, on each the kept candidates' surface points
    projected and coloured by their screening bound (weighted mm), the best ``top``
    paths (rank 1 thickest) and the target.  Saves to ``file`` if given; returns the
    figure."""
    import matplotlib.pyplot as plt

    from .path3d import Path3D

    fig, axes = plt.subplots(1, 3, figsize=(16, 5.6))
    c = search.candidates
    sel = np.nonzero(c["kept"])[0]
    sel = sel[np.argsort(-c["bound"][sel])]              # the best drawn last
    pts = np.column_stack([c["x"][sel], c["y"][sel], c["z"][sel]])
    target = np.asarray(search.target, float)
    paths = [(r, Path3D.from_json(r["record"]["path"])) for r in search.ranked[:top] if r["record"].get("path")]
    sc = None
    for axis, ax in zip((0, 1, 2), axes):
        name, a, b = PLANES[axis]
        slice_plane(volume, axis, float(target[axis]), ax, margin=False)
        sc = ax.scatter(pts[:, a], pts[:, b], s=3, c=c["bound"][sel], cmap="viridis_r", label="candidate (kept)")
        for r, p in reversed(paths):
            projection(p, axis, ax, query=False, lw=3.0 if r["rank"] == 1 else 1.3,
                       color="tab:red" if r["rank"] == 1 else "tab:orange",
                       label=f"rank {r['rank']}: W = {r['objective']:.2f}" if r["rank"] <= 3 else None)
        ax.plot(target[a], target[b], **TARGET_STYLE, label="target")
        ax.set_title(f"{name} slice through the target")
    if sc is not None:
        fig.colorbar(sc, ax=list(axes), fraction=0.02, pad=0.01, label="screening bound of W [weighted mm]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8)
    fig.subplots_adjust(bottom=0.2)
    fig.suptitle(f"entry search: {len(c['x'])} candidates ({len(sel)} kept), best {len(search.ranked)} planned")
    if file is not None:
        fig.savefig(file, dpi=dpi)
        plt.close(fig)
    return fig
