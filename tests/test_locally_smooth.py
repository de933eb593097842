"""The locally smooth planner (thesis 3.3): RG-RRT with cubic-spiral edges."""

import json
import math
import pathlib

import numpy as np
import pytest

import stingnlp as sn
from independent import problems
from stingnlp.planners import locally_smooth as lsm
from stingnlp.planners import spiral as sp

MAPS = pathlib.Path(__file__).resolve().parents[1] / "maps"


def default_case():
    """The coronal map's default case, or the thesis' case on a synthetic head."""
    side = MAPS / "coronal.json"
    if (MAPS / "coronal.png").is_file() and side.is_file():
        d = json.loads(side.read_text())["default_case"]
        cs = sn.ConfigurationSpace.from_image(MAPS / "coronal.png", probe_diameter=d["probe_diameter"])
        probe = sn.Probe(rmin=d["rmin"], diameter=d["probe_diameter"], kappa_rate_max=d["kappa_rate_max"])
        return cs, probe, sn.Pose(*d["start"]), sn.Target(*d["target"])
    n = 153
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    img = np.zeros((n, n), np.uint8)
    img[(xx - 76) ** 2 + (yy - 76) ** 2 > 66.0 ** 2] = 255
    return (sn.ConfigurationSpace.from_array(img), sn.Probe(rmin=35.0, diameter=2.0, kappa_rate_max=0.002),
            sn.Pose(30.0, 30.0, math.pi / 4), sn.Target(65.0, 80.0))


def test_default_case_succeeds_for_most_seeds_and_paths_are_valid():
    cs, probe, start, target = default_case()
    results = [lsm.plan_locally_smooth(cs, probe, start, target, rng=seed, time_limit=3.0) for seed in range(10)]
    assert sum(r.ok for r in results) >= 8
    for r in results:
        if r.ok:
            rep = sn.validate(r.path, cs, probe, start, target, ds=0.5)
            assert rep.ok, str(rep)
            assert problems(r.path, cs, probe, start, target) == []   # independent checker
            assert r.path.kappa[0] == pytest.approx(0.0, abs=1e-9)


def test_tree_growth_on_an_obstructed_map():
    # a wall ahead of the start forces a tree of several spiral edges
    n = 120
    img = np.zeros((n, n), np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = 255
    img[20:70, 55:60] = 255
    cs = sn.ConfigurationSpace.from_array(img)
    probe = sn.Probe(rmin=20.0, diameter=2.0, kappa_rate_max=0.004)
    start, target = sn.Pose(10.0, 45.0, 0.0), sn.Target(100.0, 45.0)
    ok = 0
    for seed in range(5):
        r = lsm.plan_locally_smooth(cs, probe, start, target, rng=seed, time_limit=3.0)
        if r.ok:
            ok += 1
            assert sn.validate(r.path, cs, probe, start, target, ds=0.5).ok
            # κ is continuous at the nodes: no jump larger than one step of κ'max
            assert np.max(np.abs(np.diff(r.path.kappa))) <= probe.kappa_rate_max * r.path.ds * 1.05
    assert ok >= 3


def test_every_edge_uses_the_one_cached_function(monkeypatch):
    sp.cubic_function()           # built once per process (by whichever test comes first)
    built = []
    orig = sp.build_cubic_function
    monkeypatch.setattr(sp, "build_cubic_function", lambda: built.append(1) or orig())
    cs, probe, start, target = default_case()
    res = lsm.plan_locally_smooth(cs, probe, start, target, rng=0, time_limit=1.0)
    assert res.info["steer_solves"] > 0 and built == []


def test_kappa_node_must_be_within_the_bound():
    cs, probe, start, target = default_case()
    with pytest.raises(sn.InputError, match="kappa_node"):
        lsm.plan_locally_smooth(cs, probe, start, target, kappa_node=2 * probe.kappa_max)
