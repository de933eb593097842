"""Batch planning (stingnlp.batch.plan_many, ``stingnlp batch``): records per query,
failures isolated, resume, serial = pool = Dask."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path as FsPath

import pytest

import stingnlp as sn
from stingnlp.batch import plan_many, read_queries
from stingnlp.planners import registry

from conftest import MAPS

ROOT = FsPath(__file__).resolve().parents[1]
CORONAL = str(MAPS / "coronal.png")
TIMEOUT = 300


def rgrrt(seed, **kw):
    return dict({"map": CORONAL, "method": "rgrrt", "seed": seed}, **kw)


def same(records):
    """What must not depend on where a query ran: status, costs and the path to the bit."""
    out = []
    for r in records:
        path = None if r["path"] is None else {k: v for k, v in r["path"].items() if k != "timings"}
        out.append((r["index"], r["status"], r["costs"], path))
    return out


@pytest.fixture
def crashy(monkeypatch):
    """Methods that raise or kill their worker (tests/batch_crashy.py), importable in workers."""
    monkeypatch.syspath_prepend(str(ROOT))            # spawned workers inherit sys.path
    for name, fn in (("test-raises", "plan_raises"), ("test-exits", "plan_exits"),
                     ("test-exits-if-flag", "plan_exits_if_flag")):
        monkeypatch.setitem(registry._METHODS, name, registry.MethodSpec(name, ("tests.batch_crashy",), fn))


def test_one_bad_query_loses_nothing_else(tmp_path):
    qs = [rgrrt(0), dict(rgrrt(1), seed=-1), rgrrt(2, map=str(tmp_path / "missing.png")), rgrrt(3),
          rgrrt(4, start=[1000.0, 5.0, 0.0], target=[48.0, 94.0])]
    recs = plan_many(qs, workers=1, out_dir=tmp_path / "out")
    assert [r["status"] for r in recs] == ["solved", "bad_input", "bad_input", "solved", "bad_input"]
    assert "seed: expected an integer >= 0" in recs[1]["message"]
    assert "no such file" in recs[2]["message"]
    cs = sn.ConfigurationSpace.from_image(CORONAL)
    for r in (recs[0], recs[3]):
        assert r["ok"] and r["costs"]["length"] > 0
        on_disk = json.loads((tmp_path / "out" / r["path_file"]).read_text())
        path = sn.Path.load(tmp_path / "out" / r["path_file"])
        report = sn.validate(path, cs, sn.Probe(**on_disk["probe"]), sn.Pose(*on_disk["start"]),
                             sn.Target(*on_disk["target"]), check_kappa_rate=False)
        assert report.ok
    index = [json.loads(line) for line in (tmp_path / "out" / "index.jsonl").read_text().splitlines()]
    assert [r["status"] for r in index] == [r["status"] for r in recs]


def test_a_raising_and_a_killing_query_fail_alone(tmp_path, crashy):
    qs = [rgrrt(0), rgrrt(1, method="test-raises"), rgrrt(2), rgrrt(3, method="test-exits"), rgrrt(4), rgrrt(5)]
    recs = plan_many(qs, workers=2, chunk_size=2, out_dir=tmp_path / "out")
    assert [r["status"] for r in recs] == ["solved", "failed", "solved", "failed", "solved", "solved"]
    assert "RuntimeError: simulated solver crash" in recs[1]["message"]
    assert "worker process died" in recs[3]["message"]
    good = [0, 2, 4, 5]
    serial = plan_many([qs[i] for i in good], workers=1)
    assert [x[1:] for x in same([recs[i] for i in good])] == [x[1:] for x in same(serial)]


def test_resume_after_an_interruption(tmp_path, crashy):
    qs = [rgrrt(s) for s in range(3)] + [rgrrt(3, method="test-exits-if-flag")] + [rgrrt(s) for s in (4, 5)]
    qfile = tmp_path / "queries.json"
    qfile.write_text(json.dumps({"format": "stingnlp.batch/1", "queries": qs}))
    out = tmp_path / "out"
    flag = tmp_path / "kill"
    flag.write_text("")
    code = ("import sys; from stingnlp.batch import plan_many, read_queries; "
            "from stingnlp.planners import registry; "
            "registry.register('test-exits-if-flag', ('tests.batch_crashy',), 'plan_exits_if_flag'); "
            f"plan_many(read_queries({str(qfile)!r}), workers=1, out_dir={str(out)!r})")
    env = dict(os.environ, STINGNLP_TEST_KILL_FLAG=str(flag),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", code], env=env, timeout=TIMEOUT, capture_output=True)
    assert proc.returncode == 13                       # the whole batch process died at query 3
    assert sorted(p.name for p in out.glob("q*.json") if ".path" not in p.name) == \
        ["q00000.json", "q00001.json", "q00002.json"]
    assert not list(out.glob(".stingnlp-*"))            # no half-written file
    flag.unlink()
    qs2 = read_queries(qfile)
    qs2[5] = dict(qs2[5], seed=6)                       # a changed query is planned again
    recs = plan_many(qs2, workers=1, out_dir=out)       # no flag now: the planner is RG-RRT
    assert [bool(r.get("resumed")) for r in recs] == [True, True, True, False, False, False]
    assert all(r["status"] == "solved" for r in recs)
    fresh = plan_many([dict(q, method="rgrrt") for q in qs2], workers=1)
    assert [x[2] for x in same(recs)] == [x[2] for x in same(fresh)]   # the same costs as a clean run
    again = plan_many(qs2, workers=1, out_dir=out)
    assert all(r.get("resumed") for r in again)


def test_serial_and_two_workers_are_identical(tmp_path):
    qs = [rgrrt(s) for s in range(4)] + [
        {"map": CORONAL, "method": "nlp", "seed": 0},
        {"map": CORONAL, "case": "straight_superior", "method": "nlp", "seed": 1, "ds": 0.4}]
    serial = plan_many(qs, workers=1)
    pool = plan_many(qs, workers=2, chunk_size=1, out_dir=tmp_path / "out")
    assert all(r["status"] == "solved" for r in serial)
    assert same(pool) == same(serial)
    # run in the pool's processes (at most two of them); which worker takes which chunk is
    # the scheduler's business: under load one of them may take every chunk
    assert 1 <= len({r["worker"] for r in pool}) <= 2 and all(r["worker"] != os.getpid() for r in pool)
    on_disk = json.loads((tmp_path / "out" / pool[5]["path_file"]).read_text())
    assert on_disk["points"] == serial[5]["path"]["points"]


def test_in_process_map_object_on_a_pool(make_skull_map):
    cs = make_skull_map()
    q = {"map": cs, "start": [6.0, 75.0, 0.0], "target": [110.0, 75.0], "method": "rgrrt"}
    recs = plan_many([dict(q, seed=s) for s in range(3)], workers=2, chunk_size=1)
    assert same(recs) == same(plan_many([dict(q, seed=s) for s in range(3)], workers=1))
    assert all(r["ok"] for r in recs)


def test_dask_local_cluster_gives_the_serial_records():
    distributed = pytest.importorskip("distributed")
    qs = [rgrrt(s) for s in range(4)] + [{"map": CORONAL, "method": "nlp", "seed": 0}, dict(rgrrt(0), seed="x")]
    serial = plan_many(qs, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        recs = plan_many(qs, scheduler=lc, chunk_size=1)
    assert same(recs) == same(serial)
    assert recs[5]["status"] == "bad_input"


def run(*args):
    return subprocess.run([sys.executable, "-m", "stingnlp", *map(str, args)], capture_output=True, text=True,
                          timeout=TIMEOUT, env=dict(os.environ, MPLBACKEND="Agg"))


def test_cli_batch_exit_codes(tmp_path, capsys):
    from stingnlp.cli import main

    good = tmp_path / "good.json"
    good.write_text(json.dumps({"defaults": {"map": os.path.relpath(CORONAL, tmp_path), "method": "rgrrt"},
                                "queries": [{"seed": 0}, {"seed": 1, "name": "second"}]}))
    proc = run("batch", good, "--out", tmp_path / "o", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "solved:        2 of 2" in proc.stdout and "second" in proc.stdout
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"map": CORONAL, "method": "rgrrt"}, {"map": CORONAL, "start": [1000.0, 5.0, 0.0], "target": [48.0, 94.0]}]))
    proc = run("batch", bad, "--out", tmp_path / "o2", "--workers", "1")
    assert proc.returncode == 3 and "1 of 2 queries not solved" in proc.stderr
    for doc, fragment in (([{"map": CORONAL, "start": [1, 2]}], "queries[0].start: expected a list of 3 numbers"),
                          ({"queries": [{"map": 3}]}, "queries[0].map: expected a string"),
                          ({"queries": [{}]}, "queries[0].map: expected a value"),
                          ({"defaults": {}}, "queries: expected a value"), ("[", "expected valid JSON")):
        f = tmp_path / "malformed.json"
        f.write_text(doc if isinstance(doc, str) else json.dumps(doc))
        code = main(["batch", str(f), "--out", str(tmp_path / "o3")])
        err = capsys.readouterr().err
        assert code == 2 and fragment in err, (doc, err)
        assert len(err.strip().splitlines()) == 1
