"""3-D benchmark: the warm-start planners against OMPL RRT on Dubins-airplane paths.

Usage::

    PYTHONPATH=. python benchmarks/compare3d.py [--quick] [--time-limit 10] [--ompl RRT,RRTstar | --no-ompl]

On the frozen cases of ``benchmarks/cases3d.json`` (made by ``benchmarks/cases3d.py``
on ``maps/mni_brain.nii.gz``), one run, the same machine load for all:

* ``rgrrt3d`` and ``smooth3d`` (stingnlp), seed = case index;
* OMPL ``RRT`` and ``RRTstar`` (length objective) on ``ob.VanaOwenStateSpace(R)`` (3-D Dubins airplane: bounded turning
  radius and pitch), in a frame where the start direction is level (x′ along it) and
  the target lies in the level plane (the plane of the start direction and the target
  is z′ = 0, so the planar optimum needs no pitch).  Validity: clearance ≥ 0 on the
  volume's trilinear field, raw ``avoid`` only within one probe diameter (Euclidean)
  of the start (the entry rule); motions checked every :data:`OMPL_CHECK_MM`.  The goal
  is the target position with any direction (a sampleable region, threshold
  :data:`GOAL_THRESHOLD`).  Its paths can exceed 1/R where turning and climbing combine,
  so every one goes through ``validate3d`` (κ' waived: κ jumps between segments) and,
  if κ fails, the query is re-planned with R widened by :data:`WIDEN` (up to
  :data:`MAX_WIDEN` times).

Per planner: success (SOLVED and valid by validate3d), valid κ, median planning time and
its ratio to ``rgrrt3d``'s median in the same run, and the median length over the
planar lower bound (:func:`stingnlp.planners.arcs3d.planar_lower_bound`, the shortest
curvature-bounded path from the start pose to the target point, obstacles ignored).
Results go to ``benchmarks/results/compare3d.json``; a table is printed.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from stingnlp.geometry3d import Pose3D, Target3D  # noqa: E402
from stingnlp.path3d import Path3D  # noqa: E402
from stingnlp.planners.arcs3d import planar_lower_bound  # noqa: E402
from stingnlp.planners.registry import plan  # noqa: E402
from stingnlp.probe import Probe  # noqa: E402
from stingnlp.validate3d import validate3d  # noqa: E402
from stingnlp.volume import Volume  # noqa: E402

import cases3d  # noqa: E402
import nlp3d_rows  # noqa: E402

RESULTS = HERE / "results" / "compare3d.json"
METHODS = ("rgrrt3d", "smooth3d")
#: OMPL goal threshold (mm); the validator's target tolerance is 0.5 mm.
GOAL_THRESHOLD = 0.4
#: OMPL motion-check spacing (mm).
OMPL_CHECK_MM = 0.2
#: Turning-radius widening factor when an OMPL path breaks the κ bound, and how often.
WIDEN = 1.15
MAX_WIDEN = 3
MAX_WIDEN_STAR = 1
#: Margin (mm) of OMPL's position bounds around the start–target box.
OMPL_MARGIN = 40.0
#: OMPL RRT's range (mm; its default, a fifth of the space's extent, makes every
#: motion check hundreds of states).
OMPL_RANGE = 60.0
#: Output spacing of every path (mm).
DS = 0.5


def level_frame(start: Pose3D, target: Target3D) -> np.ndarray:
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
    """Pure-Python point queries for OMPL's validity callback (numpy per point is too
    slow): the volume's clearance at voxel centres, interpolated trilinearly — the same
    values as ``Volume.clearance`` inside the volume — and raw ``avoid`` by the nearest
    voxel.  Points outside the volume are invalid."""

    def __init__(self, vol):
        n = vol.shape
        ijk = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), axis=-1).reshape(-1, 3)
        self.clear = vol.clearance(vol.voxel_to_world(ijk).reshape(-1, 3)).astype(float).tolist()
        self.avoid = vol.avoid.ravel().tolist()
        self.n = n
        self.inv = vol.world_to_voxel  # only for set-up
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

    def clearance(self, x, y, z):
        u, v, w = self._voxel(x, y, z)
        a, b, c = self.n
        i, j, k = math.floor(u), math.floor(v), math.floor(w)
        if not (0 <= i < a - 1 and 0 <= j < b - 1 and 0 <= k < c - 1):
            return -1.0
        fu, fv, fw = u - i, v - j, w - k
        g = self.clear
        base = (i * b + j) * c + k
        out = 0.0
        for di, wi in ((0, 1 - fu), (1, fu)):
            for dj, wj in ((0, 1 - fv), (1, fv)):
                row = base + (di * b + dj) * c
                out += wi * wj * ((1 - fw) * g[row] + fw * g[row + 1])
        return out


def run_ompl(vol, probe, start, target, *, radius, time_limit, seed, field=None, planner="RRT"):
    """One OMPL RRT query on ``VanaOwenStateSpace(radius)``; the solution's positions
    (world mm, dense) or None, and the solve time (s)."""
    from ompl import base as ob
    from ompl import geometric as og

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

    def valid(s):
        a, b, c = s[0], s[1], s[2]
        x = px + r00 * a + r10 * b + r20 * c
        y = py + r01 * a + r11 * b + r21 * c
        z = pz + r02 * a + r12 * b + r22 * c
        if a * a + b * b + c * c < entry2:
            return not in_avoid(x, y, z)
        return clearance(x, y, z) >= 0.0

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
    if planner == "RRT":
        pl = og.RRT(si)
    elif planner == "RRTstar":
        pl = og.RRTstar(si)
        pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    else:
        raise ValueError(f"planner: expected 'RRT' or 'RRTstar', got {planner!r}")
    pl.setRange(OMPL_RANGE)
    pl.setProblemDefinition(pdef)
    pl.setup()
    t0 = time.perf_counter()
    pl.solve(float(time_limit))
    dt = time.perf_counter() - t0
    pts = None
    if pdef.hasExactSolution():
        path = pdef.getSolutionPath()
        path.interpolate(max(2, int(math.ceil(path.length() / 0.1))))
        loc = np.array([[st[0], st[1], st[2]] for st in path.getStates()])
        pts = p0 + loc @ rot
    del pl, pdef, goal, s0
    return pts, dt


def ompl_case(vol, probe, start, target, *, time_limit, seed, field=None, planner="RRT"):
    """OMPL RRT (stops at its first solution; the widened re-plans share ``time_limit``)
    or RRT* (runs ``time_limit`` per attempt, at most :data:`MAX_WIDEN_STAR` widenings)
    with radius widening; a result dict like :func:`stingnlp_case`'s."""
    radius, total = probe.rmin, 0.0
    rec = {"found": False, "valid": False, "kappa_ok": False}
    star = planner == "RRTstar"
    for k in range((MAX_WIDEN_STAR if star else MAX_WIDEN) + 1):
        budget = time_limit if star else max(0.1, time_limit - total)
        pts, dt = run_ompl(vol, probe, start, target, radius=radius, time_limit=budget, seed=seed, field=field,
                           planner=planner)
        total += dt
        if pts is None:
            break
        rec["found"] = True
        path = Path3D.from_positions(pts, ds=DS, method=f"ompl-{planner.lower()}", start=start, target=target, probe=probe,
                                     waived=("kappa_rate",))
        rep = validate3d(path, vol, probe, start, target, waive=("kappa_rate",))
        kinds = sorted(rep.kinds())
        rec.update(valid=rep.ok, kappa_ok="kappa" not in kinds, violations=kinds, radius=radius,
                   length=path.length, max_kappa_ratio=float(rep.measured.get("max_kappa", float("nan")) * probe.rmin),
                   risk=float(path.costs(vol, probe)["risk"]))
        if rep.ok or "kappa" not in kinds or (not star and total >= time_limit):
            break
        radius *= WIDEN
    rec["time"] = total
    return rec


