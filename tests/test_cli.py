"""The command line end to end, in subprocesses (README "Conventions in brief": flags, files, exit codes).

Synthetic maps from ``conftest.skull_map`` are written to ``tmp_path`` as PNGs: a
150 × 150 px head at 1 mm/px; the start pose (6, 75, 0) lies just inside the skull on
the left, heading +x into the brain.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path as FsPath

import cv2
import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners import registry

from conftest import MAPS, skull_map

#: Seconds any single CLI run may take here (the planners' own budgets are ~2 s).
TIMEOUT = 120
START = "6,75,0"
TARGET = "110,75"


def run(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("STINGNLP_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "stingnlp", *map(str, args)], capture_output=True, text=True,
                          timeout=TIMEOUT, env=env, cwd=cwd)


def write_map(tmp_path, name="head.png", **kw) -> FsPath:
    f = tmp_path / name
    assert cv2.imwrite(str(f), skull_map(**kw))
    return f


@pytest.fixture
def head(tmp_path):
    return write_map(tmp_path, blob=(75.0, 40.0, 8.0))


def assert_one_error_line(proc, code, *fragments):
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(err) == 1, proc.stderr
    assert err[0].startswith("stingnlp: error: "), err[0]
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in err[0], err[0]


def load_and_validate(out, cs, *, ds=0.5, check_kappa_rate=True):
    d = json.loads(FsPath(out).read_text())
    path = sn.Path.load(out)
    probe = sn.Probe(**d["probe"])
    target = sn.Target(*d["target"], heading=d.get("target_heading"))
    rep = sn.validate(path, cs, probe, d["start"], target, ds=ds, check_kappa_rate=check_kappa_rate)
    return d, path, rep


# ---------------------------------------------------------------------- exit 0
def test_plan_writes_a_valid_path(head, tmp_path):
    out, csv_out, png = tmp_path / "p.json", tmp_path / "p.csv", tmp_path / "p.png"
    proc = run("plan", head, "--start", START, "--target", TARGET, "--out", out, "--csv", csv_out, "--plot", png)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    for word in ("method:", "status:", "solved", "length:", "min clearance:", "risk:", "max |κ|:", "max |κ'|:", "time:"):
        assert word in proc.stdout
    cs = sn.ConfigurationSpace.from_image(head)
    d, path, rep = load_and_validate(out, cs)
    assert rep.ok, str(rep)
    assert d["format"] == "stingnlp.path/1" and d["units"] == "mm" and d["valid"] is True
    assert d["method"] == registry.default_method() and d["waived"] == []
    assert d["start"] == [6.0, 75.0, 0.0] and d["target"] == [110.0, 75.0]
    assert d["probe"] == {"rmin": 35.0, "diameter": 2.0, "kappa_rate_max": sn.DEFAULT_KAPPA_RATE_MAX}
    assert set(d["costs"]) >= {"length", "min_clearance", "risk", "Ca", "Ca_prime"}
    assert len(d["points"][0]) == 4 and path.ds <= 0.5 * (1 + 1e-9)
    # CSV: header and the same samples at full precision
    with open(csv_out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["s", "x", "y", "theta", "kappa"]
    back = sn.Path.load(csv_out)
    np.testing.assert_array_equal(back.points, path.points)
    np.testing.assert_array_equal(back.s, path.s)
    assert png.stat().st_size > 1000
    assert not list(tmp_path.glob(".stingnlp-*"))          # no temporary files left behind


def test_json_round_trip_is_exact(head, tmp_path):
    out = tmp_path / "p.json"
    assert run("plan", head, "--start", START, "--target", TARGET, "--out", out, "--ds", 0.37).returncode == 0
    path = sn.Path.load(out)
    again = tmp_path / "again.json"
    path.save_json(again)
    assert json.loads(again.read_text())["points"] == json.loads(out.read_text())["points"]
    assert path.ds <= 0.37 * (1 + 1e-9)


def test_target_heading_and_options(head, tmp_path):
    out = tmp_path / "p.json"
    proc = run("plan", head, "--start", START, "--target", TARGET, "--target-heading", 0.0, "--rmin", 40,
               "--kappa-rate-max", 0.003, "--seed", 3, "--out", out)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(out.read_text())
    assert d["target_heading"] == 0.0 and d["seed"] == 3
    assert d["probe"]["rmin"] == 40.0 and d["probe"]["kappa_rate_max"] == 0.003
    assert abs(d["points"][-1][2]) < 1e-3


def test_rgrrt_waives_kappa_rate_and_says_so(head, tmp_path):
    out = tmp_path / "p.json"
    proc = run("plan", head, "--start", START, "--target", "100,40", "--method", "rgrrt", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith("stingnlp: warning:") and "kappa_rate" in proc.stderr
    cs = sn.ConfigurationSpace.from_image(head)
    d, _, rep = load_and_validate(out, cs, check_kappa_rate=False)
    assert rep.ok and d["waived"] == ["kappa_rate"] and d["method"] == "rgrrt"


def test_default_case_of_the_bundled_map(tmp_path):
    png = MAPS / "coronal.png"
    case = sn.ConfigurationSpace.from_image(png).meta["default_case"]
    out, fig = tmp_path / "path.json", tmp_path / "path.png"
    proc = run("plan", png, "--out", out, "--plot", fig)       # no --start/--target: default_case
    assert proc.returncode == 0, proc.stderr
    assert "case default" in proc.stdout
    cs = sn.ConfigurationSpace.from_image(png, probe_diameter=case.get("probe_diameter", 2.0))
    d, _, rep = load_and_validate(out, cs)
    assert rep.ok, str(rep)
    assert d["start"] == pytest.approx(case["start"]) and d["target"] == pytest.approx(case["target"])
    assert d["probe"]["rmin"] == case["rmin"] and d["case"] == "default"
    assert fig.stat().st_size > 1000


def test_console_script_and_help():
    exe = FsPath(sys.executable).with_name("stingnlp")
    if not exe.exists():
        pytest.skip("stingnlp console script not installed next to this interpreter")
    proc = subprocess.run([str(exe), "plan", "--help"], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0
    for flag in ("--start", "--target", "--target-heading", "--rmin", "--probe-diameter", "--kappa-rate-max",
                 "--resolution", "--method", "--seed", "--ds", "--out", "--csv", "--plot", "--default-case"):
        assert flag in proc.stdout


# ---------------------------------------------------------------------- exit 2
def test_missing_map_file(tmp_path):
    out = tmp_path / "p.json"
    proc = run("plan", tmp_path / "nope.png", "--start", START, "--target", TARGET, "--out", out)
    assert_one_error_line(proc, 2, "no such file")
    assert not out.exists()


#: Bad queries the brief names explicitly run in a subprocess; the rest in-process below.
SUBPROCESS_BAD = [
    (["--start", "nan,75,0", "--target", TARGET], "finite"),
    (["--start", "6,75", "--target", TARGET], "--start: expected X,Y,THETA"),
    (["--start", "2,75,0", "--target", TARGET], "start: expected a point outside 'avoid'"),
    (["--start", START, "--target", "75,40"], "inside 'avoid'"),
    (["--start", START, "--target", TARGET, "--rmin", "0"], "rmin"),
]
IN_PROCESS_BAD = [
    (["--start", "6,75,inf", "--target", TARGET], "finite"),
    (["--start", "6;75;0", "--target", TARGET], "--start: expected X,Y,THETA"),
    (["--start", "a,b,c", "--target", TARGET], "--start: expected X,Y,THETA"),
    (["--start", START, "--target", "110,75,0"], "--target: expected X,Y"),
    (["--start", f"6,75,{math.pi}", "--target", TARGET], "heading into the brain"),
    (["--start", START, "--target", "84,40"], "dilated margin"),
    (["--start", START, "--target", "500,75"], "inside the map"),
    (["--start", START, "--target", TARGET, "--rmin", "-3"], "rmin"),
    (["--start", START, "--target", TARGET, "--probe-diameter", "-1"], "diameter"),
    (["--start", START, "--target", TARGET, "--kappa-rate-max", "0"], "kappa_rate_max"),
    (["--start", START, "--target", TARGET, "--ds", "0"], "--ds"),
    (["--start", START, "--target", TARGET, "--ds", "1e-9"], "ds"),
    (["--start", START, "--target", TARGET, "--seed", "-1"], "--seed"),
    (["--start", START, "--target", TARGET, "--resolution", "-1"], "--resolution"),
    (["--start", START, "--target", TARGET, "--method", "nope"], "invalid choice"),
    (["--start", START, "--target", TARGET, "--rmin", "big"], "--rmin"),
    (["--start", START], "expected both"),
    ([], "sidecar"),
    (["--case", "nope"], "sidecar"),
]


@pytest.mark.parametrize("args, fragment", SUBPROCESS_BAD)
def test_bad_input_exits_2(head, tmp_path, args, fragment):
    out = tmp_path / "p.json"
    proc = run("plan", head, *args, "--out", out)
    assert_one_error_line(proc, 2, fragment)
    assert not out.exists()
    assert proc.stdout == ""


@pytest.mark.parametrize("args, fragment", IN_PROCESS_BAD)
def test_bad_input_exits_2_in_process(head, tmp_path, capsys, args, fragment):
    from stingnlp.cli import main

    out = tmp_path / "p.json"
    code = main(["plan", str(head), *args, "--out", str(out)])
    cap = capsys.readouterr()
    assert_one_error_line(subprocess.CompletedProcess([], code, cap.out, cap.err), 2, fragment)
    assert not out.exists()
    assert cap.out == ""


def test_missing_out_and_bad_output_places(head, tmp_path):
    assert_one_error_line(run("plan", head, "--start", START, "--target", TARGET), 2, "--out")
    proc = run("plan", head, "--start", START, "--target", TARGET, "--out", tmp_path / "no" / "dir" / "p.json")
    assert_one_error_line(proc, 2, "existing directory")
    proc = run("plan", head, "--start", START, "--target", TARGET, "--out", tmp_path / "p.json",
               "--plot", tmp_path / "p.notanimage")
    assert_one_error_line(proc, 2, "--plot")
    assert not (tmp_path / "p.json").exists()


def test_unreadable_and_3d_maps(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    assert_one_error_line(run("plan", bad, "--start", START, "--target", TARGET, "--out", tmp_path / "p.json"), 2,
                          "unreadable")
    colour = tmp_path / "colour.png"
    img = np.zeros((20, 20, 3), np.uint8)
    img[..., 1] = 100
    cv2.imwrite(str(colour), img)
    assert_one_error_line(run("plan", colour, "--start", "5,5,0", "--target", "9,9", "--out", tmp_path / "p.json"),
                          2, "grayscale")


def test_case_from_the_sidecar(tmp_path):
    png = write_map(tmp_path, "cased.png", blob=(75.0, 40.0, 8.0))
    side = {"resolution": 1.0,
            "default_case": {"start": [6.0, 75.0, 0.0], "target": [110.0, 75.0], "rmin": 45.0},
            "cases": [{"name": "bad", "start": [2.0, 75.0, 0.0], "target": [110.0, 75.0], "rmin": 35.0}]}
    png.with_suffix(".json").write_text(json.dumps(side))
    out = tmp_path / "p.json"
    proc = run("plan", png, "--default-case", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["probe"]["rmin"] == 45.0
    proc = run("plan", png, "--default-case", "--rmin", 50, "--out", out)   # a flag beats the case
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["probe"]["rmin"] == 50.0
    assert_one_error_line(run("plan", png, "--case", "bad", "--out", tmp_path / "q.json"), 2, "outside 'avoid'")
    assert_one_error_line(run("plan", png, "--case", "nope", "--out", tmp_path / "q.json"), 2,
                          "--case: expected one of default, bad")
    assert not (tmp_path / "q.json").exists()


# ---------------------------------------------------------------------- exit 3
@pytest.mark.parametrize("method", [None, "rgrrt"])
def test_no_path_through_a_wall_exits_3(tmp_path, method):
    wall = write_map(tmp_path, "wall.png", wall=(70, 78))
    out = tmp_path / "p.json"
    extra = ["--method", method] if method else []
    proc = run("plan", wall, "--start", START, "--target", TARGET, *extra, "--out", out, "--csv", tmp_path / "p.csv",
               "--plot", tmp_path / "p.png")
    assert_one_error_line(proc, 3, "no valid path")
    assert not out.exists() and not (tmp_path / "p.csv").exists() and not (tmp_path / "p.png").exists()
    assert "status:" in proc.stdout


def test_stale_output_is_left_alone_on_failure(tmp_path):
    wall = write_map(tmp_path, "wall.png", wall=(70, 78))
    out = tmp_path / "p.json"
    out.write_text("old")
    proc = run("plan", wall, "--start", START, "--target", TARGET, "--method", "rgrrt", "--out", out)
    assert proc.returncode == 3
    assert out.read_text() == "old"      # not overwritten with a failed path


# ---------------------------------------------------------------------- select (thesis 3.5)
def test_select_writes_the_best_valid_path(head, tmp_path):
    out, csv_out, png = tmp_path / "sel.json", tmp_path / "sel.csv", tmp_path / "sel.png"
    proc = run("select", head, "--start", START, "--target", "100,40", "--method", "globally-smooth", "--runs", 3,
               "--seed", 7, "--weights", "0,0,1", "--out", out, "--csv", csv_out, "--plot", png)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                     # not a terminal: no progress bar
    lines = proc.stdout.splitlines()
    table = [ln.split() for ln in lines if ln.split() and ln.split()[0].isdigit()]
    assert [int(r[1]) for r in table] == [7, 8, 9]          # seeds seed .. seed+n-1
    assert "C_total" in proc.stdout and "rank" in proc.stdout and "selected:" in proc.stdout
    cs = sn.ConfigurationSpace.from_image(head)
    d, path, rep = load_and_validate(out, cs)
    assert rep.ok, str(rep)
    sel = d["selection"]
    assert sel["weights"] == [0.0, 0.0, 1.0] and sel["seeds"] == [7, 8, 9]
    # the written path is the least risky of the valid runs, and ranked first in the table
    risks = {int(r[1]): float(r[5]) for r in table if r[2] == "solved"}
    assert d["seed"] == sel["selected_seed"] == min(risks, key=risks.get)
    assert next(r for r in table if int(r[1]) == d["seed"])[-1] == "1"
    assert csv_out.exists() and png.stat().st_size > 1000


@pytest.mark.parametrize("weights, fragment", [
    ("0.5,0.5,0.5", "sum"),
    ("1,0", "--weights: expected A,B,G"),
    ("a,b,c", "--weights: expected A,B,G"),
    ("=-1,1,1", "non-negative"),
    ("nan,0,1", "finite"),
])
def test_select_bad_weights_exit_2(head, tmp_path, weights, fragment):
    out = tmp_path / "sel.json"
    flag = f"--weights{weights}" if weights.startswith("=") else None
    args = [flag] if flag else ["--weights", weights]
    proc = run("select", head, "--start", START, "--target", TARGET, *args, "--out", out)
    assert_one_error_line(proc, 2, fragment)
    assert not out.exists() and proc.stdout == ""


def test_select_bad_runs_and_query_exit_2(head, tmp_path):
    out = tmp_path / "sel.json"
    assert_one_error_line(run("select", head, "--start", START, "--target", TARGET, "--runs", 0, "--out", out), 2,
                          "--runs")
    assert_one_error_line(run("select", head, "--start", "2,75,0", "--target", TARGET, "--out", out), 2,
                          "outside 'avoid'")
    assert not out.exists()


def test_select_no_path_exits_3(tmp_path):
    wall = write_map(tmp_path, "wall.png", wall=(70, 78))
    out = tmp_path / "sel.json"
    proc = run("select", wall, "--start", START, "--target", TARGET, "--method", "rgrrt", "--runs", 2, "--out", out)
    assert_one_error_line(proc, 3, "no valid path", "2 run(s)")
    assert not out.exists()
    assert "no_path" in proc.stdout                # every run is still listed


def test_select_help_lists_its_flags():
    proc = run("select", "--help")
    assert proc.returncode == 0
    for flag in ("--runs", "--weights", "--seed", "--method", "--start", "--target", "--case", "--out", "--csv",
                 "--plot", "Exit status"):
        assert flag in proc.stdout


def test_select_progress_bar_only_on_request(head, tmp_path, capsys, monkeypatch):
    from stingnlp import cli

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    out = tmp_path / "sel.json"
    code = cli.main(["select", str(head), "--start", START, "--target", "100,40", "--method", "globally-smooth",
                     "--runs", "2", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0
    assert "2/2 runs" in err


# ---------------------------------------------------------------------- issue 8: inputs never overwritten
ROOT = FsPath(__file__).resolve().parents[1]


def in_process(capsys, *argv):
    """``main(argv)`` in this process: a CompletedProcess-like result."""
    from stingnlp.cli import main

    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, cap.out, cap.err)


@pytest.fixture
def bundled(tmp_path):
    """A copy of the bundled coronal map and its sidecar in ``tmp_path/v.png``, ``v.json``,
    and a symlink ``tmp_path/sub/link.png`` to the map."""
    png, side = tmp_path / "v.png", tmp_path / "v.json"
    png.write_bytes((MAPS / "coronal.png").read_bytes())
    side.write_bytes((MAPS / "coronal.json").read_bytes())
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "link.png").symlink_to(png)
    return png


def _snapshot(folder):
    return {p.relative_to(folder): (p.read_bytes() if p.is_file() and not p.is_symlink() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("command, outputs, fragment", [
    ("plan", ["--out", "v.png"], "--out: expected a file other than the map"),
    ("plan", ["--out", "v.json"], "--out: expected a file other than the map's sidecar"),
    ("plan", ["--out", "x.json", "--plot", "v.png"], "--plot: expected a file other than the map"),
    ("plan", ["--out", "x.json", "--csv", "v.png"], "--csv: expected a file other than the map"),
    ("plan", ["--out", "x.json", "--csv", "v.json"], "--csv: expected a file other than the map's sidecar"),
    ("plan", ["--out", "x.json", "--csv", "x.json"], "--csv: expected a file other than --out's"),
    ("plan", ["--out", "x.json", "--csv", "sub/../x.json"], "--csv: expected a file other than --out's"),
    ("plan", ["--out", "sub/link.png"], "--out: expected a file other than the map"),
    ("plan", ["--out", "x.json", "--csv", "a.csv", "--plot", "a.csv"], "--plot: expected a file other than --csv's"),
    ("plan", ["--csv", "a.csv", "--out", "/proc/self/new.json"], "--out: expected a file in a writable directory"),
    ("select", ["--out", "v.png"], "--out: expected a file other than the map"),
    ("select", ["--out", "x.json", "--plot", "v.json"], "--plot: expected a file other than the map's sidecar"),
])
def test_outputs_that_are_inputs_or_each_other_exit_2(bundled, capsys, monkeypatch, command, outputs, fragment):
    if "/proc/self/new.json" in outputs and not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    folder = bundled.parent
    before = _snapshot(folder)
    monkeypatch.chdir(folder)
    proc = in_process(capsys, command, "v.png", *outputs)
    assert_one_error_line(proc, 2, fragment)
    assert proc.stdout == ""
    assert _snapshot(folder) == before               # nothing written, nothing replaced, no temp files


def test_outputs_are_written_all_or_none(head, tmp_path, capsys, monkeypatch):
    """A failure while writing the last output (--out) leaves neither the CSV nor the
    picture behind, keeps the files that were there, and leaves no temporary file."""
    from stingnlp import path as path_module

    out, csv_out, png = tmp_path / "p.json", tmp_path / "p.csv", tmp_path / "p.png"
    csv_out.write_text("old csv")

    def broken(self, file, **kw):
        with open(file, "w") as fh:
            fh.write("{half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(path_module.Path, "save_json", broken)
    before = _snapshot(tmp_path)
    proc = in_process(capsys, "plan", head, "--start", START, "--target", TARGET, "--method", "cubic",
                      "--out", out, "--csv", csv_out, "--plot", png)
    assert_one_error_line(proc, 2, "No space left on device")
    assert _snapshot(tmp_path) == before
    assert csv_out.read_text() == "old csv" and not out.exists() and not png.exists()


def test_write_outputs_unit(tmp_path):
    from stingnlp.outputs import write_outputs

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    b.write_text("old")

    def fail(name):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_outputs([(a, lambda f: FsPath(f).write_text("new a")), (b, fail)])
    assert not a.exists() and b.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["b.txt"]
    write_outputs([(a, lambda f: FsPath(f).write_text("A")), (None, fail), (b, lambda f: FsPath(f).write_text("B"))])
    assert a.read_text() == "A" and b.read_text() == "B"


# ---------------------------------------------------------------------- issue 8: the sidecar's schema
BAD_SIDECARS = [
    ([1, 2], [], "top level: expected an object, got list"),
    ("x", [], "top level: expected an object, got string 'x'"),
    ({"resolution": "abc"}, ["--start", START, "--target", TARGET], "resolution: expected a number > 0, got string"),
    ({"resolution": None}, ["--start", START, "--target", TARGET], "resolution: expected a number > 0, got null"),
    ({"resolution": [1]}, ["--start", START, "--target", TARGET], "resolution: expected a number > 0, got list"),
    ({"resolution": True}, ["--start", START, "--target", TARGET], "resolution: expected a number > 0, got boolean"),
    ({"cases": 5}, ["--case", "x"], "cases: expected a list, got number 5"),
    ({"cases": [{"name": "a", "start": [6, 75, 0], "target": [110, 75]}] * 2
      + [{"name": ["x"], "start": [6, 75, 0], "target": [110, 75]}]}, ["--case", "x"],
     "cases[2].name: expected a string, got list"),
    ({"default_case": {"start": [6, 75, "a"], "target": [110, 75]}}, [], "default_case.start[2]: expected a finite number"),
    ({"default_case": {"start": [6, 75], "target": [110, 75]}}, [], "default_case.start: expected a list of 3 numbers"),
    ({"default_case": {"start": [6, 75, 0], "target": [110, 75], "rmin": True}}, [], "default_case.rmin"),
    ({"default_case": {"start": [6, 75, 0], "target": [110, 75], "rmin": -3}}, [], "default_case.rmin"),
    ({"default_case": {"start": [6, 75, 0], "target": [110, 75], "probe_diameter": "2"}}, [],
     "default_case.probe_diameter"),
    ({"default_case": {"start": [6, 75, 0], "target": [110, 75], "kappa_rate_max": math.nan}}, [],
     "default_case.kappa_rate_max: expected a number > 0, got number nan"),
    ({"default_case": {"target": [110, 75]}}, [], "default_case.start: expected a value, got none"),
    ({"cases": [{"start": [6, 75, 0], "target": [110, 75]}]}, ["--case", "x"], "cases[0].name: expected a value"),
]


@pytest.mark.parametrize("sidecar, args, fragment", BAD_SIDECARS)
def test_bad_sidecar_exits_2_naming_the_field(tmp_path, capsys, sidecar, args, fragment):
    png = write_map(tmp_path, "m.png", blob=(75.0, 40.0, 8.0))
    png.with_suffix(".json").write_text(json.dumps(sidecar))
    proc = in_process(capsys, "plan", png, *args, "--out", tmp_path / "p.json")
    assert_one_error_line(proc, 2, "m.json: " + fragment)
    assert not (tmp_path / "p.json").exists()


def test_sidecar_that_is_not_utf8_exits_2(tmp_path, capsys):
    png = write_map(tmp_path, "m.png", blob=(75.0, 40.0, 8.0))
    png.with_suffix(".json").write_bytes(b'{"plane": "\xff\xfe"}')
    proc = in_process(capsys, "plan", png, "--start", START, "--target", TARGET, "--out", tmp_path / "p.json")
    assert_one_error_line(proc, 2, "m.json: expected a UTF-8 JSON file")


# ---------------------------------------------------------------------- issue 8: what a user sees
def test_version():
    proc = run("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"stingnlp {sn.__version__}"


def test_summary_clearance_is_the_validators(head, tmp_path):
    out = tmp_path / "p.json"
    proc = run("plan", head, "--start", START, "--target", TARGET, "--method", "cubic", "--out", out)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(out.read_text())
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("min clearance:"))
    shown = float(line.split()[2])
    assert d["costs"]["min_clearance"] == d["measured"]["min_clearance"]
    assert shown == pytest.approx(d["measured"]["min_clearance"], abs=5e-4)     # printed with 3 decimals


@pytest.mark.parametrize("method", registry.available_methods())
def test_start_equal_to_target_is_bad_input_for_every_method(head, tmp_path, capsys, method):
    proc = in_process(capsys, "plan", head, "--start", START, "--target", "6,75", "--method", method,
                      "--out", tmp_path / "p.json")
    assert_one_error_line(proc, 2, "target: expected a point more than the target tolerance")


def test_quartic_solves_the_bundled_default_case(tmp_path, capsys):
    out = tmp_path / "q.json"
    proc = in_process(capsys, "plan", MAPS / "coronal.png", "--method", "quartic", "--out", out)
    assert proc.returncode == 0, proc.stderr
    cs = sn.ConfigurationSpace.from_image(MAPS / "coronal.png")
    d, path, rep = load_and_validate(out, cs)
    assert rep.ok, str(rep)
    assert rep.measured["max_kappa"] <= d["probe"]["rmin"] ** -1 * (1 + 1e-3)


def test_readme_setup_is_what_ci_runs():
    """Exactly two set-up commands near the top of the README; the first installs the
    test, bench and dask extras; .ci/run runs the same install and the same test command."""
    readme = (ROOT / "README.md").read_text()
    setup = readme.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    blocks = [b.split("\n", 1)[1].strip() for b in setup.split("```bash")[1:]]
    blocks = [b.split("```")[0].strip() for b in blocks]
    assert len(blocks) == 2, blocks
    install = blocks[0].split(" && ")[1]
    assert install == ".venv/bin/pip install -e '.[test,bench,dask]'"
    ci = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert install in ci and blocks[1] in ci
    ignored = (ROOT / ".gitignore").read_text().split()
    assert "path.json" in ignored and "path.png" in ignored


def test_time_limit(head, tmp_path, capsys):
    """``--time-limit``: spent before any solve, no path (exit 3, nothing written); not
    positive, or for a planner without a time limit, bad input (exit 2)."""
    from stingnlp.cli import main

    out = tmp_path / "p.json"
    query = ["plan", str(head), "--start", START, "--target", TARGET, "--out", str(out)]
    for args, code, fragment in ((["--time-limit", "1e-9"], 3, "time limit of 1e-09 s reached"),
                                 (["--time-limit", "0"], 2, "time_limit: expected a positive number"),
                                 (["--time-limit", "nan"], 2, "time_limit: expected a positive number"),
                                 (["--method", "cubic", "--time-limit", "1"], 2, "unknown 'time_limit'")):
        rc = main(query + args)
        cap = capsys.readouterr()
        assert_one_error_line(subprocess.CompletedProcess([], rc, cap.out, cap.err), code, fragment)
        assert not out.exists()
    assert main(query + ["--time-limit", "600"]) == 0 and out.exists()
