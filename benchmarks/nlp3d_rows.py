"""The 3-D NLP's rows of ``compare3d.py``: per seed, replanning, set-up and scaling.

Called by :mod:`compare3d` (``--nlp-seeds 0,1,2``), in the same run as every other
planner.  Per case and seed: status, validity (validate3d, no waiver, re-checked here),
time, the time with everything built (minus solver construction), risk, the warm start's
risk, length.  Replanning: from the seed-0 solution, a tip 0.3 mm and 0.5° off the path at
30 % of its length; the warm replan against a fresh query from that tip (solvers built),
each the median of :data:`REPLAN_REPEATS` calls (a controller replans at its rate; the
first calls' times and ratio are kept too), with the replan's stages and iterations, and a
projected replan's J against IPOPT's replan from the same tip (not timed).
Scaling: the bundled volume and its ×2 refinement, each in its own process (peak RSS).
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from stingnlp.geometry3d import Pose3D  # noqa: E402
from stingnlp.planners.nlp3d import nlp_fields, planner_for3d, plan_nlp3d  # noqa: E402
from stingnlp.validate3d import validate3d  # noqa: E402

#: Tip perturbation of the replanning test: lateral offset (mm) and rotation (deg).
REPLAN_OFFSET_MM, REPLAN_ROT_DEG, REPLAN_AT = 0.3, 0.5, 0.3
#: Calls of the replan and of the fresh query from its tip (each timed; medians compared).
REPLAN_REPEATS = 3


def nlp_case(vol, probe, start, target, seed, ds):
    t0 = time.perf_counter()
    res = plan_nlp3d(vol, probe, start, target, rng=seed, ds=ds)
    dt = time.perf_counter() - t0
    rec = {"seed": seed, "status": res.status.value, "time": dt,
           "time_built": dt - res.timings.get("build", 0.0), "timings": dict(res.timings),
           "found": res.path is not None, "valid": False, "kappa_ok": False, "rate_ok": False}
    if res.path is not None:
        rep = validate3d(res.path, vol, probe, start, target)           # no waiver
        rec.update(valid=bool(rep.ok and res.ok), kappa_ok="kappa" not in rep.kinds(),
                   rate_ok="kappa_rate" not in rep.kinds(), length=res.path.length,
                   risk=float(res.path.costs["risk"]),
                   max_rate_ratio=float(rep.measured["max_kappa_rate"] / probe.kappa_rate_max))
        ini = res.info.get("initial")
        if ini is not None and getattr(ini, "path", None) is not None:
            rec["warm_risk"] = float(ini.path.costs["risk"])
    return rec, res


def tip_pose3d(path, at=REPLAN_AT, offset=REPLAN_OFFSET_MM, deg=REPLAN_ROT_DEG, phi=0.0):
    """A tracking error at ``at`` of the path's length: ``offset`` mm sideways and turned
    ``deg``° the same way, the side ``phi``° about the tangent from t × x (t × y near x)."""
    i = int(np.searchsorted(path.s, at * path.length))
    t = path.tangents[i] / np.linalg.norm(path.tangents[i])
    a = np.cross(t, [1.0, 0.0, 0.0] if abs(t[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    side = math.cos(math.radians(phi)) * a + math.sin(math.radians(phi)) * np.cross(t, a)
    rot = math.radians(deg)
    return Pose3D(*(path.points[i] + offset * side), *(t * math.cos(rot) + side * math.sin(rot)))


def replan_case(vol, probe, res, target, ds):
    tip = tip_pose3d(res.path)
    pl = planner_for3d(vol, probe)
    built, first = [], None
    for _ in range(REPLAN_REPEATS):        # the same replan (deterministic), timed each time
        t0 = time.perf_counter()
        r = pl.replan(res, tip, rng=0, ds=ds)
        t_replan = time.perf_counter() - t0
        built.append(t_replan - r.timings.get("build", 0.0))
        first = first or (t_replan, r)
    ok = r.path is not None and r.ok and validate3d(r.path, vol, probe, tip, target).ok
    rec = {"replan_time": first[0], "replan_built": float(np.median(built)), "replan_first_built": built[0],
           "replan_built_calls": built, "replan_ok": bool(ok), "replan_attempts": r.info.get("attempts"),
           "replan_stages": {k: float(v) for k, v in first[1].timings.items()},
           "replan_iterations": r.info.get("iterations"), "replan_projected": bool(r.info.get("projected"))}
    if ok and r.info.get("projected"):
        # the replan re-optimised by IPOPT from the same tip (not timed): J of the projection against it
        other = planner_for3d(vol, probe, replace(pl.options, replan_project=False)).replan(res, tip, rng=0, ds=ds)
        if other.ok:
            rec["replan_j_over_ipopt"] = float(r.info["objective"] / other.info["objective"])
    # a fresh query from the same tip with everything built (the warm start included)
    try:
        fresh = []
        for _ in range(REPLAN_REPEATS):
            t0 = time.perf_counter()
            f = pl.plan(tip, target, rng=0, ds=ds)
            t_fresh = time.perf_counter() - t0
            fresh.append(t_fresh - f.timings.get("build", 0.0))
            rec.setdefault("fresh_time", t_fresh)
        rec.update(fresh_built=float(np.median(fresh)), fresh_first_built=fresh[0], fresh_built_calls=fresh,
                   fresh_ok=bool(f.ok))
    except Exception as exc:       # e.g. the tip is refused as an entry
        rec.update(fresh_error=str(exc))
    return rec


def summarise_nlp(rows, ompl_name="ompl-rrt"):
    recs = [r for row in rows for r in row.get("nlp_seeds", [])]
    solved = [r for r in recs if r["valid"]]
    ompl_solved = [row for row in rows if row["planners"].get(ompl_name, {}).get("valid")]
    must = [(row["name"], r["seed"], r["valid"]) for row in ompl_solved for r in row.get("nlp_seeds", [])]
    t_ratio, risk_ompl = [], []
    for row in ompl_solved:
        o = row["planners"][ompl_name]
        for r in row["nlp_seeds"]:
            if r["valid"]:
                t_ratio.append(r["time_built"] / o["time"])
                if "risk" in o:
                    risk_ompl.append(r["risk"] / o["risk"])
    warm = [r["risk"] / r["warm_risk"] for r in solved if r.get("warm_risk")]
    lb = [r["length"] / row["lower_bound"] for row in rows for r in row.get("nlp_seeds", []) if r["valid"]]
    rp = [row["replan"] for row in rows if "replan" in row]
    rr = [r["replan_built"] / r["fresh_built"] for r in rp if r["replan_ok"] and r.get("fresh_ok")]
    rr1 = [r["replan_first_built"] / r["fresh_first_built"] for r in rp
           if r["replan_ok"] and r.get("fresh_ok") and "replan_first_built" in r]
    return {
        "queries": len(recs), "valid": len(solved), "found": sum(r["found"] for r in recs),
        "rate_ok_of_found": f"{sum(r['rate_ok'] for r in recs if r['found'])}/{sum(r['found'] for r in recs)}",
        "ompl_solved_cases": len(ompl_solved), "ompl_solved_all_seeds_solved": all(v for _, _, v in must),
        "missed_ompl_cases": sorted({f"{n}@{s}" for n, s, v in must if not v}),
        "median_time_s": float(np.median([r["time"] for r in solved])) if solved else math.nan,
        "median_time_built_s": float(np.median([r["time_built"] for r in solved])) if solved else math.nan,
        "median_ratio_to_ompl_rrt_time": float(np.median(t_ratio)) if t_ratio else math.nan,
        "max_ratio_to_ompl_rrt_time": float(np.max(t_ratio)) if t_ratio else math.nan,
        "ratio_to_ompl_rrt_time_within_1": f"{sum(t <= 1.0 for t in t_ratio)}/{len(t_ratio)}",
        "median_risk_over_ompl_rrt": float(np.median(risk_ompl)) if risk_ompl else math.nan,
        "median_risk_over_warm_start": float(np.median(warm)) if warm else math.nan,
        "median_length_over_lb": float(np.median(lb)) if lb else math.nan,
        "replans": len(rp), "replan_success": sum(r["replan_ok"] for r in rp),
        "median_replan_s": float(np.median([r["replan_built"] for r in rp if r["replan_ok"]])) if rp else math.nan,
        "median_fresh_s": float(np.median([r["fresh_built"] for r in rp if r.get("fresh_ok")])) if rp else math.nan,
        "median_replan_over_fresh": float(np.median(rr)) if rr else math.nan,
        "median_first_replan_over_first_fresh": float(np.median(rr1)) if rr1 else math.nan,
        "replan_repeats": REPLAN_REPEATS,
        "replans_projected": sum(bool(r.get("replan_projected")) for r in rp if r["replan_ok"]),
        "projected_j_over_ipopt": [float(np.median(jr)), float(np.max(jr))] if (jr := [
            r["replan_j_over_ipopt"] for r in rp if "replan_j_over_ipopt" in r]) else None,
    }


def table_nlp(s) -> str:
    return "\n".join([
        f"nlp: {s['valid']}/{s['queries']} queries valid (no waiver), κ' held on {s['rate_ok_of_found']} found paths",
        f"  every OMPL-RRT-solved case solved for every seed: {s['ompl_solved_all_seeds_solved']} "
        f"({s['ompl_solved_cases']} cases; missed {s['missed_ompl_cases']})",
        f"  per query: median {s['median_time_s']:.3f} s, with solvers built {s['median_time_built_s']:.3f} s; "
        f"/ OMPL RRT first-solution time: median {s['median_ratio_to_ompl_rrt_time']:.2f}, max "
        f"{s['max_ratio_to_ompl_rrt_time']:.2f}, ≤ 1× on {s.get('ratio_to_ompl_rrt_time_within_1', '?')} case-seeds",
        f"  risk / OMPL RRT's: {s['median_risk_over_ompl_rrt']:.3f}; risk / warm start's: "
        f"{s['median_risk_over_warm_start']:.3f}; length / planar LB: {s['median_length_over_lb']:.3f}",
        f"  replans: {s['replan_success']}/{s['replans']} valid; median {s['median_replan_s']:.3f} s vs fresh "
        f"{s['median_fresh_s']:.3f} s (each the median of {s.get('replan_repeats', 1)} calls); ratio median "
        f"{s['median_replan_over_fresh']:.2f} (first calls: {s.get('median_first_replan_over_first_fresh', math.nan):.2f}); "
        f"{s.get('replans_projected', 0)} projected, J / IPOPT's replan from the same tip (median, max) "
        f"{s.get('projected_j_over_ipopt')}",
    ])


# ------------------------------------------------------------------ scaling (one process per volume)
def _scaling_child(refine: int, case: dict):
    from stingnlp.probe import Probe
    from stingnlp.geometry3d import Target3D
    from stingnlp.volume import Volume

    import cases3d

    t0 = time.perf_counter()
    base = Volume.from_nifti(cases3d.VOLUME, probe_diameter=case["probe_diameter"])
    if refine > 1:
        lv = base.levels
        for ax in range(3):
            lv = np.repeat(lv, refine, axis=ax)
        aff = base.affine.copy()
        aff[:3, :3] /= refine
        aff[:3, 3] -= (base.affine[:3, :3] @ np.full(3, 0.5 - 0.5 / refine))
        t0 = time.perf_counter()
        vol = Volume(lv, aff, case["probe_diameter"], name=f"x{refine}")
        del lv
    else:
        vol = base
    t_vol = time.perf_counter() - t0
    t0 = time.perf_counter()
    nlp_fields(vol)
    t_fields = time.perf_counter() - t0
    probe = Probe(rmin=case["rmin"], diameter=case["probe_diameter"], kappa_rate_max=case["kappa_rate_max"])
    start, target = Pose3D(*case["start"]), Target3D(*case["target"])
    first = plan_nlp3d(vol, probe, start, target, rng=0)
    t0 = time.perf_counter()
    second = plan_nlp3d(vol, probe, start, target, rng=0)
    t_q = time.perf_counter() - t0
    print(json.dumps({"refine": refine, "shape": list(vol.shape), "volume_s": t_vol, "nlp_fields_s": t_fields,
                      "first_query_s": sum(first.timings.values()), "build_s": first.timings.get("build", 0.0),
                      "query_s": t_q, "status": second.status.value,
                      "peak_rss_mib": _peak_mib()}))


def _peak_mib() -> float:
    """This process's peak resident memory (VmHWM: unlike ru_maxrss, not inherited
    from the parent across exec)."""
    for line in FsPath("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def scaling(case: dict) -> list:
    out = []
    for refine in (1, 2):
        cmd = [sys.executable, __file__, "--scaling-child", str(refine), json.dumps(case)]
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=str(HERE), timeout=1800)
        line = p.stdout.strip().splitlines()[-1] if p.stdout.strip() else ""
        out.append(json.loads(line) if line.startswith("{") else {"refine": refine, "error": p.stderr[-2000:]})
    return out


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--scaling-child":
        sys.path.insert(0, str(HERE))
        _scaling_child(int(sys.argv[2]), json.loads(sys.argv[3]))
