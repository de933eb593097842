"""One-time set-up time and peak memory of a 3-D volume (one size per process).

``python benchmarks/volume_setup.py`` measures, each in its own subprocess (so that the
peak resident memory ``ru_maxrss`` belongs to that size alone):

* ``bundled`` — ``maps/mni_brain.nii.gz`` as shipped (151×187×158, 1 mm);
* ``mni`` — the same anatomy in the full MNI 1 mm grid 197×233×189 (the bundled crop
  put back where ``maps/mni_brain.json``'s ``crop`` says, the rest ``avoid``);
* ``bundled_x2`` and ``mni_x2`` — the same twice as fine (0.5 mm, ×8 voxels, each voxel
  split into 2×2×2).

Stages: ``load`` (NIfTI read or array build), ``cspace`` (levels, the two exact
distance transforms, the signed clearance — ``Volume.__init__``), ``fields`` (the
smoothed risk and the CasADi cubic B-splines, ``Volume.casadi_fields``) and ``query``
(clearance and risk of 10 000 points plus one CasADi evaluation).  Timings on a shared
machine mean little alone, so every run also times a baseline in the same process —
one ``scipy.ndimage.distance_transform_edt`` of a 197×233×189 ball, the mean of one run
before and one after the set-up — and prints each set-up as a ratio to it, and each ×2
case as a ratio to its ×1 case.

Aim (issue 11): ≤ 5 s and ≤ 2 GiB for 197×233×189.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path as FsPath

import numpy as np

ROOT = FsPath(__file__).resolve().parent.parent
BUNDLED = ROOT / "maps" / "mni_brain.nii.gz"
CASES = ("bundled", "mni", "bundled_x2", "mni_x2")
MNI_SHAPE = (197, 233, 189)


def _baseline() -> float:
    from scipy import ndimage

    ii, jj, kk = np.indices(MNI_SHAPE, sparse=True)
    ball = (ii - 98) ** 2 + (jj - 116) ** 2 + (kk - 94) ** 2 < 80 ** 2
    t = time.perf_counter()
    ndimage.distance_transform_edt(ball, sampling=(1.0, 1.0, 1.0))
    return time.perf_counter() - t


def _refine(data, affine):
    """Each voxel split into 2×2×2 (nearest neighbour): spacing halved, same anatomy."""
    d2 = np.repeat(np.repeat(np.repeat(data, 2, 0), 2, 1), 2, 2)
    A = np.array(affine, float)
    A2 = A.copy()
    A2[:3, :3] = A[:3, :3] / 2
    A2[:3, 3] = A[:3, 3] + A[:3, :3] @ np.full(3, -0.25)  # new voxel 0 is old −0.25
    return d2, A2


def _case_data(name):
    import nibabel as nib

    img = nib.load(str(BUNDLED))
    data = np.asarray(img.dataobj, dtype=np.uint8)
    affine = img.affine
    if name.startswith("mni"):
        crop = json.loads(BUNDLED.with_name("mni_brain.json").read_text())["crop"]
        full = np.full(MNI_SHAPE, 255, np.uint8)
        (i0, i1), (j0, j1), (k0, k1) = crop["i"], crop["j"], crop["k"]
        full[i0:i1, j0:j1, k0:k1] = data
        A = np.array(affine, float)
        A[:3, 3] = A[:3, 3] - A[:3, :3] @ np.array([i0, j0, k0], float)
        data, affine = full, A
    if name.endswith("_x2"):
        data, affine = _refine(data, affine)
    return data, affine


def measure(name: str) -> dict:
    """Set up one case in this process; times per stage (s) and peak memory (MiB)."""
    from stingnlp.volume import Volume

    base = _baseline()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    if name == "bundled":
        vol = Volume.from_nifti(BUNDLED)
    else:
        data, affine = _case_data(name)
        vol = Volume.from_array(data, affine, name=name)
        del data
    t_total = time.perf_counter() - t0
    t_cspace = vol.timings["cspace"]
    t1 = time.perf_counter()
    clear_fn, risk_fn = vol.casadi_fields()
    t_fields = time.perf_counter() - t1
    rng = np.random.default_rng(0)
    lo, hi = vol.bounds
    pts = rng.uniform(lo, hi, size=(10_000, 3))
    t2 = time.perf_counter()
    vol.clearance(pts)
    vol.risk(pts)
    float(clear_fn(0.5 * (lo + hi)))
    t_query = time.perf_counter() - t2
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    base = 0.5 * (base + _baseline())  # before and after: the machine's load drifts
    setup = t_total + t_fields
    return {
        "case": name, "shape": list(vol.shape), "voxels": int(np.prod(vol.shape)),
        "spacing": vol.spacing.tolist(), "field_step": vol.field_step.tolist(),
        "grid": list(vol._clear_p.shape),
        "load": t_total - t_cspace, "cspace": t_cspace, "fields": t_fields, "setup": setup, "query": t_query,
        "baseline_edt": base, "setup_over_baseline": setup / base,
        "peak_mib": rss, "peak_before_mib": rss0,
    }


def run_children(script, flag: str, names, key: str, extra=()) -> list[dict]:
    """``python script flag NAME *extra`` for each name, each in a fresh subprocess (its
    peak memory its own); the JSON record each prints last, or ``{key: name, "error": …}``."""
    out = []
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    for name in names:
        proc = subprocess.run([sys.executable, str(script), flag, name, *extra], capture_output=True, text=True,
                              env=env)
        lines = proc.stdout.strip().splitlines()
        if proc.returncode != 0 or not lines:
            out.append({key: name, "error": (proc.stderr.strip().splitlines() or ["?"])[-1:]})
            continue
        out.append(json.loads(lines[-1]))
    return out


def emit(rows, text: str, json_path=None) -> int:
    """Print the report, write the records to ``json_path`` if given; exit status 0."""
    print(text)
    if json_path:
        FsPath(json_path).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


def run(cases=CASES) -> list[dict]:
    """Each case in a fresh subprocess; returns their records."""
    return run_children(__file__, "--case", cases, "case")


def report(rows) -> str:
    by = {r["case"]: r for r in rows}
    lines = [f"{'case':<11} {'shape':<15} {'grid':<15} {'load':>5} {'cspace':>6} {'fields':>6} {'setup s':>7} "
             f"{'/EDT':>5} {'peak MiB':>8}"]
    for r in rows:
        if "error" in r:
            lines.append(f"{r['case']:<11} failed: {r['error']}")
            continue
        lines.append(f"{r['case']:<11} {'x'.join(map(str, r['shape'])):<15} {'x'.join(map(str, r['grid'])):<15} "
                     f"{r['load']:5.2f} {r['cspace']:6.2f} {r['fields']:6.2f} {r['setup']:7.2f} "
                     f"{r['setup_over_baseline']:5.1f} {r['peak_mib']:8.0f}")
    for one in ("bundled", "mni"):
        two = one + "_x2"
        if one in by and two in by and "error" not in by[one] and "error" not in by[two]:
            a, b = by[one], by[two]
            lines.append(f"{two} / {one}: voxels ×{b['voxels'] / a['voxels']:.0f}, set-up ×"
                         f"{b['setup_over_baseline'] / a['setup_over_baseline']:.2f} (in baseline units), "
                         f"peak memory ×{b['peak_mib'] / a['peak_mib']:.2f}")
    lines.append("'/EDT': set-up time over one distance transform of a 197x233x189 ball in the same process "
                 "(mean of one before and one after)")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=CASES, help="measure one case in this process and print JSON")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated cases to run (default all)")
    ap.add_argument("--json", help="also write the records to this file")
    args = ap.parse_args(argv)
    if args.case:
        print(json.dumps(measure(args.case)))
        return 0
    rows = run(tuple(c for c in args.cases.split(",") if c))
    return emit(rows, report(rows), args.json)


if __name__ == "__main__":
    sys.exit(main())
