"""The one per-map cache: built once, owned by the map, not pickled with it."""

from __future__ import annotations

import pickle

import numpy as np

import stingnlp as sn
from stingnlp.planners import spiral_ipopt


def small_map():
    levels = np.zeros((40, 60), np.uint8)
    levels[:, :3] = 5
    levels[15:25, 30:35] = 5
    return sn.ConfigurationSpace(levels, 1.0, 2.0)


def test_cache_builds_once_per_key_and_map():
    cs, other = small_map(), small_map()
    calls = []
    build = lambda: calls.append(1) or object()          # noqa: E731
    a = cs.cache(("mine", 1), build)
    assert cs.cache(("mine", 1), build) is a and len(calls) == 1
    assert cs.cache(("mine", 2), build) is not a and len(calls) == 2
    assert other.cache(("mine", 1), build) is not a and len(calls) == 3


def test_a_failed_build_stores_nothing():
    cs = small_map()

    def boom():
        raise RuntimeError("no")

    try:
        cs.cache("k", boom)
    except RuntimeError:
        pass
    assert "k" not in cs.cached_keys()
    assert cs.cache("k", lambda: 5) == 5


def test_derived_fields_live_in_the_cache_and_are_rebuilt_after_clear():
    cs = small_map()
    r = cs.risk_smooth
    assert "risk_smooth" in cs.cached_keys() and cs.risk_smooth is r
    cs.clear_cache()
    assert cs.cached_keys() == []
    np.testing.assert_array_equal(cs.risk_smooth, r)


def test_pickled_map_travels_without_its_cache():
    cs = small_map()
    cs.risk_smooth
    spiral_ipopt._window_cached(cs, 5.0, None)
    assert len(cs.cached_keys()) >= 2
    back = pickle.loads(pickle.dumps(cs))
    assert back.cached_keys() == []
    np.testing.assert_array_equal(back.clearance, cs.clearance)
    assert cs.cached_keys()                                 # the original keeps its own


def test_quartic_window_and_solver_are_built_once_per_map():
    cs = small_map()
    probe = sn.Probe(rmin=35.0, kappa_rate_max=0.002)
    start, target = sn.Pose(8.0, 10.0, 0.0), sn.Target(50.0, 12.0)
    sn.plan_quartic(cs, probe, start, target)
    keys = [k for k in cs.cached_keys() if isinstance(k, tuple)]
    assert any(k[0] == "leff_window" for k in keys) and any(k[0] == "quartic_solver" for k in keys)
    before = {k: cs.cache(k, lambda: None) for k in keys}
    sn.plan_quartic(cs, probe, start, target)
    assert all(cs.cache(k, lambda: None) is v for k, v in before.items())
    assert len([k for k in cs.cached_keys() if isinstance(k, tuple)]) == len(keys)
