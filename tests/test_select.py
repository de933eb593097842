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
