"""The 3-D branch of ``stingnlp plan`` (CONVENTIONS "3-D command line"): dispatch on the
map's file, bad input (exit 2), no path (exit 3), the files written.

Most runs call :func:`stingnlp.cli.main` in-process with a stub planner (a straight
line from the start along its direction), on small synthetic volumes written with
nibabel: a 40 mm cube at 1 mm, ``avoid`` on its faces, free inside.  One run goes
through ``python -m stingnlp`` on the bundled volume with a real 3-D planner.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys

import nibabel as nib
import numpy as np
import pytest

from stingnlp import cli, cli3d
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.probe import Probe
from stingnlp.result import PlanResult, Status
from stingnlp.validate3d import validate3d
from stingnlp.volume import Volume

from conftest import MAPS

N = 40                              #: voxels per side of the synthetic cube (1 mm)
START = "3,20,20,1,0,0"            #: on the inner face, pointing +x
TARGET = "30,20,20"
CALLS = []                          #: queries the stub planner received


def plan_stub(volume, probe, start, target, *, initial=None, rng=None, ds=0.5, options=None):
    """Straight line from the start along its direction to the target's projection on it."""
    CALLS.append((start, target))
    p0, d = start.position, start.direction
    L = float((target.position - p0) @ d)
    n = max(2, int(math.ceil(L / ds)) + 1)
    s = np.linspace(0.0, L, n)
    pts = p0 + s[:, None] * d
    path = Path3D(s, pts, np.tile(d, (n, 1)), np.zeros((n, 3)), method="stub3d", start=start, target=target,
                  probe=probe)
    return PlanResult(Status.SOLVED, path, None, "stub3d", timings={"stub": 0.0})


def plan_nothing(volume, probe, start, target, **kw):
    return PlanResult(Status.NO_PATH, None, None, "none3d", message="the stub never finds one")


def plan_through_wall(volume, probe, start, target, **kw):
    """A 'solved' path that stops 5 mm short of the target: the CLI must refuse it (validator)."""
    res = plan_stub(volume, probe, start, Target3D(*(target.position - 5.0 * start.direction)))
    return PlanResult(Status.SOLVED, res.path, None, "bad3d")


@pytest.fixture(autouse=True)
def stubs(monkeypatch):
    from stingnlp.planners import registry

    stub_fns = {"stub3d": plan_stub, "none3d": plan_nothing, "bad3d": plan_through_wall}
    for name, fn in stub_fns.items():           # 3-D methods of the registry, planned by the stubs here
        monkeypatch.setitem(registry._METHODS, name, registry.MethodSpec(name, (), fn.__name__, "stub (tests)",
                                                                         (), (3,)))
    real_get = registry.get
    monkeypatch.setattr(registry, "get", lambda m: stub_fns[m] if m in stub_fns else real_get(m))
    CALLS.clear()


def cube(value=0, shape=(N, N, N)):
    a = np.full(shape, value, np.uint8)
    a[0], a[-1], a[:, 0], a[:, -1], a[:, :, 0], a[:, :, -1] = 255, 255, 255, 255, 255, 255
    return a


def write_volume(tmp_path, data, name="head.nii.gz", affine=None, sidecar=None):
    f = tmp_path / name
    nib.save(nib.Nifti1Image(np.asarray(data), np.eye(4) if affine is None else affine), str(f))
    if sidecar is not None:
        (tmp_path / (name.split(".")[0] + ".json")).write_text(json.dumps(sidecar))
    return f


def run_main(capsys, *args):
    rc = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_bad(rc, err, *words):
    assert rc == 2, err
    lines = [l for l in err.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("stingnlp: error:"), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, err)


# ---------------------------------------------------------------------------- dispatch
def test_dispatch_by_suffix():
    assert cli3d.wants_3d(["plan", "head.nii.gz", "--out", "p.json"])
    assert cli3d.wants_3d(["plan", "--out", "p.json", "--method", "stub3d", "HEAD.NII"])
    assert cli3d.wants_3d(["plan", "--start=1,2,3,0,0,1", "head.nii"])
    assert not cli3d.wants_3d(["plan", "maps/coronal.png", "--out", "p.nii.gz"])
    assert not cli3d.wants_3d(["plan", "--out", "p.nii.gz", "maps/coronal.png"])
    assert not cli3d.wants_3d(["--help"])
    assert not cli3d.wants_3d([])


