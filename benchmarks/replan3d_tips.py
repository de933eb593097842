"""3-D replanning from many tips: how often a replan is valid, with and without the
plan's curvature reserve (:data:`stingnlp.planners.nlp3d.KAPPA_RESERVE`).

``compare3d.py`` replans from one tip per case.  Here, per case of ``cases3d.json`` with a
seed-0 plan, six tracking errors (:data:`TIPS`: 0.15–0.6 of the path, 0.3–1 mm off, 0–0.5°
turned, four directions about the tangent), each replanned with the default replan
(projection, then IPOPT, then fresh warm starts; κ(0) pinned to the plan's at the tip).
Each ``--reserve`` value is one planner (``NLPOptions(kappa_reserve=...)``) over the same
cases, in the same run.  A failed replan's tip is then planned from as a fresh query with
κ(0) free (what a tip without the pinned curvature would allow), for the record.

    PYTHONPATH=. python benchmarks/replan3d_tips.py [--reserve 0.1,0] [--out F.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import cases3d  # noqa: E402
import nlp3d_rows  # noqa: E402
from stingnlp.geometry3d import Pose3D, Target3D  # noqa: E402
from stingnlp.planners.nlp3d import DEFAULT_OPTIONS, planner_for3d  # noqa: E402
from stingnlp.probe import Probe  # noqa: E402
from stingnlp.validate3d import validate3d  # noqa: E402
from stingnlp.volume import Volume  # noqa: E402

#: (at, offset mm, turn °, direction ° about the tangent) of each tip.
TIPS = ((0.3, 0.3, 0.5, 0.0), (0.3, -0.3, -0.5, 0.0), (0.3, 0.3, 0.5, 90.0), (0.6, 0.3, 0.5, 0.0),
        (0.6, -0.3, 0.5, 90.0), (0.15, 1.0, 0.0, 45.0))
DS = 0.5


def run(vol, cases, reserve):
    opts = replace(DEFAULT_OPTIONS, kappa_reserve=reserve)
    plans, rows = {}, []
    for c in cases:
        probe = Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
        start, target = Pose3D(*c["start"]), Target3D(*c["target"])
        pl = planner_for3d(vol, probe, opts)
        res = pl.plan(start, target, rng=0, ds=DS)
        plans[c["name"]] = bool(res.ok)
        if not res.ok:
            continue
        for tip_args in TIPS:
            tip = nlp3d_rows.tip_pose3d(res.path, *tip_args)
            t0 = time.perf_counter()
            r = pl.replan(res, tip, rng=0, ds=DS)
            dt = time.perf_counter() - t0 - r.timings.get("build", 0.0)
            ok = bool(r.ok and validate3d(r.path, vol, probe, tip, target).ok)
            row = {"case": c["name"], "tip": list(tip_args), "valid": ok, "replan_s": dt,
                   "projected": bool(r.info.get("projected")), "plan_kappa_reserve": res.info.get("kappa_reserve")}
            if not ok:
                try:
                    f = planner_for3d(vol, probe, opts).plan(tip, target, rng=0, ds=DS)
                    row["fresh_free_valid"] = bool(f.ok)
                except Exception as exc:        # a tip refused as an entry
                    row["fresh_free_valid"] = f"error: {exc}"
                row["message"] = r.message[:200]
            rows.append(row)
            print(f"reserve {reserve:g} {c['name']:30s} {str(tip_args):24s} valid={ok} {dt * 1e3:8.1f} ms", flush=True)
    return plans, rows


def summary(plans, rows, cases):
    ok = [r for r in rows if r["valid"]]
    return {"plans": sum(plans.values()), "cases": len(plans), "replans_valid": len(ok), "replans": len(rows),
            "projected": sum(r["projected"] for r in ok),
            "median_valid_replan_ms": float(np.median([r["replan_s"] for r in ok]) * 1e3) if ok else math.nan,
            "median_failed_replan_s": float(np.median([r["replan_s"] for r in rows if not r["valid"]]))
            if len(ok) < len(rows) else math.nan,
            "failed_with_fresh_free_valid": sum(r.get("fresh_free_valid") is True for r in rows if not r["valid"]),
            "plans_at_full_kappa": sum(1 for c in cases if any(r["case"] == c and r["plan_kappa_reserve"] == 0.0
                                                               for r in rows))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reserve", default="0.1,0", help="curvature reserves to compare (fractions of κmax)")
    ap.add_argument("--out", default=None, help="write the rows and summaries here (JSON)")
    args = ap.parse_args(argv)
    vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
    nlp3d_rows.nlp_fields(vol)
    cases = cases3d.load()
    out = {}
    for v in (float(x) for x in args.reserve.split(",") if x.strip()):
        plans, rows = run(vol, cases, v)
        out[f"{v:g}"] = {"plans": plans, "rows": rows}
    names = set.intersection(*({n for n, ok in d["plans"].items() if ok} for d in out.values()))
    print(f"\n{len(names)} cases with a seed-0 plan under every reserve; {len(TIPS)} tips each")
    for k, d in out.items():
        both = [r for r in d["rows"] if r["case"] in names]
        d["summary"] = summary(d["plans"], d["rows"], names)
        d["summary_common"] = summary({n: True for n in names}, both, names)
        s, sc = d["summary"], d["summary_common"]
        print(f"reserve {k}: plans {s['plans']}/{s['cases']}; replans valid {s['replans_valid']}/{s['replans']} "
              f"(on the common cases {sc['replans_valid']}/{sc['replans']}), {s['projected']} projected; "
              f"median valid replan {s['median_valid_replan_ms']:.1f} ms, median failed replan "
              f"{s['median_failed_replan_s']:.1f} s; failed tips a free fresh query solves "
              f"{s['failed_with_fresh_free_valid']}; plans made at the full κmax {s['plans_at_full_kappa']}")
    if args.out:
        FsPath(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
