"""Path3D: resampling, frames, costs, the stingnlp.path3d/1 JSON and the CSV."""

import json
import math

import numpy as np
import pytest

from stingnlp.errors import InputError
from stingnlp.geometry3d import Pose3D, Target3D, as_pose3d, as_target3d
from stingnlp.path3d import CSV_HEADER, FORMAT, Path3D
from stingnlp.probe import Probe
from stingnlp.volume import Volume

#: Spline resampling of a polyline sampled every 0.05 mm: positions and κ to ≲ 1e-5 relative.
RESAMPLE_TOL = 1e-4


def helix_positions(r=15.0, c=4.0, turns=1.0, n=4000):
    u = np.linspace(0, 2 * math.pi * turns, n)
    return np.c_[r * np.cos(u), r * np.sin(u), c * u]


def test_from_positions_uniform_with_exact_frames():
    r, c = 15.0, 4.0
    p = Path3D.from_positions(helix_positions(r, c), ds=0.5)
    L = 2 * math.pi * math.hypot(r, c)
    assert p.length == pytest.approx(L, rel=1e-6)
    assert np.allclose(np.diff(p.s), p.ds) and p.ds <= 0.5
    chords = np.linalg.norm(np.diff(p.points, axis=0), axis=1)
    assert np.allclose(chords, p.ds, rtol=1e-3)
    assert np.allclose(np.linalg.norm(p.tangents, axis=1), 1.0)
    k = r / (r * r + c * c)
    assert np.allclose(p.kappa, k, rtol=RESAMPLE_TOL)
    inner = slice(5, -5)
    assert np.allclose(np.sum(p.curvature * p.tangents, axis=1), 0.0, atol=1e-9)
    assert np.allclose(p.kappa_rate[inner], k * c / (r * r + c * c), rtol=1e-2)


def test_resampled_keeps_the_curve():
    p = Path3D.from_positions(helix_positions(), ds=0.5)
    q = p.resampled(0.2)
    assert q.length == pytest.approx(p.length, rel=1e-6)
    assert q.ds <= 0.2
    # every new point lies on the old polyline's spline: compare at common arc lengths
    from scipy.interpolate import CubicSpline

    at_p = CubicSpline(q.s, q.points, axis=0)(p.s)
    assert np.max(np.linalg.norm(at_p - p.points, axis=1)) < RESAMPLE_TOL
    assert np.allclose(q.kappa, np.interp(q.s, p.s, p.kappa), rtol=1e-2)


def _free_volume():
    A = np.eye(4)
    A[:3, 3] = -30.0
    data = np.zeros((61, 61, 61), np.uint8)
    data[:, :, :20] = 102  # careful (risk 0.4) below z = -10
    return Volume.from_array(data, A)


def test_costs_of_a_straight_line():
    vol = _free_volume()
    s = np.linspace(0, 20, 41)
    P = np.c_[s - 10, 0 * s, 0 * s - 20]  # in the careful slab
    p = Path3D.from_frames(s, P, np.tile([1.0, 0, 0], (41, 1)), np.zeros((41, 3)))
    c = p.costs(vol)
    assert c["length"] == 20.0 and c["Ca"] == 0.0 and c["Ca_prime"] == 0.0 and c["max_kappa"] == 0.0
    assert c["risk"] == pytest.approx(0.4 * 20.0)
    assert c["min_clearance"] > 5


def test_costs_Ca_of_a_circle():
    vol = _free_volume()
    r = 20.0
    s = np.linspace(0, 30, 61)
    u = s / r
    P = np.c_[r * np.sin(u) - 10, r - r * np.cos(u) - 10, 0 * u]
    T = np.c_[np.cos(u), np.sin(u), 0 * u]
    K = np.c_[-np.sin(u), np.cos(u), 0 * u] / r
    c = Path3D.from_frames(s, P, T, K).costs(vol)
    assert c["Ca"] == pytest.approx(1 / r ** 2) and c["max_kappa"] == pytest.approx(1 / r)
    assert c["Ca_prime"] == pytest.approx(0.0, abs=1e-20) and c["max_kappa_rate"] < 1e-12


def _full_path():
    p = Path3D.from_positions(helix_positions(n=500), ds=0.5)
    return p.with_meta(method="test", start=Pose3D(*p.points[0], *p.tangents[0]),
                       target=Target3D(*p.points[-1], direction=tuple(p.tangents[-1]), cone=0.1),
                       probe=Probe(rmin=20.0), waived=("kappa_rate",))


