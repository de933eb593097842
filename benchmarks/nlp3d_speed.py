"""The 3-D NLP's speed on a few cases: per query (everything built) against OMPL RRT's
time to its first κ-only path, and the warm replan against a fresh query, in one run.

Usage::

    PYTHONPATH=. python benchmarks/nlp3d_speed.py [--cases A,B] [--seeds 0,1,2] [--no-ompl]
        [--time-limit 10] [--out benchmarks/results/nlp3d_speed.json]

A quicker measurement than ``compare3d.py`` (which runs every planner on every case):
by default the cases OMPL RRT solved in the last full run (:data:`OMPL_SOLVED`).  The
rows are :mod:`nlp3d_rows`' (the same records as in ``compare3d.py``) and OMPL is
:func:`compare3d.ompl_case`, so the ratios are the ones the full benchmark reports.
Solvers are built once per case before timing (a first query, not counted).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import cases3d  # noqa: E402
import compare3d  # noqa: E402
import nlp3d_rows  # noqa: E402
from stingnlp.geometry3d import Pose3D, Target3D  # noqa: E402
from stingnlp.planners.arcs3d import planar_lower_bound  # noqa: E402
from stingnlp.probe import Probe  # noqa: E402
from stingnlp.volume import Volume  # noqa: E402

#: The cases OMPL RRT solved in the last full ``compare3d.py`` run (10 s budget).
OMPL_SOLVED = ("sidecar_straight_superior_left", "r35_00", "r35_02", "r35_07_behind", "r50_03", "r50_04",
               "r50_07_behind", "r80_02")
RESULTS = HERE / "results" / "nlp3d_speed.json"


def run(names, seeds, *, ompl: bool, time_limit: float) -> dict:
    cases = {c["name"]: c for c in cases3d.load()}
    vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
    nlp3d_rows.nlp_fields(vol)
    field = compare3d.FastField(vol) if ompl else None
    if ompl:
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(1)
    index = {name: i for i, name in enumerate(cases)}       # compare3d seeds OMPL by the case index
    rows = []
    for name in names:
        c, i = cases[name], index[name]
        probe = Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
        start, target = Pose3D(*c["start"]), Target3D(*c["target"])
        nlp3d_rows.nlp_case(vol, probe, start, target, seeds[0], compare3d.DS)      # builds the solvers
        row: dict = {"name": name, "planners": {},
                     "lower_bound": planar_lower_bound(start.position, start.direction, target.position, probe.rmin)}
        if ompl:
            row["planners"]["ompl-rrt"] = compare3d.ompl_case(vol, probe, start, target, time_limit=time_limit,
                                                              seed=i, field=field)
        recs, first = [], None
        for sd in seeds:
            rec, res = nlp3d_rows.nlp_case(vol, probe, start, target, sd, compare3d.DS)
            rec["iterations"] = res.info.get("iterations")
            recs.append(rec)
            first = first or (res if rec["valid"] else None)
        row["nlp_seeds"] = recs
        if first is not None:
            row["replan"] = nlp3d_rows.replan_case(vol, probe, first, target, compare3d.DS)
        rows.append(row)
        o = row["planners"].get("ompl-rrt", {})
        print(f"{name:32s} nlp {[round(r['time_built'], 3) for r in recs]} valid {[r['valid'] for r in recs]}"
              f" solve {[round(r['timings'].get('solve', 0), 3) for r in recs]} it {[r['iterations'] for r in recs]}"
              f" ompl {o.get('valid')} {o.get('time', math.nan):.3f}"
              f" replan {row.get('replan', {}).get('replan_built', math.nan):.3f}"
              f" fresh {row.get('replan', {}).get('fresh_built', math.nan):.3f}", flush=True)
    return {"rows": rows}


def summary(rows) -> dict:
    recs = [r for row in rows for r in row["nlp_seeds"]]
    per_case = {}
    for row in rows:
        o = row["planners"].get("ompl-rrt")
        if o and o.get("valid"):
            per_case[row["name"]] = [r["time_built"] / o["time"] for r in row["nlp_seeds"] if r["valid"]]
    ratios = [v for vs in per_case.values() for v in vs]
    risk_ompl = [r["risk"] / row["planners"]["ompl-rrt"]["risk"] for row in rows for r in row["nlp_seeds"]
                 if r["valid"] and row["planners"].get("ompl-rrt", {}).get("valid")
                 and row["planners"]["ompl-rrt"].get("risk")]
    risk_warm = [r["risk"] / r["warm_risk"] for r in recs if r["valid"] and r.get("warm_risk")]
    lb = [r["length"] / row["lower_bound"] for row in rows for r in row["nlp_seeds"] if r["valid"]]
    rp = [row["replan"] for row in rows if "replan" in row]
    rr = [r["replan_built"] / r["fresh_built"] for r in rp if r["replan_ok"] and r.get("fresh_ok")]
    return {"queries": len(recs), "valid": sum(r["valid"] for r in recs),
            "median_time_built_s": float(np.median([r["time_built"] for r in recs if r["valid"]])),
            "ratio_to_ompl_median": float(np.median(ratios)) if ratios else math.nan,
            "ratio_to_ompl_le_1": f"{sum(v <= 1.0 for v in ratios)}/{len(ratios)}",
            "median_risk_over_ompl_rrt": float(np.median(risk_ompl)) if risk_ompl else math.nan,
            "median_risk_over_warm_start": float(np.median(risk_warm)) if risk_warm else math.nan,
            "median_length_over_lb": float(np.median(lb)) if lb else math.nan,
            "replans_valid": f"{sum(r['replan_ok'] for r in rp)}/{len(rp)}",
            "median_replan_s": float(np.median([r["replan_built"] for r in rp if r["replan_ok"]])) if rp else math.nan,
            "median_replan_over_fresh": float(np.median(rr)) if rr else math.nan,
            "replan_over_fresh_pairs": len(rr)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(OMPL_SOLVED))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    doc = run([c for c in args.cases.split(",") if c], [int(s) for s in args.seeds.split(",")],
              ompl=not args.no_ompl, time_limit=args.time_limit)
    doc["summary"] = summary(doc["rows"])
    doc["wall_s"] = time.perf_counter() - t0
    FsPath(args.out).parent.mkdir(parents=True, exist_ok=True)
    FsPath(args.out).write_text(json.dumps(doc, indent=1, default=str) + "\n")
    print(json.dumps(doc["summary"], indent=1))


if __name__ == "__main__":
    main()
