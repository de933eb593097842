"""The plot functions draw something on the axes they return (Agg, no display)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import stingnlp as sn  # noqa: E402
from stingnlp import plot  # noqa: E402
from stingnlp.planners import registry  # noqa: E402
from stingnlp.planners._common import Stopwatch, finish, result  # noqa: E402

from conftest import skull_map  # noqa: E402

START = sn.Pose(6.0, 75.0, 0.0)
TARGET = sn.Target(110.0, 75.0)
PROBE = sn.Probe(rmin=35.0, diameter=2.0)


@pytest.fixture(scope="module")
def cs():
    return sn.ConfigurationSpace.from_array(skull_map(blob=(75.0, 40.0, 8.0)), 1.0, 2.0)


@pytest.fixture(scope="module")
def straight(cs):
    """A hand-made SOLVED result: the straight line from START to TARGET."""
    L = TARGET.x - START.x
    s = np.linspace(0.0, L, 200)
    samples = (s, START.x + s, np.full_like(s, START.y), np.zeros_like(s), np.zeros_like(s))
    path, report = finish(samples, cs, PROBE, START, TARGET, ds=0.5, method="straight")
    assert report.ok
    info = {"tree": {"poses": np.array([[6.0, 75.0, 0.0], [50.0, 75.0, 0.0], [40.0, 60.0, -0.5]]),
                     "parents": np.array([-1, 0, 0])},
            "control_points": [np.array([[6.0, 75.0], [30.0, 75.0], [60.0, 75.0]]),
                               np.array([[60.0, 75.0], [90.0, 75.0], [110.0, 75.0]])]}
    return result(sn.Status.SOLVED, path, report, "straight", START, TARGET, Stopwatch(), info)


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def test_cspace_puts_world_mm_on_the_axes(cs):
    ax = plot.plot_cspace(cs)
    assert len(ax.images) == 2                      # levels + dilated-margin overlay
    xmin, xmax, ymin, ymax = cs.extent
    assert ax.get_xlim() == pytest.approx((xmin, xmax))
    assert ax.get_ylim() == pytest.approx((ymax, ymin))  # y grows downwards
    assert ax.images[0].get_extent() == pytest.approx([xmin, xmax, ymax, ymin])


def test_cspace_on_given_axes_and_colorbar(cs):
    fig, ax = plt.subplots()
    assert plot.plot_cspace(cs, ax=ax, colorbar=True, margin=False) is ax
    assert len(ax.images) == 1 and len(fig.axes) == 2


def test_path_and_profiles(cs, straight):
    p = straight.path
    ax = plot.plot_path(p, color="k")
    assert len(ax.lines) == 1
    np.testing.assert_allclose(ax.lines[0].get_xdata(), p.x)
    for fn in (plot.curvature, plot.curvature_rate):
        ax = fn(p, PROBE)
        assert len(ax.lines) == 3                   # profile and the ± bound lines
    ax = plot.curvature(p, PROBE)
    assert ax.lines[1].get_ydata()[0] == pytest.approx(PROBE.kappa_max)
    ax = plot.curvature_rate(p, PROBE, geometric=True)
    assert ax.lines[1].get_ydata()[0] == pytest.approx(PROBE.kappa_rate_max)
    ax = plot.risk_along(p, cs)
    assert len(ax.lines) == 1


@pytest.mark.parametrize("tree, n", [
    ({"poses": np.array([[0, 0, 0], [1, 1, 0], [2, 0, 0]]), "parents": np.array([-1, 0, 1])}, 2),
    ({"nodes": [(0, 0), (1, 1)], "parent": [None, 0]}, 1),
    ({"edges": [np.array([[0, 0], [1, 1], [2, 1]]), np.array([[1, 1], [1, 2]])]}, 2),
    (np.zeros((3, 2, 2)), 3),
    ([[(0, 0), (1, 0)], [(1, 0), (1, 1)]], 2),
    ([(sn.Pose(0, 0, 0), sn.Pose(1, 1, 0))], 1),
    (None, 0),
    ({"unrelated": 1}, 0),
])
def test_tree_accepts_several_shapes(tree, n):
    assert len(plot._tree_segments(tree)) == n
    ax = plot.tree(tree)
    assert len(ax.collections) == (1 if n else 0)


def test_control_points(straight):
    ax = plot.control_points(straight.info["control_points"])
    assert len(ax.lines) == 2
    ax = plot.control_points(np.array([[0, 0], [1, 1], [2, 0]]))
    assert len(ax.lines) == 1


def test_plan_shows_everything(cs, straight):
    ax = plot.plot_plan(straight, cs)
    assert len(ax.images) == 2
    assert len(ax.collections) == 1                 # the tree
    labels = {ln.get_label() for ln in ax.lines}
    assert {"straight", "start", "target", "control points"} <= labels
    assert "solved" in ax.get_title()


def test_plan_with_a_real_rgrrt_tree(cs):
    res = registry.get("rgrrt")(cs, PROBE, START, sn.Target(100.0, 40.0), rng=0)
    assert res.ok
    ax = plot.plot_plan(res, cs)
    assert len(ax.collections) == 1 and len(ax.collections[0].get_segments()) >= 1


def test_plan_without_a_path(cs):
    res = sn.PlanResult(sn.Status.NO_PATH, None, None, "none", START, TARGET)
    ax = plot.plot_plan(res, cs)
    assert "no_path" in ax.get_title()


def test_figure_has_three_panels(cs, straight, tmp_path):
    fig = plot.figure(straight, cs, PROBE)
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 3 and len(fig.axes) == 4          # + the level colour bar
    assert all(ax.has_data() for ax in panels)
    out = tmp_path / "fig.png"
    plot.save_figure(straight, cs, PROBE, out)
    assert out.stat().st_size > 1000


def test_pose_arrow_direction():
    ax = plot.query(sn.Pose(10, 10, math.pi / 2), sn.Target(20, 20, heading=0.0))
    arrows = [t for t in ax.texts]
    assert len(arrows) == 2
    # the start arrow points along +y (down in the picture)
    assert arrows[0].xy == pytest.approx((10.0, 18.0))


def test_plan_draws_the_warm_start(cs, straight):
    res = sn.PlanResult(sn.Status.SOLVED, straight.path, straight.report, "nlp", START, TARGET)
    ax = plot.plot_plan(res, cs, initial=straight)
    labels = [ln.get_label() for ln in ax.lines]
    assert "initial (straight)" in labels and "straight" in labels
    assert len(ax.collections) == 1                 # the warm start's tree
    ax = plot.plot_plan(res, cs, initial=straight.path)  # a bare Path works too
    assert any(lbl.startswith("initial") for lbl in (ln.get_label() for ln in ax.lines))


# ---------------------------------------------------------------------- several paths
@pytest.fixture(scope="module")
def bent(cs):
    """A second hand-made SOLVED result: a circular arc of κ = 0.004 from START (not to TARGET)."""
    k = 0.004
    s = np.linspace(0.0, 60.0, 400)
    samples = (s, START.x + np.sin(k * s) / k, START.y + (1 - np.cos(k * s)) / k, k * s, np.full_like(s, k))
    end = sn.Target(float(samples[1][-1]), float(samples[2][-1]))
    path, report = finish(samples, cs, PROBE, START, end, ds=0.5, method="arc")
    assert report.ok, str(report)
    return result(sn.Status.SOLVED, path, report, "arc", START, end, Stopwatch(), {})


def test_paths_overlays_in_order_and_skips_missing(cs, straight, bent):
    none = sn.PlanResult(sn.Status.NO_PATH, None, None, "none", START, TARGET)
    ax = plot.paths([straight, none, bent.path], labels=["a", "b", "c"])
    assert [ln.get_label() for ln in ax.lines] == ["a", "c"]
    np.testing.assert_allclose(ax.lines[1].get_xdata(), bent.path.x)
    assert ax.lines[0].get_color() != ax.lines[1].get_color()


@pytest.mark.parametrize("quantity, n_bounds", [("kappa", 2), ("kappa_rate", 2), ("risk", 0)])
def test_profiles_draw_one_curve_per_path_and_the_bounds_once(cs, straight, bent, quantity, n_bounds):
    ax = plot.profiles([straight, bent], PROBE, quantity=quantity, cs=cs)
    assert len(ax.lines) == 2 + n_bounds
    if quantity == "kappa":
        np.testing.assert_allclose(ax.lines[1].get_ydata(), bent.path.kappa)
        assert ax.lines[2].get_ydata()[0] == pytest.approx(PROBE.kappa_max)


def test_profiles_reject_bad_requests(straight):
    with pytest.raises(ValueError, match="quantity"):
        plot.profiles([straight], PROBE, quantity="speed")
    with pytest.raises(ValueError, match="cs"):
        plot.profiles([straight], PROBE, quantity="risk")


def test_curvature_without_bounds(straight):
    assert len(plot.curvature(straight.path, PROBE, bounds=False).lines) == 1
    assert len(plot.curvature_rate(straight.path, PROBE, bounds=False).lines) == 1


def test_selection_draws_the_best_bold(cs, straight, bent):
    sel = sn.select_paths([straight, bent], (0.0, 0.0, 1.0))
    fig, ax = plt.subplots()
    assert plot.selection(sel, cs, ax=ax) is ax
    best = next(ln for ln in ax.lines if ln.get_label().startswith("selected"))
    np.testing.assert_allclose(best.get_xdata(), sel.best.path.x)
    assert f"#{sel.best.index}" in best.get_label()
    assert sum(ln.get_label() == "other candidates" for ln in ax.lines) == 1
    assert "(0, 0, 1)" in ax.get_title()


def test_comparison_has_three_panels(cs, straight, bent):
    fig = plot.comparison([straight, bent], cs, PROBE, labels=["straight", "arc"], title="two")
    assert len(fig.axes) == 3
    ax_map, ax_k, ax_r = fig.axes
    assert {"straight", "arc"} <= {ln.get_label() for ln in ax_map.lines}
    assert len(ax_k.lines) == 4 and len(ax_r.lines) == 4      # two curves + ± bound each
    assert ax_map.get_title() == "two"


# ---------------------------------------------------------------------- the default figure (issue 8, section 6)
def _texts(ax):
    return [t.get_text() for t in ax.texts]


def test_default_figure_names_levels_orientation_and_bounds(coronal, tmp_path):
    """The bundled map's figure: a colour bar with the six level names, the sidecar's
    patient directions on the map's sides, both κ and both κ' bound lines labelled with
    their values, and the legend outside the map (below it), not over the brain."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    cspace, probe, start, target = coronal
    res = registry.plan(cspace, probe, start, target, method="cubic")
    assert res.ok, res.message
    fig = plot.figure(res, cspace, probe)
    FigureCanvasAgg(fig).draw()
    bar = next(ax for ax in fig.axes if ax.get_label() == "<colorbar>")
    assert [t.get_text() for t in bar.get_yticklabels()] == list(sn.LEVEL_NAMES)
    ax_map = next(ax for ax in fig.axes if ax.images)
    orient = cspace.meta["orientation"]
    assert {orient[k] for k in ("up", "down", "left", "right")} <= set(_texts(ax_map))
    assert {"superior", "inferior", "patient left", "patient right"} <= set(_texts(ax_map))
    ax_k = next(ax for ax in fig.axes if ax.get_title() == "curvature")
    ax_r = next(ax for ax in fig.axes if ax.get_title() == "curvature rate")
    for ax, bound in ((ax_k, probe.kappa_max), (ax_r, probe.kappa_rate_max)):
        labels = [t for t in _texts(ax) if f"{bound:.4g}" in t]
        assert len(labels) == 2, _texts(ax)                  # one label per line: + and −
        lo, hi = ax.get_ylim()
        assert lo < -bound and hi > bound                    # room for the labels beyond the lines
    legend = ax_map.get_legend()
    assert legend is not None
    box, frame = legend.get_window_extent(), ax_map.get_window_extent()
    assert box.y1 <= frame.y0 + 1                            # entirely below the map's frame


def test_orientation_without_a_sidecar_draws_nothing(cs):
    ax = plot.orientation(cs)
    assert len(ax.texts) == 0


def test_plan_legend_inside_by_default(cs, straight):
    ax = plot.plot_plan(straight, cs)
    frame, box = ax.get_window_extent(), ax.get_legend().get_window_extent()
    assert box.y0 >= frame.y0 - 1
