"""benchmarks/risk_gap.py: the attribution of a risk gap to corridor, local optimum or metric."""

import sys
from pathlib import Path as FsPath

import pytest

from stingnlp.path import path_costs
from stingnlp.planners.corridors import corridor_warm_starts

sys.path.insert(0, str(FsPath(__file__).resolve().parent.parent / "benchmarks"))

import risk_gap  # noqa: E402
from test_search import two_corridors  # noqa: E402


def record(case, planner, path, cs, probe):
    c = path_costs(path, cs, probe)
    return {"case": case, "seed": 0, "planner": planner, "valid": True, "valid_no_rate": True,
            "risk": c["risk"], "length": c["length"]}


@pytest.fixture(scope="module")
def setting():
    cs, probe, start, target = two_corridors()
    safe, risky = corridor_warm_starts(cs, probe, start, target, k=2)
    return cs, probe, safe, risky


def test_another_corridor_is_named(setting):
    cs, probe, safe, risky = setting
    # the "NLP" took the risky corridor, "BIT*-risk" the safe one
    recs = [record("c", "nlp", risky, cs, probe), record("c", "ompl-bitstar-risk", safe, cs, probe)]
    rows = risk_gap.attribute(recs, {("c", 0, "nlp"): risky, ("c", 0, "ompl-bitstar-risk"): safe}, lambda _: cs)
    assert len(rows) == 1
    r = rows[0]
    assert not r["same_corridor"] and r["cause"] == "corridor" and r["ratio"] > 1.05
    text = "\n".join(risk_gap.render(rows))
    assert "| c | 0 |" in text and "corridor" in text


def test_same_path_is_no_gap(setting):
    cs, probe, safe, _ = setting
    recs = [record("c", "nlp", safe, cs, probe), record("c", "ompl-bitstar-risk", safe, cs, probe)]
    rows = risk_gap.attribute(recs, {("c", 0, "nlp"): safe, ("c", 0, "ompl-bitstar-risk"): safe}, lambda _: cs)
    r = rows[0]
    assert r["same_corridor"] and r["ratio"] == pytest.approx(1.0) and r["cost_ratio"] == pytest.approx(1.0)
    assert r["cause"] == "metric"
    assert r["nlp_smoothed"] == pytest.approx(risk_gap.smoothed_risk(safe, cs))


def test_pairs_without_a_valid_partner_are_left_out(setting):
    cs, probe, safe, risky = setting
    recs = [record("c", "nlp", safe, cs, probe), dict(record("c", "ompl-bitstar-risk", risky, cs, probe),
                                                       valid_no_rate=False)]
    rows = risk_gap.attribute(recs, {("c", 0, "nlp"): safe, ("c", 0, "ompl-bitstar-risk"): risky}, lambda _: cs)
    assert rows == [] and risk_gap.render(rows) == []


@pytest.mark.parametrize("j_from_bit, length_factor, cause", [
    (0.5, 1.0, "local optimum"),      # BIT*'s path leads the NLP to a lower J
    (1.0, 1.0, "metric"),             # back to its own J; the same smoothed cost
    (1.0, 1.1, "objective"),          # back to its own J; a higher smoothed cost
])
def test_resolving_from_bits_path_tells_local_optima_apart(setting, j_from_bit, length_factor, cause):
    cs, probe, safe, _ = setting
    nlp = dict(record("c", "nlp", safe, cs, probe), objective=1.0)
    nlp.update(risk=1.2 * nlp["risk"], length=length_factor * nlp["length"])   # a gap, in the same corridor
    calls = []

    def resolve(cid, seed, path):
        calls.append((cid, seed))
        return j_from_bit, 1.0

    rows = risk_gap.attribute([nlp, record("c", "ompl-bitstar-risk", safe, cs, probe)],
                              {("c", 0, "nlp"): safe, ("c", 0, "ompl-bitstar-risk"): safe}, lambda _: cs,
                              resolve=resolve)
    assert calls == [("c", 0)]
    assert rows[0]["cause"] == cause and rows[0]["from_bit_objective"] == j_from_bit
    assert cause in "\n".join(risk_gap.render(rows))
