"""Batch planning: 2 worker processes against a serial run, and a Dask LocalCluster.

    PYTHONPATH=. python benchmarks/batch.py [--queries 100] [--method nlp] [--out benchmarks/results/batch.json]

The queries are the bundled coronal map's feasible sidecar cases × seeds.  The three runs
plan the same queries: serially in this process (``workers=1``), on a pool of 2 spawned
processes (``workers=2``, worker start-up included), and on a ``distributed.LocalCluster``
of 2 single-thread worker processes (cluster start-up excluded, reported apart).  Reported:
wall times, the speed-ups as ratios to the serial run of the same invocation, whether every
record (status, costs, path points to the bit) is identical (and the names of those that are
not: RG-RRT warm starts stop at a wall-clock budget, so a query near its budget can differ on
a loaded machine), the Dask overhead per query, (t_dask − t_pool) / n, and the time spent
inside queries summed over workers (pool / serial > 1 means the cores were shared).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path as FsPath

ROOT = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stingnlp.batch import plan_many  # noqa: E402

CORONAL = str(ROOT / "maps" / "coronal.png")


def queries(n, method):
    meta = json.loads((ROOT / "maps" / "coronal.json").read_text())
    cases = [c["name"] for c in meta["cases"] if c.get("feasible", True)]
    return [{"map": CORONAL, "case": cases[k % len(cases)], "method": method, "seed": k // len(cases),
             "name": f"{cases[k % len(cases)]}-{k // len(cases)}"} for k in range(n)]


def fingerprint(records):
    return [(r["status"], r["costs"], None if r["path"] is None else r["path"]["points"]) for r in records]


def differing(records, reference):
    """Names of the records that differ from the reference run."""
    return [r["name"] for r, q in zip(records, reference) if fingerprint([r]) != fingerprint([q])]


def busy(records):
    """Seconds spent inside the queries (summed over workers)."""
    return sum((r.get("time") or {}).get("total", 0.0) for r in records)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--method", default="nlp")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "batch.json"))
    args = ap.parse_args(argv)
    qs = queries(args.queries, args.method)
    serial, t_serial = timed(lambda: plan_many(qs, workers=1))
    pool, t_pool = timed(lambda: plan_many(qs, workers=2))
    res = {"queries": len(qs), "method": args.method, "cpu_count": os.cpu_count(),
           "load_before": os.getloadavg(),
           "solved": sum(r["ok"] for r in serial),
           "serial_s": t_serial, "pool2_s": t_pool, "speedup_pool2": t_serial / t_pool,
           "pool2_identical": fingerprint(pool) == fingerprint(serial), "pool2_differing": differing(pool, serial),
           "serial_busy_s": busy(serial), "pool2_busy_s": busy(pool),
           # > 1 when a query takes longer on a worker than in the serial run: the cores are shared
           "pool2_slowdown_per_query": busy(pool) / busy(serial)}
    try:
        import distributed
    except ImportError:
        res["dask"] = "distributed not installed"
    else:
        t0 = time.perf_counter()
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as lc:
            t_start = time.perf_counter() - t0
            dask, t_dask = timed(lambda: plan_many(qs, scheduler=lc))
        res.update({"dask_cluster_start_s": t_start, "dask_s": t_dask, "speedup_dask": t_serial / t_dask,
                    "dask_identical": fingerprint(dask) == fingerprint(serial),
                    "dask_differing": differing(dask, serial),
                    "dask_overhead_per_query_s": (t_dask - t_pool) / len(qs)})
    res["load_after"] = os.getloadavg()
    FsPath(args.out).parent.mkdir(parents=True, exist_ok=True)
    FsPath(args.out).write_text(json.dumps(res, indent=1) + "\n")
    for k, v in res.items():
        print(f"{k:28} {v}")


if __name__ == "__main__":
    main()
