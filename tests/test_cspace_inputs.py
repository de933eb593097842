"""Bad input to the configuration space: one clear InputError, before anything large is
allocated (issue 8, section 3), and the dilation by a distance transform against the
disc it replaces."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import stingnlp as sn
from stingnlp import cspace as csm

ROOT = Path(__file__).resolve().parents[1]
MAPS = ("coronal", "axial")
CORONAL = ROOT / "maps" / "coronal.png"


def small_map():
    img = np.zeros((20, 20), np.uint8)
    img[:, :3] = 255
    return img


@pytest.mark.parametrize("kw, match", [
    ({"resolution": "abc"}, "resolution: expected a number > 0 mm/px, got 'abc'"),
    ({"resolution": None}, "resolution: expected a number > 0 mm/px, got None"),
    ({"resolution": [1]}, "resolution: expected a number > 0 mm/px, got \\[1\\]"),
    ({"resolution": True}, "resolution: expected a number > 0 mm/px, got True"),
    ({"resolution": np.bool_(True)}, "resolution: expected a number"),
    ({"resolution": 0.0}, "resolution: expected a finite number > 0"),
    ({"resolution": float("nan")}, "resolution: expected a finite number > 0"),
    ({"probe_diameter": "x"}, "probe diameter: expected a number >= 0 mm, got 'x'"),
    ({"probe_diameter": True}, "probe diameter: expected a number >= 0 mm, got True"),
    ({"probe_diameter": -1.0}, "probe diameter: expected a finite number >= 0"),
    ({"field_spacing": "fine"}, "field_spacing: expected a number"),
    ({"memory_budget": False}, "memory_budget: expected a number"),
])
def test_bad_numbers_are_input_errors(kw, match):
    with pytest.raises(sn.InputError, match=match):
        sn.ConfigurationSpace.from_array(small_map(), **kw)


def test_numpy_numbers_are_numbers():
    cs = sn.ConfigurationSpace.from_array(small_map(), np.float32(0.5), np.int64(1))
    assert cs.resolution == 0.5 and cs.probe_diameter == 1.0


@pytest.mark.parametrize("image, match", [
    ([[0, 0, 0], [0, 0]], "rectangular 2-D array"),
    ([[0, "a"], [0, 0]], "numeric gray values|numbers"),
    ([[0, None], [0, 0]], "numbers"),
    (np.zeros((5, 5), bool), "numeric gray values"),
    (np.full((5, 5), 300, np.int32), "0..255, got 300..300"),
    (None, "2-D"),
])
def test_bad_images_are_input_errors(image, match):
    with pytest.raises(sn.InputError, match=match):
        sn.ConfigurationSpace.from_array(image)


def test_integer_and_float_gray_values_round_alike():
    v = np.arange(256, dtype=np.uint8).reshape(16, 16)
    assert np.array_equal(sn.quantise(v), sn.quantise(v.astype(float)))
    assert np.array_equal(sn.quantise(v.astype(np.int64)), sn.quantise(v.astype(float)))


@pytest.mark.parametrize("path", [None, 3, ["maps/coronal.png"]])
def test_from_image_needs_a_path(path):
    with pytest.raises(sn.InputError, match="map: expected a path to an image file"):
        sn.ConfigurationSpace.from_image(path)


@pytest.mark.parametrize("value", [True, "1.0", None, [1]])
def test_sidecar_resolution_must_be_a_number(tmp_path, value):
    cv2.imwrite(str(tmp_path / "m.png"), small_map())
    (tmp_path / "m.json").write_text(json.dumps({"resolution": value}))
    with pytest.raises(sn.InputError, match="resolution: expected a number > 0"):
        sn.ConfigurationSpace.from_image(tmp_path / "m.png")
    (tmp_path / "m.json").write_text(json.dumps({"resolution": 0.5}))
    assert sn.ConfigurationSpace.from_image(tmp_path / "m.png").resolution == 0.5


@pytest.mark.parametrize("factor", ["a", None, True, 2.5, 0, -1, [2]])
def test_upsampled_needs_a_positive_integer(factor):
    cs = sn.ConfigurationSpace.from_array(small_map())
    with pytest.raises(sn.InputError, match="factor: expected an integer >= 1"):
        cs.upsampled(factor)


def test_upsampled_accepts_integral_floats():
    assert sn.ConfigurationSpace.from_array(small_map()).upsampled(2.0).shape == (40, 40)


# ------------------------------------------------------------------ memory budget
def test_memory_budget_refuses_before_allocating():
    cs = sn.ConfigurationSpace.from_array(small_map())
    # 20·10⁵ px square: ~3 TB of levels alone, so only a check before np.repeat answers
    with pytest.raises(sn.InputError, match="memory budget of 2 GiB, got 2000000x2000000 px"):
        cs.upsampled(100_000)
    need = csm.estimate_bytes((20, 20), 1.0)
    with pytest.raises(sn.InputError, match="memory budget"):
        sn.ConfigurationSpace.from_array(small_map(), memory_budget=need - 1)
    assert sn.ConfigurationSpace.from_array(small_map(), memory_budget=need).shape == (20, 20)


def test_memory_budget_from_the_environment(monkeypatch):
    need = csm.estimate_bytes((20, 20), 1.0)
    monkeypatch.setenv("STINGNLP_MEMORY_BUDGET", str(need - 1))
    with pytest.raises(sn.InputError, match="memory budget"):
        sn.ConfigurationSpace.from_array(small_map())
    monkeypatch.setenv("STINGNLP_MEMORY_BUDGET", "lots")
    with pytest.raises(sn.InputError, match="STINGNLP_MEMORY_BUDGET: expected a number > 0 bytes, got 'lots'"):
        sn.ConfigurationSpace.from_array(small_map())
    monkeypatch.setenv("STINGNLP_MEMORY_BUDGET", str(need))
    assert sn.ConfigurationSpace.from_array(small_map()).shape == (20, 20)


def test_memory_budget_is_inherited():
    cs = sn.ConfigurationSpace.from_array(small_map(), memory_budget=csm.estimate_bytes((40, 40), 0.5))
    assert cs.upsampled(2).shape == (40, 40)
    with pytest.raises(sn.InputError, match="memory budget"):
        cs.upsampled(3)


def test_estimate_covers_the_arrays_kept():
    cs = sn.ConfigurationSpace.from_image(CORONAL).upsampled(4)
    kept = sum(a.nbytes for a in (cs.levels, cs.avoid, cs.obstacle, cs._padded_clearance))
    assert csm.estimate_bytes(cs.shape, cs.resolution) > kept


# ------------------------------------------------------------------ huge radii (issue 8: MemoryError / hangs)
@pytest.mark.parametrize("kw", [{"resolution": 1e-9}, {"resolution": 3e-5}, {"resolution": 1e-4},
                                {"probe_diameter": 1e5}, {"probe_diameter": 2e4}])
def test_a_probe_wider_than_the_map_is_refused(kw):
    with pytest.raises(sn.InputError, match="got none after dilation"):
        sn.ConfigurationSpace.from_image(CORONAL, **kw)


def test_tiny_resolution_without_probe_still_builds_its_fields():
    cs = sn.ConfigurationSpace.from_image(CORONAL, resolution=1e-9, probe_diameter=0.0)
    assert cs.field_step > 1
    assert np.isfinite(float(cs.risk_function([5e-8, 5e-8])))


# ------------------------------------------------------------------ dilation against the disc
def disc_dilation(avoid, radius_px):
    """The dilation the distance transform replaced: a disc kernel of the probe's size."""
    r = int(np.floor(radius_px + 1e-9))
    yy, xx = np.mgrid[-r: r + 1, -r: r + 1]
    disc = ((xx * xx + yy * yy) <= radius_px * radius_px + 1e-9).astype(np.uint8)
    return cv2.dilate(avoid.astype(np.uint8), disc).astype(bool)


