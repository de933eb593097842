"""OMPL baselines of the 3-D benchmark (:mod:`compare3d`) on ``ob.VanaOwenStateSpace``.

Planners (``--ompl`` of ``compare3d.py``):

* ``RRT`` — stops at its first solution (feasibility, time to a first κ-only path);
* ``RRTstar``, ``BITstar`` — path length (``PathLengthOptimizationObjective``), run for
  their whole budget;
* ``RRTstar-risk``, ``BITstar-risk`` — α·length + γ·∫ risk ds with the NLP's default
  α, γ (``stingnlp.weights.NLP_WEIGHTS``): :class:`RiskObjective3D`, the shared
  :class:`risk_objective.IntegratedCost` (``motionCost`` integrates α + γ·risk along
  ``space.interpolate`` at :data:`RISK_STEP_MM`, ``motionCostHeuristic`` is
  α·distance, admissible since risk ≥ 0) with the volume's raw risk (level/5,
  trilinear at voxel centres, 1 outside — ``Volume.risk``).  Every motion cost is a
  Python loop, so these are slow; the benchmark reports what they find in their budget
  (solved, time to their first solution — the first ``solve`` stops at the first exact
  solution, then the planner resumes from its tree — and the risk of their best path).

Set-up: the state space's frame is level (x′ along the start direction, the target in
the plane z′ = 0, so the planar optimum needs no pitch).  Validity: clearance ≥ 0 on the
volume's trilinear field, raw ``avoid`` only within one probe diameter (Euclidean) of
the start (the entry rule); motions checked every :data:`OMPL_CHECK_MM`.  The goal is
the target position with any direction (a sampleable region, threshold
:data:`GOAL_THRESHOLD`).  Paths can exceed 1/R where turning and climbing combine, so
every one goes through ``validate3d`` (κ′ waived: κ jumps between segments) and, if κ
fails, the query is re-planned with R widened by :data:`WIDEN`.
"""

from __future__ import annotations

import math
import random
import time

import numpy as np

from stingnlp.path3d import Path3D
from stingnlp.validate3d import validate3d
from stingnlp.weights import NLP_WEIGHTS

#: OMPL goal threshold (mm); the validator's target tolerance is 0.5 mm.
GOAL_THRESHOLD = 0.4
#: OMPL motion-check spacing (mm).
OMPL_CHECK_MM = 0.2
#: Turning-radius widening factor when an OMPL path breaks the κ bound, and how often
#: (RRT within its budget; the optimising planners at most :data:`MAX_WIDEN_STAR` times).
WIDEN = 1.15
MAX_WIDEN = 3
MAX_WIDEN_STAR = 1
#: Margin (mm) of OMPL's position bounds around the start–target box.
OMPL_MARGIN = 40.0
#: The planners' range (mm; OMPL's default, a fifth of the space's extent, makes every
#: motion check hundreds of states).
OMPL_RANGE = 60.0
#: Integration step of the risk objective (mm, one voxel of the bundled volume).
RISK_STEP_MM = 1.0
#: Output spacing of every path (mm).
DS = 0.5
#: The planners ``--ompl`` accepts and their row names.
PLANNERS = {"RRT": "ompl-rrt", "RRTstar": "ompl-rrtstar", "BITstar": "ompl-bitstar",
            "RRTstar-risk": "ompl-rrtstar-risk", "BITstar-risk": "ompl-bitstar-risk"}


def level_frame(start, target) -> np.ndarray:
    """Rows e1, e2, e3: e1 the start direction, e3 normal to the plane of e1 and the
    target (so the start is level and the target at z′ = 0)."""
    e1 = start.direction
    d = target.position - start.position
    side = d - (d @ e1) * e1
    if np.linalg.norm(side) < 1e-9:
        side = np.cross(e1, [0.0, 0.0, 1.0]) if abs(e1[2]) < 0.9 else np.cross(e1, [1.0, 0.0, 0.0])
    e2 = side / np.linalg.norm(side)
    return np.vstack([e1, e2, np.cross(e1, e2)])


