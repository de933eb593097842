"""Entry-point search (stingnlp.entries): an obvious best entry is found, a region that
excludes it yields the next best, the screening bound is a lower bound."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.entries import search_entries, shortest_length, surface

from conftest import skull_map

#: Two accessible channels to the target through 'dangerous' tissue: from the right
#: surface (about 50 mm, the obvious best) and from the top (about 67 mm).  The skull disc
#: has its centre at (74.5, 74.5) and radius 70 mm (conftest.skull_map).
TARGET = (95.0, 75.0)
RIGHT_MOUTH = (144.0, 75.0)
TOP_MOUTH = (95.0, 8.0)
HALF_WIDTH = 7
#: Fast marching's discretisation error allowed in the screening bound.
BOUND_TOL = 0.03


def valid(record, cs, probe, tmp_path):
    """The record's path passes the validator for its own entry pose and target."""
    f = tmp_path / f"{record['name']}.json"
    f.write_text(json.dumps(record["path"]))
    doc = record["path"]
    return sn.validate(sn.Path.load(f), cs, probe, sn.Pose(*doc["start"]), sn.Target(*doc["target"])).ok


def channel_map():
    img = skull_map(150)
    inside = img < 255
    img[inside] = 204                                  # dangerous
    img[75 - HALF_WIDTH: 75 + HALF_WIDTH + 1, 88:] = 0  # right channel, rows = y
    img[:76, 95 - HALF_WIDTH: 95 + HALF_WIDTH + 1] = 0  # top channel
    img[~inside] = 255
    return sn.ConfigurationSpace.from_array(img, 1.0, 2.0)


@pytest.fixture(scope="module")
def setting():
    return channel_map(), sn.Probe(rmin=35.0, diameter=2.0, kappa_rate_max=0.002)


def test_shortest_length_under_kappa_max():
    r = 35.0
    assert shortest_length(0.0, 0.0, 0.0, 100.0, 0.0, r) == pytest.approx(100.0)
    assert shortest_length(0.0, 0.0, 0.0, r, r, r) == pytest.approx(r * math.pi / 2)    # a quarter turn
    assert shortest_length(0.0, 0.0, 0.0, 0.0, 2 * r, r) == pytest.approx(r * math.pi)  # a half turn
    assert shortest_length(0.0, 0.0, 0.0, 0.0, r, r) == math.inf                        # inside the circle
    assert shortest_length(0.0, 0.0, 0.0, 0.0, -2 * r, r) == pytest.approx(r * math.pi)  # mirrored


def test_surface_normals_point_inwards(setting):
    cs, _ = setting
    rows, cols, nx, ny = surface(cs)
    x, y = cs.pixel_to_world(rows, cols)
    c = 74.5
    inward = np.hypot(x + 3 * nx - c, y + 3 * ny - c) < np.hypot(x - c, y - c)
    assert len(rows) > 300 and inward.all()


def test_obvious_best_entry_is_found(setting, tmp_path):
    cs, probe = setting
    res = search_entries(cs, probe, TARGET, top=6, workers=1)
    best = res.best
    assert best is not None and res.certified
    assert math.hypot(best["entry"][0] - RIGHT_MOUTH[0], best["entry"][1] - RIGHT_MOUTH[1]) < 4.0
    assert valid(best["record"], cs, probe, tmp_path)
    # every planned path is valid and no cheaper than its screening bound (the bound is honest)
    for r in res.ranked:
        assert r["objective"] >= r["bound"] * (1 - BOUND_TOL)
    doc = res.to_json_dict()
    assert doc["n_candidates"] == len(res.candidates["x"]) and doc["ranked"][0]["rank"] == 1
    assert set(doc["pareto"]) <= {r["rank"] for r in res.ranked} and 1 in doc["pareto"]


def test_a_region_that_excludes_it_finds_the_next_best(setting, tmp_path):
    cs, probe = setting
    res = search_entries(cs, probe, TARGET, region=(0.0, 0.0, 150.0, 40.0), max_angle=0.35, top=6, workers=1)
    best = res.best
    assert best is not None
    assert best["entry"][1] <= 40.0
    assert abs(best["entry"][0] - TOP_MOUTH[0]) <= HALF_WIDTH and best["entry"][1] < TOP_MOUTH[1] + 6.0
    assert all(a <= 0.35 + 1e-9 for a in res.candidates["angle"])
    unrestricted = search_entries(cs, probe, TARGET, top=3, workers=1).best
    assert best["objective"] > unrestricted["objective"]
    assert valid(best["record"], cs, probe, tmp_path)


def test_bad_region(setting):
    cs, probe = setting
    with pytest.raises(sn.InputError, match="region: expected"):
        search_entries(cs, probe, TARGET, region=(10.0, 10.0, 5.0, 20.0))
    with pytest.raises(sn.InputError, match="region: expected some brain surface"):
        search_entries(cs, probe, TARGET, region=(60.0, 60.0, 90.0, 90.0))
    with pytest.raises(sn.InputError, match="max_angle"):
        search_entries(cs, probe, TARGET, max_angle=2.0)


def test_cli_entries(tmp_path):
    import os
    import subprocess
    import sys

    import cv2

    cs = channel_map()
    png = tmp_path / "channels.png"
    assert cv2.imwrite(str(png), (np.asarray(cs.levels) * 51).astype(np.uint8))
    out = tmp_path / "entries.json"
    env = dict(os.environ, MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "stingnlp", "entries", str(png), "--target", "95,75", "--top", "3",
           "--workers", "1", "--out", str(out), "--plot", str(tmp_path / "entries.png")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert doc["format"] == "stingnlp.entries/1" and doc["ranked"][0]["rank"] == 1
    x, y, _ = doc["ranked"][0]["entry"]
    assert math.hypot(x - RIGHT_MOUTH[0], y - RIGHT_MOUTH[1]) < 4.0
    assert (tmp_path / "entries.png").stat().st_size > 0
    assert (tmp_path / "entries.paths" / doc["ranked"][0]["path_file"]).is_file()
    assert "pareto:" in proc.stdout and "certified:" in proc.stdout
    bad = subprocess.run(cmd[:-4] + ["--region-box", "10,10,5,20", "--out", str(out)], capture_output=True,
                         text=True, timeout=300, env=env)
    assert bad.returncode == 2 and "region: expected a box" in bad.stderr
