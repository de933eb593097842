"""Issue 8, sections 1 and 4: no over-bound path is a success; spacing does not change
the answer; arcs cannot claim the κ' bound.

Every SOLVED path here is re-checked by the independent checker of
``tests/independent.py`` (not stingnlp.validate).
"""

import json

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.cli import main
from stingnlp.planners import registry

from conftest import MAPS
from independent import problems

CORONAL = str(MAPS / "coronal.png")

#: The issue's three globally-smooth cases: (rmin, kappa_rate_max, start, target, seed).
ISSUE_CASES = {
    "cli": (11.208031940493296, 0.025580515016291702, (56.818270107899764, 111.73711377044353, -2.2762054251264834),
            (24.570039265677803, 72.96655036294631), 1324364708),
    "api-1": (10.090940500170316, 0.002, (40.390726911164585, 138.22458316849836, -2.4057421136381496),
              (19.46969627321672, 116.25186238809056), 989754425),
    "api-2": (90.35471697975878, 0.003500346626563039, (58.36954538529081, 97.01604365671957, -1.6938540206222015),
              (31.825535298926088, 40.05486738509517), 627817062),
}


@pytest.fixture(scope="module")
def cs():
    return sn.ConfigurationSpace.from_image(CORONAL)


def assert_honest(res, cs, probe, start, target, rate=True):
    """SOLVED with a path the independent checker accepts, or an honest NO_PATH."""
    assert res.status in (sn.Status.SOLVED, sn.Status.NO_PATH), res.message
    if res.ok:
        assert problems(res.path, cs, probe, sn.Pose(*start), sn.Target(*target), rate=rate) == []
        assert res.costs["max_kappa"] <= probe.kappa_max * (1 + 1e-3)
        if rate:
            assert res.costs["max_kappa_rate"] <= probe.kappa_rate_max * (1 + 1e-2)
    else:
        assert res.path is None


@pytest.mark.parametrize("case", list(ISSUE_CASES))
def test_issue_cases_are_valid_or_no_path(cs, case):
    rmin, krate, start, target, seed = ISSUE_CASES[case]
    probe = sn.Probe(rmin=rmin, kappa_rate_max=krate)
    res = sn.plan_globally_smooth(cs, probe, start, target, rng=seed)
    assert_honest(res, cs, probe, start, target)
    # before the fix these came back SOLVED with κ(0) = 0.356, 28.6 and 0.0123 1/mm
    if res.ok:
        assert abs(res.path.kappa[0]) <= probe.kappa_max


def test_issue_cli_case(tmp_path, capsys):
    rmin, krate, start, target, seed = ISSUE_CASES["cli"]
    out = tmp_path / "p.json"
    code = main(["plan", CORONAL, "--start", ",".join(map(repr, start)), "--target", ",".join(map(repr, target)),
                 "--rmin", repr(rmin), "--kappa-rate-max", repr(krate), "--method", "globally-smooth",
                 "--seed", str(seed), "--out", str(out)])
    assert code in (0, 3)
    if code == 0:
        d = json.loads(out.read_text())
        path = sn.Path.load(out)
        probe = sn.Probe(rmin=rmin, kappa_rate_max=krate)
        cs = sn.ConfigurationSpace.from_image(CORONAL)
        assert d["valid"] and problems(path, cs, probe, sn.Pose(*start), sn.Target(*target)) == []
    else:
        assert not out.exists()


def test_bezier_start_leg_is_lengthened():
    """A 0.04 mm first leg gave κ(0) = 28.6 1/mm; the fix gives κ(0) = κmax/2."""
    from stingnlp.planners.bezier import START_KAPPA_FRACTION, bezier_curvature, fix_start_leg

    kmax = 0.1
    cp = np.array([[0.0, 0.0], [0.04, 0.0], [3.0, 0.5], [6.0, 1.5], [9.0, 3.0]])
    assert abs(bezier_curvature(cp, [0.0])[0]) > 100 * kmax
    fixed = fix_start_leg(cp, 0.0, kmax)
    assert fixed[1, 1] == 0.0 and fixed[1, 0] > 0.04
    assert abs(bezier_curvature(fixed, [0.0])[0]) == pytest.approx(START_KAPPA_FRACTION * kmax)
    assert fix_start_leg(np.array([[0.0, 0.0], [0.01, 0.0], [0.02, 5.0], [1.0, 9.0]]), 0.0, kmax) is None


