"""Path selection (thesis 3.5, eq. 3.12) and run_many."""

import io
import math

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.select import run_many, select_paths


def hand_path(length, clearance, risk, name):
    """A straight stub whose costs are set by hand (select_paths only reads costs)."""
    s = np.linspace(0.0, length, 3)
    pts = np.column_stack([s, np.zeros(3), np.zeros(3), np.zeros(3)])
    costs = {"length": length, "min_clearance": clearance, "risk": risk, "Ca": 0.0, "Ca_prime": 0.0}
    return sn.Path(s, pts, name, costs)


# length, clearance, risk — each path is best in exactly one cost
PATHS = [hand_path(60.0, 2.0, 10.0, "short"),      # shortest
         hand_path(80.0, 6.0, 12.0, "clear"),      # furthest from obstacles
         hand_path(70.0, 3.0, 4.0, "safe")]        # least risky


@pytest.mark.parametrize("weights, ranking", [
    # Cpath^n = L / 80: 0.75, 1, 0.875
    ((1, 0, 0), (0, 2, 1)),
    # 1 − Cobstacle^n = 1 − c / 6: 0.667, 0, 0.5
    ((0, 1, 0), (1, 2, 0)),
    # Crisk^n = r / 12: 0.833, 1, 0.333
    ((0, 0, 1), (2, 0, 1)),
])
def test_hand_computed_rankings(weights, ranking):
    sel = select_paths(PATHS, weights)
    assert sel.ranking == ranking
    assert sel.best.path.method == PATHS[ranking[0]].method


def test_totals_are_eq_3_12():
    sel = select_paths(PATHS, (0.5, 0.25, 0.25))
    c = sel.candidates[2]
    assert c.total == pytest.approx(0.5 * 70 / 80 + 0.25 * (1 - 3 / 6) + 0.25 * 4 / 12)
    assert c.normalised["Cpath"] == pytest.approx(70 / 80)


@pytest.mark.parametrize("weights", [(0.5, 0.5, 0.5), (1.2, -0.2, 0.0), (1, 0), (math.nan, 1, 0)])
def test_bad_weights(weights):
    with pytest.raises(sn.InputError, match="weights"):
        select_paths(PATHS, weights)


def test_failed_results_are_skipped():
    fail = sn.PlanResult(sn.Status.NO_PATH, None, None, "x")
    ok = sn.PlanResult(sn.Status.SOLVED, PATHS[0], None, "x")
    sel = select_paths([fail, ok], (1, 0, 0))
    assert sel.skipped == (0,) and sel.ranking == (1,)


def test_paths_without_costs_need_the_map():
    bare = sn.Path(PATHS[0].s, PATHS[0].points, "bare")
    with pytest.raises(sn.InputError, match="cspace"):
        select_paths([bare])


def test_run_many_uses_consecutive_seeds_and_is_quiet_off_terminal(monkeypatch):
    seen = []

    def planner(cspace, probe, start, target, *, rng=None):
        seen.append(rng)
        return sn.PlanResult(sn.Status.NO_PATH, None, None, "fake")

    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    out = run_many(planner, None, None, None, None, n=4, seed=7)
    assert seen == [7, 8, 9, 10] and len(out) == 4
    assert err.getvalue() == ""
    run_many(planner, None, None, None, None, n=2, seed=0, progress=True)
    assert "2/2" in err.getvalue()


# ---------------------------------------------------------------------- issue 8: ties
def test_identical_runs_share_rank_1_in_run_order():
    """Five copies of one path (a deterministic planner): every run has rank 1, the
    ranking is the run order, the first run is the best, and it is one path."""
    sel = select_paths([PATHS[1]] * 5, (1, 0, 0))
    assert sel.ranking == (0, 1, 2, 3, 4)
    assert sel.ranks == (1, 1, 1, 1, 1)
    assert sel.best.index == 0
    assert sel.same_path()


def test_solver_noise_is_a_tie_but_a_real_difference_is_not():
    """Totals 6e-6 apart (IPOPT noise on the bundled default case) tie and keep the run
    order; a path 1 % longer ranks below them."""
    noisy = [hand_path(60.0 * (1 + d), 2.0, 10.0, f"run{i}") for i, d in enumerate((0.0, -6e-6, 3e-6, 0.01))]
    sel = select_paths(noisy, (1, 0, 0))
    assert sel.ranking == (0, 1, 2, 3)
    assert sel.ranks == (1, 1, 1, 4)
    assert sel.rank_of(3) == 4 and sel.rank_of(1) == 1
    assert not sel.same_path()          # the longer one is another path


def test_distinct_paths_keep_distinct_ranks():
    sel = select_paths(PATHS, (1, 0, 0))
    assert sel.ranks == (1, 2, 3)
    assert "   1   0" in sel.table() and "   3   1" in sel.table()


def test_same_path_tolerance():
    p = PATHS[0]
    moved = sn.Path(p.s, p.points + np.array([0.0, 0.02, 0.0, 0.0]), "moved", dict(p.costs))
    assert not select_paths([p, moved]).same_path()                 # 0.02 mm > SAME_PATH_TOL
    assert select_paths([p, moved]).same_path(tol=0.05)
    assert not select_paths([p]).same_path()                        # one candidate is no "every run"


def test_cli_select_with_identical_runs_says_so(tmp_path):
    """The bundled default case with nlp: every seed gives the same path; the table
    shows rank 1 for all, run 0 is selected, and the note says it is the same path."""
    import subprocess
    import sys

    from conftest import MAPS

    out = tmp_path / "sel.json"
    proc = subprocess.run([sys.executable, "-m", "stingnlp", "select", str(MAPS / "coronal.png"), "--runs", "3",
                           "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = [ln.split() for ln in proc.stdout.splitlines() if ln.split() and ln.split()[0].isdigit()]
    assert [r[-1] for r in rows] == ["1", "1", "1"]
    assert "found the same path" in proc.stdout
    assert "selected:      run 0 (seed 0)" in proc.stdout
    import json

    sel = json.loads(out.read_text())["selection"]
    assert sel["ranking"] == [0, 1, 2] and sel["ranks"] == [1, 1, 1] and sel["same_path"] is True
