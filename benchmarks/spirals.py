"""Measurements for the gradient planners and the locally smooth planner.

    /work/venv/bin/python benchmarks/spirals.py

Prints; never asserts timings.
"""

import itertools
import json
import math
import pathlib
import time

import numpy as np

import stingnlp as sn
from stingnlp.planners import gradient as gr
from stingnlp.planners import locally_smooth as lsm
from stingnlp.planners import spiral as sp
from stingnlp.select import run_many, select_paths

ROOT = pathlib.Path(__file__).resolve().parents[1]
RATE = "max κ'"


def envelope_grid(ell=20.0):
    """Nagy–Kelly's envelope (eq. 3.1), 1 m → ell mm: 5 × 5 × 7 × 3 = 525 targets."""
    return [(f * ell, l * ell, th, k / ell) for f, l, th, k in itertools.product(
        np.linspace(1, 5, 5), np.linspace(-1, 1, 5), np.linspace(-0.75, 0.75, 7) * math.pi, (-0.1, 0.0, 0.1))]


def convergence():
    grid = envelope_grid()
    print(f"== cubic spiral on {len(grid)} envelope targets (start (0,0,0,0), from eq. 2.6)")
    print(f"{'method':8} {'tolerances':10} {'converged':>9} {'median it':>9} {'median ms':>9} {'p95 ms':>7}")
    for method, (tname, tol) in itertools.product(("newton", "thesis"),
                                                  (("Table 2.1", sp.THESIS_TOLERANCES),
                                                   ("planner", sp.PLANNER_TOLERANCES))):
        its, ts, ok = [], [], 0
        for t in grid:
            t0 = time.perf_counter()
            sol = sp.solve_cubic((0.0, 0.0, 0.0, 0.0), t, method=method, tol=tol)
            ts.append(time.perf_counter() - t0)
            if sol.converged:
                ok += 1
                its.append(sol.iterations)
        print(f"{method:8} {tname:10} {100 * ok / len(grid):8.1f}% {np.median(its):9.0f} "
              f"{1e3 * np.median(ts):9.3f} {1e3 * np.percentile(ts, 95):7.3f}")
    t0 = time.perf_counter()
    F = sp.build_cubic_function()
    print(f"building the CasADi residual+Jacobian function: {1e3 * (time.perf_counter() - t0):.2f} ms")
    t0 = time.perf_counter()
    for t in grid[:100]:
        sp.solve_cubic((0.0, 0.0, 0.0, 0.0), t, function=sp.build_cubic_function())
    print(f"solve with a new function each time: {1e3 * (time.perf_counter() - t0) / 100:.3f} ms per solve")


def default_case():
    d = json.loads((ROOT / "maps/coronal.json").read_text())["default_case"]
    cs = sn.ConfigurationSpace.from_image(ROOT / "maps/coronal.png", probe_diameter=d["probe_diameter"])
    probe = sn.Probe(rmin=d["rmin"], diameter=d["probe_diameter"], kappa_rate_max=d["kappa_rate_max"])
    return cs, probe, sn.Pose(*d["start"]), sn.Target(*d["target"])


def row(name, results):
    ok = [r for r in results if r.ok]
    t = np.median([r.time for r in results])
    line = f"{name:24} {len(ok):>2}/{len(results):<2} {1e3 * t:9.1f}"
    if ok:
        c = ok[0].path.costs if len(ok) == 1 else {k: np.median([r.path.costs[k] for r in ok])
                                                   for k in ok[0].path.costs}
        line += (f" {c['length']:7.1f} {c['min_clearance']:6.2f} {c['risk']:7.2f} {c['max_kappa']:8.5f}"
                 f" {c['max_kappa_rate']:8.5f}")
    else:
        r = results[0]
        line += "   " + r.message[:70]
    print(line)


def planners():
    cs, probe, start, target = default_case()
    print(f"\n== default case {start} -> {target}, rmin {probe.rmin}, κ'max {probe.kappa_rate_max}")
    print(f"{'planner':24} {'ok':5} {'ms':>9} {'length':>7} {'clear':>6} {'risk':>7} {'max κ':>8} {RATE:>8}")
    row("cubic (newton)", [gr.plan_cubic(cs, probe, start, target)])
    row("cubic (thesis FD)", [gr.plan_cubic(cs, probe, start, target, method="thesis")])
    row("cubic bounded (IPOPT)", [gr.plan_cubic(cs, probe, start, target, bounded=True)])
    gr.plan_quartic(cs, probe, start, target)   # build the NLP once (cached per map)
    row("quartic L_eff", [gr.plan_quartic(cs, probe, start, target)])
    gr.plan_quartic(cs, probe, start, target, bounded=True)
    row("quartic L_eff bounded", [gr.plan_quartic(cs, probe, start, target, bounded=True)])
    for bounded in (False, True):
        sweep = gr.heading_sweep(cs, probe, start, target, bounded=bounded)
        name = "sweep bounded" if bounded else "sweep"
        print(f"-- {name}: heading / converged / |κ|≤κmax / |κ'|≤κ'max / status")
        for r in sweep:
            print(f"   {r.info['target_heading']:5.2f} {r.info['converged']!s:5} {r.info['satisfies_kappa_bound']!s:5} "
                  f"{r.info['satisfies_kappa_rate_bound']!s:5} {r.status.value:14} "
                  f"{','.join(sorted(r.report.kinds())) if r.report and not r.report.ok else ''}")
        rel = gr.heading_sweep(cs, probe, start, target, np.linspace(-0.3, 0.3, 7), relative=True, bounded=bounded)
        row(name + " (arc±0.3, rel.)", rel)
    ls_runs = run_many(lsm.plan_locally_smooth, cs, probe, start, target, n=10, seed=0, time_limit=5.0)
    row("locally smooth (10 seeds)", ls_runs)
    for w in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
        sel = select_paths(ls_runs, w)
        if sel.best is not None:
            c = sel.best.costs
            print(f"   select {w}: seed {sel.ranking[0]}, length {c['Cpath']:.1f}, clearance {c['Cobstacle']:.2f}, "
                  f"risk {c['Crisk']:.2f}")


def reuse():
    print("\n== locally smooth: one cached CasADi function vs a new one per edge")
    cs, probe, start, target = default_case()
    n = 120
    img = np.zeros((n, n), np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = 255
    img[20:70, 55:60] = 255
    wall = (sn.ConfigurationSpace.from_array(img), sn.Probe(rmin=20.0, diameter=2.0, kappa_rate_max=0.004),
            sn.Pose(10.0, 45.0, 0.0), sn.Target(100.0, 45.0))
    for name, case in (("default case", (cs, probe, start, target)), ("synthetic wall", wall)):
        for flag in (False, True):
            ts, solves, ok = [], [], 0
            for seed in range(5):
                r = lsm.plan_locally_smooth(*case, rng=seed, reuse_solver=flag, time_limit=30.0)
                ts.append(r.time)
                solves.append(r.info["steer_solves"])
                ok += r.ok
            per = sum(ts) / max(1, sum(solves))
            print(f"{name:15} reuse={flag!s:5} ok {ok}/5  median plan {1e3 * np.median(ts):8.1f} ms  "
                  f"spiral solves {int(np.median(solves)):5d}  ≈{1e3 * per:.2f} ms per solve (incl. tree)")


if __name__ == "__main__":
    convergence()
    planners()
    reuse()
