"""Pictures of maps, trees and paths (the only module that imports matplotlib).

Every function draws on ``ax`` (a new figure's axes when ``ax=None``) and returns the
axes.  World coordinates in mm are on the map axes, y downwards as in the image
(``origin="upper"``), so ``ax.plot(x, y)`` of any path lands where it belongs.
pyplot is imported only when a function has to make a new figure; :func:`save_figure`
uses matplotlib's object-oriented API with the Agg canvas and works headless.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# the profiles along s (κ, κ', risk) live in plot_profiles; importable from here too
from .plot_profiles import (  # noqa: F401
    BOUND_HEADROOM, PATH_STYLE, _axes, _bound_lines, _kappa_label, _rate_label, curvature, curvature_rate, risk_along,
)

#: Grey of each risk level 0..5 on the map (0 white … 4 mid grey, 5 'avoid' black).
LEVEL_GREYS = (1.0, 0.88, 0.76, 0.64, 0.52, 0.0)
#: RGBA of the dilated margin of 'avoid' (configuration-space obstacle minus 'avoid').
MARGIN_RGBA = (0.85, 0.15, 0.1, 0.55)

#: Box behind the orientation labels (readable on black 'avoid' and on white tissue).
ORIENTATION_BOX = {"boxstyle": "round,pad=0.2", "fc": "0.15", "ec": "none", "alpha": 0.75}
#: Where each side's label goes (axes fraction) and its rotation (degrees).
_SIDES = {"up": ((0.5, 0.985), "center", "top", 0), "down": ((0.5, 0.015), "center", "bottom", 0),
          "left": ((0.015, 0.5), "left", "center", 90), "right": ((0.985, 0.5), "right", "center", 270)}
TREE_STYLE = {"color": "tab:green", "lw": 0.5, "alpha": 0.6}
#: Size (inches) of :func:`figure`'s three panels, with room for the legend under the map.
FIGSIZE = (12.0, 6.5)
CONTROL_STYLE = {"color": "tab:orange", "marker": "o", "ms": 3.0, "lw": 0.8, "ls": "--"}


# ---------------------------------------------------------------------- map
def plot_cspace(cs, ax=None, *, margin: bool = True, colorbar: bool = False):
    """The risk map in grey with the dilated obstacle margin overlaid.

    Parameters
    ----------
    cs : ConfigurationSpace
    margin : bool
        Overlay the configuration-space obstacle's margin (dilated minus raw 'avoid').
    colorbar : bool
        Add a colour bar labelled with the level names.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from .cspace import LEVEL_NAMES

    ax = _axes(ax)
    xmin, xmax, ymin, ymax = cs.extent
    extent = (xmin, xmax, ymax, ymin)          # origin="upper": row 0 (y = 0) at the top
    cmap = ListedColormap([(g, g, g) for g in LEVEL_GREYS])
    norm = BoundaryNorm(np.arange(-0.5, 6.0, 1.0), cmap.N)
    im = ax.imshow(np.asarray(cs.levels), cmap=cmap, norm=norm, origin="upper", extent=extent,
                   interpolation="nearest")
    if margin:
        over = np.zeros(cs.shape + (4,))
        over[np.asarray(cs.obstacle) & ~np.asarray(cs.avoid)] = MARGIN_RGBA
        ax.imshow(over, origin="upper", extent=extent, interpolation="nearest")
    if colorbar:
        cb = ax.figure.colorbar(im, ax=ax, ticks=range(6), fraction=0.046, pad=0.02)
        cb.ax.set_yticklabels(LEVEL_NAMES)
        cb.set_label("risk level")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymax, ymin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    return ax


def orientation(cs, ax=None):
    """Label the map's sides with the patient directions of its sidecar's
    ``orientation`` (``up``/``down``/``left``/``right``, e.g. "superior", "patient
    left"), and the plane in the lower left corner; nothing without a sidecar."""
    ax = _axes(ax)
    meta = getattr(cs, "meta", None) or {}
    orient = meta.get("orientation")
    if not isinstance(orient, dict):
        return ax
    for side, (xy, ha, va, rot) in _SIDES.items():
        name = orient.get(side)
        if isinstance(name, str) and name:
            ax.text(*xy, name, transform=ax.transAxes, ha=ha, va=va, rotation=rot, color="white",
                    fontsize="small", bbox=ORIENTATION_BOX, zorder=5)
    return ax


