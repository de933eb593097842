"""The entry search re-plans, with the full planner, a candidate its budget left without a
path when that candidate's bound beats the best objective found (and only then)."""

from __future__ import annotations

import stingnlp.batch as batch
from stingnlp import entries_plan as ep

W = (1.0, 0.0, 0.5)


def _ok(length, risk):
    return {"ok": True, "costs": {"length": length, "risk": risk}}


def test_only_failed_candidates_that_could_win_are_planned_again(monkeypatch):
    queries = [{"name": f"entry{i:02d}", "method": ep.ENTRY_METHOD} for i in range(4)]
    records = [_ok(20.0, 4.0),                    # W = 22 (the best)
               {"ok": False, "status": "solver_failure"},   # bound 15 < 22: re-planned, now solved
               {"ok": False, "status": "solver_failure"},   # bound 30 > 22: left alone
               {"ok": False, "status": "solver_failure"}]   # bound 18 < 22: re-planned, fails again
    bounds = [12.0, 15.0, 30.0, 18.0]
    seen = []

    def fake_plan_many(qs, **kw):
        seen.extend(qs)
        return [_ok(16.0, 2.0) if q["name"] == "entry01-rescue" else {"ok": False, "status": "no_path"} for q in qs]

    monkeypatch.setattr(batch, "plan_many", fake_plan_many)
    out = ep._rescue(queries, records, bounds, W, ep.ENTRY_METHOD, out_dir=None, workers=1, progress=False)
    assert [q["name"] for q in seen] == ["entry01-rescue", "entry03-rescue"]
    assert all(q["method"] == ep.RESCUE_METHOD for q in seen)
    assert out[1]["ok"] and out[1]["costs"]["length"] == 16.0
    assert out[0] is records[0] and not out[2]["ok"] and not out[3]["ok"]
    assert not records[1]["ok"]                   # the caller's list is not modified


def test_a_user_method_is_not_replaced(monkeypatch):
    monkeypatch.setattr(batch, "plan_many", lambda *a, **k: (_ for _ in ()).throw(AssertionError("planned")))
    records = [_ok(20.0, 4.0), {"ok": False, "status": "no_path"}]
    out = ep._rescue([{}, {}], records, [10.0, 1.0], W, "rgrrt", out_dir=None, workers=1, progress=False)
    assert out is records
