"""Scaling of the NLP planner's stages with map size (one size per process).

``python benchmarks/scaling.py --factor 4`` upsamples the bundled coronal map ×4
(``cspace.upsampled``), ``--size 4000`` resizes it to 4000 × 4000 px (nearest
neighbour, 150 mm / 4000 = 0.0375 mm/px); either plans the default case with
``plan_nlp`` and prints one JSON line: the time of each stage and the process's peak
memory.  :func:`run` starts one subprocess per case so that peak memory
(``ru_maxrss``) belongs to that size alone.

``python benchmarks/scaling.py --before /work/main`` measures ×1, ×7 and 4000² with the
code at that path (``PYTHONPATH``) and with this one, in the same run, and prints every
time and memory as a ratio against the ×1 case of the same code (the machine is shared:
only ratios within one run compare).  ``--pixel-fields`` adds a ×7 case whose NLP fields
stay on the pixel grid (``field_spacing=0``), to show what the coarse field grid
changes in the answer.

Stages: ``cspace`` (levels, dilation, distance transform), ``interpolants`` (the NLP
fields on their grid and the CasADi B-splines), ``setup`` (the two), ``build``
(transcription + IPOPT solver, the first query's ``timings['build']``), ``warm_start``
(globally smooth / RG-RRT guesses), ``solve`` (IPOPT), ``validate`` (resampling, costs
and the validator), ``plan`` (the first query's wall time, build included), and
``query`` — a second, warm query with everything built (``plan`` wall time).
``end_to_end`` is setup + first query.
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
#: The cases of the before/after comparison: ×1 (the baseline), ×7, and a 4000² map.
COMPARE_CASES = ("x1", "x7", "s4000")


def measure(factor: int | None = 1, map_name: str = "coronal", seed: int = 0, *, size: int | None = None,
            pixel_fields: bool = False) -> dict:
    """Plan the map's default case on a finer copy of the map; time every stage.

    Parameters
    ----------
    factor : int
        Upsampling factor (``cspace.upsampled``), if ``size`` is None.
    size : int, optional
        Resize the map's image to ``size`` × ``size`` px instead (nearest neighbour,
        the same extent in mm).
    pixel_fields : bool
        Keep the NLP fields on the pixel grid (``field_spacing=0``; code that has no
        field grid ignores it).
    """
    import cv2

    import stingnlp as sn
    from stingnlp.planners.nlp import planner_for

    import cases as bench_cases

    path = bench_cases.map_path(map_name)
    base = sn.ConfigurationSpace.from_image(path, probe_diameter=2.0)
    dc = base.meta["default_case"]
    probe = sn.Probe(rmin=float(dc.get("rmin", 35.0)), diameter=2.0,
                     kappa_rate_max=float(dc.get("kappa_rate_max", sn.DEFAULT_KAPPA_RATE_MAX)))
    opts = {"field_spacing": 0.0} if pixel_fields else {}
    t = {}
    if size is not None:
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        h, w = img.shape
        big = cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST)
        res = base.resolution * w / size
        t0 = time.perf_counter()
        cs = sn.ConfigurationSpace.from_array(big, res, 2.0, base.meta, **opts)
        label, factor = f"{size}x{size}", round(size / w, 2)
    else:
        t0 = time.perf_counter()
        if opts:
            base = sn.ConfigurationSpace(base.levels, base.resolution, 2.0, base.meta, **opts)
        cs = base.upsampled(factor)   # factor 1 rebuilds it too, so every size is timed alike
        label = f"x{factor}"
    t["cspace"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cs.clearance_function
    cs.risk_function
    cs.fields_function
    t["interpolants"] = time.perf_counter() - t0
    t["setup"] = t["cspace"] + t["interpolants"]
    planner = planner_for(cs, probe)
    start, target = sn.Pose(*dc["start"]), sn.Target(*dc["target"])
    t0 = time.perf_counter()
    r = planner.plan(start, target, rng=seed)
    t["plan"] = time.perf_counter() - t0
    for k in ("build", "warm_start", "solve", "validate"):
        t[k] = float(r.timings.get(k, 0.0))
    t0 = time.perf_counter()
    r2 = planner.plan(start, target, rng=seed + 1)
    t["query"] = time.perf_counter() - t0
    t["query_build"] = float(r2.timings.get("build", 0.0))
    t["end_to_end"] = t["setup"] + t["plan"]
    valid = bool(r.path is not None and sn.validate(r.path, cs, probe, start, target).ok)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "case": label + ("-pixel-fields" if pixel_fields else ""), "factor": factor, "shape": list(cs.shape),
        "resolution": cs.resolution, "field_step": getattr(cs, "field_step", 1),
        "status": r.status.value, "status_second": r2.status.value, "valid": valid,
        "length": r.costs.get("length"), "risk": r.costs.get("risk"),
        "timings": t, "peak_rss_mib": peak_kib / 1024.0,
    }


def _case_args(case) -> list[str]:
    if isinstance(case, int):
        return ["--factor", str(case)]
    case = str(case)
    pixel = case.endswith("-pixel")
    case = case.removesuffix("-pixel")
    args = ["--size", case[1:]] if case.startswith("s") else ["--factor", case.lstrip("x")]
    return args + (["--pixel-fields"] if pixel else [])


def run(factors=FACTORS, timeout: float = 900.0, code: str | None = None) -> list[dict]:
    """One subprocess per case (an int factor, or ``"x7"``, ``"s4000"``, ``"x7-pixel"``);
    ``code`` is a source tree put first on ``PYTHONPATH`` (default: this one).
    Failures are reported, not raised."""
    out = []
    env = dict(os.environ)
    env["PYTHONPATH"] = str(code if code is not None else HERE.parent) + os.pathsep + env.get("PYTHONPATH", "")
    for f in factors:
        cmd = [sys.executable, str(HERE / "scaling.py")] + _case_args(f)
        t0 = time.perf_counter()
        try:
            cp = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
            line = [ln for ln in cp.stdout.splitlines() if ln.startswith("{")]
            if cp.returncode != 0 or not line:
                out.append({"factor": f, "error": (cp.stderr.strip().splitlines() or ["no output"])[-1]})
            else:
                out.append(json.loads(line[-1]))
        except subprocess.TimeoutExpired:
            out.append({"factor": f, "error": f"timeout after {timeout:.0f} s"})
        out[-1]["wall"] = time.perf_counter() - t0
        print(f"  scaling {f}: " + (out[-1].get("error") or
              f"{out[-1]['shape'][0]}x{out[-1]['shape'][1]} px, peak {out[-1]['peak_rss_mib']:.0f} MiB, "
              + ", ".join(f"{k} {v:.2f}s" for k, v in out[-1]["timings"].items())), flush=True)
    return out


RATIO_KEYS = ("setup", "plan", "query", "end_to_end")


def compare(before: str, cases=COMPARE_CASES, pixel_fields: bool = True) -> dict:
    """Every case with the code at ``before`` and with this code, in one run."""
    doc = {"before_code": str(before), "after_code": str(HERE.parent), "cases": list(cases),
           "before": [], "after": []}
    for case in cases:      # interleaved, so that the machine's load falls on both alike
        doc["before"] += run((case,), code=before)
        doc["after"] += run((case,))
    if pixel_fields:
        doc["after"] += run(("x7-pixel",))
    return doc


def render(doc) -> str:
    """A markdown table: absolute numbers and ratios against ×1 of the same code."""
    head = ("| code | map | field step | status (valid) | length mm | risk | setup s | first query s | "
            "second query s | end to end s | peak RSS MiB | setup / ×1 | query / ×1 | end to end / ×1 | "
            "peak / ×1 |")
    L = [head, "|" + "---|" * (head.count("|") - 1)]
    for which in ("before", "after"):
        rows = doc.get(which) or []
        base = next((r for r in rows if r.get("case") == "x1" and "error" not in r), None)
        for r in rows:
            if "error" in r:
                L.append(f"| {which} | {r['factor']} | – | {r['error']} |" + " – |" * 11)
                continue
            t = r["timings"]
            ratio = (lambda k: f"{t[k] / base['timings'][k]:.1f}") if base else (lambda k: "–")
            peak = f"{r['peak_rss_mib'] / base['peak_rss_mib']:.2f}" if base else "–"
            L.append(f"| {which} | {r['case']} ({r['shape'][0]}×{r['shape'][1]} px, {r['resolution']:.4g} mm/px) | "
                     f"{r['field_step']} | {r['status']} ({r['valid']}) | {r['length']:.3f} | {r['risk']:.3f} | "
                     f"{t['setup']:.3f} | {t['plan']:.3f} | {t['query']:.3f} | {t['end_to_end']:.3f} | "
                     f"{r['peak_rss_mib']:.0f} | {ratio('setup')} | {ratio('query')} | {ratio('end_to_end')} | "
                     f"{peak} |")
    return "\n".join(L)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="one scaling measurement (prints a JSON line), or --before")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--factor", type=int)
    g.add_argument("--size", type=int, help="resize the map to SIZE x SIZE px")
    g.add_argument("--before", help="source tree of the code to compare against (e.g. /work/main)")
    ap.add_argument("--map", default="coronal")
    ap.add_argument("--pixel-fields", action="store_true", help="NLP fields on the pixel grid")
    ap.add_argument("--out", help="with --before: write the JSON here")
    a = ap.parse_args()
    if a.before:
        doc = compare(a.before)
        md = render(doc)
        print(md)
        if a.out:
            FsPath(a.out).write_text(json.dumps(doc, indent=1) + "\n")
            FsPath(a.out).with_suffix(".md").write_text(md + "\n")
        sys.exit(0)
    res = measure(a.factor, a.map, size=a.size, pixel_fields=a.pixel_fields)
    print(json.dumps(res), flush=True)
    os._exit(0)