# ---------------------------------------------------------------------- curves on the map
def plot_path(p, ax=None, **style):
    """The path's centre line; ``style`` goes to ``ax.plot`` (default blue, 2 pt)."""
    ax = _axes(ax)
    kw = dict(PATH_STYLE, label=p.method or "path")
    kw.update(style)
    ax.plot(p.x, p.y, **kw)
    return ax


def _as_xy(a):
    a = np.asarray(a, float)
    if a.ndim == 1 and a.size >= 2:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] < 2:
        return None
    return a[:, :2]


def _node_xy(n):
    """(x, y) of a tree node given as a Pose-like object, a mapping or a sequence."""
    if isinstance(n, dict):
        if "x" in n and "y" in n:
            return float(n["x"]), float(n["y"])
        for k in ("pose", "xy", "point", "state"):
            if k in n:
                return _node_xy(n[k])
    if hasattr(n, "x") and hasattr(n, "y"):
        return float(n.x), float(n.y)
    if hasattr(n, "pose"):
        return _node_xy(n.pose)
    a = np.asarray(n, float).ravel()
    return float(a[0]), float(a[1])


def _tree_segments(tree) -> list:
    """Normalise a planner's tree to a list of (M, 2) polylines.

    Accepts, defensively: a mapping (or object) with ``edges`` / ``segments`` (polylines
    or point pairs) or with ``nodes`` / ``poses`` plus ``parents`` / ``parent`` indices
    (negative or ``None`` for the root); an array of shape (E, 2, ≥2) of edges; or a
    sequence of polylines.  Anything else gives no segments.
    """
    if tree is None:
        return []
    get = (lambda k: tree.get(k)) if isinstance(tree, dict) else (lambda k: getattr(tree, k, None))
    for k in ("edges", "segments", "curves", "polylines"):
        e = get(k)
        if e is not None:
            return _tree_segments(list(e) if not isinstance(e, np.ndarray) else e)
    nodes = next((get(k) for k in ("nodes", "poses", "vertices", "states", "points") if get(k) is not None), None)
    parents = next((get(k) for k in ("parents", "parent") if get(k) is not None), None)
    if nodes is not None and parents is not None:
        node_xy = [_node_xy(n) for n in nodes]
        pairs = []
        for i, par in enumerate(parents):
            if par is None or int(par) < 0 or int(par) == i or int(par) >= len(node_xy):
                continue
            pairs.append(np.array([node_xy[int(par)], node_xy[i]]))
        return pairs
    if isinstance(tree, dict):
        return []
    if isinstance(tree, np.ndarray) and tree.ndim == 3 and tree.shape[-1] >= 2:
        return [t[:, :2] for t in tree]
    segs: list[Any] = []
    try:
        items = list(tree)
    except TypeError:
        return []
    for item in items:
        try:
            xy = _as_xy(item)
        except (TypeError, ValueError):
            xy = None
            try:                     # (parent_node, child_node) pairs of objects
                xy = np.array([_node_xy(n) for n in item])
            except (TypeError, ValueError, IndexError):
                xy = None
        if xy is not None and len(xy) >= 2:
            segs.append(xy)
    return segs


def tree(info_tree, ax=None, **style):
    """The edges of a planner's search tree (``result.info["tree"]``), thin green."""
    from matplotlib.collections import LineCollection

    ax = _axes(ax)
    segs = _tree_segments(info_tree)
    if segs:
        kw = dict(TREE_STYLE)
        kw.update(style)
        ax.add_collection(LineCollection(segs, **{k: v for k, v in kw.items() if k != "lw"},
                                         linewidths=kw.get("lw", 0.5), label="tree"))
    return ax


