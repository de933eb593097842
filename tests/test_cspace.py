"""Configuration space on small synthetic maps, against hand-computed expectations."""

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.cspace import PAD


def test_quantise_rounds_to_nearest_level():
    img = np.array([[0, 25, 26, 51], [76, 77, 230, 255]], np.uint8)
    assert sn.quantise(img).tolist() == [[0, 0, 1, 1], [1, 2, 5, 5]]


def test_dilation_by_probe_radius():
    img = np.zeros((11, 11), np.uint8)
    img[5, 5] = 255
    cs = sn.ConfigurationSpace.from_array(img, probe_diameter=2.0)
    # a disc of radius 1 px: the pixel and its 4 neighbours (and the map's border,
    # since outside the map is avoid)
    expected = np.zeros((11, 11), bool)
    expected[5, 4:7] = expected[4:7, 5] = True
    expected[0, :] = expected[-1, :] = expected[:, 0] = expected[:, -1] = True
    assert np.array_equal(cs.obstacle, expected)
    cs4 = sn.ConfigurationSpace.from_array(img, probe_diameter=4.0)
    assert cs4.obstacle[2:-2, 2:-2].sum() == 13  # lattice points with i²+j² ≤ 4
    cs0 = sn.ConfigurationSpace.from_array(img, probe_diameter=0.0)
    assert np.array_equal(cs0.obstacle, cs0.avoid)


def test_resolution_scales_the_dilation():
    img = np.zeros((21, 21), np.uint8)
    img[10, 10] = 255
    # 0.5 mm/px, probe 2 mm: radius 1 mm = 2 px
    cs = sn.ConfigurationSpace.from_array(img, resolution=0.5, probe_diameter=2.0)
    assert cs.obstacle[2:-2, 2:-2].sum() == 13


def test_signed_clearance_against_a_wall():
    img = np.zeros((41, 20), np.uint8)
    img[:, :3] = 255                      # avoid columns 0..2, dilated to 0..3
    cs = sn.ConfigurationSpace.from_array(img, resolution=1.0, probe_diameter=2.0)
    row = cs.clearance[20]
    # free pixel centre at column j is (j - 3.5) mm from the edge at x = 3.5
    assert row[4:12].tolist() == pytest.approx([j - 3.5 for j in range(4, 12)])
    # ... and the map's right edge counts as avoid too (dilated into column 19)
    assert row[18] == pytest.approx(0.5) and row[19] == pytest.approx(-0.5)
    assert row[3] == pytest.approx(-0.5) and row[0] == pytest.approx(-3.5)
    # bilinear interpolation changes sign on the edge
    assert cs.clearance_at(3.5, 20.0) == pytest.approx(0.0)
    assert cs.clearance_at(8.25, 20.0) == pytest.approx(4.75)


def test_clearance_is_negative_outside_the_map_even_far_away():
    img = np.zeros((10, 10), np.uint8)
    cs = sn.ConfigurationSpace.from_array(img)
    assert cs.clearance_at(-100.0, 5.0) < -90
    f = cs.clearance_function
    # inside the padded interpolation grid the spline is negative off the map
    assert float(f([-PAD * 0.6, 5.0])) < -2.0
    assert float(f([5.0, 5.0])) > 3.0
    r = cs.risk_function
    assert float(r([-PAD * 0.6, 5.0])) > 0.9
    assert float(r([5.0, 5.0])) < 0.05


def test_world_pixel_frames():
    img = np.zeros((4, 6), np.uint8)
    img[1, 4] = 153
    cs = sn.ConfigurationSpace.from_array(img, resolution=2.0, probe_diameter=0.0)
    assert cs.pixel_to_world(1, 4) == (8.0, 2.0)
    row, col = cs.world_to_pixel(8.0, 2.0)
    assert (row, col) == (1.0, 4.0)
    assert cs.level_at(8.9, 1.2) == 3           # same pixel (nearest centre)
    assert cs.risk_at(8.0, 2.0) == pytest.approx(0.6)
    assert cs.extent == (-1.0, 11.0, -1.0, 7.0)
    assert not cs.is_free(-1.5, 0.0)            # outside the map is avoid
    assert cs.level_at(100.0, 100.0) == 5


def test_interpolants_agree_with_the_grid():
    rng = np.random.default_rng(0)
    img = (rng.integers(0, 6, (30, 40)) * 51).astype(np.uint8)
    img[:, :2] = 255
    cs = sn.ConfigurationSpace.from_array(img)
    f = cs.clearance_function
    for (i, j) in [(5, 7), (20, 30), (12, 3)]:
        assert float(f([j, i])) == pytest.approx(cs.clearance[i, j], abs=1e-6)
    r = cs.risk_function
    assert float(r([30.0, 20.0])) == pytest.approx(cs.risk_smooth[20, 30], abs=1e-6)


def test_upsampled_keeps_the_anatomy():
    img = np.zeros((20, 20), np.uint8)
    img[5:10, 5:10] = 255
    cs = sn.ConfigurationSpace.from_array(img)
    up = cs.upsampled(4)
    assert up.shape == (80, 80) and up.resolution == 0.25
    assert up.avoid.sum() == 16 * cs.avoid.sum()
    # the same dilation radius in mm
    assert up.obstacle.sum() / 16 == pytest.approx(cs.obstacle.sum(), rel=0.5)


def test_float_images_in_0_to_1_are_refused():
    img = np.zeros((10, 10))
    img[:, :2] = 1.0
    img[5, 5] = 0.6
    with pytest.raises(sn.InputError, match="0..1"):
        sn.ConfigurationSpace.from_array(img)
    # float images holding 0..255 gray values are fine
    assert sn.ConfigurationSpace.from_array(img * 255).avoid[:, :2].all()


def test_path_files_without_points_are_refused(tmp_path):
    f = tmp_path / "p.json"
    f.write_text('{"format": "stingnlp.path/1"}')
    with pytest.raises(sn.InputError, match="points"):
        sn.Path.load(f)
    f.write_text("[1, 2]")
    with pytest.raises(sn.InputError, match="format"):
        sn.Path.load(f)