class FastField:
    """Pure-Python point queries for OMPL's callbacks (numpy per point is too slow):
    the volume's clearance and raw risk at voxel centres, interpolated trilinearly —
    the same values as ``Volume.clearance`` / ``Volume.risk`` inside the volume — and
    raw ``avoid`` by the nearest voxel.  Outside the volume: invalid, risk 1."""

    def __init__(self, vol):
        n = vol.shape
        ijk = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1).reshape(-1, 3)
        self.clear = vol.clearance(vol.voxel_to_world(ijk).reshape(-1, 3)).astype(float).tolist()
        self.raw_risk = (vol.levels.astype(float) / 5.0).ravel().tolist()
        self.avoid = vol.avoid.ravel().tolist()
        self.n = n
        self.m = np.linalg.inv(vol.affine)[:3].tolist()

    def _voxel(self, x, y, z):
        m = self.m
        return (m[0][0] * x + m[0][1] * y + m[0][2] * z + m[0][3], m[1][0] * x + m[1][1] * y + m[1][2] * z + m[1][3],
                m[2][0] * x + m[2][1] * y + m[2][2] * z + m[2][3])

    def in_avoid(self, x, y, z):
        i, j, k = (int(round(v)) for v in self._voxel(x, y, z))
        a, b, c = self.n
        if not (0 <= i < a and 0 <= j < b and 0 <= k < c):
            return True
        return self.avoid[(i * b + j) * c + k]

    def _trilinear(self, g, outside, x, y, z):
        u, v, w = self._voxel(x, y, z)
        a, b, c = self.n
        i, j, k = math.floor(u), math.floor(v), math.floor(w)
        if not (0 <= i < a - 1 and 0 <= j < b - 1 and 0 <= k < c - 1):
            return outside
        fu, fv, fw = u - i, v - j, w - k
        base = (i * b + j) * c + k
        out = 0.0
        for di, wi in ((0, 1 - fu), (1, fu)):
            for dj, wj in ((0, 1 - fv), (1, fv)):
                row = base + (di * b + dj) * c
                out += wi * wj * ((1 - fw) * g[row] + fw * g[row + 1])
        return out

    def clearance(self, x, y, z):
        """Signed clearance (mm); −1 outside the volume."""
        return self._trilinear(self.clear, -1.0, x, y, z)

    def risk(self, x, y, z):
        """Raw risk 0..1; 1 outside the volume."""
        return self._trilinear(self.raw_risk, 1.0, x, y, z)


def _make_objective(si, space, to_world, field, weights):
    """:class:`RiskObjective3D` (imported here: it subclasses an OMPL class)."""
    from risk_objective import IntegratedCost

    class RiskObjective3D(IntegratedCost):
        """α + γ·risk at a state of the level frame (world risk of :class:`FastField`)."""

        def __init__(self):
            a, _, g = weights
            super().__init__(si, space, a, RISK_STEP_MM)
            self.a, self.g = float(a), float(g)

        def point_cost(self, s):
            return self.a + self.g * field.risk(*to_world(s[0], s[1], s[2]))

    return RiskObjective3D()