def control_points(pts, ax=None, **style):
    """Control polygons: an (K, 2) array, or a sequence of them (one per curve)."""
    ax = _axes(ax)
    if pts is None:
        return ax
    kw = dict(CONTROL_STYLE)
    kw.update(style)
    arr = None
    try:
        arr = _as_xy(pts)
    except (TypeError, ValueError):
        arr = None
    polys = [arr] if arr is not None else [p for p in (_as_xy(q) for q in pts) if p is not None]
    for i, poly in enumerate(polys):
        ax.plot(poly[:, 0], poly[:, 1], **dict(kw, label="control points" if i == 0 else None))
    return ax


def _pose_arrow(ax, pose, length, **kw):
    ax.annotate("", xy=(pose.x + length * math.cos(pose.theta), pose.y + length * math.sin(pose.theta)),
                xytext=(pose.x, pose.y), arrowprops=dict(arrowstyle="->", lw=1.5, **kw))


def query(start, target, ax=None, *, arrow: float = 8.0):
    """Start pose (dot and heading arrow) and target (cross; arrow if a heading is set)."""
    from .geometry import as_pose, as_target

    ax = _axes(ax)
    if start is not None:
        start = as_pose(start)
        ax.plot([start.x], [start.y], "o", color="tab:red", ms=5, label="start")
        _pose_arrow(ax, start, arrow, color="tab:red")
    if target is not None:
        target = as_target(target)
        ax.plot([target.x], [target.y], "x", color="tab:purple", ms=8, mew=2, label="target")
        if target.heading is not None:
            from .geometry import Pose

            _pose_arrow(ax, Pose(target.x, target.y, target.heading), arrow, color="tab:purple")
    return ax


def plot_plan(result, cs, ax=None, *, initial=None, legend: bool | str = True, colorbar: bool = False,
         orient: bool = True):
    """Map + tree + control points + path + start pose arrow + target of a PlanResult.

    ``initial`` (a PlanResult or Path, e.g. the warm start of an NLP) is drawn dashed
    with its tree and control points; by default ``result.info["initial"]`` if present.
    ``legend``: ``True`` inside the axes (``loc="best"``), ``"outside"`` below the map
    (it never covers the brain), ``False`` none.  ``colorbar`` adds the level names,
    ``orient`` the sidecar's patient directions (:func:`orientation`).
    """
    ax = plot_cspace(cs, ax, colorbar=colorbar)
    if orient:
        orientation(cs, ax)
    info = result.info or {}
    if initial is None:
        initial = info.get("initial")
    init_info = getattr(initial, "info", None) or {}
    init_path = getattr(initial, "path", initial)
    for src in (init_info, info):
        if src.get("tree") is not None:
            tree(src["tree"], ax)
        if src.get("control_points") is not None:
            control_points(src["control_points"], ax)
    if init_path is not None and hasattr(init_path, "x"):
        plot_path(init_path, ax, color="0.35", lw=1.2, ls="--",
             label=f"initial ({getattr(initial, 'method', '') or init_path.method or 'warm start'})")
    if result.path is not None:
        plot_path(result.path, ax)
    query(result.start, result.target, ax)
    title = f"{result.method}: {result.status.value}"
    if result.path is not None:
        title += f", L = {result.path.length:.1f} mm"
    ax.set_title(title)
    if legend == "outside":
        from matplotlib.patches import Patch

        handles, labels = ax.get_legend_handles_labels()
        handles.append(Patch(fc=MARGIN_RGBA, label="margin (probe radius)"))
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=4,
                  fontsize="small", frameon=False)
    elif legend:
        ax.legend(loc="best", fontsize="small")
    return ax


# ---------------------------------------------------------------------- several paths
def _colours(n, cmap="viridis"):
    import matplotlib

    cm = matplotlib.colormaps[cmap]
    return [cm(v) for v in (np.linspace(0.0, 0.9, n) if n > 1 else [0.0])]


def _path_of(item):
    """A Path from a Path or a PlanResult (``None`` if the result has none)."""
    return getattr(item, "path", item) if not hasattr(item, "x") else item


