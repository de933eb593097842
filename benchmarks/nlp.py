"""Issue-3 measurements of the NLP planner: where a cold plan spends its time, a second
query and replans from a perturbed tip (5 mm along the path, 1 mm to either side,
±0.05 rad: four per run) on the same map, as ratios to the second (fresh, everything
built) query and to the cold plan, each replan checked by the validator, and the NLP's risk
against the best of five globally smooth runs.  "Everything built" includes the replan
window's solver (one untimed replan by IPOPT first).  The four replans run back to back;
the checks below run after them, untimed.  A replan that fails counts against
the planner unless its tip is shown infeasible (:func:`tip_evidence`).  A replan that was
projected (:mod:`stingnlp.planners.nlp_project`: not re-optimised) is compared with
IPOPT's replan of the whole remainder from the same tip (J ratio; not timed).  The second query's
time is broken down by stage (warm start, certificate, IPOPT, validation), and so is a
replan's.

    python benchmarks/nlp.py [--repeats 3] [--cases coronal-default,axial-r80]
    python benchmarks/nlp.py --transcription   # mesh spacing × quadrature order
    python benchmarks/nlp.py --cases-file FILE  # the feasible cases of a benchmarks/cases.py file

It prints and never asserts.  "Cold" starts from the map file: configuration space,
warm start, solver build (B-spline fields and IPOPT), IPOPT solve and validation.  The
solvers run compiled (``NLPOptions(codegen="compile")``, as in ``compare.py``): a first run
on an installation compiles each mesh's functions in its cold plans' build.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from dataclasses import replace
from pathlib import Path as FsPath

import numpy as np

import stingnlp as sn
from stingnlp.nlp.codegen import MODES as CODEGEN_MODES
from stingnlp.planners.nlp import NLPOptions, NLPPlanner

ROOT = FsPath(__file__).resolve().parents[1]
CASES = json.loads((ROOT / "tests" / "data" / "nlp_regression.json").read_text())["cases"]
STAGES = ("cspace", "warm_start", "build", "solve", "validate")
#: Stages of the second (everything built) query.
SECOND_STAGES = ("warm_start", "certificate", "solve", "validate")
#: Stages of a replan.
REPLAN_STAGES = ("build", "solve", "validate")


def bench_cases(file) -> list[dict]:
    """The feasible cases of a ``benchmarks/cases.py`` file (e.g. a ``--fresh`` set) in
    this module's form (name, map, start, target, rmin, target_heading; the default probe)."""
    out = []
    default = sn.Probe(rmin=35.0)
    for c in json.loads(FsPath(file).read_text())["cases"]:
        if (c["probe_diameter"], c["kappa_rate_max"]) != (default.diameter, default.kappa_rate_max):
            raise SystemExit(f"{c['id']}: nlp.py plans with the default probe (diameter {default.diameter} mm, "
                             f"kappa_rate_max {default.kappa_rate_max}), this case has another")
        if c["feasible"]:
            out.append({"name": c["id"].replace("/", "-"), "map": c["map"], "start": c["start"],
                        "target": c["target"], "rmin": c["rmin"], "target_heading": None})
    return out


def tip_pose(path, s=5.0, offset=1.0, dtheta=0.05):
    """The tip 5 mm along the path, pushed 1 mm sideways and turned by 0.05 rad."""
    i = int(np.searchsorted(path.s, s))
    n = path.theta[i] + math.pi / 2
    return sn.Pose(path.x[i] + offset * math.cos(n), path.y[i] + offset * math.sin(n), path.theta[i] + dtheta)


#: A failed replan's tip is classified infeasible only with evidence: every arc with
#: |κ| ≤ κmax (this many, evenly spaced) from the tip enters raw ``avoid`` within
#: TIP_AVOID_MM (a κ-bounded path stays within s²/(2·rmin) of them: 0.02 mm at 1 mm for
#: rmin 35), or the lattice search from the tip, refined twice, expands every class of
#: its graph without a path (resolution-complete up to that discretisation).
TIP_ARCS = 21
TIP_AVOID_MM = 2.0
TIP_SEARCH_EXPANSIONS = 2_000_000     # poses the evidence search may expand (no clock)


