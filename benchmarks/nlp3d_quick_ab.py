"""Paired A/B of the 3-D NLP's per-query time: the s-q3d defaults (quick arc, 6 mm /
8-interval mesh) against the previous ones (no quick arc, 4 mm / 16), alternating query
by query in one process (the same load for both), solvers built before timing.

Usage::

    PYTHONPATH=. python benchmarks/nlp3d_quick_ab.py CASE[,CASE...]

Prints per case (time s, status, IPOPT iterations, risk) for seeds 0, 1, 2 and the median
over cases of the after / before ratio of the per-case median times.
"""
import os
import sys, time, json, numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import cases3d
from dataclasses import replace
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.probe import Probe
from stingnlp.volume import Volume
import stingnlp.planners.nlp3d as N
names = sys.argv[1].split(',')
cases = {c["name"]: c for c in cases3d.load()}
vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
N.nlp_fields(vol)
OLD = replace(N.DEFAULT_OPTIONS, spacing=4.0, n_min=16)
ratios = []
for name in names:
    c = cases[name]
    probe = Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
    start, target = Pose3D(*c["start"]), Target3D(*c["target"])
    pls = {"before": (N.NLP3DPlanner(vol, probe, options=OLD), False), "after": (N.NLP3DPlanner(vol, probe), True)}
    for k, (pl, q) in pls.items():
        N.QUICK_ARC = q; pl.plan(start, target, rng=0)
    t = {"before": [], "after": []}
    for sd in (0, 1, 2):
        for k, (pl, q) in pls.items():
            N.QUICK_ARC = q
            t0 = time.perf_counter(); r = pl.plan(start, target, rng=sd); dt = time.perf_counter() - t0
            t[k].append((round(dt, 3), r.status.value, r.info.get("iterations"), round(float(r.path.costs["risk"]), 3) if r.path is not None else None))
    tb = np.median([x[0] for x in t["before"]]); ta = np.median([x[0] for x in t["after"]])
    if t["before"][0][1] == "solved": ratios.append(ta / tb)
    print(f"{name:32s} before {t['before']} after {t['after']} ratio {ta / tb:.2f}", flush=True)
print("median after/before", np.median(ratios), "n", len(ratios))