def _styled(items, labels, cmap, lw, style):
    """(path, plot keywords) for each item that has a path, coloured along ``cmap``."""
    items = list(items)
    labels = list(labels) if labels is not None else [None] * len(items)
    for item, lab, col in zip(items, labels, _colours(len(items), cmap)):
        p = _path_of(item)
        if p is not None:
            kw = dict(color=col, lw=lw, label=lab if lab is not None else (p.method or "path"))
            kw.update(style)
            yield p, kw


def paths(items, ax=None, *, labels=None, cmap: str = "viridis", **style):
    """Several paths (Paths or PlanResults; those without a path are skipped) on one
    axes, colour-coded along ``cmap`` in order, labelled by ``labels`` (default each
    path's method).  Draws on the map if ``ax`` already shows one."""
    ax = _axes(ax)
    for p, kw in _styled(items, labels, cmap, 1.5, style):
        ax.plot(p.x, p.y, **kw)
    return ax


def profiles(items, probe=None, ax=None, *, quantity: str = "kappa", cs=None, labels=None, cmap: str = "viridis",
             **style):
    """κ(s) (``quantity="kappa"``), κ'(s) (``"kappa_rate"``) or the risk under the path
    (``"risk"``, needs ``cs``) of several paths on one axes, coloured as :func:`paths`;
    the probe's bounds are drawn once (for κ and κ', if ``probe`` is given)."""
    if quantity not in ("kappa", "kappa_rate", "risk"):
        raise ValueError(f"quantity: expected 'kappa', 'kappa_rate' or 'risk', got {quantity!r}")
    if quantity == "risk" and cs is None:
        raise ValueError("cs: expected a ConfigurationSpace for quantity='risk', got None")
    ax = _axes(ax)
    drawn = False
    for p, kw in _styled(items, labels, cmap, 1.2, style):
        if quantity == "kappa":
            curvature(p, probe, ax, bounds=False, **kw)
        elif quantity == "kappa_rate":
            curvature_rate(p, probe, ax, bounds=False, **kw)
        else:
            risk_along(p, cs, ax, **kw)
        drawn = True
    if probe is not None and quantity != "risk":
        bound = probe.kappa_max if quantity == "kappa" else probe.kappa_rate_max
        _bound_lines(ax, bound, _kappa_label(probe) if quantity == "kappa" else _rate_label(probe))
    if not drawn:
        ax.set_xlabel("s [mm]")
    return ax


def selection(sel, cs, ax=None, *, title: str | None = None, legend: bool = True):
    """A :class:`stingnlp.select.Selection` on the map: every candidate thin grey, the
    best (lowest C_total of eq. 3.12) bold, titled with the weights (α, β, γ)."""
    ax = plot_cspace(cs, ax)
    best = sel.best
    for c in sel.candidates:
        if best is not None and c.index == best.index:
            continue
        ax.plot(c.path.x, c.path.y, color="0.45", lw=0.9, ls="--",
                label="other candidates" if not any(ln.get_label() == "other candidates" for ln in ax.lines) else None)
    if best is not None:
        ax.plot(best.path.x, best.path.y, color="tab:green", lw=2.2,
                label=f"selected (#{best.index}, C_total {best.total:.3f})")
        p = best.path
        from .geometry import Pose, Target

        query(Pose(p.x[0], p.y[0], p.theta[0]), Target(p.x[-1], p.y[-1]), ax)
    a, b, g = sel.weights
    ax.set_title(title if title is not None else f"(α, β, γ) = ({a:g}, {b:g}, {g:g})")
    if legend:
        ax.legend(loc="best", fontsize="small")
    return ax


