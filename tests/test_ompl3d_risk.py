"""The OMPL risk objective shared by the 2-D and 3-D benchmarks, and the 3-D fast field."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ob = pytest.importorskip("ompl.base")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import ompl3d  # noqa: E402
from risk_objective import IntegratedCost  # noqa: E402

from stingnlp.volume import Volume  # noqa: E402

ALPHA, GAMMA = 0.25, 0.73


def _space():
    space = ob.VanaOwenStateSpace(20.0)
    b = ob.RealVectorBounds(3)
    for i in range(3):
        b.setLow(i, -100.0)
        b.setHigh(i, 100.0)
    space.setBounds(b)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: True)
    si.setup()
    return space, si


def _state(space, x, y, z, yaw):
    s = space.allocState()
    s[0], s[1], s[2], s[3] = float(x), float(y), float(z), 0.0
    s.setYaw(float(yaw))
    return s


class Field(IntegratedCost):
    """Risk 1 where x > 10 mm, else 0."""

    def point_cost(self, s):
        return ALPHA + GAMMA * (1.0 if s[0] > 10.0 else 0.0)


def test_motion_cost_integrates_risk_along_the_steered_motion():
    space, si = _space()
    obj = Field(si, space, ALPHA, 0.05)
    a, b = _state(space, 0, 0, 0, 0.0), _state(space, 20, 5, 0, 0.3)
    length = space.distance(a, b)
    # the share of the motion beyond x = 10, sampled on the motion itself
    tmp = space.allocState()
    fr = np.linspace(0, 1, 4001)
    beyond = []
    for f in fr:
        space.interpolate(a, b, float(f), tmp)
        beyond.append(tmp[0] > 10.0)
    want = length * (ALPHA + GAMMA * np.mean(beyond))
    got = obj.motionCost(a, b).value()
    assert got == pytest.approx(want, rel=5e-3)
    assert obj.motionCostHeuristic(a, b).value() == pytest.approx(ALPHA * length)
    assert obj.motionCostHeuristic(a, b).value() <= got             # admissible
    c, d = _state(space, -80, 0, 0, 0.0), _state(space, -30, 4, 0, 0.0)   # all in risk 0
    assert obj.motionCost(c, d).value() == pytest.approx(ALPHA * space.distance(c, d), rel=1e-12)


def test_objective_is_never_satisfied():
    space, si = _space()
    obj = Field(si, space, ALPHA, 1.0)
    assert not obj.isSatisfied(ob.Cost(1e-6))


def test_fast_field_matches_the_volume():
    A = np.diag([1.5, 1.0, 2.0, 1.0])
    A[:3, 3] = [-10.0, -12.0, -14.0]
    rng = np.random.default_rng(3)
    data = (rng.integers(0, 6, size=(14, 20, 12)) * 51).astype(np.uint8)
    data[4:9, 6:12, 3:8] = 0
    vol = Volume.from_array(data, A, probe_diameter=1.0)
    field = ompl3d.FastField(vol)
    lo, hi = vol.bounds
    pts = rng.uniform(lo + 2.0, hi - 2.0, size=(200, 3))
    risk = np.array([field.risk(*p) for p in pts])
    clear = np.array([field.clearance(*p) for p in pts])
    assert np.allclose(risk, vol.risk(pts), atol=1e-9)
    assert np.allclose(clear, vol.clearance(pts), atol=1e-6)
    assert field.risk(1e4, 0.0, 0.0) == 1.0 and field.clearance(1e4, 0.0, 0.0) < 0


def test_planner_names_are_checked():
    with pytest.raises(ValueError, match="planner"):
        ompl3d.run_ompl(None, None, _Pose(), _Pose(), radius=20.0, time_limit=0.1, seed=0, field=object(),
                        planner="PRMstar")


class _Pose:
    position = np.zeros(3)
    direction = np.array([1.0, 0.0, 0.0])


def test_risk_step_default_is_one_voxel():
    assert ompl3d.RISK_STEP_MM == 1.0 and math.isfinite(ompl3d.OMPL_RANGE)