def stingnlp_case(vol, probe, start, target, method, seed):
    t0 = time.perf_counter()
    waive = ("kappa_rate",) if method == "rgrrt3d" else ()      # arcs: κ jumps (the registry refuses it unwaived)
    res = plan(vol, probe, start, target, method=method, rng=seed, ds=DS, waive=waive)
    dt = time.perf_counter() - t0
    rec = {"status": res.status.value, "time": dt, "found": res.path is not None, "valid": False, "kappa_ok": False}
    if res.path is not None:
        waive = ("kappa_rate",) if method == "rgrrt3d" else ()
        rep = validate3d(res.path, vol, probe, start, target, waive=waive)       # re-check, independently
        rec.update(valid=rep.ok and res.ok, kappa_ok="kappa" not in rep.kinds(), length=res.path.length,
                   max_kappa_ratio=float(rep.measured.get("max_kappa", float("nan")) * probe.rmin),
                   max_rate_ratio=float(rep.measured.get("max_kappa_rate", float("nan")) / probe.kappa_rate_max))
    return rec


def summarise(rows, names):
    base = np.median([r["planners"]["rgrrt3d"]["time"] for r in rows]) if rows else float("nan")
    out = {}
    for name in names:
        recs = [r["planners"][name] for r in rows if name in r["planners"]]
        ok = [r for r in recs if r["valid"]]
        lb = [r["length"] / row["lower_bound"] for row in rows for r in [row["planners"].get(name)]
              if r is not None and r["valid"]]
        t = float(np.median([r["time"] for r in recs])) if recs else float("nan")
        t_ok = float(np.median([r["time"] for r in ok])) if ok else float("nan")
        out[name] = {"cases": len(recs), "success": len(ok), "found": sum(r["found"] for r in recs),
                     "kappa_ok": sum(r["kappa_ok"] for r in recs if r["found"]),
                     "median_time_s": t, "time_ratio_to_rgrrt3d": t / base if base > 0 else float("nan"),
                     "median_time_solved_s": t_ok,
                     "median_length_over_lb": float(np.median(lb)) if lb else float("nan"),
                     "success_behind": sum(r["planners"][name]["valid"] for r in rows if r["behind_ventricle"]),
                     "cases_behind": sum(1 for r in rows if r["behind_ventricle"])}
    return out


