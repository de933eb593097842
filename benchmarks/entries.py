"""Entry-point search on the bundled coronal map: time, and the best entry against the
map's hand-chosen cases to the same target and against the median candidate.

    PYTHONPATH=. python benchmarks/entries.py [--workers 2] [--top 20] [--max-angle 0.35]
    PYTHONPATH=. python benchmarks/entries.py --3d [--workers 2] [--top 20]

Reported: the number of candidates screened, wall time of the whole search (candidates,
screening, the NLP on the best --top, validation; worker start-up included) for the given
--workers and for 1 (in-process) in the same run; the best W = α·length + γ·∫risk ds
(the NLP's default α, γ) against W of every sidecar case whose target is the same point,
planned with the same method and seed; and against the median candidate, both as the
median screening bound of all reachable candidates (a lower bound of their W, so the ratio
understates the gain) and as the median W of the planned ones.

``--3d``: the same on the bundled volume (maps/mni_brain.nii.gz, its default case's
target), with the volume's set-up included; the baseline measured in the same run is one
3-D NLP query (``plan_nlp``, default options, the default case) on a fresh volume, so
the search time is also given in units of single queries.  The hand-chosen cases are
the sidecar's cases to the same target, planned by the 3-D NLP with seed 0.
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
from stingnlp.entries_plan import objective  # noqa: E402

CORONAL = ROOT / "maps" / "coronal.png"
VOLUME = ROOT / "maps" / "mni_brain.nii.gz"


def _compare(res, s, hand) -> None:
    """The best entry against the hand-chosen cases and the median candidate (into ``res``)."""
    best = s.best
    res["best"] = {k: best[k] for k in ("entry", "angle", "objective", "risk", "length", "max_kappa", "min_clearance")}
    res["hand_chosen"] = hand
    solved = [h["objective"] for h in hand if h["objective"] is not None]
    res["best_vs_best_hand_chosen"] = best["objective"] / min(solved) if solved else None
    bounds = s.candidates["bound"][s.candidates["reachable"]]
    res["median_candidate_bound"] = float(np.median(bounds))
    res["median_planned_objective"] = float(np.median([r["objective"] for r in s.ranked]))
    res["best_vs_median_bound"] = best["objective"] / res["median_candidate_bound"]
    res["best_vs_median_planned"] = best["objective"] / res["median_planned_objective"]


def time_split(s) -> dict:
    """Seconds in the workers: set-up before each worker's first plan (maps, fields,
    solvers: a record's total minus its planning time), planning of the solved and of the
    candidates without a valid path."""
    recs = [(r["record"]["time"], r["record"]["worker"], True) for r in s.ranked] + \
        [(f["time"], f["worker"], False) for f in s.failed]
    setup = sum(t.get("total", 0.0) - t.get("plan", 0.0) for t, _, _ in recs)
    return {"setup_s": setup, "plan_solved_s": sum(t.get("plan", 0.0) for t, _, ok in recs if ok),
            "plan_failed_s": sum(t.get("plan", 0.0) for t, _, ok in recs if not ok),
            "workers": len({w for _, w, _ in recs}), "records": len(recs)}


def main3d(args):
    from stingnlp.planners.nlp import plan_nlp
    from stingnlp.volume import Volume

    meta = json.loads((ROOT / "maps" / "mni_brain.json").read_text())
    case = meta["default_case"]
    probe = sn.Probe(rmin=case["rmin"], diameter=case["probe_diameter"], kappa_rate_max=case["kappa_rate_max"])
    res = {"map": "maps/mni_brain.nii.gz", "target": list(case["target"]), "top": args.top, "workers": args.workers,
           "load_before": os.getloadavg()}
    t0 = time.perf_counter()
    vol = Volume.from_nifti(str(VOLUME), probe_diameter=probe.diameter)
    t1 = time.perf_counter()
    s = search_entries(vol, probe, case["target"], top=args.top, workers=args.workers)
    t2 = time.perf_counter()
    # the baseline, in the same run: one 3-D NLP query on a fresh volume (set-up included)
    fresh = Volume.from_nifti(str(VOLUME), probe_diameter=probe.diameter)
    t3 = time.perf_counter()
    one = plan_nlp(fresh, probe, case["start"], case["target"], rng=0)
    t4 = time.perf_counter()
    res.update({"n_candidates": int(len(s.candidates["x"])), "n_reachable": int(s.candidates["reachable"].sum()),
                "n_kept": int(s.candidates["kept"].sum()), "n_planned": int(s.candidates["planned"].sum()),
                "n_valid": len(s.ranked), "time_volume_s": t1 - t0, "time_search_s": t2 - t1,
                "time_total_s": t2 - t0, "timings": s.timings, "certified": s.certified,
                "baseline_one_query_s": t4 - t3 + (t1 - t0), "baseline_status": one.status.value})
    res["total_in_single_queries"] = res["time_total_s"] / res["baseline_one_query_s"]
    w = s.weights
    hand = []
    for c in [dict(case, name="default")] + [c for c in meta["cases"] if c.get("target") == case["target"]
                                             and c.get("name") != "default"]:
        r = one if c["name"] == "default" else plan_nlp(fresh, probe, c["start"], c["target"], rng=0)
        hand.append({"name": c["name"], "status": r.status.value,
                     "objective": objective(w, r.path.costs(fresh, probe)) if r.ok else None})
    _compare(res, s, hand)
    res["failed"] = [{k: f[k] for k in ("bound", "status", "message")} for f in s.failed]
    res["where_the_time_goes"] = time_split(s)
    res["load_after"] = os.getloadavg()
    FsPath(args.out).write_text(json.dumps(res, indent=1) + "\n")
    for k, v in res.items():
        print(f"{k:28} {v}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--max-angle", type=float, default=0.35)
    ap.add_argument("--method", default="nlp", help="planner of the hand-chosen cases (the search: nlp-entry)")
    ap.add_argument("--3d", dest="three_d", action="store_true", help="the bundled volume instead of the coronal map")
    ap.add_argument("--out", default=None, help="results file (default benchmarks/results/entries[3d].json)")
    args = ap.parse_args(argv)
    if args.out is None:
        args.out = str(ROOT / "benchmarks" / "results" / ("entries3d.json" if args.three_d else "entries.json"))
    if args.three_d:
        return main3d(args)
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
        s = search_entries(cs, probe, target, max_angle=args.max_angle, top=args.top, workers=workers)
        runs[workers] = (s, time.perf_counter() - t0)
    s, t = runs[args.workers]
    w = s.weights
    res.update({"n_candidates": int(len(s.candidates["x"])), "n_reachable": int(s.candidates["reachable"].sum()),
                "n_planned": int(s.candidates["planned"].sum()), "n_valid": len(s.ranked),
                f"time_workers{args.workers}_s": t, "time_workers1_s": runs[1][1],
                "speedup": runs[1][1] / t, "timings": s.timings, "certified": s.certified,
                "same_best_with_1_worker": runs[1][0].best["entry"] == s.best["entry"],
                "where_the_time_goes": time_split(s)})
    hand = [dict(case, name="default")] + [c for c in meta["cases"] if c.get("target") == case["target"]
                                           and c["name"] != "default"]
    qs = [{"map": str(CORONAL), "case": c["name"], "method": args.method, "seed": 0, "name": c["name"]} for c in hand]
    recs = plan_many(qs, workers=1)
    _compare(res, s, [{"name": r["name"], "status": r["status"],
                       "objective": objective(w, r["costs"]) if r["ok"] else None} for r in recs])
    res["load_after"] = os.getloadavg()
    FsPath(args.out).write_text(json.dumps(res, indent=1) + "\n")
    for k, v in res.items():
        print(f"{k:28} {v}")


if __name__ == "__main__":
    main()