def test_json_format_and_round_trip(tmp_path):
    p = _full_path()
    f = tmp_path / "p.json"
    p.save(f, valid=True, costs={"length": p.length})
    d = json.loads(f.read_text())
    for key in ("format", "units", "frame", "volume", "ds", "method", "points", "start", "target", "probe",
                "costs", "valid", "waived"):
        assert key in d, key
    assert d["format"] == FORMAT == "stingnlp.path3d/1" and d["frame"] == "RAS" and d["units"] == "mm"
    assert len(d["points"][0]) == 9 and len(d["start"]) == 6 and len(d["target"]) == 3
    assert d["waived"] == ["kappa_rate"] and d["valid"] is True
    q = Path3D.load(f)
    # full double precision: bit-identical after the round trip
    assert np.array_equal(q.points, p.points) and np.array_equal(q.curvature, p.curvature)
    assert np.array_equal(q.s, p.s) and q.start == p.start and q.target == p.target and q.probe == p.probe
    assert q.waived == p.waived and q.method == "test"


def test_csv_header_and_round_trip(tmp_path):
    p = _full_path()
    f = tmp_path / "p.csv"
    p.save_csv(f)
    assert f.read_text().splitlines()[0] == ",".join(CSV_HEADER) == "s,x,y,z,tx,ty,tz,kx,ky,kz"
    q = Path3D.load(f)
    assert np.array_equal(q.points, p.points) and np.array_equal(q.tangents, p.tangents)
    assert np.array_equal(q.curvature, p.curvature) and np.array_equal(q.s, p.s)


def test_bad_files_and_arrays(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"format": "stingnlp.path/1", "points": []}))
    with pytest.raises(InputError, match="stingnlp.path3d/1"):
        Path3D.load(f)
    g = tmp_path / "bad.csv"
    g.write_text("s,x,y,theta,kappa\n0,0,0,0,0\n")
    with pytest.raises(InputError, match="header"):
        Path3D.load(g)
    with pytest.raises(InputError, match="finite"):
        Path3D.from_positions([[0, 0, 0], [np.nan, 0, 0]], ds=0.5)
    with pytest.raises(InputError, match="increasing"):
        Path3D.from_frames([0, 0], np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="ds"):
        Path3D.from_positions([[0, 0, 0], [1, 0, 0]], ds=0.0)


# ---------------------------------------------------------------------------- poses and targets
def test_pose_normalised_and_bad_directions():
    p = Pose3D(1, 2, 3, 0, 3, 4)
    assert np.allclose(p.direction, [0, 0.6, 0.8]) and p.to_list() == [1.0, 2.0, 3.0, 0.0, 0.6, 0.8]
    for bad in ((0, 0, 0), (math.nan, 1, 0), (math.inf, 0, 0)):
        with pytest.raises(InputError, match="start direction"):
            Pose3D(0, 0, 0, *bad)
    with pytest.raises(InputError, match="start.x"):
        Pose3D(math.nan, 0, 0, 1, 0, 0)
    with pytest.raises(InputError, match="target direction"):
        Target3D(0, 0, 0, direction=(0, 0, 0))
    with pytest.raises(InputError, match="cone"):
        Target3D(0, 0, 0, cone=0.2)
    with pytest.raises(InputError, match="half-angle"):
        Target3D(0, 0, 0, direction=(1, 0, 0), cone=4.0)
    with pytest.raises(InputError, match="6 numbers"):
        as_pose3d((1, 2, 0.5))  # a 2-D pose where a 3-D one is wanted
    with pytest.raises(InputError, match="3 numbers"):
        as_target3d((1, 2))


def test_target_arrival_modes():
    free = Target3D(0, 0, 0)
    assert free.direction_ok([0, 1, 0]) and not free.has_direction
    fixed = Target3D(0, 0, 0, direction=(0, 0, 2))
    assert fixed.direction == (0.0, 0.0, 1.0) and fixed.direction_ok([0, 0, 1]) and not fixed.direction_ok([0, 0.1, 1])
    cone = Target3D(0, 0, 0, direction=(0, 0, 1), cone=0.2)
    assert cone.direction_ok([0, math.sin(0.19), math.cos(0.19)]) and not cone.direction_ok([0, math.sin(0.25), math.cos(0.25)])


def test_costs_are_a_dict_like_2d_and_callable():
    from stingnlp.result import PlanResult, Status

    vol = _free_volume()
    p = _full_path()
    assert dict(p.costs) == {}
    computed = p.costs(vol)
    q = p.with_costs(computed)
    assert q.costs["length"] == pytest.approx(p.length) and q.costs(vol) == computed
    r = PlanResult(Status.SOLVED, q, None, "test")
    assert "length=" in repr(r) and r.costs["risk"] == computed["risk"]