def table(summary) -> str:
    head = (f"{'planner':<12}{'success':>9}{'behind':>8}{'κ ok':>7}{'med t (s)':>11}{'t/rgrrt3d':>11}"
            f"{'t solved':>10}{'L/LB':>8}")
    lines = [head, "-" * len(head)]
    for name, s in summary.items():
        lines.append(f"{name:<12}{s['success']:>4}/{s['cases']:<4}{s['success_behind']:>3}/{s['cases_behind']:<4}"
                     f"{s['kappa_ok']:>3}/{s['found']:<3}{s['median_time_s']:>11.3f}{s['time_ratio_to_rgrrt3d']:>11.2f}"
                     f"{s['median_time_solved_s']:>10.3f}{s['median_length_over_lb']:>8.3f}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="first 4 cases, short OMPL budget")
    ap.add_argument("--time-limit", type=float, default=10.0, help="OMPL budget per query (s)")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--ompl", default="RRT,RRTstar", help="OMPL planners, comma-separated (RRT, RRTstar)")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--nlp-seeds", default="0,1,2", help="seeds of the NLP row (empty: no NLP row)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the NLP's bundled/x2 scaling runs")
    ap.add_argument("--table", metavar="RESULTS.json", help="only re-summarise a saved run and print its table")
    args = ap.parse_args(argv)
    if args.table:
        doc = json.loads(FsPath(args.table).read_text())
        names = list(doc["cases"][0]["planners"]) if doc["cases"] else []
        doc["summary"] = summarise(doc["cases"], names)
        FsPath(args.table).write_text(json.dumps(doc, indent=1) + "\n")
        print(table(doc["summary"]))
        return
    cases = cases3d.load()
    if args.quick:
        cases = cases[:4]
        args.time_limit = min(args.time_limit, 2.0)
    t0 = time.perf_counter()
    vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
    load_time = time.perf_counter() - t0
    use_ompl = not args.no_ompl
    if use_ompl:
        try:
            from ompl import util as ou

            ou.setLogLevel(ou.LOG_NONE)
            ou.RNG.setSeed(1)
        except ImportError:
            use_ompl = False
    ompl_names = {"RRT": "ompl-rrt", "RRTstar": "ompl-rrtstar"}
    ompl_planners = [p for p in args.ompl.split(",") if p] if use_ompl else []
    for p in ompl_planners:
        if p not in ompl_names:
            ap.error(f"--ompl: expected RRT and/or RRTstar, got {p!r}")
    names = list(METHODS) + [ompl_names[p] for p in ompl_planners] + (["nlp"] if args.nlp_seeds.strip() else [])
    field = FastField(vol) if use_ompl else None
    nlp_seeds = [int(v) for v in args.nlp_seeds.split(",") if v.strip()]
    setup = {"volume_load_s": load_time}
    if nlp_seeds:
        t1 = time.perf_counter()
        nlp3d_rows.nlp_fields(vol)
        setup["nlp_fields_s"] = time.perf_counter() - t1
    rows = []
    for i, c in enumerate(cases):
        probe = Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
        start, target = Pose3D(*c["start"]), Target3D(*c["target"])
        row = {"name": c["name"], "rmin": c["rmin"], "behind_ventricle": c["behind_ventricle"],
               "lower_bound": planar_lower_bound(start.position, start.direction, target.position, probe.rmin),
               "planners": {}}
        for m in METHODS:
            row["planners"][m] = stingnlp_case(vol, probe, start, target, m, i)
        for p in ompl_planners:
            row["planners"][ompl_names[p]] = ompl_case(vol, probe, start, target, time_limit=args.time_limit,
                                                       seed=i, field=field, planner=p)
        if nlp_seeds:
            recs, first = [], None
            for sd in nlp_seeds:
                rec, res = nlp3d_rows.nlp_case(vol, probe, start, target, sd, DS)
                recs.append(rec)
                first = first or (res if rec["valid"] else None)
            row["nlp_seeds"] = recs
            row["planners"]["nlp"] = dict(recs[0])
            if first is not None:
                row["replan"] = nlp3d_rows.replan_case(vol, probe, first, target, DS)
        rows.append(row)
        print(c["name"], {k: (v["valid"], round(v["time"], 2)) for k, v in row["planners"].items()}, flush=True)
    summary = summarise(rows, names)
    doc = {"format": "stingnlp.compare3d/1", "volume": cases3d.VOLUME.name, "volume_load_s": load_time,
           "ompl_time_limit_s": args.time_limit if use_ompl else None, "quick": bool(args.quick),
           "summary": summary, "cases": rows}
    if nlp_seeds:
        doc["nlp"] = nlp3d_rows.summarise_nlp(rows)
        doc["nlp"]["seeds"] = nlp_seeds
        doc["nlp_setup"] = setup
        if not args.no_scaling:
            doc["nlp_scaling"] = nlp3d_rows.scaling(cases[0])
    out = FsPath(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print()
    print(table(summary))
    if nlp_seeds:
        print()
        print(nlp3d_rows.table_nlp(doc["nlp"]))
        print("  set-up:", {k: round(v, 2) for k, v in setup.items()})
        for sc in doc.get("nlp_scaling", []):
            print("  scaling:", sc)
    print(f"\n{len(rows)} cases; success = SOLVED and valid by validate3d; L/LB = median length over the planar "
          f"lower bound (valid paths); results -> {out}")


if __name__ == "__main__":
    main()
