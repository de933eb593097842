"""Entry-point search in 3-D (stingnlp.entries3d): on a small synthetic volume an obvious
best entry is found, a region that excludes it yields the next best, the screening bound
is a lower bound, bad input is an InputError / exit 2, and the command line writes valid
outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.entries import search_entries
from stingnlp.entries3d import FIELD_SLACK_3D, candidates3d, surface3d, turn_line_guess
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.validate3d import validate3d
from stingnlp.volume import Volume

#: A 40³ mm volume at 1 mm: a cubic brain [4, 36)³ of 'dangerous' tissue with two
#: accessible channels to the target: from the +x face (13 mm, the obvious best) and from
#: the +y face (15 mm).
N = 40
LO, HI = 4, 36
TARGET = (22.0, 20.0, 16.0)
HALF = 3
#: Tolerance of the bound check (the 3-D bound already takes FIELD_SLACK_3D off).
BOUND_TOL = 0.01
PROBE = sn.Probe(rmin=20.0, diameter=2.0, kappa_rate_max=0.01)


def channel_data() -> np.ndarray:
    g = np.full((N, N, N), 255, np.uint8)
    g[LO:HI, LO:HI, LO:HI] = 204
    x, y, z = (int(v) for v in TARGET)
    g[x - HALF: HI, y - HALF: y + HALF + 1, z - HALF: z + HALF + 1] = 0       # +x channel
    g[x - HALF: x + HALF + 1, y - HALF: HI, z - HALF: z + HALF + 1] = 0       # +y channel
    return g


@pytest.fixture(scope="module")
def volume():
    return Volume.from_array(channel_data(), np.eye(4), probe_diameter=PROBE.diameter, name="channels")


@pytest.fixture(scope="module")
def best_search(volume):
    return search_entries(volume, PROBE, TARGET, top=3, workers=1)


def _valid(volume, rec):
    path = Path3D.from_json(rec["path"])
    doc = rec["path"]
    return validate3d(path, volume, PROBE, Pose3D(*doc["start"]), Target3D(*doc["target"]), ds=doc["ds"]).ok


def test_surface_normals_point_inwards(volume):
    pts, normals = surface3d(volume)
    c = np.full(3, 0.5 * (LO + HI - 1))
    assert len(pts) > 4000          # six faces of 32² voxels, minus the closed edges
    inward = np.linalg.norm(pts + 3 * normals - c, axis=1) < np.linalg.norm(pts - c, axis=1)
    assert inward.all()
    cand = candidates3d(volume, max_angle=0.3)
    assert np.allclose(np.linalg.norm(np.column_stack([cand["dx"], cand["dy"], cand["dz"]]), axis=1), 1.0)
    assert cand["angle"].max() <= 0.3 + 1e-9 and len(cand["x"]) > len(pts)


def test_turn_line_guess_is_curvature_bounded():
    start = Pose3D(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    g = turn_line_guess(start, Target3D(30.0, 25.0, 5.0), 20.0, ds=0.5)
    assert g is not None and np.linalg.norm(g.points[-1] - [30.0, 25.0, 5.0]) < 1e-6
    assert np.allclose(g.tangents[0], [1.0, 0.0, 0.0], atol=1e-2)
    assert np.max(np.linalg.norm(g.curvature, axis=1)) <= 1.0 / 20.0 * 1.05
    assert turn_line_guess(start, Target3D(0.0, 5.0, 0.0), 20.0) is None          # inside every circle


def test_obvious_best_entry_is_found(volume, best_search):
    best = best_search.best
    assert best is not None and best_search.certified
    x, y, z, dx, dy, dz = best["entry"]
    assert x >= HI - 1.5 and abs(y - TARGET[1]) <= HALF and abs(z - TARGET[2]) <= HALF
    assert dx < -0.95
    assert best["length"] == pytest.approx(x - TARGET[0], abs=1.0)
    for r in best_search.ranked:
        assert _valid(volume, r["record"])
        assert r["objective"] >= r["bound"] * (1 - BOUND_TOL)
    doc = best_search.to_json_dict()
    assert doc["format"] == "stingnlp.entries/1" and doc["n_candidates"] > 4000 and doc["target"] == list(TARGET)
    assert doc["screened_subset"] == "kept" and len(doc["screened"]["x"]) == doc["n_kept"]
    assert 1 in doc["pareto"]


def test_a_region_that_excludes_it_finds_the_next_best(volume, best_search):
    res = search_entries(volume, PROBE, TARGET, region=(0.0, 0.0, 0.0, HI - 4.0, float(N), float(N)), top=2,
                         workers=1)
    best = res.best
    assert best is not None
    x, y, z, _, dy, _ = best["entry"]
    assert y >= HI - 1.5 and abs(x - TARGET[0]) <= HALF and abs(z - TARGET[2]) <= HALF and dy < -0.95
    assert best["objective"] > best_search.best["objective"]
    assert _valid(volume, best["record"])
    # a voxel mask gives the same candidates as the box
    ii = np.indices(volume.shape)[0]
    mask = ii <= HI - 4.0
    a = candidates3d(volume, region=mask)
    b = candidates3d(volume, region=(0.0, 0.0, 0.0, HI - 4.0, float(N), float(N)))
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["dz"], b["dz"])


@pytest.mark.parametrize("target, match", [((1.0, 1.0, 1.0), "target: expected a point in free space"),
                                           ((80.0, 0.0, 0.0), "target: expected a point inside the volume")])
def test_bad_target(volume, target, match):
    with pytest.raises(sn.InputError, match=match):
        search_entries(volume, PROBE, target)


def test_bad_region(volume):
    with pytest.raises(sn.InputError, match="region: expected some brain surface"):
        search_entries(volume, PROBE, TARGET, region=(15.0, 15.0, 15.0, 25.0, 25.0, 25.0))
    with pytest.raises(sn.InputError, match="region: expected a box"):
        search_entries(volume, PROBE, TARGET, region=(10.0, 10.0, 10.0, 5.0, 20.0, 20.0))
    with pytest.raises(sn.InputError, match="region: expected a mask"):
        search_entries(volume, PROBE, TARGET, region=np.ones((3, 3, 3), bool))
    with pytest.raises(sn.InputError, match="top"):
        search_entries(volume, PROBE, TARGET, top=0)


def _write_volume(tmp_path):
    import nibabel as nib

    f = tmp_path / "channels.nii.gz"
    nib.save(nib.Nifti1Image(channel_data(), np.eye(4)), str(f))
    return f


def test_cli_entries3d(tmp_path, capsys):
    from stingnlp.cli import main

    f = _write_volume(tmp_path)
    out, png = tmp_path / "e.json", tmp_path / "e.png"
    argv = ["entries", str(f), f"--target={TARGET[0]},{TARGET[1]},{TARGET[2]}", "--rmin", "20",
            "--kappa-rate-max", "0.01", "--top", "2", "--workers", "1", "--out", str(out), "--plot", str(png)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "pareto:" in text and "certified:" in text
    doc = json.loads(out.read_text())
    assert doc["format"] == "stingnlp.entries/1" and doc["ranked"] and png.stat().st_size > 0
    first = doc["ranked"][0]
    assert first["entry"][0] >= HI - 1.5
    paths = tmp_path / "e.paths"
    path_doc = json.loads((paths / first["path_file"]).read_text())
    assert path_doc["format"] == "stingnlp.path3d/1" and path_doc["valid"] is True
    mrk = json.loads((paths / first["path_file"].replace(".path.json", ".mrk.json")).read_text())
    assert mrk["markups"][0]["type"] == "Curve" and mrk["markups"][0]["coordinateSystem"] == "LPS"
    vol = Volume.from_nifti(str(f), probe_diameter=2.0)
    assert validate3d(Path3D.load(paths / first["path_file"]), vol, PROBE, Pose3D(*path_doc["start"]),
                      Target3D(*path_doc["target"])).ok


@pytest.mark.parametrize("extra, match", [(["--target=1,1,1"], "target: expected a point in free space"),
                                          (["--target=80,0,0"], "inside the volume"),
                                          (["--target=22,20,16", "--region-box=15,15,15,25,25,25"], "region"),
                                          (["--target=22,20"], "X,Y,Z")])
def test_cli_entries3d_bad_input(tmp_path, capsys, extra, match):
    from stingnlp.cli import main

    f = _write_volume(tmp_path)
    out = tmp_path / "e.json"
    assert main(["entries", str(f), *extra, "--rmin", "20", "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err and not out.exists()


def test_cost_to_go_in_3d_is_the_weighted_distance():
    from stingnlp.planners.cost_to_go import DEFAULT_WEIGHTS, cost_to_go

    g = np.full((N, N, N), 255, np.uint8)
    g[LO:HI, LO:HI, LO:HI] = 0                          # accessible: cost α per mm
    vol = Volume.from_array(g, np.diag([1.0, 1.5, 1.0, 1.0]), probe_diameter=PROBE.diameter)
    target = vol.voxel_to_world([20, 20, 20])
    T = cost_to_go(vol, target)
    for ijk in ([30, 20, 20], [20, 28, 20], [26, 26, 14], [30, 30, 30], [12, 27, 28]):
        d = np.linalg.norm(vol.voxel_to_world(ijk) - target)
        ratio = T[tuple(ijk)] / (DEFAULT_WEIGHTS[0] * d)
        assert 0.97 < ratio and (1 - FIELD_SLACK_3D) * ratio <= 1.0     # the slack keeps the bound below
    assert np.isinf(T[0, 0, 0]) and T[20, 20, 20] < 0.5
