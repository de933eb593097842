"""The hard 3-D benchmark cases follow their documented rule (benchmarks/cases3d.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import cases3d  # noqa: E402

from stingnlp.planners.arcs3d import reachable  # noqa: E402
from stingnlp.volume import Volume  # noqa: E402


@pytest.fixture(scope="module")
def vol():
    return Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)


def test_hard_cases_are_appended_and_the_old_ones_kept():
    cases = cases3d.load()
    origins = [c["origin"] for c in cases]
    first_hard = origins.index("hard")
    assert first_hard == 27 and set(origins[first_hard:]) == {"hard"}     # appended after the 27 frozen ones
    assert [c["name"] for c in cases[:3]] == ["sidecar_default", "sidecar_straight_superior_left",
                                              "sidecar_curved_r50_right"]
    hard = cases[first_hard:]
    assert {c["rmin"] for c in hard} == {80.0, 50.0} and sum(c["rmin"] == 80.0 for c in hard) >= 4


def test_hard_cases_follow_the_rule(vol):
    hard = [c for c in cases3d.load() if c["origin"] == "hard"]
    interior = vol.avoid & ~cases3d._exterior_avoid(vol)
    for c in hard:
        p, t, q = np.array(c["start"][:3]), np.array(c["start"][3:]), np.array(c["target"])
        i, j, k = np.rint(vol.world_to_voxel(q)).astype(int)
        assert vol.levels[i, j, k] == cases3d.DANGEROUS                       # a deep grey nucleus
        assert float(vol.clearance(q[None])[0]) >= cases3d.HARD_TARGET_CLEARANCE - 1e-6
        assert p[0] * q[0] > 0 and min(abs(p[0]), abs(q[0])) >= cases3d.HARD_SAME_SIDE_MM
        assert t[2] <= -cases3d.HARD_MIN_DOWN + 1e-6
        assert cases3d.HARD_DIST_RANGE[0] <= np.linalg.norm(q - p) <= cases3d.HARD_DIST_RANGE[1]
        assert bool(reachable(p, t, q, c["rmin"]))
        line = np.rint(vol.world_to_voxel(cases3d._segment(p, q))).astype(int)
        assert interior[line[:, 0], line[:, 1], line[:, 2]].any()             # the straight line crosses a ventricle
        assert c["behind_ventricle"]


def test_hard_cases_regenerate_to_the_frozen_file(vol):
    frozen = [c for c in cases3d.load() if c["origin"] == "hard"]
    assert cases3d.hard_cases(vol) == frozen
