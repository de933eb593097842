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


def test_dubins_pose_pairs_on_one_arc_or_line():
    """Poses joined by one exact arc or segment (as OMPL's interpolated states are) get
    that arc back, not a word with a spurious 2π·r loop (round-off used to turn p² = 0
    into NaN, or split a single turn as t + q = 2π + Δ)."""
    rng = np.random.default_rng(3)
    for _ in range(3000):
        th = rng.uniform(-math.pi, math.pi)
        x, y = rng.uniform(0, 150, 2)
        d, r = rng.uniform(0.01, 30.0), float(rng.choice([35.0, 50.0, 80.0]))
        if rng.integers(2):
            end = (x + d * math.cos(th), y + d * math.sin(th), th)
        else:
            k = float(rng.choice([1.0, -1.0])) / r
            te = th + k * d
            end = (x + (math.sin(te) - math.sin(th)) / k, y - (math.cos(te) - math.cos(th)) / k, te)
        assert dubins.distance((x, y, th), end, r) == pytest.approx(d, abs=1e-6)
    # a chain of states along one arc is sampled as that arc
    r, k = 50.0, 1 / 50.0
    poses = [(r * math.sin(k * s), r - r * math.cos(k * s), k * s) for s in np.linspace(0, 60, 13)]
    s, *_ = dubins.sample_chain(poses, r)
    assert s[-1] == pytest.approx(60.0, abs=1e-6)


def test_frozen_cases_cover_the_issue():
    cs = bench_cases.load()
    assert len(cs) >= 24
    assert {c["rmin"] for c in cs} >= {35.0, 50.0, 80.0}
    # the sidecars' two infeasible cases (the coronal one's target was in avoid before the maps were rebuilt)
    assert sum(not c["feasible"] for c in cs) >= 2
    assert sum(c["straight_blocked"] and c["feasible"] for c in cs) >= 6
    assert all(c["probe_diameter"] == 2.0 and c["kappa_rate_max"] > 0 for c in cs)
    spaces = {}
    for c in cs:
        if c["map"] not in spaces:
            spaces[c["map"]] = sn.ConfigurationSpace.from_image(bench_cases.map_path(c["map"]), probe_diameter=2.0)
        # the project's own query check accepts every start (entry rule) and every target
        spaces[c["map"]].check_query(c["start"], c["target"])
        assert c["dubins_lower_bound"] >= c["distance"] - DUBINS_TOL


def test_frozen_cases_hold_every_sidecar_case():
    doc = json.loads(bench_cases.CASES_FILE.read_text())
    assert doc["excluded"] == [], "a sidecar case fails the query check: regenerate with benchmarks/cases.py"
    for m in bench_cases.MAPS:
        frozen = {(tuple(c["start"]), tuple(c["target"]), c["rmin"]): c for c in doc["cases"]
                  if c["map"] == m and c["origin"] == "sidecar"}
        meta = json.loads(bench_cases.map_path(m).with_suffix(".json").read_text())
        side = meta.get("cases", []) + [meta["default_case"]]
        for c in side:
            # the same query under two names (default_case and its entry in cases) is kept once;
            # cases.json is stale when a sidecar query is missing from it
            key = (tuple(c["start"]), tuple(c["target"]), float(c.get("rmin", 35.0)))
            assert key in frozen, f"{m}/{c.get('name', 'default')} missing: run benchmarks/cases.py"
            assert frozen[key]["feasible"] == c.get("feasible", True)


def test_fresh_cases_enter_between_the_frozen_rays():
    # a --fresh set's entries lie on rays turned by its phase, so none is a frozen case's
    cspace = sn.ConfigurationSpace.from_image(bench_cases.map_path("axial"), probe_diameter=2.0)
    step = 2 * math.pi / bench_cases.N_RAYS
    base = bench_cases.surface_entries(cspace)
    turned = bench_cases.surface_entries(cspace, phase=0.5 * step)
    assert len(turned) >= 10
    k = (np.array([e[3] for e in turned]) - 0.5 * step) / step
    assert np.allclose(k, np.rint(k), atol=1e-9)
    frozen = {(round(e[0], 6), round(e[1], 6)) for e in base}
    assert not frozen & {(round(e[0], 6), round(e[1], 6)) for e in turned}
    with pytest.raises(SystemExit):          # never over the frozen file
        bench_cases.main(["--fresh", "1", "--out", str(bench_cases.CASES_FILE)])


def _quick(tmp_path, *extra):
    import compare

    out = tmp_path / "results"
    # (no compiling in the tests: the planners as a user's first process runs them)
    assert compare.main(["--quick", "--out", str(out), "--codegen", "off", *extra]) == 0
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


@pytest.fixture(scope="module")
def quick_sn_doc(tmp_path_factory):
    """One ``--quick --no-ompl`` run, shared by the tests that read its results."""
    return _quick(tmp_path_factory.mktemp("quick"), "--no-ompl")


def test_quick_stingnlp(quick_sn_doc):
    doc = quick_sn_doc
    _check_records(doc, ["nlp"])
    assert any("OMPL skipped" in n for n in doc["notes"])


def test_readme_section_renders(tmp_path, quick_sn_doc):
    import readme

    doc = quick_sn_doc
    text = readme.section(doc)
    assert "| `nlp` |" in text and "nlp 100 % valid with the κ′ bound" in text
    # the README holds exactly one pair of markers, and writing replaces only what is between them
    src = (BENCH.parent / "README.md").read_text()
    assert src.count(readme.BEGIN) == 1 and src.count(readme.END) == 1
    fake = tmp_path / "README.md"
    fake.write_text("# x\n\n## Benchmarks\n\n" + readme.BEGIN + "\nold\n" + readme.END + "\n\n## Python API\n")
    (tmp_path / "results.json").write_text(json.dumps(doc))
    assert readme.main(["--results", str(tmp_path / "results.json"), "--readme", str(fake)]) == 0
    out = fake.read_text()
    assert out.startswith("# x\n\n## Benchmarks\n\n" + readme.BEGIN) and out.endswith(readme.END + "\n\n## Python API\n")
    assert "\nold\n" not in out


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