@pytest.mark.parametrize("radius", [1.0, 2 ** 0.5, 1.5, 2.0, 2.5, 5.0, 50 ** 0.5, 13.35, 26.6667, 100.0, 150.5])
def test_distance_transform_dilation_equals_the_disc(radius):
    rng = np.random.default_rng(int(radius * 100))
    n = 120 if radius < 50 else 400
    avoid = rng.random((n, n + 10)) < (0.01 if radius < 50 else 2e-5)
    avoid[:, 0] = True
    assert np.array_equal(csm.dilate(avoid, radius), disc_dilation(avoid, radius))


@pytest.mark.parametrize("name", MAPS)
@pytest.mark.parametrize("diameter, resolution", [(2.0, 1.0), (3.0, 1.0), (6.4, 1.0), (2.0, 0.1)])
def test_bundled_maps_dilate_as_before(name, diameter, resolution):
    img = cv2.imread(str(ROOT / "maps" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    cs = sn.ConfigurationSpace.from_array(img, resolution, diameter)
    padded = np.pad(cs.avoid, csm.PAD, constant_values=True)
    ref = disc_dilation(padded, 0.5 * diameter / resolution)[csm.PAD:-csm.PAD, csm.PAD:-csm.PAD]
    assert np.array_equal(cs.obstacle, ref)