def run_ompl(vol, probe, start, target, *, radius, time_limit, seed, field=None, planner="RRT", weights=None):
    """One OMPL query on ``VanaOwenStateSpace(radius)``.

    Returns
    -------
    (points or None, solve time (s), time to the first solution (s) or None)
        ``points``: the best solution's positions (world mm, every 0.1 mm).
    """
    from ompl import base as ob
    from ompl import geometric as og

    if planner not in PLANNERS:
        raise ValueError(f"planner: expected one of {sorted(PLANNERS)}, got {planner!r}")
    rot = level_frame(start, target)
    p0 = start.position
    loc_t = rot @ (target.position - p0)
    space = ob.VanaOwenStateSpace(float(radius))
    b = ob.RealVectorBounds(3)
    for i in range(3):
        b.setLow(i, float(min(0.0, loc_t[i]) - OMPL_MARGIN))
        b.setHigh(i, float(max(0.0, loc_t[i]) + OMPL_MARGIN))
    space.setBounds(b)
    si = ob.SpaceInformation(space)
    entry2 = probe.diameter ** 2
    field = field or FastField(vol)
    clearance, in_avoid = field.clearance, field.in_avoid
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot.tolist()
    px, py, pz = p0.tolist()

    def to_world(a, b, c):
        return (px + r00 * a + r10 * b + r20 * c, py + r01 * a + r11 * b + r21 * c, pz + r02 * a + r12 * b + r22 * c)

    def valid(s):
        a, b, c = s[0], s[1], s[2]
        if a * a + b * b + c * c < entry2:
            return not in_avoid(*to_world(a, b, c))
        return clearance(*to_world(a, b, c)) >= 0.0

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(OMPL_CHECK_MM / space.getMaximumExtent())
    si.setMotionValidator(ob.VanaOwenMotionValidator(si))
    si.setup()
    rng = random.Random(seed)

    class Goal(ob.GoalSampleableRegion):
        def __init__(self):
            super().__init__(si)
            self.setThreshold(GOAL_THRESHOLD)

        def distanceGoal(self, s):
            return math.dist((s[0], s[1], s[2]), loc_t)

        def sampleGoal(self, s):
            s[0], s[1], s[2] = (float(v) for v in loc_t)
            s[3] = rng.uniform(-0.5, 0.5)
            s.setYaw(rng.uniform(-math.pi, math.pi))

        def maxSampleCount(self):
            return 64

        def couldSample(self):
            return True

    pdef = ob.ProblemDefinition(si)
    s0 = space.allocState()
    s0[0], s0[1], s0[2], s0[3] = 0.0, 0.0, 0.0, 0.0
    s0.setYaw(0.0)
    pdef.addStartState(s0)
    goal = Goal()
    pdef.setGoal(goal)
    kind, _, objective_name = planner.partition("-")
    pl = {"RRT": og.RRT, "RRTstar": og.RRTstar, "BITstar": og.BITstar}[kind](si)
    objective = None
    if objective_name == "risk":
        objective = _make_objective(si, space, to_world, field, weights or NLP_WEIGHTS)
        pdef.setOptimizationObjective(objective)
    elif kind != "RRT":
        pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    if kind != "BITstar":
        pl.setRange(OMPL_RANGE)
    pl.setProblemDefinition(pdef)
    pl.setup()
    # solve until the first exact solution (an optimising planner publishes its solution
    # only when solve() returns, so its objective is made satisfiable by any path for
    # the first call), then go on from the same tree for the rest of the budget
    obj = pdef.getOptimizationObjective() if kind != "RRT" else None
    threshold = obj.getCostThreshold() if obj is not None else None
    if obj is not None:
        obj.setCostThreshold(obj.infiniteCost())
    t0 = time.perf_counter()
    ptc = ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(float(time_limit)),
                                           ob.exactSolnPlannerTerminationCondition(pdef))
    pl.solve(ptc)
    t_first = time.perf_counter() - t0 if pdef.hasExactSolution() else None
    rest = float(time_limit) - (time.perf_counter() - t0)
    if obj is not None:
        obj.setCostThreshold(threshold)
        if t_first is not None and rest > 0:
            pl.solve(rest)
    dt = time.perf_counter() - t0
    pts = None
    if pdef.hasExactSolution():
        path = pdef.getSolutionPath()
        path.interpolate(max(2, int(math.ceil(path.length() / 0.1))))
        loc = np.array([[st[0], st[1], st[2]] for st in path.getStates()])
        pts = p0 + loc @ rot
    del pl, pdef, goal, s0, objective
    return pts, dt, t_first


def ompl_case(vol, probe, start, target, *, time_limit, seed, field=None, planner="RRT"):
    """RRT (stops at its first solution; the widened re-plans share ``time_limit``) or
    an optimising planner (runs ``time_limit`` per attempt, at most
    :data:`MAX_WIDEN_STAR` widenings), a result dict like ``compare3d.stingnlp_case``'s
    with ``first_time`` (s to the first solution of the first attempt that found one)
    and the path's ``risk`` (∫ raw risk ds, mm); ``path`` is the last Path3D found (kept in
    memory for the figure, not written)."""
    radius, total = probe.rmin, 0.0
    rec = {"found": False, "valid": False, "kappa_ok": False, "first_time": None}
    star = planner != "RRT"
    for _ in range((MAX_WIDEN_STAR if star else MAX_WIDEN) + 1):
        budget = time_limit if star else max(0.1, time_limit - total)
        pts, dt, t_first = run_ompl(vol, probe, start, target, radius=radius, time_limit=budget, seed=seed,
                                    field=field, planner=planner)
        if pts is None:
            total += dt
            break
        if rec["first_time"] is None:
            rec["first_time"] = total + t_first
        total += dt
        rec["found"] = True
        path = Path3D.from_positions(pts, ds=DS, method=PLANNERS[planner], start=start, target=target, probe=probe,
                                     waived=("kappa_rate",))
        rep = validate3d(path, vol, probe, start, target, waive=("kappa_rate",))
        kinds = sorted(rep.kinds())
        rec.update(valid=rep.ok, kappa_ok="kappa" not in kinds, violations=kinds, radius=radius, path=path,
                   length=path.length, max_kappa_ratio=float(rep.measured.get("max_kappa", float("nan")) * probe.rmin),
                   risk=float(path.costs(vol, probe)["risk"]))
        if rep.ok or "kappa" not in kinds or (not star and total >= time_limit):
            break
        radius *= WIDEN
    rec["time"] = total
    return rec
