"""The OMPL risk objective shared by the 2-D and 3-D benchmarks.

:class:`IntegratedCost` is an ``ob.OptimizationObjective`` for α·length + γ·∫ risk ds,
the NLP's cost without its clearance term (``stingnlp.weights.NLP_WEIGHTS``; the NLP
divides both terms by the straight distance D, a per-query constant that does not
change the optimum).  A subclass says what ``α + γ·risk`` is at one state
(:meth:`IntegratedCost.point_cost`); this class integrates it along a motion:

* ``motionCost(s1, s2)``: the trapezoid rule on ``n = ceil(L / step)`` equal pieces of
  the motion, its states from ``space.interpolate`` (so on a Dubins or
  ``VanaOwenStateSpace`` the samples lie on the steered curve), L = ``space.distance``;
* ``motionCostHeuristic(s1, s2)``: α·``space.distance(s1, s2)``, admissible because
  risk ≥ 0 makes every motion cost at least α·L;
* the cost threshold is 0, so the objective is never "satisfied" and an optimising
  planner (BIT*, RRT*) uses its whole budget.

Overriding ``stateCost`` of ``StateCostIntegralObjective`` instead is not honoured by
BIT* in OMPL 2.0.1's bindings (its costs come out as plain length), hence the override
of ``motionCost`` itself.  Every call is a Python callback, which is why these planners
are slow (see the 2-D and 3-D benchmark reports).

Import this module only when OMPL is installed (``pip install stingnlp[bench]``).
"""

from __future__ import annotations

import math

from ompl import base as ob


class IntegratedCost(ob.OptimizationObjective):
    """α·length + γ·∫ risk ds along the motions of ``space`` (see the module doc).

    Parameters
    ----------
    si : ob.SpaceInformation
    space : ob.StateSpace
        Must provide ``distance`` (the motion's length, mm) and ``interpolate``.
    alpha : float
        Weight of length (per mm); the heuristic is α·distance.
    step : float
        Longest integration piece (mm), e.g. one pixel or voxel.
    """

    def __init__(self, si, space, alpha: float, step: float):
        super().__init__(si)
        self.space = space
        self.alpha = float(alpha)
        self.step = float(step)
        self.tmp = space.allocState()
        self.setCostThreshold(ob.Cost(0.0))     # never "satisfied": the planner uses its whole budget

    def point_cost(self, state) -> float:
        """α + γ·risk at one state (per mm of path); subclasses define it."""
        raise NotImplementedError

    def stateCost(self, s):
        return ob.Cost(self.point_cost(s))

    def motionCost(self, s1, s2):
        length = self.space.distance(s1, s2)
        n = max(1, math.ceil(length / self.step))
        total = 0.5 * (self.point_cost(s1) + self.point_cost(s2))
        for k in range(1, n):
            self.space.interpolate(s1, s2, k / n, self.tmp)
            total += self.point_cost(self.tmp)
        return ob.Cost(total * length / n)

    def motionCostHeuristic(self, s1, s2):
        return ob.Cost(self.alpha * self.space.distance(s1, s2))