def tip_evidence(cs, probe, tip, target):
    """Why a replan from ``tip`` may have no valid path: a sentence, or None (no evidence:
    the tip counts as feasible)."""
    from stingnlp.planners.rgrrt import arc_edge
    from stingnlp.planners.search import SearchOptions, search_refined

    hits = []
    for k in np.linspace(-probe.kappa_max, probe.kappa_max, TIP_ARCS):
        rows = arc_edge((tip.x, tip.y, tip.theta), float(k), TIP_AVOID_MM).samples(0.02)
        bad = ~np.asarray(cs.is_free(rows[:, 1], rows[:, 2], dilated=False), bool)
        hits.append(float(rows[np.argmax(bad), 0]) if bad.any() else math.inf)
    if max(hits) <= TIP_AVOID_MM:
        return f"tip turned into avoid (every arc |κ| ≤ κmax reaches raw avoid within {max(hits):.2f} mm)"
    arcs, info = search_refined(cs, probe, tip, target, options=SearchOptions(max_expansions=TIP_SEARCH_EXPANSIONS))
    if arcs is None and info["stopped"].startswith("every"):
        return f"no κ-feasible path (lattice search, {info['levels']} levels: {info['stopped']})"
    return None


def measure(case, repeat, codegen="compile"):
    t0 = time.perf_counter()
    cs = sn.ConfigurationSpace.from_image(ROOT / "maps" / f"{case['map']}.png")
    t_cspace = time.perf_counter() - t0
    probe = sn.Probe(rmin=case["rmin"])
    target = sn.Target(*case["target"], heading=case["target_heading"])
    planner = NLPPlanner(cs, probe, options=NLPOptions(codegen=codegen))
    # IPOPT's replan of the whole remainder from the same tips (not timed), for J of the projected ones
    reoptimised = NLPPlanner(cs, probe, options=NLPOptions(replan_project=False, replan_window=0.0, codegen=codegen))
    t0 = time.perf_counter()
    cold = planner.plan(case["start"], target, rng=repeat)
    t_cold = time.perf_counter() - t0 + t_cspace
    t0 = time.perf_counter()
    second = planner.plan(case["start"], target, rng=repeat + 100)
    t_second = time.perf_counter() - t0
    # everything built: one replan by IPOPT (not timed) builds the replan window's solver
    projecting = planner.options
    planner.options = replace(projecting, replan_project=False)
    planner.replan(cold, tip_pose(cold.path, offset=0.5, dtheta=0.0))
    planner.options = projecting
    replans = []
    evidence = []
    tips = [(offset, dtheta, tip_pose(cold.path, offset=offset, dtheta=dtheta))
            for offset in (1.0, -1.0) for dtheta in (0.05, -0.05)]   # 1 mm to either side, ±0.05 rad
    # the four replans back to back, as a controller's loop calls them; the benchmark's own
    # checks (the validator, the evidence search, IPOPT's replan for J) after them, untimed
    timed = []
    for *_, tip in tips:
        t0 = time.perf_counter()
        again = planner.replan(cold, tip)
        timed.append((again, time.perf_counter() - t0))
    for (offset, dtheta, tip), (again, dt) in zip(tips, timed):
        # valid: the independent validator, κ' bound on, from the tip (not an entry)
        ok = again.ok and sn.validate(again.path, cs, probe, again.start, target, ds=0.5).ok
        why = None if ok else tip_evidence(cs, probe, again.start, target)
        j_ratio = math.nan
        if ok and again.info.get("projected"):
            other = reoptimised.replan(cold, tip)
            if other.ok:
                j_ratio = again.info["objective"] / other.info["objective"]
        replans.append((ok, dt, why is not None, "window" in again.info,
                        {k: float(v) for k, v in again.timings.items()}, bool(again.info.get("projected")), j_ratio))
        if why:
            evidence.append(f"{case['name']} tip {offset:+g} mm {dtheta:+g} rad: {why}")
    t_replan = statistics.median(t for ok, t, *_ in replans if ok) if any(r[0] for r in replans) else math.nan
    best_gs = min((r.costs["risk"] for r in (sn.plan_globally_smooth(cs, probe, case["start"], target, rng=k)
                                              for k in range(5)) if r.ok), default=math.nan)
    stages = dict(cold.timings, cspace=t_cspace)
    return {
        "ok": cold.ok and second.ok, "replans_ok": sum(r[0] for r in replans),
        "replans_infeasible": sum(r[2] for r in replans), "replans_window": sum(r[0] and r[3] for r in replans),
        "replans_projected": sum(r[0] and r[5] for r in replans),
        "j_ratios": [r[6] for r in replans if math.isfinite(r[6])],
        "replan_times": [r[1] for r in replans if r[0]], "evidence": evidence,
        "replan_stages": [r[4] for r in replans if r[0]],
        "second_stages": {k: float(v) for k, v in second.timings.items()},
        "second_iterations": second.info.get("iterations"), "second_route": "; ".join(second.info.get("attempts", [])),
        "cold": t_cold, "stages": {k: stages.get(k, 0.0) for k in STAGES},
        "second": t_second, "replan": t_replan,
        "risk": cold.costs.get("risk", math.nan), "risk_gs": best_gs,
    }


