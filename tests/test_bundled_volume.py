"""The bundled volume maps/mni_brain.nii.gz and its sidecar, checked with stingnlp's own
Volume (independently of the builder, maps/build_volume.py): format, frame, size, and
that every case is what its sidecar says (straight line blocked or free, target free,
entry on the surface pointing inwards)."""

from __future__ import annotations

import json

import nibabel as nib
import numpy as np
import pytest

from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.volume import Volume

from conftest import MAPS

VOLUME = MAPS / "mni_brain.nii.gz"
SIDE = json.loads((MAPS / "mni_brain.json").read_text())
#: Size budget for a committed volume (bytes).
MAX_BYTES = 1_000_000
#: Step (mm) for sampling straight lines against the clearance field.
STEP = 0.1


@pytest.fixture(scope="module")
def vol():
    return Volume.from_nifti(VOLUME)


def line(p0, p1, skip):
    L = np.linalg.norm(p1 - p0)
    s = np.arange(skip, L, STEP)
    return p0 + np.outer(s / L, p1 - p0)


def test_file_format_and_frame():
    img = nib.load(str(VOLUME))
    assert VOLUME.stat().st_size <= MAX_BYTES
    data = np.asarray(img.dataobj)
    assert data.dtype == np.uint8 and data.ndim == 3 and tuple(data.shape) == tuple(SIDE["shape"])
    assert set(np.unique(data).tolist()) == {0, 51, 102, 153, 204, 255}
    aff, code = img.get_sform(coded=True)
    assert code > 0 and np.allclose(aff, SIDE["affine"])
    # MNI mm: voxel (i, j, k) of the crop at x = i + crop_i0 - 98 etc. (the 1 mm template's frame)
    assert np.allclose(aff[:3, :3], np.eye(3))
    assert np.allclose(aff[:3, 3], [SIDE["crop"]["i"][0] - 98, SIDE["crop"]["j"][0] - 134, SIDE["crop"]["k"][0] - 72])
    assert SIDE["format"] == "stingnlp.volume/1" and SIDE["volume"] == VOLUME.name and SIDE["frame"] == "RAS"


def test_left_right_symmetric_template(vol):
    """The 2009a symmetric template: the avoid region is (nearly) mirror-symmetric in x = 0."""
    lo, hi = vol.bounds
    pts = np.stack(np.meshgrid(np.arange(2.0, 60.0, 3.0), np.arange(lo[1] + 5, hi[1] - 5, 3.0),
                               np.arange(lo[2] + 5, hi[2] - 5, 3.0), indexing="ij"), -1).reshape(-1, 3)
    mirror = pts * [-1.0, 1.0, 1.0]
    assert np.mean(vol.in_avoid(pts) == vol.in_avoid(mirror)) > 0.97


@pytest.mark.parametrize("case", SIDE["cases"], ids=lambda c: c["name"])
def test_case_geometry(vol, case):
    start, target = Pose3D(*case["start"]), Target3D(*case["target"])
    vol.check_query(start, target)              # inside, start not in avoid, pointing inwards, target free
    assert np.isclose(np.linalg.norm(case["start"][3:]), 1.0, atol=1e-5)
    # the entry is on the brain surface: 'avoid' connected to the outside within 4 mm behind it
    behind = start.position - np.linspace(0.5, 4.0, 8)[:, None] * start.direction
    assert vol.in_avoid(behind).any()
    clear = vol.clearance(line(start.position, target.position, skip=case["probe_diameter"]))
    assert bool((clear <= 0).any()) == case["check"]["straight_line_blocked"]
    if case["feasible"]:
        assert vol.clearance(target.position) >= 2.0


def test_default_case(vol):
    d = SIDE["default_case"]
    assert d == {k: v for k, v in SIDE["cases"][0].items() if k != "name"} and SIDE["cases"][0]["name"] == "default"
    assert d["feasible"] and d["rmin"] == 35.0 and d["check"]["straight_line_blocked"]
    start, target = np.array(d["start"]), np.array(d["target"])
    assert start[2] > 70 and start[5] < -0.9                 # superior entry, heading down
    assert d["check"]["straight_line_crosses_lateral_ventricle_mm"] >= 5.0
    # the blocked stretch of the straight line lies in deep 'avoid' (the ventricle), not at the surface
    pts = line(start[:3], target, skip=2.0)
    inside = pts[vol.in_avoid(pts)]
    assert len(inside) and np.all(np.abs(inside[:, 0]) < 30) and np.all(inside[:, 2] > 5) and np.all(inside[:, 2] < 40)
    names = {c["name"] for c in SIDE["cases"]}
    assert {"straight_superior_left", "curved_r50_right", "infeasible_sharp_turn"} <= names
    assert [c["feasible"] for c in SIDE["cases"]].count(False) == 1
