"""The benchmark harness (benchmarks/compare.py --quick) and its helpers.

Benchmarks never assert timings; these tests check that the harness runs, that every
path went through the validator, and that the frozen cases are what the issue asks for.
The stingnlp part always runs; the OMPL part is skipped when ``ompl`` is not installed.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCH))

import cases as bench_cases  # noqa: E402
import dubins  # noqa: E402

import stingnlp as sn  # noqa: E402

#: Dubins lengths are closed-form; agreement is to rounding (mm).
DUBINS_TOL = 1e-6


def test_dubins_straight_and_half_turn():
    # straight ahead: the bound is the distance
    L, _ = dubins.lower_bound((0.0, 0.0, 0.0), (50.0, 0.0), 35.0)
    assert L == pytest.approx(50.0, abs=DUBINS_TOL)
    # a point 2r to the left (θ increasing, +y): a half circle, π r
    L, th = dubins.lower_bound((0.0, 0.0, 0.0), (0.0, 70.0), 35.0)
    assert L == pytest.approx(math.pi * 35.0, abs=1e-4)
    assert abs(float(sn.geometry.wrap_angle(th - math.pi))) < 1e-3


def test_dubins_samples_reach_the_end_pose():
    rng = np.random.default_rng(1)
    for _ in range(200):
        p, q = rng.uniform(-80, 80, 3), rng.uniform(-80, 80, 3)
        word, lengths = dubins.shortest(p, q, 35.0)
        s, x, y, th, k, end = dubins.sample(p, word, lengths, 35.0)
        assert s[-1] == pytest.approx(sum(lengths), abs=DUBINS_TOL)
        assert math.hypot(end[0] - q[0], end[1] - q[1]) < DUBINS_TOL
        assert np.all(np.abs(k) <= 1 / 35.0 + 1e-12)


def test_frozen_cases_cover_the_issue():
    cs = bench_cases.load()
    assert len(cs) >= 24
    assert {c["rmin"] for c in cs} >= {35.0, 50.0, 80.0}
    assert any(not c["feasible"] for c in cs)
    assert sum(c["straight_blocked"] and c["feasible"] for c in cs) >= 6
    assert all(c["probe_diameter"] == 2.0 and c["kappa_rate_max"] > 0 for c in cs)
    spaces = {}
    for c in cs:
        if c["map"] not in spaces:
            spaces[c["map"]] = sn.ConfigurationSpace.from_image(bench_cases.map_path(c["map"]), probe_diameter=2.0)
        # the project's own query check accepts every start (entry rule) and every target
        spaces[c["map"]].check_query(c["start"], c["target"])
        assert c["dubins_lower_bound"] >= c["distance"] - DUBINS_TOL


def _quick(tmp_path, *extra):
    import compare

    out = tmp_path / "results"
    assert compare.main(["--quick", "--out", str(out), *extra]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert (out / "results.md").read_text().startswith("# stingnlp benchmark")
    return doc


def _check_records(doc, planners):
    recs = doc["records"]
    got = {r["planner"] for r in recs}
    assert set(planners) <= got
    for r in recs:
        if r["has_path"]:
            # every path was re-validated by the harness, both ways
            assert isinstance(r["valid"], bool) and isinstance(r["valid_no_rate"], bool)
            assert r["valid"] <= r["valid_no_rate"]
        if not r["feasible"]:
            assert not r["valid_no_rate"], f"{r['planner']} returned a valid path on an infeasible case"


def test_quick_stingnlp(tmp_path):
    doc = _quick(tmp_path, "--no-ompl")
    _check_records(doc, ["nlp"])
    assert any("OMPL skipped" in n for n in doc["notes"])


def test_quick_ompl(tmp_path):
    pytest.importorskip("ompl")
    doc = _quick(tmp_path, "--planners", "ompl-rrt,ompl-bitstar")
    _check_records(doc, ["ompl-rrt", "ompl-bitstar"])
    rrt = [r for r in doc["records"] if r["planner"] == "ompl-rrt" and r["has_path"]]
    # Dubins paths jump in curvature: the κ' bound is what they fail, if anything
    for r in rrt:
        assert set(r["violations"]) <= {"kappa_rate", "collision"}


def test_dubins_matches_ompl():
    pytest.importorskip("ompl")
    from ompl import base as ob

    rng = np.random.default_rng(2)
    sp = ob.DubinsStateSpace(50.0)
    a, b = sp.allocState(), sp.allocState()
    for _ in range(200):
        p, q = rng.uniform(-100, 100, 3), rng.uniform(-100, 100, 3)
        a.setX(p[0]); a.setY(p[1]); a.setYaw(p[2])  # noqa: E702
        b.setX(q[0]); b.setY(q[1]); b.setYaw(q[2])  # noqa: E702
        assert dubins.distance(p, q, 50.0) == pytest.approx(sp.distance(a, b), abs=DUBINS_TOL)
