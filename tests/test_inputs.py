"""Bad input to the library raises InputError (a ValueError) with a clear message.

Synthetic maps from ``conftest.skull_map``: a 150 × 150 px head at 1 mm/px, brain a
disc of radius 70 mm around (74.5, 74.5), everything outside it 'avoid'.  The start
pose (6, 75, 0) lies just inside the skull on the left, heading +x into the brain.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import stingnlp as sn
from stingnlp import InputError
from stingnlp.planners import registry

from conftest import skull_map

START = (6.0, 75.0, 0.0)
TARGET = (110.0, 75.0)
PROBE = sn.Probe(rmin=35.0, diameter=2.0)
#: A disc of 'avoid' of radius 10 mm at (75, 75); with the 2 mm probe its dilated
#: margin reaches 11 mm from the centre.
BLOB = (75.0, 75.0, 10.0)


@pytest.fixture
def cs():
    return sn.ConfigurationSpace.from_array(skull_map(blob=BLOB), 1.0, 2.0)


def test_input_error_is_a_value_error():
    assert issubclass(InputError, ValueError)


# ---------------------------------------------------------------------- maps
def test_missing_map_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        sn.ConfigurationSpace.from_image(tmp_path / "nope.png")


def test_unreadable_map_file(tmp_path):
    bad = tmp_path / "garbage.png"
    bad.write_bytes(b"this is not a PNG")
    with pytest.raises(InputError, match="unreadable"):
        sn.ConfigurationSpace.from_image(bad)


def test_colour_map_file(tmp_path):
    img = np.zeros((20, 20, 3), np.uint8)
    img[..., 2] = 200
    f = tmp_path / "colour.png"
    cv2.imwrite(str(f), img)
    with pytest.raises(InputError, match="grayscale"):
        sn.ConfigurationSpace.from_image(f)


def test_three_d_array():
    with pytest.raises(InputError, match="2-D"):
        sn.ConfigurationSpace.from_array(np.zeros((8, 8, 8)))


def test_empty_array():
    with pytest.raises(InputError, match="non-empty"):
        sn.ConfigurationSpace.from_array(np.zeros((0, 0)))


def test_map_with_no_free_space():
    with pytest.raises(InputError, match="free space"):
        sn.ConfigurationSpace.from_array(np.full((20, 20), 255, np.uint8))


def test_map_with_no_free_space_after_dilation():
    img = np.full((20, 20), 255, np.uint8)
    img[10, 2:18] = 0                         # a 1-px corridor: too narrow for a 2 mm probe
    with pytest.raises(InputError, match="after dilation"):
        sn.ConfigurationSpace.from_array(img, probe_diameter=2.0)


@pytest.mark.parametrize("res", [0.0, -1.0, math.nan, math.inf])
def test_bad_resolution(res):
    with pytest.raises(InputError, match="resolution"):
        sn.ConfigurationSpace.from_array(skull_map(), resolution=res)


# ---------------------------------------------------------------------- probe
@pytest.mark.parametrize("rmin", [0.0, -5.0])
def test_rmin_not_positive(rmin):
    with pytest.raises(InputError, match="rmin: expected > 0"):
        sn.Probe(rmin=rmin)


@pytest.mark.parametrize("rmin", [math.nan, math.inf])
def test_rmin_not_finite(rmin):
    with pytest.raises(InputError, match="rmin: expected a finite number"):
        sn.Probe(rmin=rmin)


def test_negative_diameter():
    with pytest.raises(InputError, match="diameter: expected >= 0"):
        sn.Probe(rmin=35.0, diameter=-1.0)
    with pytest.raises(InputError, match="diameter"):
        sn.ConfigurationSpace.from_array(skull_map(), probe_diameter=-1.0)


@pytest.mark.parametrize("k", [0.0, -0.001])
def test_kappa_rate_max_not_positive(k):
    with pytest.raises(InputError, match="kappa_rate_max: expected > 0"):
        sn.Probe(rmin=35.0, kappa_rate_max=k)


def test_probe_diameter_differs_from_cspace(cs):
    with pytest.raises(InputError, match="with_diameter"):
        cs.check_query(START, TARGET, sn.Probe(rmin=35.0, diameter=4.0))


# ---------------------------------------------------------------------- poses and targets
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_coordinates(bad):
    with pytest.raises(InputError, match="start.x: expected a finite number"):
        sn.Pose(bad, 75.0, 0.0)
    with pytest.raises(InputError, match="start.theta: expected a finite number"):
        sn.Pose(6.0, 75.0, bad)
    with pytest.raises(InputError, match="target.y: expected a finite number"):
        sn.Target(110.0, bad)


def test_non_finite_coordinates_as_tuples(cs):
    with pytest.raises(InputError, match="finite"):
        cs.check_query((math.nan, 75.0, 0.0), TARGET)
    with pytest.raises(InputError, match="finite"):
        cs.check_query(START, (110.0, math.inf))


def test_malformed_pose(cs):
    with pytest.raises(InputError, match=r"start: expected a Pose or \(x, y, theta\)"):
        cs.check_query((6.0, 75.0), TARGET)


@pytest.mark.parametrize("start", [(-10.0, 75.0, 0.0), (6.0, 400.0, 0.0)])
def test_start_outside_the_map(cs, start):
    with pytest.raises(InputError, match="start: expected a point inside the map"):
        cs.check_query(start, TARGET)


@pytest.mark.parametrize("target", [(200.0, 75.0), (75.0, -3.0)])
def test_target_outside_the_map(cs, target):
    with pytest.raises(InputError, match="target: expected a point inside the map"):
        cs.check_query(START, target)


def test_start_inside_avoid(cs):
    with pytest.raises(InputError, match="start: expected a point outside 'avoid'"):
        cs.check_query((2.0, 75.0, 0.0), TARGET)            # outside the skull


def test_heading_out_of_the_brain(cs):
    with pytest.raises(InputError, match="start: expected a heading into the brain"):
        cs.check_query((6.0, 75.0, math.pi), TARGET)        # points back out through the skull


def test_target_inside_avoid(cs):
    with pytest.raises(InputError, match="target: expected a point in free space.*inside 'avoid'"):
        cs.check_query(START, (75.0, 75.0))                 # the blob's centre


def test_target_inside_dilated_margin(cs):
    # 11 mm from the blob's centre: not 'avoid' (radius 10) but within the probe radius of it
    assert cs.level_at(86.0, 75.0) != 5
    with pytest.raises(InputError, match="target: expected a point in free space.*dilated margin"):
        cs.check_query(START, (86.0, 75.0))


def test_good_query_passes(cs):
    start, target = cs.check_query(START, TARGET, PROBE)
    assert start == sn.Pose(*START) and target == sn.Target(*TARGET)


# ---------------------------------------------------------------------- through the planners
BAD_QUERIES = {
    "start inside avoid": ((2.0, 75.0, 0.0), TARGET, "outside 'avoid'"),
    "heading out of the brain": ((6.0, 75.0, math.pi), TARGET, "heading into the brain"),
    "target inside avoid": (START, (75.0, 75.0), "inside 'avoid'"),
    "target in the margin": (START, (86.0, 75.0), "dilated margin"),
    "target outside the map": (START, (200.0, 75.0), "inside the map"),
    "NaN start": ((math.nan, 75.0, 0.0), TARGET, "finite"),
    # issue 8: start == target was "bad input" for cubic/quartic and a 1–3 s search ending
    # in "no path" for the others; now one answer, before any planning
    "start equals target": (START, START[:2], "more than the target tolerance"),
    "target within its tolerance of the start": (START, (6.3, 75.2), "more than the target tolerance"),
}


@pytest.mark.parametrize("method", registry.available_methods())
@pytest.mark.parametrize("case", list(BAD_QUERIES))
def test_every_planner_raises_input_error(cs, method, case):
    start, target, match = BAD_QUERIES[case]
    with pytest.raises(InputError, match=match):
        registry.get(method)(cs, PROBE, start, target, rng=0)


@pytest.mark.parametrize("case", list(BAD_QUERIES))
def test_front_door_returns_bad_input(cs, case):
    start, target, match = BAD_QUERIES[case]
    res = registry.plan(cs, PROBE, start, target, method="rgrrt", rng=0)
    assert res.status is sn.Status.BAD_INPUT and not res.ok and res.path is None
    assert match in res.message


def test_front_door_unknown_method(cs):
    res = registry.plan(cs, PROBE, START, TARGET, method="no-such-planner")
    assert res.status is sn.Status.BAD_INPUT
    assert "method: expected one of" in res.message


def test_planner_rejects_a_non_probe(cs):
    with pytest.raises(InputError, match="probe: expected a stingnlp.Probe"):
        registry.get("rgrrt")(cs, {"rmin": 35.0}, START, TARGET)


def test_registry_survives_a_missing_planner_module():
    registry.register("test-missing", ("no_such_planner_module",), "plan_nothing")
    try:
        assert not registry.is_available("test-missing")
        assert "test-missing" not in registry.available_methods()
        assert "rgrrt" in registry.available_methods()
        with pytest.raises(InputError, match="not available"):
            registry.get("test-missing")
    finally:
        registry._METHODS.pop("test-missing", None)


@pytest.mark.parametrize("method", registry.available_methods())
def test_start_equal_to_target_is_one_answer_through_the_front_door(cs, method):
    res = registry.plan(cs, PROBE, START, START[:2], method=method, rng=0)
    assert res.status is sn.Status.BAD_INPUT
    assert "target: expected a point more than the target tolerance 0.5 mm from the start" in res.message


# ---------------------------------------------------------------------- issue 8: booleans are not numbers
@pytest.mark.parametrize("kw", [dict(rmin=True), dict(rmin=35.0, diameter=True), dict(rmin=35.0, kappa_rate_max=True),
                                dict(rmin=np.bool_(True)), dict(rmin=35.0, max_length=False)])
def test_probe_refuses_booleans(kw):
    name = next(k for k, v in kw.items() if isinstance(v, (bool, np.bool_)))
    with pytest.raises(InputError, match=f"{name}: expected a number, got"):
        sn.Probe(**kw)


# ---------------------------------------------------------------------- issue 8: the sidecar through the API
@pytest.mark.parametrize("text, match", [
    ("[1, 2]", "top level: expected an object, got list"),
    ('"coronal"', "top level: expected an object, got string"),
    ('{"resolution": true}', "resolution: expected a number > 0, got boolean true"),
    ('{"resolution": "abc"}', "resolution: expected a number > 0, got string 'abc'"),
    ('{"cases": [{"name": 3, "start": [1, 2, 3], "target": [1, 2]}]}', r"cases\[0\]\.name: expected a string"),
    ('{"resolution": ', "expected valid JSON"),
])
def test_from_image_checks_the_sidecar(tmp_path, text, match):
    png = tmp_path / "m.png"
    cv2.imwrite(str(png), skull_map())
    png.with_suffix(".json").write_text(text)
    with pytest.raises(InputError, match="m.json: " + match):
        sn.ConfigurationSpace.from_image(png)


def test_sidecar_schema_accepts_the_bundled_sidecars():
    from stingnlp.sidecar import read_sidecar

    from conftest import MAPS

    for name in ("coronal.png", "axial.png"):
        meta = read_sidecar(MAPS / name)
        assert meta["resolution"] == 1.0 and len(meta["cases"]) >= 1
