"""Issue-3 measurements of the NLP planner: where a cold plan spends its time, a second
query and replans from a perturbed tip (5 mm along the path, 1 mm to either side,
±0.05 rad: four per run) on the same map, as ratios to the second (fresh, everything
built) query and to the cold plan, each replan checked by the validator, and the NLP's risk
against the best of five globally smooth runs.

    python benchmarks/nlp.py [--repeats 3]
    python benchmarks/nlp.py --transcription   # mesh spacing × quadrature order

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
from stingnlp.planners.nlp import NLPOptions, NLPPlanner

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
            tip = tip_pose(cold.path, offset=offset, dtheta=dtheta)
            t0 = time.perf_counter()
            again = planner.replan(cold, tip)
            dt = time.perf_counter() - t0
            # valid: the independent validator, κ' bound on, from the tip (not an entry)
            ok = again.ok and sn.validate(again.path, cs, probe, again.start, target, ds=0.5).ok
            replans.append((ok, dt))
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


def defect(planner, res):
    """Largest position error (mm) of the NLP's own quadrature over one interval,
    against a 12-point Gauss–Legendre integration of the same exact θ(s)."""
    att = res.info["attempt"]
    v, n = att.values, att.n
    h = v["L"][0] / n
    x, w = np.polynomial.legendre.leggauss(12)
    sig = 0.5 * (x + 1.0) * h
    th = v["theta"][:-1, None] + v["kappa"][:-1, None] * sig + 0.5 * v["u"][:, None] * sig ** 2
    ex = v["x"][:-1] + 0.5 * h * (np.cos(th) @ w) - v["x"][1:]
    ey = v["y"][:-1] + 0.5 * h * (np.sin(th) @ w) - v["y"][1:]
    return float(np.max(np.hypot(ex, ey)))


def transcription_study(cases=("coronal-default", "coronal-around-ventricle")):
    """Mesh spacing and quadrature order against solve time, iterations and accuracy."""
    print("| case | mesh spacing mm | Gauss points | N | valid | query s | solve s | iterations | "
          "quadrature defect mm | length mm | risk mm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for case in (c for c in CASES if c["name"] in cases):
        cs = sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{case['map']}.png")
        probe = sn.Probe(rmin=case["rmin"])
        for spacing in (1.0, 2.0, 3.0):
            for q in (2, 3, 4):
                planner = NLPPlanner(cs, probe, options=NLPOptions(spacing=spacing, quadrature=q, n_min=8))
                planner.plan(case["start"], case["target"], rng=0)          # build
                t0 = time.perf_counter()
                res = planner.plan(case["start"], case["target"], rng=0)
                dt = time.perf_counter() - t0
                if not res.ok:
                    print(f"| {case['name']} | {spacing:g} | {q} | – | NO ({res.status.value}) | {dt:.3f} | | | | | |")
                    continue
                print(f"| {case['name']} | {spacing:g} | {q} | {res.info['n_intervals']} | yes | {dt:.3f} | "
                      f"{res.timings['solve']:.3f} | {res.info['iterations']} | {defect(planner, res):.1e} | "
                      f"{res.costs['length']:.3f} | {res.costs['risk']:.3f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="cold runs per case (medians are printed)")
    ap.add_argument("--transcription", action="store_true",
                    help="instead: mesh spacing and quadrature order against time and accuracy")
    args = ap.parse_args(argv)
    if args.transcription:
        transcription_study()
        return
    rows = []
    all_runs = []
    print("| case | valid | cold s | " + " | ".join(f"{s} s" for s in STAGES)
          + " | 2nd query s | 2nd/cold | replans valid | replan s | replan/cold | replan/2nd | risk | "
          "best-of-5 GS risk | risk ratio |")
    print("|" + "---|" * (13 + len(STAGES) - 1))
    for case in CASES:
        runs = [measure(case, r) for r in range(args.repeats)]
        all_runs.append(runs)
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
              f"{med['replan'] / med['cold']:.2f} | {med['replan'] / med['second']:.2f} | {med['risk']:.2f} | "
              + (f"{gs:.2f} | {med['risk'] / gs:.2f} |" if math.isfinite(gs) else "none valid | – |"))
    ratios = [r[2]["replan"] / r[2]["second"] for r in rows if math.isfinite(r[2]["replan"])]
    cold_ratios = [r[2]["replan"] / r[2]["cold"] for r in rows if math.isfinite(r[2]["replan"])]
    replan_s = [r[2]["replan"] for r in rows if math.isfinite(r[2]["replan"])]
    risk = [r[2]["risk"] / r[2]["risk_gs"] for r in rows if math.isfinite(r[2]["risk_gs"])]
    second = [r[2]["second"] / r[2]["cold"] for r in rows]
    print(f"\nmedian over cases: replan / fresh built query (2nd) {statistics.median(ratios):.2f} (aim <= 0.2), "
          f"replan {1e3 * statistics.median(replan_s):.1f} ms (aim <= 10 ms), "
          f"replans valid {sum(r['replans_ok'] for rr in all_runs for r in rr)}/{sum(4 * len(rr) for rr in all_runs)}, "
          f"replan/cold {statistics.median(cold_ratios):.2f} (cold includes the build), "
          f"second/cold {statistics.median(second):.2f}, "
          f"risk / best-of-5 globally smooth {statistics.median(risk):.2f} (aim <= 0.7) "
          f"over {len(risk)} cases with a valid globally smooth path; "
          f"all valid: {all(r[1] for r in rows)}")


if __name__ == "__main__":
    main()
