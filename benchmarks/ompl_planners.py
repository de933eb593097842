"""OMPL baselines on the same configuration space: RRT and BIT* on a Dubins state space.

OMPL is an optional dependency (``pip install stingnlp[bench]`` → ``ompl>=2.0``, the
nanobind bindings on PyPI).  Import this module only after :func:`available` says so.

Set-up, shared by both planners and built once per (map, probe):

* state space ``DubinsStateSpace(rmin)`` (forward-only, |κ| ≤ 1/rmin, κ jumps allowed),
  bounded to the map's box;
* validity: a state is valid when its nearest pixel is free in the configuration space
  (``cspace.obstacle``, the avoid region dilated by the probe radius); states within
  one probe diameter (Euclidean) of the start are tested against the raw ``avoid``
  pixels instead — the entry rule of the README's "Conventions in brief", with distance from the start standing
  in for arc length;
* motions are checked at a quarter pixel (``setStateValidityCheckingResolution``);
* goal: the target position with any heading — a Python ``GoalSampleableRegion`` with
  threshold :data:`GOAL_THRESHOLD` that samples the exact target position with a random
  heading.  BIT* adds goal samples to its graph up to ``maxSampleCount``; with an
  unbounded count its informed sampler stalls, so the region offers
  :data:`GOAL_HEADINGS` headings.

Known limits of OMPL 2.0.1's Python bindings (checked while writing this): RRTConnect
finds nothing on Dubins spaces, PRM* deadlocks (its thread calls back into Python),
AORRTC crashes on a second ``solve()``; RRT* variants warn about the asymmetric space.
So: RRT for feasibility / first solution, BIT* as the asymptotically optimal planner.

BIT* runs with two objectives: ``BITstar`` minimises path length
(``PathLengthOptimizationObjective``); ``BITstar-risk`` minimises the NLP's cost without
its clearance term, α·length + γ·∫ risk ds (raw risk = level/5, the NLP's default α, γ;
the NLP divides both by the straight distance D, a per-query constant that does not
change the optimum) with :class:`RiskObjective`, a Python ``OptimizationObjective``
whose ``motionCost`` integrates α + γ·risk along ``space.interpolate`` (one sample per
pixel, trapezoid rule) and whose ``motionCostHeuristic`` is α·``space.distance``
(admissible: risk ≥ 0).  Overriding ``stateCost`` of ``StateCostIntegralObjective``
instead is not honoured by BIT* in these bindings (its costs come out as plain length).
"""

from __future__ import annotations

import math
import random
import time

import numpy as np

from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

import dubins
from risk_objective import IntegratedCost

#: Goal threshold in mm (the validator's target tolerance is 0.5 mm).
GOAL_THRESHOLD = 0.4
#: Number of arrival headings the goal region offers BIT*.
GOAL_HEADINGS = 64

ou.setLogLevel(ou.LOG_NONE)


def version() -> str:
    try:
        from importlib.metadata import version as _v

        return _v("ompl")
    except Exception:  # noqa: BLE001 - only for the report
        return "?"


def seed(value: int) -> None:
    """Seed OMPL's global RNG (call once, before the first planner is made)."""
    ou.RNG.setSeed(int(value))


class _PositionGoal(ob.GoalSampleableRegion):
    """Target position, any heading."""

    def __init__(self, si, x, y, rng: random.Random):
        super().__init__(si)
        self.x, self.y = float(x), float(y)
        self.rng = rng
        self.setThreshold(GOAL_THRESHOLD)

    def distanceGoal(self, state):
        return math.hypot(state.getX() - self.x, state.getY() - self.y)

    def sampleGoal(self, state):
        state.setX(self.x)
        state.setY(self.y)
        state.setYaw(self.rng.uniform(-math.pi, math.pi))

    def maxSampleCount(self):
        return GOAL_HEADINGS

    def couldSample(self):
        return True


class RiskObjective(IntegratedCost):
    """α·length + γ·∫ risk ds along the Dubins motions (see the module doc and
    :mod:`risk_objective`; one sample per pixel).

    Parameters
    ----------
    si : ob.SpaceInformation
    space : ob.DubinsStateSpace
    cspace : stingnlp.ConfigurationSpace
    weights : (α, β, γ)
        β is unused.
    """

    def __init__(self, si, space, cspace, weights):
        a, _, g = weights
        super().__init__(si, space, a, cspace.resolution)
        self.cost = (a + g * np.asarray(cspace.risk, float)).ravel().tolist()
        self.h, self.w = cspace.shape
        self.res = cspace.resolution

    def point_cost(self, st):
        i = min(max(round(st.getY() / self.res), 0), self.h - 1)
        j = min(max(round(st.getX() / self.res), 0), self.w - 1)
        return self.cost[i * self.w + j]


