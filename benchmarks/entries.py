"""Entry-point search on the bundled coronal map: time, and the best entry against the
map's hand-chosen cases to the same target and against the median candidate.

    PYTHONPATH=. python benchmarks/entries.py [--workers 2] [--top 20] [--max-angle 0.35]

Reported: the number of candidates screened, wall time of the whole search (candidates,
screening, the NLP on the best --top, validation; worker start-up included) for the given
--workers and for 1 (in-process) in the same run; the best W = α·length + γ·∫risk ds
(the NLP's default α, γ) against W of every sidecar case whose target is the same point,
planned with the same method and seed; and against the median candidate, both as the
median screening bound of all reachable candidates (a lower bound of their W, so the ratio
understates the gain) and as the median W of the planned ones.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path as FsPath

import numpy as np

ROOT = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import stingnlp as sn  # noqa: E402
from stingnlp.batch import plan_many  # noqa: E402
from stingnlp.entries import search_entries  # noqa: E402

CORONAL = ROOT / "maps" / "coronal.png"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--max-angle", type=float, default=0.35)
    ap.add_argument("--method", default="nlp")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "entries.json"))
    args = ap.parse_args(argv)
    meta = json.loads((ROOT / "maps" / "coronal.json").read_text())
    case = meta["default_case"]
    target = sn.Target(*case["target"])
    probe = sn.Probe(rmin=case["rmin"], diameter=case["probe_diameter"], kappa_rate_max=case["kappa_rate_max"])
    res = {"map": "maps/coronal.png", "target": list(case["target"]), "top": args.top, "method": args.method,
           "max_angle": args.max_angle, "load_before": os.getloadavg()}
    runs = {}
    for workers in (args.workers, 1):
        cs = sn.ConfigurationSpace.from_image(CORONAL, probe_diameter=probe.diameter)   # a fresh map: no caches
        t0 = time.perf_counter()
        s = search_entries(cs, probe, target, max_angle=args.max_angle, top=args.top, method=args.method,
                           workers=workers)
        runs[workers] = (s, time.perf_counter() - t0)
    s, t = runs[args.workers]
    w = s.weights
    res.update({"n_candidates": int(len(s.candidates["x"])), "n_reachable": int(s.candidates["reachable"].sum()),
                "n_planned": int(s.candidates["planned"].sum()), "n_valid": len(s.ranked),
                f"time_workers{args.workers}_s": t, "time_workers1_s": runs[1][1],
                "speedup": runs[1][1] / t, "timings": s.timings, "certified": s.certified,
                "same_best_with_1_worker": runs[1][0].best["entry"] == s.best["entry"]})
    best = s.best
    res["best"] = {k: best[k] for k in ("entry", "angle", "objective", "risk", "length", "max_kappa", "min_clearance")}
    hand = [dict(case, name="default")] + [c for c in meta["cases"] if c.get("target") == case["target"]
                                           and c["name"] != "default"]
    qs = [{"map": str(CORONAL), "case": c["name"], "method": args.method, "seed": 0, "name": c["name"]} for c in hand]
    recs = plan_many(qs, workers=1)
    res["hand_chosen"] = [{"name": r["name"], "status": r["status"],
                           "objective": (w[0] * r["costs"]["length"] + w[2] * r["costs"]["risk"]) if r["ok"] else None}
                          for r in recs]
    solved = [h["objective"] for h in res["hand_chosen"] if h["objective"] is not None]
    res["best_vs_best_hand_chosen"] = best["objective"] / min(solved) if solved else None
    bounds = s.candidates["bound"][s.candidates["reachable"]]
    res["median_candidate_bound"] = float(np.median(bounds))
    res["median_planned_objective"] = float(np.median([r["objective"] for r in s.ranked]))
    res["best_vs_median_bound"] = best["objective"] / res["median_candidate_bound"]
    res["best_vs_median_planned"] = best["objective"] / res["median_planned_objective"]
    res["load_after"] = os.getloadavg()
    FsPath(args.out).write_text(json.dumps(res, indent=1) + "\n")
    for k, v in res.items():
        print(f"{k:28} {v}")


if __name__ == "__main__":
    main()