# ------------------------------------------------------------------ output spacing (section 4)
DS_SWEEP = (0.01, 0.1, 0.5, 2.0)


@pytest.fixture(scope="module")
def nlp_default(coronal):
    cs, probe, start, target = coronal
    return registry.plan(cs, probe, start, target, method="nlp", rng=0, ds=0.01)


def test_nlp_default_case_at_ds_0_01(coronal, nlp_default):
    cs, probe, start, target = coronal
    assert nlp_default.ok, nlp_default.message
    assert nlp_default.path.ds <= 0.01 * (1 + 1e-9)
    assert problems(nlp_default.path, cs, probe, start, target) == []


@pytest.mark.parametrize("ds", DS_SWEEP)
def test_default_case_path_valid_at_every_spacing(coronal, nlp_default, ds):
    """The same curve resampled at each ds passes the validator and the independent check."""
    cs, probe, start, target = coronal
    p = nlp_default.path
    q = sn.Path.from_samples(p.s, p.x, p.y, p.theta, p.kappa, ds=ds, method="nlp")
    rep = sn.validate(q, cs, probe, start, target, ds=ds)
    assert rep.ok, rep
    assert problems(q, cs, probe, start, target) == []


@pytest.mark.parametrize("method", ["rgrrt", "globally-smooth", "locally-smooth"])
@pytest.mark.parametrize("ds", DS_SWEEP)
def test_tree_planners_at_every_spacing(coronal, method, ds):
    cs, probe, start, target = coronal
    res = registry.plan(cs, probe, start, target, method=method, rng=0, ds=ds, waive=("kappa_rate",))
    assert res.ok, res.message
    assert res.path.ds <= ds * (1 + 1e-9)
    assert problems(res.path, cs, probe, start, target, rate=method != "rgrrt") == []


def test_cli_default_case_at_ds_0_01(tmp_path):
    out = tmp_path / "p.json"
    assert main(["plan", CORONAL, "--ds", "0.01", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["valid"] and d["ds"] <= 0.01


def test_ds_longer_than_the_path_is_capped(coronal, tmp_path, capsys):
    cs, probe, start, target = coronal
    res = registry.plan(cs, probe, start, target, method="globally-smooth", rng=0, ds=1000.0)
    assert res.ok and len(res.path) == 11
    assert res.report.measured["ds_capped"] == pytest.approx(res.path.length / 10)
    out = tmp_path / "p.json"
    assert main(["plan", CORONAL, "--method", "globally-smooth", "--ds", "1000", "--out", str(out)]) == 0
    assert "capped" in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert len(d["points"]) == 11 and d["ds"] == pytest.approx(d["costs"]["length"] / 10)


# ------------------------------------------------------------------ arcs cannot honour κ'
def test_registry_refuses_rgrrt_unless_waived(coronal):
    cs, probe, start, target = coronal
    res = registry.plan(cs, probe, start, target, method="rgrrt", rng=0)
    assert res.status is sn.Status.BAD_INPUT and "waive" in res.message and "globally-smooth" in res.message
    ok = registry.plan(cs, probe, start, target, method="rgrrt", rng=0, waive="kappa_rate")
    assert ok.ok and ok.report.waived == ("kappa_rate",)
    bad = registry.plan(cs, probe, start, target, method="nlp", waive=("length",))
    assert bad.status is sn.Status.BAD_INPUT and "waive: expected" in bad.message


def test_cli_rgrrt_with_explicit_kappa_rate(tmp_path, capsys):
    out = tmp_path / "p.json"
    args = ["plan", CORONAL, "--method", "rgrrt", "--kappa-rate-max", "0.002", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--waive kappa_rate" in err and not out.exists()
    assert main(args + ["--waive", "kappa_rate"]) == 0
    assert json.loads(out.read_text())["waived"] == ["kappa_rate"]