def test_methods_listed_in_help(capsys):
    with pytest.raises(SystemExit):
        cli3d.build_parser().parse_args(["plan", "--help"])
    out = capsys.readouterr().out
    for m in ("rgrrt3d", "smooth3d", "--slicer", "--target-direction", "X,Y,Z,DX,DY,DZ"):
        assert m in out


# ---------------------------------------------------------------------------- success
def test_plan_writes_valid_path3d(tmp_path, capsys):
    vol = write_volume(tmp_path, cube())
    out, csv_f, mrk, png = (tmp_path / n for n in ("p.json", "p.csv", "p.mrk.json", "p.png"))
    rc, stdout, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "stub3d",
                               "--ds", "0.5", "--out", out, "--csv", csv_f, "--slicer", mrk, "--plot", png)
    assert rc == 0, err
    d = json.loads(out.read_text())
    assert d["format"] == "stingnlp.path3d/1" and d["frame"] == "RAS" and d["valid"] is True
    assert d["volume"] == "head.nii.gz" and d["method"] == "stub3d"
    assert d["start"] == [3.0, 20.0, 20.0, 1.0, 0.0, 0.0] and d["target"] == [30.0, 20.0, 20.0]
    assert d["probe"] == {"rmin": 35.0, "diameter": 2.0, "kappa_rate_max": 0.002}
    assert abs(d["costs"]["length"] - 27.0) < 1e-9 and len(d["points"][0]) == 9
    # the written path passes the validator again, read back from the file
    p = Path3D.load(str(out))
    v = Volume.from_nifti(str(vol))
    assert validate3d(p, v, Probe(35.0), Pose3D(3, 20, 20, 1, 0, 0), Target3D(30, 20, 20), ds=0.5).ok
    with open(csv_f) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["s", "x", "y", "z", "tx", "ty", "tz", "kx", "ky", "kz"] and len(rows) == len(d["points"]) + 1
    m = json.loads(mrk.read_text())
    assert [mk["type"] for mk in m["markups"]] == ["Curve", "Fiducial"]
    assert png.stat().st_size > 10_000
    assert "length:" in stdout and "wrote:" in stdout
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".stingnlp-")]


def test_default_case_from_sidecar_and_flags_win(tmp_path, capsys):
    side = {"default_case": {"start": [3, 20, 20, 1, 0, 0], "target": [25, 20, 20], "rmin": 50.0},
            "cases": [{"name": "short", "start": [3, 20, 20, 1, 0, 0], "target": [12, 20, 20]}]}
    vol = write_volume(tmp_path, cube(), sidecar=side)
    out = tmp_path / "p.json"
    rc, _, err = run_main(capsys, "plan", vol, "--method", "stub3d", "--out", out)
    assert rc == 0, err
    d = json.loads(out.read_text())
    assert d["target"] == [25.0, 20.0, 20.0] and d["probe"]["rmin"] == 50.0 and d["case"] == "default"
    rc, _, err = run_main(capsys, "plan", vol, "--method", "stub3d", "--case", "short", "--rmin", "40", "--out", out)
    assert rc == 0, err
    d = json.loads(out.read_text())
    assert d["target"] == [12.0, 20.0, 20.0] and d["probe"]["rmin"] == 40.0


# ---------------------------------------------------------------------------- bad input: exit 2
def test_2d_image_with_3d_start(tmp_path, capsys):
    rc, _, err = run_main(capsys, "plan", MAPS / "coronal.png", "--start=12,52,0.4,0,0,1", "--target=48,94",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "--start", "X,Y,THETA")


def test_volume_with_2d_start(tmp_path, capsys):
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "plan", vol, "--start=3,20,0", "--target=30,20", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "--start", "X,Y,Z,DX,DY,DZ", "3-D volume")
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", "--target=30,20", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "--target", "X,Y,Z")
    assert not CALLS and not (tmp_path / "p.json").exists()


def test_4d_volume(tmp_path, capsys):
    vol = write_volume(tmp_path, np.stack([cube(), cube()], axis=-1))
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "3-D")