def _median_or_nan(values):
    return statistics.median(values) if values else math.nan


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
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--cases-file", default=None,
                    help="instead of the regression cases: the feasible cases of this benchmarks/cases.py file")
    ap.add_argument("--codegen", default="compile", choices=CODEGEN_MODES,
                    help="the planners' NLPOptions.codegen (default: compile what the cache lacks)")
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
    selected = [c for c in (bench_cases(args.cases_file) if args.cases_file else CASES)
                if not args.cases or c["name"] in args.cases.split(",")]
    for case in selected:
        runs = [measure(case, r, args.codegen) for r in range(args.repeats)]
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
    n_all = sum(4 * len(rr) for rr in all_runs)
    n_inf = sum(r["replans_infeasible"] for rr in all_runs for r in rr)
    n_ok = sum(r["replans_ok"] for rr in all_runs for r in rr)
    every = [t for rr in all_runs for r in rr for t in r["replan_times"]]
    jr = [j for rr in all_runs for r in rr for j in r["j_ratios"]]
    print("\n| case | 2nd query s | " + " | ".join(f"{k} s" for k in SECOND_STAGES) + " | iterations | route |")
    print("|" + "---|" * (4 + len(SECOND_STAGES)))
    for case, runs in zip(selected, all_runs):
        st = {k: statistics.median(r["second_stages"].get(k, 0.0) for r in runs) for k in SECOND_STAGES}
        print(f"| {case['name']} | {statistics.median(r['second'] for r in runs):.3f} | "
              + " | ".join(f"{st[k]:.3f}" for k in SECOND_STAGES)
              + f" | {runs[0]['second_iterations']} | {runs[0]['second_route']} |")
    print("\n| case | replans valid | replan s | " + " | ".join(f"{k} s" for k in REPLAN_STAGES) + " |")
    print("|" + "---|" * (3 + len(REPLAN_STAGES)))
    for case, runs in zip(selected, all_runs):
        st = {k: statistics.median([x.get(k, 0.0) for r in runs for x in r["replan_stages"]] or [math.nan])
              for k in REPLAN_STAGES}
        print(f"| {case['name']} | {sum(r['replans_ok'] for r in runs)}/{4 * len(runs)} | "
              f"{statistics.median([t for r in runs for t in r['replan_times']] or [math.nan]):.4f} | "
              + " | ".join(f"{st[k]:.4f}" for k in REPLAN_STAGES) + " |")
    print("\nfailed replans classified infeasible (with evidence):")
    for line in sorted({e for rr in all_runs for r in rr for e in r["evidence"]}):
        print(f"- {line}")
    print(f"\nmedian over cases: replan / fresh built query (2nd) {_median_or_nan(ratios):.2f} (aim <= 0.2), "
          f"replan {1e3 * _median_or_nan(replan_s):.1f} ms (aim <= 10 ms; over every valid replan "
          f"{1e3 * _median_or_nan(every):.1f} ms), "
          f"replans of feasible tips valid {n_ok}/{n_all - n_inf} ({n_inf} of {n_all} tips infeasible with evidence; "
          f"{sum(r['replans_window'] for rr in all_runs for r in rr)} solved on the window, "
          f"{sum(r['replans_projected'] for rr in all_runs for r in rr)} projected), "
          f"J of a projected replan / IPOPT's from the same tip: median {_median_or_nan(jr):.4f}, "
          f"max {max(jr, default=math.nan):.4f} ({len(jr)} tips), "
          f"median 2nd query {statistics.median(r[2]['second'] for r in rows):.3f} s, "
          f"replan/cold {_median_or_nan(cold_ratios):.2f} (cold includes the build), "
          f"second/cold {statistics.median(second):.2f}, "
          f"risk / best-of-5 globally smooth {_median_or_nan(risk):.2f} (aim <= 0.7) "
          f"over {len(risk)} cases with a valid globally smooth path; "
          f"all valid: {all(r[1] for r in rows)}")


if __name__ == "__main__":
    main()
