"""Issue-3 measurements of the NLP planner: where a cold plan spends its time, a second
query and replans from a perturbed tip (5 mm along the path, 1 mm to either side,
±0.05 rad: four per run) on the same map, as ratios to the cold plan, and the NLP's risk
against the best of five globally smooth runs.

    python benchmarks/nlp.py [--repeats 3]

It prints and never asserts.  "Cold" starts from the map file: configuration space,
warm start, solver build (B-spline fields and IPOPT), IPOPT solve and validation.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path as FsPath

import numpy as np

import stingnlp as sn
from stingnlp.planners.nlp import NLPPlanner

ROOT = FsPath(__file__).resolve().parents[1]
CASES = json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]
STAGES = ("cspace", "warm_start", "build", "solve", "validate")


def tip_pose(path, s=5.0, offset=1.0, dtheta=0.05):
    """The tip 5 mm along the path, pushed 1 mm sideways and turned by 0.05 rad."""
    i = int(np.searchsorted(path.s, s))
    n = path.theta[i] + math.pi / 2
    return sn.Pose(path.x[i] + offset * math.cos(n), path.y[i] + offset * math.sin(n), path.theta[i] + dtheta)


def measure(case, repeat):
    t0 = time.perf_counter()
    cs = sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{case['map']}.png")
    t_cspace = time.perf_counter() - t0
    probe = sn.Probe(rmin=case["rmin"])
    target = sn.Target(*case["target"], heading=case["target_heading"])
    planner = NLPPlanner(cs, probe)
    t0 = time.perf_counter()
    cold = planner.plan(case["start"], target, rng=repeat)
    t_cold = time.perf_counter() - t0 + t_cspace
    t0 = time.perf_counter()
    second = planner.plan(case["start"], target, rng=repeat + 100)
    t_second = time.perf_counter() - t0
    replans = []
    for offset in (1.0, -1.0):          # 1 mm to either side, turned by ±0.05 rad
        for dtheta in (0.05, -0.05):
            t0 = time.perf_counter()
            again = planner.replan(cold, tip_pose(cold.path, offset=offset, dtheta=dtheta))
            replans.append((again.ok, time.perf_counter() - t0))
    t_replan = statistics.median(t for ok, t in replans if ok) if any(ok for ok, _ in replans) else math.nan
    best_gs = min((r.costs["risk"] for r in (sn.plan_globally_smooth(cs, probe, case["start"], target, rng=k)
                                              for k in range(5)) if r.ok), default=math.nan)
    stages = dict(cold.timings, cspace=t_cspace)
    return {
        "ok": cold.ok and second.ok, "replans_ok": sum(ok for ok, _ in replans),
        "cold": t_cold, "stages": {k: stages.get(k, 0.0) for k in STAGES},
        "second": t_second, "replan": t_replan,
        "risk": cold.costs.get("risk", math.nan), "risk_gs": best_gs,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="cold runs per case (medians are printed)")
    args = ap.parse_args(argv)
    rows = []
    print("| case | valid | cold s | " + " | ".join(f"{s} s" for s in STAGES)
          + " | 2nd query s | 2nd/cold | replans solved | replan s | replan/cold | risk | best-of-5 GS risk | risk ratio |")
    print("|" + "---|" * (12 + len(STAGES) - 1))
    for case in CASES:
        runs = [measure(case, r) for r in range(args.repeats)]
        med = {k: statistics.median(r[k] for r in runs) for k in ("cold", "second", "risk", "risk_gs")}
        rt = [r["replan"] for r in runs if math.isfinite(r["replan"])]
        med["replan"] = statistics.median(rt) if rt else math.nan
        st = {s: statistics.median(r["stages"][s] for r in runs) for s in STAGES}
        ok = all(r["ok"] for r in runs)
        rep_ok = sum(r["replans_ok"] for r in runs)
        gs = med["risk_gs"]
        rows.append((case["name"], ok, med, st))
        print(f"| {case['name']} | {'yes' if ok else 'NO'} | {med['cold']:.3f} | "
              + " | ".join(f"{st[s]:.3f}" for s in STAGES)
              + f" | {med['second']:.3f} | {med['second'] / med['cold']:.2f} | {rep_ok}/{4 * len(runs)} | {med['replan']:.3f} | "
              f"{med['replan'] / med['cold']:.2f} | {med['risk']:.2f} | "
              + (f"{gs:.2f} | {med['risk'] / gs:.2f} |" if math.isfinite(gs) else "none valid | – |"))
    ratios = [r[2]["replan"] / r[2]["cold"] for r in rows if math.isfinite(r[2]["replan"])]
    risk = [r[2]["risk"] / r[2]["risk_gs"] for r in rows if math.isfinite(r[2]["risk_gs"])]
    second = [r[2]["second"] / r[2]["cold"] for r in rows]
    print(f"\nmedian over cases: replan/cold {statistics.median(ratios):.2f} (aim <= 0.2), "
          f"second/cold {statistics.median(second):.2f}, "
          f"risk / best-of-5 globally smooth {statistics.median(risk):.2f} (aim <= 0.7) "
          f"over {len(risk)} cases with a valid globally smooth path; "
          f"all valid: {all(r[1] for r in rows)}")


if __name__ == "__main__":
    main()
