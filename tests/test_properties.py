"""Property: every path a planner returns as valid IS valid (issue 8, "Must show").

Random queries on the bundled maps — starts on the brain surface heading inwards or in
free space with any heading, targets in free space, random rmin and κ'max — with every
registered planner (small search budgets, so that hopeless queries end quickly).  Each
SOLVED path, and each fallback path, is re-checked by the independent checker of
``tests/independent.py``: curvature from the geometry (Menger curvature and the first
chord) and from the κ column, the rate, clearance on the configuration space's own
pixels, and both ends.  Draws are derandomised: the same examples on every run.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

import stingnlp as sn
from stingnlp.planners import registry
from stingnlp.planners.nlp import NLPOptions

from conftest import MAPS
from independent import problems

DIAMETER = 2.0
#: Search budgets per method (seconds / iterations): a failed search is cheap.
BUDGET = {
    "rgrrt": dict(time_limit=0.4, max_tries=1),
    "globally-smooth": dict(time_limit=0.4, max_tries=4),
    "locally-smooth": dict(time_limit=0.4, max_iter=400),
    "cubic": {},
    "quartic": {},
    "nlp": dict(options=NLPOptions(n_guesses=1)),
    "search": {},
}
#: Examples per method (the whole file runs in about a minute on 2 cores).
EXAMPLES = {"rgrrt": 20, "globally-smooth": 20, "locally-smooth": 12, "cubic": 20, "quartic": 12, "nlp": 10, "search": 10}
#: NLP solvers are built per probe: its probes come from a few rmin / κ'max values.
NLP_RMIN, NLP_RATE = (20.0, 35.0), (0.002, 0.01)


@lru_cache(maxsize=None)
def space(name):
    """(cspace, surface starts (x, y, inward heading), free pixel centres (x, y))."""
    cs = sn.ConfigurationSpace.from_image(MAPS / f"{name}.png", probe_diameter=DIAMETER)
    res = cs.resolution
    dist = cv2.distanceTransform((~cs.avoid).astype(np.uint8), cv2.DIST_L2, 5)
    gy, gx = np.gradient(dist)
    ring = (~cs.avoid) & (cv2.dilate(cs.avoid.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0)
    rows, cols = np.nonzero(ring)
    heads = np.arctan2(gy[rows, cols], gx[rows, cols])
    surface = [(c * res, r * res, h) for r, c, h in zip(rows, cols, heads)
               if _ray_free(cs, c * res, r * res, h)]
    fr, fc = np.nonzero(~cs.obstacle)
    free = np.column_stack([fc * res, fr * res])
    return cs, surface, free


def _ray_free(cs, x, y, heading, length=DIAMETER + 1.0):
    t = np.linspace(0.0, length, 13)
    return bool(np.all(cs.is_free(x + t * math.cos(heading), y + t * math.sin(heading), dilated=False)))


@st.composite
def queries(draw, method):
    """(map, probe, start, target, seed).  Pixels are picked by a numpy generator
    seeded from the draw: hypothesis' integers favour small values, which would put
    every start on the top rows of the map."""
    name = draw(st.sampled_from(["coronal", "axial"]))
    cs, surface, free = space(name)
    pick = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    if draw(st.booleans()):
        x, y, h = surface[int(pick.integers(len(surface)))]
        h += draw(st.floats(-0.6, 0.6))
    else:
        x, y = free[int(pick.integers(len(free)))]
        h = draw(st.floats(-math.pi, math.pi))
    # targets 10–50 mm away, within ±0.7 rad of the heading (most of them reachable)
    d = np.hypot(free[:, 0] - x, free[:, 1] - y)
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(free[:, 1] - y, free[:, 0] - x) - h))))
    near = free[(d > 10.0) & (d < 50.0) & (off < 0.7)]
    assume(len(near) > 0)
    tx, ty = near[int(pick.integers(len(near)))]
    if method == "nlp":
        probe = sn.Probe(rmin=draw(st.sampled_from(NLP_RMIN)), diameter=DIAMETER,
                         kappa_rate_max=draw(st.sampled_from(NLP_RATE)))
    else:
        probe = sn.Probe(rmin=draw(st.floats(10.0, 60.0)), diameter=DIAMETER,
                         kappa_rate_max=draw(st.floats(0.002, 0.03)))
    return name, probe, sn.Pose(float(x), float(y), float(h)), sn.Target(float(tx), float(ty)), int(pick.integers(2 ** 31))


def known_good(method):
    """A query the method solves (so the property is never tested on failures only):
    the coronal map's default case; for quartic, which fails that one (README), an
    axial query it solves."""
    if method == "quartic":
        return ("axial", sn.Probe(rmin=24.5, diameter=DIAMETER, kappa_rate_max=0.01), sn.Pose(110.0, 51.0, 0.0),
                sn.Target(126.0, 54.0), 0)
    case = space("coronal")[0].meta["default_case"]
    return ("coronal", sn.Probe(rmin=case["rmin"], diameter=DIAMETER, kappa_rate_max=case["kappa_rate_max"]),
            sn.Pose(*case["start"]), sn.Target(*case["target"]), 0)


def run_property(method):
    waive = registry.spec(method).waives
    seen = {"examples": 0, "solved": 0}

    @example(known_good(method))
    @settings(derandomize=True, max_examples=EXAMPLES[method], deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(queries(method))
    def check(q):
        name, probe, start, target, seed = q
        cs = space(name)[0]
        try:
            cs.check_query(start, target, probe)
        except sn.InputError:
            assume(False)
        res = registry.plan(cs, probe, start, target, method=method, rng=seed, waive=waive, **BUDGET[method])
        seen["examples"] += 1
        assert res.status is not sn.Status.BAD_INPUT, res.message
        if res.path is not None:
            assert res.status in (sn.Status.SOLVED, sn.Status.SOLVER_FAILURE)
            bad = problems(res.path, cs, probe, start, target, rate="kappa_rate" not in waive)
            assert bad == [], f"{method} on {name}: {start}, {target}, {probe}, seed {seed}: {bad}"
            seen["solved"] += res.ok
        else:
            assert not res.ok

    check()
    return seen


@pytest.mark.parametrize("method", list(EXAMPLES))
def test_every_returned_path_is_valid(method):
    assert method in registry.methods()
    seen = run_property(method)
    assert seen["examples"] >= EXAMPLES[method] // 2     # the draws were mostly usable queries
    assert seen["solved"] >= 1                           # and the property was tested on some paths


def test_every_registered_planner_is_covered():
    assert set(registry.methods()) <= set(EXAMPLES)
