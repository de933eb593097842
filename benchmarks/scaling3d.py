"""3-D scaling: the bundled volume and its ×2 refinement, set-up, per-query time, peak memory.

Usage::

    PYTHONPATH=. python benchmarks/scaling3d.py [--sizes bundled,bundled_x2] [--repeats 2] [--json out.json]

Each size runs in its own subprocess, so that the peak resident memory (``VmHWM``)
belongs to that size alone.  ``bundled`` is ``maps/mni_brain.nii.gz`` (151×187×158,
1 mm); ``bundled_x2`` the same anatomy at 0.5 mm (each voxel split into 2×2×2, ×8
voxels; :func:`volume_setup._refine`).  Stages, in seconds:

* ``load``: the NIfTI read (or the refined array built) and the configuration space
  (``Volume.__init__``: levels, exact distance transforms, signed clearance);
* ``fields``: the NLP's CasADi B-spline fields (``planners.nlp3d.nlp_fields``);
* ``build``: the NLP solvers' construction, from the first query's timings (once per
  volume, probe and mesh size; summed over the cases' probes and meshes);
* per query, everything built: the NLP (``plan_nlp3d``, median over the cases of the
  median of ``--repeats`` repeats, the solver build subtracted), and ``rgrrt3d`` and
  ``smooth3d`` (their whole query).

The queries are the sidecar cases of ``benchmarks/cases3d.json`` (the bundled volume's
own cases, all feasible), seed 0.  Timings on a shared machine mean little alone, so each
process also times a baseline — one ``scipy.ndimage.distance_transform_edt`` of a
197×233×189 ball (:func:`volume_setup._baseline`), the mean of one run before and one
after — and the report gives the ×2 size's ratios to ×1 in those units.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path as FsPath

import numpy as np

HERE = FsPath(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
SIZES = ("bundled", "bundled_x2")


def _peak_mib() -> float:
    """This process's peak resident memory (MiB, ``VmHWM``)."""
    for line in FsPath("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure(size: str, repeats: int) -> dict:
    """Set up one size in this process and time its queries (see the module doc)."""
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(HERE))
    import cases3d
    import volume_setup

    from stingnlp.geometry3d import Pose3D, Target3D
    from stingnlp.planners.nlp3d import nlp_fields, plan_nlp3d
    from stingnlp.planners.registry import plan
    from stingnlp.probe import Probe
    from stingnlp.volume import Volume

    cases = [c for c in cases3d.load() if c["origin"] == "sidecar"]
    base = volume_setup._baseline()
    t0 = time.perf_counter()
    if size == "bundled":
        vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
    else:
        data, affine = volume_setup._case_data(size)
        vol = Volume.from_array(data, affine, probe_diameter=cases3d.PROBE_DIAMETER, name=size)
        del data
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    nlp_fields(vol)
    t_fields = time.perf_counter() - t0
    rows, build = [], 0.0
    for c in cases:
        probe = Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
        start, target = Pose3D(*c["start"]), Target3D(*c["target"])
        first = plan_nlp3d(vol, probe, start, target, rng=0)
        build += first.timings.get("build", 0.0)
        nlp = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = plan_nlp3d(vol, probe, start, target, rng=0)
            nlp.append(time.perf_counter() - t0 - r.timings.get("build", 0.0))
        row = {"case": c["name"], "nlp_s": float(np.median(nlp)), "nlp_status": r.status.value}
        for m in ("rgrrt3d", "smooth3d"):
            t0 = time.perf_counter()
            res = plan(vol, probe, start, target, method=m, rng=0, waive=("kappa_rate",) if m == "rgrrt3d" else ())
            row[f"{m}_s"], row[f"{m}_status"] = time.perf_counter() - t0, res.status.value
        rows.append(row)
    base = 0.5 * (base + volume_setup._baseline())
    return {"size": size, "shape": list(vol.shape), "voxels": int(np.prod(vol.shape)),
            "spacing": vol.spacing.tolist(), "load_s": t_load, "fields_s": t_fields, "build_s": build,
            "setup_s": t_load + t_fields + build, "queries": rows,
            "nlp_query_s": float(np.median([r["nlp_s"] for r in rows])),
            "rgrrt3d_query_s": float(np.median([r["rgrrt3d_s"] for r in rows])),
            "smooth3d_query_s": float(np.median([r["smooth3d_s"] for r in rows])),
            "baseline_edt_s": base, "peak_mib": _peak_mib()}


def run(sizes, repeats: int) -> list[dict]:
    """Each size in a fresh subprocess; their records."""
    import volume_setup

    return volume_setup.run_children(__file__, "--child", sizes, "size", ("--repeats", str(repeats)))


def report(rows) -> str:
    """A fixed-width table and the ×2 / ×1 ratios in baseline units."""
    head = (f"{'size':<11} {'shape':<13} {'load s':>7} {'fields s':>8} {'build s':>8} {'set-up s':>8} "
            f"{'nlp/query s':>11} {'rgrrt3d s':>9} {'smooth3d s':>10} {'peak MiB':>8}")
    lines = [head]
    for r in rows:
        if "error" in r:
            lines.append(f"{r['size']:<11} failed: {r['error']}")
            continue
        lines.append(f"{r['size']:<11} {'x'.join(map(str, r['shape'])):<13} {r['load_s']:7.2f} {r['fields_s']:8.2f} "
                     f"{r['build_s']:8.2f} {r['setup_s']:8.2f} {r['nlp_query_s']:11.3f} {r['rgrrt3d_query_s']:9.3f} "
                     f"{r['smooth3d_query_s']:10.3f} {r['peak_mib']:8.0f}")
    by = {r["size"]: r for r in rows if "error" not in r}
    if "bundled" in by and "bundled_x2" in by:
        a, b = by["bundled"], by["bundled_x2"]

        def ratio(key):
            return (b[key] / b["baseline_edt_s"]) / (a[key] / a["baseline_edt_s"])

        lines.append(f"x2 / x1 (baseline units): set-up x{ratio('setup_s'):.2f}, NLP per query "
                     f"x{ratio('nlp_query_s'):.2f}, smooth3d x{ratio('smooth3d_query_s'):.2f}; "
                     f"peak memory x{b['peak_mib'] / a['peak_mib']:.2f}; voxels x{b['voxels'] / a['voxels']:.0f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(SIZES), help=f"comma-separated, of {', '.join(SIZES)}")
    ap.add_argument("--repeats", type=int, default=2, help="built NLP queries per case (median)")
    ap.add_argument("--json", help="also write the records to this file")
    ap.add_argument("--child", choices=SIZES, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child, args.repeats)))
        return 0
    sizes = [s for s in args.sizes.split(",") if s]
    bad = [s for s in sizes if s not in SIZES]
    if bad or args.repeats < 1:
        ap.error(f"--sizes: expected some of {', '.join(SIZES)} and --repeats ≥ 1, got {bad or args.repeats}")
    import volume_setup

    rows = run(sizes, args.repeats)
    return volume_setup.emit(rows, report(rows), args.json)


if __name__ == "__main__":
    sys.exit(main())