@pytest.mark.parametrize("direction", ["0,0,0", "nan,0,1", "1,inf,0"])
def test_zero_or_nan_direction(tmp_path, capsys, direction):
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "plan", vol, f"--start=3,20,20,{direction}", f"--target={TARGET}",
                          "--method", "stub3d", "--out", tmp_path / "p.json")
    assert_bad(rc, err, "direction")
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}",
                          f"--target-direction={direction}", "--method", "stub3d", "--out", tmp_path / "p.json")
    assert_bad(rc, err, "direction")
    assert not CALLS


@pytest.mark.parametrize("start, target, words", [
    ("-5,20,20,1,0,0", TARGET, ("start", "inside the volume")),
    (START, "30,20,60", ("target", "inside the volume")),
    ("0,20,20,1,0,0", TARGET, ("start", "avoid")),
    (START, "39,20,20", ("target", "avoid")),
    (START, "37.5,20,20", ("target", "margin")),
    ("1,20,20,-1,0,0", TARGET, ("start", "direction")),
])
def test_start_or_target_outside_or_in_avoid(tmp_path, capsys, start, target, words):
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "plan", vol, f"--start={start}", f"--target={target}", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, *words)
    assert not CALLS


@pytest.mark.parametrize("args, words", [
    (("--method", "nope"), ("--method", "rgrrt3d")),
    (("--case", "nope"), ("--case",)),
    (("--ds", "0"), ("--ds",)),
    (("--ds", "nan"), ("--ds",)),
    (("--rmin", "-1"), ("rmin",)),
    (("--seed", "-3"), ("--seed",)),
    (("--target-cone", "0.3"), ("--target-cone", "--target-direction")),
    (("--plot", "x.nope"), ("--plot",)),
])
def test_bad_flags(tmp_path, capsys, args, words):
    vol = write_volume(tmp_path, cube(), sidecar={"default_case": {"start": [3, 20, 20, 1, 0, 0],
                                                                    "target": [30, 20, 20]}})
    args = tuple(str(tmp_path / a) if a == "x.nope" else a for a in args)
    rc, _, err = run_main(capsys, "plan", vol, "--method", "stub3d", *args, "--out", tmp_path / "p.json")
    assert_bad(rc, err, *words)


def test_missing_file_and_sidecar(tmp_path, capsys):
    rc, _, err = run_main(capsys, "plan", tmp_path / "none.nii.gz", "--out", tmp_path / "p.json")
    assert_bad(rc, err, "no such file")
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "plan", vol, "--method", "stub3d", "--out", tmp_path / "p.json")
    assert_bad(rc, err, "sidecar", "default_case")
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", "--method", "stub3d", "--out", tmp_path / "p.json")
    assert_bad(rc, err, "both")


def test_select_on_a_volume_is_bad_input(tmp_path, capsys):
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "select", vol, "--out", tmp_path / "p.json")
    assert_bad(rc, err, "select")


# ---------------------------------------------------------------------------- no path: exit 3
def test_all_avoid_volume_is_bad_input_as_in_2d(tmp_path, capsys):
    vol = write_volume(tmp_path, np.full((N, N, N), 255, np.uint8))
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "volume", "free space")
    assert not (tmp_path / "p.json").exists() and not CALLS


def test_planner_without_path_is_exit_3(tmp_path, capsys):
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "none3d",
                          "--out", tmp_path / "p.json", "--csv", tmp_path / "p.csv")
    assert rc == 3 and "no valid path found by none3d" in err
    assert not (tmp_path / "p.json").exists() and not (tmp_path / "p.csv").exists()


def test_time_limit_spent_before_any_solve_is_exit_3(tmp_path, capsys):
    vol, out = write_volume(tmp_path, cube()), tmp_path / "p.json"
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "nlp",
                          "--time-limit", "1e-9", "--out", out)
    assert rc == 3 and "time limit of 1e-09 s reached" in err and not out.exists(), err
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "nlp",
                          "--time-limit=-1", "--out", out)
    assert_bad(rc, err, "time_limit")


def test_invalid_planner_path_is_never_written(tmp_path, capsys):
    vol = write_volume(tmp_path, cube())
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "bad3d",
                          "--out", tmp_path / "p.json")
    assert rc == 3 and "fails the validator" in err
    assert not (tmp_path / "p.json").exists()