def comparison(items, cs, probe, fig=None, *, labels=None, cmap: str = "viridis", title: str | None = None):
    """A 3-panel figure like :func:`figure` for several paths at once: map with all
    paths (left), their κ(s) (top right) and κ'(s) (bottom right).  Returns the figure."""
    if fig is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(11, 5.5), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=(1.2, 1.0))
    ax_map = fig.add_subplot(gs[:, 0])
    ax_k = fig.add_subplot(gs[0, 1])
    ax_r = fig.add_subplot(gs[1, 1], sharex=ax_k)
    plot_cspace(cs, ax_map)
    items = list(items)
    paths(items, ax_map, labels=labels, cmap=cmap)
    first = next((r for r in items if getattr(r, "start", None) is not None), None)
    if first is not None:
        query(first.start, first.target, ax_map)
    ax_map.legend(loc="best", fontsize="small")
    if title:
        ax_map.set_title(title)
    profiles(items, probe, ax_k, quantity="kappa", labels=labels, cmap=cmap)
    profiles(items, probe, ax_r, quantity="kappa_rate", labels=labels, cmap=cmap)
    ax_k.set_title("curvature")
    ax_r.set_title("curvature rate")
    return fig


# ---------------------------------------------------------------------- whole figures
def _fill(fig, result, cs, probe, initial=None):
    gs = fig.add_gridspec(2, 2, width_ratios=(1.2, 1.0))
    ax_map = fig.add_subplot(gs[:, 0])
    ax_k = fig.add_subplot(gs[0, 1])
    ax_r = fig.add_subplot(gs[1, 1], sharex=ax_k)
    plot_plan(result, cs, ax_map, initial=initial, legend="outside", colorbar=True)
    if result.path is not None:
        curvature(result.path, probe, ax_k)
        curvature_rate(result.path, probe, ax_r)
    ax_k.set_title("curvature")
    ax_r.set_title("curvature rate")
    return fig


def figure(result, cs, probe, fig=None, *, initial=None):
    """A 3-panel figure like the thesis' Figures 4.4/4.7: configuration space with tree
    and path (left), κ(s) (top right) and κ'(s) (bottom right).  Returns the figure."""
    if fig is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=FIGSIZE, layout="constrained")
    return _fill(fig, result, cs, probe, initial)


def supported_formats() -> list[str]:
    """File extensions :func:`save_figure` can write (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def save_figure(result, cs, probe, file, *, initial=None, dpi: int = 120) -> None:
    """Write :func:`figure` to ``file`` (format by extension) without pyplot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, layout="constrained")
    FigureCanvasAgg(fig)
    _fill(fig, result, cs, probe, initial)
    fig.savefig(file, dpi=dpi)


def entries(search, cs, file=None, *, top: int = 5, dpi: int = 120):
    """An entry search (:func:`stingnlp.entries.search_entries`): the map, every screened
    candidate's surface point coloured by its bound (weighted mm; grey: not reachable),
    the best ``top`` paths (rank 1 thickest) and the target.  Saves to ``file`` if given;
    returns the figure."""
    import matplotlib.pyplot as plt

    from .path import Path

    fig, ax = plt.subplots(figsize=(7, 6.5))
    plot_cspace(cs, ax, margin=False)
    c = search.candidates
    order = np.argsort(-np.where(np.isfinite(c["bound"]), c["bound"], np.inf))   # best drawn last
    fin = np.isfinite(c["bound"][order])
    ax.scatter(c["x"][order][~fin], c["y"][order][~fin], s=4, c="0.6", label="not reachable")
    sc = ax.scatter(c["x"][order][fin], c["y"][order][fin], s=6, c=c["bound"][order][fin], cmap="viridis_r",
                    label="candidate (screened)")
    fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.02, label="screening bound of W [weighted mm]")
    for r in reversed(search.ranked[:top]):
        doc = r["record"].get("path")
        if not doc:
            continue
        pts = np.asarray(doc["points"])
        ax.plot(pts[:, 0], pts[:, 1], lw=3.0 if r["rank"] == 1 else 1.4,
                color="tab:red" if r["rank"] == 1 else "tab:orange",
                label=f"rank {r['rank']}: W = {r['objective']:.2f}" if r["rank"] <= 3 else None)
    ax.plot([search.target[0]], [search.target[1]], "x", color="tab:purple", ms=9, mew=2, label="target")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8)
    ax.set_title(f"entry search: {len(c['x'])} candidates, best {len(search.ranked)} planned")
    fig.tight_layout()
    if file is not None:
        fig.savefig(file, dpi=dpi)
        plt.close(fig)
    return fig