class OMPLSetup:
    """The Dubins space and validity checker of one map and probe (built once).

    Parameters
    ----------
    cspace : stingnlp.ConfigurationSpace
    probe : stingnlp.Probe
    """

    def __init__(self, cspace, probe):
        t0 = time.perf_counter()
        self.cspace, self.probe = cspace, probe
        self.rmin = probe.rmin
        space = ob.DubinsStateSpace(probe.rmin)
        xmin, xmax, ymin, ymax = cspace.extent
        b = ob.RealVectorBounds(2)
        b.setLow(0, xmin)
        b.setHigh(0, xmax - 1e-9)
        b.setLow(1, ymin)
        b.setHigh(1, ymax - 1e-9)
        space.setBounds(b)
        self.space = space
        si = ob.SpaceInformation(space)
        h, w = cspace.shape
        res = cspace.resolution
        obst = cspace.obstacle.ravel().tolist()
        avoid = cspace.avoid.ravel().tolist()
        self._entry = [0.0, 0.0, -1.0]          # start x, y and squared entry radius
        entry = self._entry
        rint = round                            # banker's rounding, as np.rint in cspace

        def valid(state):
            x = state.getX()
            y = state.getY()
            j = rint(x / res)
            i = rint(y / res)
            if i < 0 or j < 0 or i >= h or j >= w:
                return False
            dx = x - entry[0]
            dy = y - entry[1]
            if dx * dx + dy * dy < entry[2]:
                return not avoid[i * w + j]
            return not obst[i * w + j]

        self._valid = valid                     # keep the callback alive
        si.setStateValidityChecker(valid)
        si.setStateValidityCheckingResolution(0.25 * res / space.getMaximumExtent())
        si.setup()
        self.si = si
        self.setup_time = time.perf_counter() - t0

    def _state(self, x, y, theta):
        s = self.space.allocState()
        s.setX(float(x))
        s.setY(float(y))
        s.setYaw(float(theta))
        return s

    def solve(self, planner: str, start, target, *, time_limit: float, rng_seed: int = 0, weights=None):
        """One query.

        Parameters
        ----------
        planner : {"RRT", "BITstar", "BITstar-risk"}
            RRT stops at its first solution; BIT* runs for the whole ``time_limit``
            and returns its best path (shortest, or least α·length + γ·∫risk ds).
        start : stingnlp.Pose
        target : stingnlp.Target
        time_limit : float
            Seconds.
        rng_seed : int
            Seeds the goal region's heading sampler (OMPL's own RNG is seeded once
            per process with :func:`seed`).
        weights : (α, β, γ), optional
            Of the ``BITstar-risk`` objective (default: the NLP's).

        Returns
        -------
        dict with ``status`` (OMPL's status string), ``exact`` (bool), ``time`` (s,
        solve only; the planner's set-up is excluded as OMPL's benchmark does),
        ``poses`` (list of (x, y, θ) or None), ``length`` (OMPL's path length),
        ``cost`` (the objective's cost of the path).
        """
        self._entry[:] = [start.x, start.y, self.probe.diameter ** 2]
        pdef = ob.ProblemDefinition(self.si)
        s0 = self._state(start.x, start.y, start.theta)
        pdef.addStartState(s0)
        goal = _PositionGoal(self.si, target.x, target.y, random.Random(rng_seed))
        pdef.setGoal(goal)
        if planner == "RRT":
            pl = og.RRT(self.si)
        elif planner == "BITstar":
            pl = og.BITstar(self.si)
            pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(self.si))
        elif planner == "BITstar-risk":
            from stingnlp.planners.cost_to_go import DEFAULT_WEIGHTS

            pl = og.BITstar(self.si)
            objective = RiskObjective(self.si, self.space, self.cspace, weights or DEFAULT_WEIGHTS)
            pdef.setOptimizationObjective(objective)
        else:
            raise ValueError(f"planner: expected 'RRT', 'BITstar' or 'BITstar-risk', got {planner!r}")
        pl.setProblemDefinition(pdef)
        pl.setup()
        t0 = time.perf_counter()
        status = pl.solve(float(time_limit))
        dt = time.perf_counter() - t0
        exact = bool(pdef.hasExactSolution())
        poses = None
        length = float("nan")
        if exact:
            p = pdef.getSolutionPath()
            poses = [(st.getX(), st.getY(), st.getYaw()) for st in p.getStates()]
            length = float(p.length())
            cost = float(p.cost(pdef.getOptimizationObjective()).value()) if planner != "RRT" else length
        # keep references until the planner is gone
        del pl, pdef, goal, s0
        return {"status": str(status), "exact": exact, "time": dt, "poses": poses, "length": length,
                "cost": cost if exact else float("nan")}

    def samples(self, poses):
        """Dense ``(s, x, y, θ, κ)`` of an OMPL Dubins solution (exact segments)."""
        return dubins.sample_chain(poses, self.rmin)