def test_no_avoid_at_all_is_fine(tmp_path, capsys):
    """A volume without any 'avoid' voxel: only the outside is avoid, the straight line works."""
    vol = write_volume(tmp_path, np.zeros((N, N, N), np.uint8))
    rc, _, err = run_main(capsys, "plan", vol, "--start=0,20,20,1,0,0", f"--target={TARGET}", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert rc == 0, err


# ---------------------------------------------------------------------------- bundled volume, real planner
def test_bundled_volume_default_case_subprocess(tmp_path):
    """``python -m stingnlp plan maps/mni_brain.nii.gz`` with the first available 3-D planner."""
    method = next((m for m in cli3d.DEFAULT_METHODS if cli3d.is_available(m)), None)
    if method is None:
        pytest.skip("no 3-D planner available")
    out = tmp_path / "p.json"
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("STINGNLP_DEBUG", None)
    r = subprocess.run([sys.executable, "-m", "stingnlp", "plan", str(MAPS / "mni_brain.nii.gz"),
                        "--case", "straight_superior_left", "--method", method, "--out", str(out)],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    side = json.loads((MAPS / "mni_brain.json").read_text())
    case = next(c for c in side["cases"] if c["name"] == "straight_superior_left")
    assert d["valid"] and d["target"] == case["target"]
    assert np.allclose(d["start"], case["start"], atol=1e-5)
    # the straight case: a path no longer than the straight line plus 1 %
    assert d["costs"]["length"] <= 1.01 * case["check"]["distance_mm"] + 0.5


def test_2d_nifti_and_shear_affine_are_bad_input(tmp_path, capsys):
    flat = write_volume(tmp_path, np.zeros((N, N), np.uint8), name="flat.nii.gz")
    rc, _, err = run_main(capsys, "plan", flat, f"--start={START}", f"--target={TARGET}", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "volume")
    shear = np.eye(4)
    shear[0, 1] = 0.5
    sh = write_volume(tmp_path, cube(), name="shear.nii.gz", affine=shear)
    rc, _, err = run_main(capsys, "plan", sh, f"--start={START}", f"--target={TARGET}", "--method", "stub3d",
                          "--out", tmp_path / "p.json")
    assert_bad(rc, err, "shear")
    assert not CALLS


def test_target_direction_is_checked_by_the_validator(tmp_path, capsys):
    """The stub arrives along +x: accepted for that arrival direction (and within a cone
    around a direction 0.3 rad off), refused (exit 3) for a perpendicular one."""
    vol = write_volume(tmp_path, cube())
    out = tmp_path / "p.json"
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--target-direction=2,0,0",
                          "--method", "stub3d", "--out", out)
    assert rc == 0, err
    assert json.loads(out.read_text())["target_direction"] == [1.0, 0.0, 0.0]
    off = f"{math.cos(0.3)},{math.sin(0.3)},0"
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", f"--target-direction={off}",
                          "--target-cone", "0.35", "--method", "stub3d", "--out", out)
    assert rc == 0, err
    out.unlink()
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--target-direction=0,1,0",
                          "--method", "stub3d", "--out", out)
    assert rc == 3 and "fails the validator" in err and not out.exists()


@pytest.mark.parametrize("flag, target", [("--out", "volume"), ("--slicer", "volume"), ("--csv", "sidecar"),
                                          ("--plot", "out")])
def test_outputs_never_replace_inputs_or_each_other(tmp_path, capsys, flag, target):
    """As in 2-D (issue 8): an output that is the volume, its sidecar or another output is
    bad input, and nothing is written or replaced."""
    vol = write_volume(tmp_path, cube(), sidecar={"cases": []})
    side = tmp_path / "head.json"
    before = {f: f.read_bytes() for f in (vol, side)}
    out = tmp_path / "p.json"
    files = {"--out": out, "--csv": tmp_path / "p.csv", "--plot": tmp_path / "p.png", "--slicer": tmp_path / "p.mrk.json"}
    files[flag] = {"volume": vol, "sidecar": side, "out": out}[target]
    args = [a for k, f in files.items() for a in (k, f)]
    rc, _, err = run_main(capsys, "plan", vol, f"--start={START}", f"--target={TARGET}", "--method", "stub3d", *args)
    assert_bad(rc, err, flag)
    assert {f: f.read_bytes() for f in (vol, side)} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.json", "head.nii.gz"]
