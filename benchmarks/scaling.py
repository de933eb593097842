"""Scaling of the NLP planner's stages with map size (one size per process).

``python benchmarks/scaling.py --factor 4`` upsamples the bundled coronal map ×4
(``cspace.upsampled``), plans its default case with ``plan_nlp`` and prints one JSON
line: the time of each stage and the process's peak memory.  :func:`run` starts one
subprocess per factor so that peak memory (``ru_maxrss``) belongs to that size alone.

Stages: ``cspace`` (levels, dilation, distance transform, risk smoothing), ``interpolants``
(the padded fields and the CasADi B-splines), ``build`` (transcription + IPOPT solver,
the first query's ``timings['build']``), ``warm_start`` (globally smooth / RG-RRT
guesses), ``solve`` (IPOPT), ``validate`` (resampling, costs and the validator), and
``query`` — a second, warm query with everything built (``plan`` wall time).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path as FsPath

HERE = FsPath(__file__).resolve().parent
sys.path.insert(0, str(HERE))

FACTORS = (1, 2, 4, 7)


def measure(factor: int, map_name: str = "coronal", seed: int = 0) -> dict:
    import stingnlp as sn
    from stingnlp.planners.nlp import planner_for

    import cases as bench_cases

    base = sn.ConfigurationSpace.from_image(bench_cases.map_path(map_name), probe_diameter=2.0)
    dc = base.meta["default_case"]
    probe = sn.Probe(rmin=float(dc.get("rmin", 35.0)), diameter=2.0,
                     kappa_rate_max=float(dc.get("kappa_rate_max", sn.DEFAULT_KAPPA_RATE_MAX)))
    t = {}
    t0 = time.perf_counter()
    cs = base.upsampled(factor)   # factor 1 rebuilds it too, so every size is timed alike
    t["cspace"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cs.clearance_function
    cs.risk_function
    t["interpolants"] = time.perf_counter() - t0
    planner = planner_for(cs, probe)
    start, target = sn.Pose(*dc["start"]), sn.Target(*dc["target"])
    r = planner.plan(start, target, rng=seed)
    for k in ("build", "warm_start", "solve", "validate"):
        t[k] = float(r.timings.get(k, 0.0))
    t0 = time.perf_counter()
    r2 = planner.plan(start, target, rng=seed + 1)
    t["query"] = time.perf_counter() - t0
    t["query_build"] = float(r2.timings.get("build", 0.0))
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "factor": factor, "shape": list(cs.shape), "resolution": cs.resolution,
        "status": r.status.value, "status_second": r2.status.value,
        "length": r.costs.get("length"), "risk": r.costs.get("risk"),
        "timings": t, "peak_rss_mib": peak_kib / 1024.0,
    }


def run(factors=FACTORS, timeout: float = 600.0) -> list[dict]:
    """One subprocess per factor; failures are reported, not raised."""
    out = []
    for f in factors:
        cmd = [sys.executable, str(HERE / "scaling.py"), "--factor", str(f)]
        t0 = time.perf_counter()
        try:
            cp = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
            line = [ln for ln in cp.stdout.splitlines() if ln.startswith("{")]
            if cp.returncode != 0 or not line:
                out.append({"factor": f, "error": (cp.stderr.strip().splitlines() or ["no output"])[-1]})
            else:
                out.append(json.loads(line[-1]))
        except subprocess.TimeoutExpired:
            out.append({"factor": f, "error": f"timeout after {timeout:.0f} s"})
        out[-1]["wall"] = time.perf_counter() - t0
        print(f"  scaling x{f}: " + (out[-1].get("error") or
              f"{out[-1]['shape'][0]}x{out[-1]['shape'][1]} px, peak {out[-1]['peak_rss_mib']:.0f} MiB, "
              + ", ".join(f"{k} {v:.2f}s" for k, v in out[-1]["timings"].items())), flush=True)
    return out


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="one scaling measurement (prints a JSON line)")
    ap.add_argument("--factor", type=int, required=True)
    ap.add_argument("--map", default="coronal")
    a = ap.parse_args()
    res = measure(a.factor, a.map)
    print(json.dumps(res), flush=True)
    os._exit(0)
