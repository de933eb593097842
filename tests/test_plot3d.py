"""Pictures of 3-D plans (stingnlp.plot3d): slices land in world coordinates whatever the
affine, the path is projected onto them, the profiles show the bounds, the 3-D view's
surface points are the 'avoid' boundary near the path."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure

from stingnlp import plot3d
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.probe import Probe
from stingnlp.volume import Volume

#: Affine flipping x (an LAS-stored volume) with 1 x 2 x 1.5 mm voxels, origin at (40, -10, 5).
AFFINE = np.array([[-1.0, 0, 0, 40.0], [0, 2.0, 0, -10.0], [0, 0, 1.5, 5.0], [0, 0, 0, 1]])
#: World box of an 'avoid' block inside it (mm).
BLOCK = ((10.0, 20.0), (20.0, 30.0), (20.0, 30.0))


def volume(affine=AFFINE, shape=(50, 30, 40)):
    a = np.zeros(shape, np.uint8)
    idx = np.indices(shape).reshape(3, -1).T
    w = idx @ affine[:3, :3].T + affine[:3, 3]
    inb = np.all([(w[:, k] >= lo) & (w[:, k] <= hi) for k, (lo, hi) in enumerate(BLOCK)], axis=0)
    a.reshape(-1)[inb] = 255
    return Volume.from_array(a, affine, name="synthetic")


def straight(p0, p1, ds=0.5):
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    L = np.linalg.norm(p1 - p0)
    s = np.linspace(0, L, int(np.ceil(L / ds)) + 1)
    d = (p1 - p0) / L
    return Path3D(s, p0 + s[:, None] * d, np.tile(d, (len(s), 1)), np.zeros((len(s), 3)), method="line",
                  start=Pose3D(*p0, *d), target=Target3D(*p1), probe=Probe(35.0))


def helix(r=20.0, c=5.0, turns=0.5, ds=0.25):
    """x = r cos u, y = r sin u, z = c u: |k| = r/(r²+c²), normal-plane rate κτ."""
    a = np.hypot(r, c)
    s = np.arange(0, turns * 2 * np.pi * a, ds)
    u = s / a
    P = np.c_[r * np.cos(u), r * np.sin(u), c * u]
    T = np.c_[-r * np.sin(u), r * np.cos(u), np.full_like(u, c)] / a
    K = np.c_[-r * np.cos(u), -r * np.sin(u), 0 * u] / a ** 2
    return Path3D(s, P, T, K, method="helix")


def new_axes(n=1, **kw):
    fig = Figure()
    return [fig.add_subplot(1, n, k + 1, **kw) for k in range(n)]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_slice_image_is_in_world_coordinates(axis):
    """The 'avoid' block appears exactly where its world box is, on every plane, although
    the affine flips x and the spacing differs per axis."""
    vol = volume()
    (ax,) = new_axes()
    value = 25.0 if axis else 15.0                     # a plane through the block
    plot3d.slice_plane(vol, axis, value, ax, margin=False)
    im = ax.images[0]
    img = np.asarray(im.get_array())
    x0, x1, y0, y1 = im.get_extent()
    _, a, b = plot3d.PLANES[axis]
    h = (x1 - x0) / img.shape[1]
    u = x0 + h * (np.arange(img.shape[1]) + 0.5)
    v = y0 + (y1 - y0) / img.shape[0] * (np.arange(img.shape[0]) + 0.5)
    U, V = np.meshgrid(u, v)
    (ua, ub), (va, vb) = BLOCK[a], BLOCK[b]
    inside = (U > ua + 1) & (U < ub - 1) & (V > va + 1) & (V < vb - 1)
    outside = (U < ua - 2) | (U > ub + 2) | (V < va - 2) | (V > vb + 2)
    lo, hi = vol.bounds
    in_box = (U > lo[a] + 1) & (U < hi[a] - 1) & (V > lo[b] + 1) & (V < hi[b] - 1)
    assert np.all(img[inside] == 5)
    assert np.all(img[outside & in_box] == 0)
    assert x0 == pytest.approx(lo[a]) and y0 == pytest.approx(lo[b])   # origin="lower", x/y increasing
    assert im.origin == "lower"


def test_margin_overlay_is_the_dilated_band():
    vol = volume()
    (ax,) = new_axes()
    plot3d.slice_plane(vol, 2, 25.0, ax, margin=True)
    lv = np.asarray(ax.images[0].get_array())
    over = np.asarray(ax.images[1].get_array())[..., 3] > 0
    assert over.any() and not np.any(over & (lv == 5))
    # the band is at most the probe radius (1 mm) plus half a voxel wide around the block
    x0, x1, y0, y1 = ax.images[1].get_extent()
    h = (x1 - x0) / lv.shape[1]
    U, V = np.meshgrid(x0 + h * (np.arange(lv.shape[1]) + 0.5), y0 + h * (np.arange(lv.shape[0]) + 0.5))
    dx = np.maximum(np.maximum(BLOCK[0][0] - U, U - BLOCK[0][1]), 0)
    dy = np.maximum(np.maximum(BLOCK[1][0] - V, V - BLOCK[1][1]), 0)
    lo, hi = vol.bounds                                  # (outside the box is avoid too)
    inner = (U > lo[0] + 3) & (U < hi[0] - 3) & (V > lo[1] + 3) & (V < hi[1] - 3)
    assert (over & inner).any()
    assert np.hypot(dx, dy)[over & inner].max() <= 1.0 + 1.5 + 1e-9


def test_projection_and_slices_through_the_path():
    vol = volume()
    p = straight((0.0, 0.0, 10.0), (30.0, 10.0, 40.0))
    axes = new_axes(3)
    out = plot3d.slices(p, vol, axes, point=(5.0, 6.0, 7.0))
    assert out == axes
    for axis, ax in zip((0, 1, 2), axes):
        _, a, b = plot3d.PLANES[axis]
        line = ax.lines[0]
        assert np.allclose(line.get_xdata(), p.points[:, a]) and np.allclose(line.get_ydata(), p.points[:, b])
        assert ax.get_title().startswith(plot3d.PLANES[axis][0]) and f"{(5.0, 6.0, 7.0)[axis]:.1f}" in ax.get_title()


def test_slice_point_is_the_closest_approach():
    vol = volume()
    p = straight((0.0, 25.0, 25.0), (8.0, 25.0, 25.0))        # heads at the block's face x = 10
    c = plot3d.slice_point(p, vol)
    assert np.allclose(c, p.points[-1])
    assert np.allclose(plot3d.slice_point(p, vol, "middle"), (4.0, 25.0, 25.0))
    assert np.allclose(plot3d.slice_point(p, vol, "target"), p.points[-1])


def test_curvature_profiles_show_values_and_bounds():
    p = helix()
    probe = Probe(rmin=15.0, kappa_rate_max=0.003)
    ax_k, ax_r = new_axes(2)
    plot3d.curvature3d(p, probe, ax_k)
    plot3d.curvature_rate3d(p, probe, ax_r)
    k_line, bound = ax_k.lines[0], ax_k.lines[1]
    assert np.allclose(k_line.get_ydata(), 20.0 / (20.0 ** 2 + 5.0 ** 2), rtol=1e-9)
    assert np.allclose(bound.get_ydata(), 1 / 15.0) and "kappa_{max}" in bound.get_label()
    # normal-plane rate of a helix: κτ (CONVENTIONS), τ = c/(r²+c²)
    assert np.allclose(ax_r.lines[0].get_ydata(), 20.0 * 5.0 / (20.0 ** 2 + 5.0 ** 2) ** 2, rtol=1e-3)
    assert np.allclose(ax_r.lines[1].get_ydata(), 0.003) and "kappa'_{max}" in ax_r.lines[1].get_label()


def test_avoid_surface_near_matches_brute_force():
    vol = volume(np.diag([1.0, 1.0, 1.0, 1.0]), shape=(40, 40, 40))
    p = straight((2.0, 25.0, 25.0), (8.0, 25.0, 25.0))
    xyz, dist = plot3d.avoid_surface_near(vol, p.points, radius=6.0, max_points=10 ** 6)
    # brute force: avoid voxels with a free 6-neighbour, within 6 mm of a path sample
    av = np.asarray(vol.avoid)
    free_nb = np.zeros_like(av)
    for ax_ in range(3):
        for sh in (1, -1):
            free_nb |= ~np.roll(av, sh, axis=ax_)
    ijk = np.argwhere(av & free_nb)
    w = vol.voxel_to_world(ijk)
    d = np.min(np.linalg.norm(w[:, None, :] - p.points[None], axis=2), axis=1)
    expect = {tuple(r) for r in np.round(w[d < 6.0], 6)}
    got = {tuple(r) for r in np.round(xyz, 6)}
    assert got == expect and len(got) > 20
    assert np.all(dist < 6.0)
    few, _ = plot3d.avoid_surface_near(vol, p.points, radius=6.0, max_points=10)
    assert len(few) == 10


def test_figure3d_one_call(tmp_path):
    vol = volume()
    p = straight((0.0, 0.0, 10.0), (30.0, 10.0, 40.0))
    fig = plot3d.figure3d(p, vol, Probe(35.0), Figure(figsize=(12, 8)))
    assert len(fig.axes) >= 6 and sum(a.name == "3d" for a in fig.axes) == 1
    f = tmp_path / "fig.png"
    plot3d.save_figure3d(p, vol, Probe(35.0), f)
    assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 20_000


def test_figure3d_without_a_path_shows_the_volume():
    from stingnlp.result import PlanResult, Status

    vol = volume()
    res = PlanResult(Status.NO_PATH, None, None, "none")
    fig = plot3d.figure3d(res, vol, Probe(35.0), Figure())
    slices = [a for a in fig.axes if a.images]
    assert len(slices) == 3 and not any(a.lines for a in slices)
