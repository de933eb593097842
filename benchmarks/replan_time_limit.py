"""How long a replan takes to fail, with and without ``time_limit`` (2-D and 3-D).

A replan from a tip with no valid path ends in ``NO_PATH`` or ``SOLVER_FAILURE`` after
its warm replan and its fallbacks (the neighbouring corridors, fresh warm starts).  This
script finds such tips the way the replanning benchmarks pick their tips (2-D:
``benchmarks/nlp.py``'s four per regression case; 3-D: ``benchmarks/replan3d_tips.py``'s
six per case of ``cases3d.json``), replans from each failing tip without a limit and
with ``--limit`` seconds, and prints both times and their ratio, in the same run.  The
replans that succeed are checked too: with the limit they return the same path (the limit
only cuts the fallbacks).

    PYTHONPATH=. python benchmarks/replan_time_limit.py [--limit 0.1] [--dims 2,3] [--out F.json]

It prints and never asserts.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import stingnlp as sn  # noqa: E402

DS = 0.5


def _timed(fn):
    t0 = time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t0 - r.timings.get("build", 0.0)


def _row(name, tip, free, limited, t_free, t_limited):
    same = None
    if free.ok and limited.ok:
        same = bool(np.array_equal(free.path.points, limited.path.points))
    return {"case": name, "tip": tip, "ok": bool(free.ok), "ok_limited": bool(limited.ok),
            "s": t_free, "s_limited": t_limited, "time_limited": bool(limited.info.get("time_limited")),
            "same_path": same, "message_limited": limited.message[-160:]}


def rows_2d(limit):
    from nlp import CASES, ROOT, tip_pose
    from stingnlp.planners.nlp import NLPPlanner

    out = []
    for case in CASES:
        cs = sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{case['map']}.png")
        probe = sn.Probe(rmin=case["rmin"])
        target = sn.Target(*case["target"], heading=case["target_heading"])
        planner = NLPPlanner(cs, probe)
        cold = planner.plan(case["start"], target, rng=0)
        if not cold.ok:
            continue
        planner.replan(cold, tip_pose(cold.path, offset=0.5, dtheta=0.0))      # builds the replan's solvers
        for offset in (1.0, -1.0):
            for dtheta in (0.05, -0.05):
                tip = tip_pose(cold.path, offset=offset, dtheta=dtheta)
                limited, t_lim = _timed(lambda: planner.replan(cold, tip, rng=0, time_limit=limit))
                free, t_free = _timed(lambda: planner.replan(cold, tip, rng=0))
                out.append(_row(case["name"], [offset, dtheta], free, limited, t_free, t_lim))
                print(f"2-D {case['name']:28s} {offset:+g} mm {dtheta:+g} rad  ok={free.ok} "
                      f"{t_free:7.3f} s, limited {t_lim:7.3f} s", flush=True)
    return out


def rows_3d(limit):
    import cases3d
    import nlp3d_rows
    from replan3d_tips import TIPS
    from stingnlp.geometry3d import Pose3D, Target3D
    from stingnlp.planners.nlp3d import planner_for3d
    from stingnlp.volume import Volume

    vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
    nlp3d_rows.nlp_fields(vol)
    out = []
    for c in cases3d.load():
        probe = sn.Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
        start, target = Pose3D(*c["start"]), Target3D(*c["target"])
        pl = planner_for3d(vol, probe)
        res = pl.plan(start, target, rng=0, ds=DS)
        if not res.ok:
            continue
        for tip_args in TIPS:
            tip = nlp3d_rows.tip_pose3d(res.path, *tip_args)
            limited, t_lim = _timed(lambda: pl.replan(res, tip, rng=0, ds=DS, time_limit=limit))
            if limited.ok and not limited.info.get("time_limited"):
                continue                # (the limit cuts only the fallbacks: a fast success is the same)
            free, t_free = _timed(lambda: pl.replan(res, tip, rng=0, ds=DS))
            out.append(_row(c["name"], list(tip_args), free, limited, t_free, t_lim))
            print(f"3-D {c['name']:28s} {str(tip_args):24s} ok={free.ok} {t_free:7.3f} s, "
                  f"limited {t_lim:7.3f} s", flush=True)
    return out


def summary(rows):
    failed = [r for r in rows if not r["ok"]]
    same = [r["same_path"] for r in rows if r["same_path"] is not None]
    return {"replans": len(rows), "failed": len(failed),
            "median_failed_s": statistics.median(r["s"] for r in failed) if failed else None,
            "median_failed_limited_s": statistics.median(r["s_limited"] for r in failed) if failed else None,
            "max_failed_limited_s": max((r["s_limited"] for r in failed), default=None),
            "median_ratio": statistics.median(r["s_limited"] / r["s"] for r in failed) if failed else None,
            "limited_ok_where_free_failed": sum(r["ok_limited"] for r in failed),
            "free_ok_lost_by_limit": sum(r["ok"] and not r["ok_limited"] for r in rows),
            "same_path_where_both_ok": f"{sum(same)}/{len(same)}"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--limit", type=float, default=0.1, help="the replans' time_limit (s)")
    ap.add_argument("--dims", default="2,3", help="2, 3 or 2,3")
    ap.add_argument("--out", default=None, help="write the rows and summaries here (JSON)")
    args = ap.parse_args(argv)
    result = {"limit_s": args.limit}
    for d in args.dims.split(","):
        rows = rows_2d(args.limit) if d.strip() == "2" else rows_3d(args.limit)
        result[f"{d.strip()}d"] = {"rows": rows, "summary": summary(rows)}
        print(f"{d.strip()}-D, time_limit {args.limit:g} s: {json.dumps(summary(rows))}", flush=True)
    if args.out:
        FsPath(args.out).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
