"""3-D benchmark: the warm-start planners and the NLP against OMPL on Dubins-airplane paths.

Usage::

    PYTHONPATH=. python benchmarks/compare3d.py [--quick] [--time-limit 10] [--risk-time-limit 15]
        [--ompl RRT,RRTstar,BITstar,RRTstar-risk,BITstar-risk | --no-ompl] [--nlp-seeds 0,1,2]

On the frozen cases of ``benchmarks/cases3d.json`` (made by ``benchmarks/cases3d.py``
on ``maps/mni_brain.nii.gz``), one run, the same machine load for all:

* ``rgrrt3d`` and ``smooth3d`` (stingnlp), seed = case index;
* OMPL on ``ob.VanaOwenStateSpace(R)`` (3-D Dubins airplane: bounded turning radius and
  pitch), set up as :mod:`ompl3d` describes: ``RRT`` (first solution, ``--time-limit``),
  ``RRTstar`` / ``BITstar`` (length, ``--time-limit``) and ``RRTstar-risk`` /
  ``BITstar-risk`` (α·length + γ·∫ risk ds with the NLP's weights, the objective shared
  with the 2-D benchmark, ``--risk-time-limit``);
* the NLP (:mod:`nlp3d_rows`), one query per ``--nlp-seeds`` seed, plus a replan.

Per planner: success (SOLVED and valid by validate3d), valid κ, median planning time and
its ratio to ``rgrrt3d``'s median in the same run, the median time to the first
solution (where one was found), the median ∫ risk ds (mm, valid paths) and its ratio to
OMPL RRT's on the cases both solved, and the median length over the planar lower bound
(:func:`stingnlp.planners.arcs3d.planar_lower_bound`, the shortest curvature-bounded
path from the start pose to the target point, obstacles ignored).  Results go to
``benchmarks/results/compare3d.json``; a table is printed.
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
sys.path.insert(0, str(ROOT))

from stingnlp.geometry3d import Pose3D, Target3D  # noqa: E402
from stingnlp.planners.arcs3d import planar_lower_bound  # noqa: E402
from stingnlp.planners.registry import plan  # noqa: E402
from stingnlp.probe import Probe  # noqa: E402
from stingnlp.validate3d import validate3d  # noqa: E402
from stingnlp.volume import Volume  # noqa: E402

import cases3d  # noqa: E402
import nlp3d_rows  # noqa: E402
from ompl3d import DS, PLANNERS, FastField, level_frame, ompl_case  # noqa: E402,F401

RESULTS = HERE / "results" / "compare3d.json"
METHODS = ("rgrrt3d", "smooth3d")


def stingnlp_case(vol, probe, start, target, method, seed):
    t0 = time.perf_counter()
    waive = ("kappa_rate",) if method == "rgrrt3d" else ()      # arcs: κ jumps (the registry refuses it unwaived)
    res = plan(vol, probe, start, target, method=method, rng=seed, ds=DS, waive=waive)
    dt = time.perf_counter() - t0
    rec = {"status": res.status.value, "time": dt, "found": res.path is not None, "valid": False, "kappa_ok": False}
    if res.path is not None:
        waive = ("kappa_rate",) if method == "rgrrt3d" else ()
        rep = validate3d(res.path, vol, probe, start, target, waive=waive)       # re-check, independently
        rec.update(valid=rep.ok and res.ok, kappa_ok="kappa" not in rep.kinds(), length=res.path.length,
                   max_kappa_ratio=float(rep.measured.get("max_kappa", float("nan")) * probe.rmin),
                   risk=float(res.path.costs(vol, probe)["risk"]), path=res.path,
                   max_rate_ratio=float(rep.measured.get("max_kappa_rate", float("nan")) / probe.kappa_rate_max))
    return rec


def _median(values) -> float:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else float("nan")


def summarise(rows, names, reference="ompl-rrt"):
    """Per planner: counts, median times, risk and length (see the module doc)."""
    base = np.median([r["planners"]["rgrrt3d"]["time"] for r in rows]) if rows else float("nan")
    out = {}
    for name in names:
        recs = [r["planners"][name] for r in rows if name in r["planners"]]
        ok = [r for r in recs if r["valid"]]
        lb = [r["length"] / row["lower_bound"] for row in rows for r in [row["planners"].get(name)]
              if r is not None and r["valid"]]
        both = [(row["planners"][name]["risk"], row["planners"][reference]["risk"]) for row in rows
                if row["planners"].get(name, {}).get("valid") and row["planners"].get(reference, {}).get("valid")]
        t = _median([r["time"] for r in recs])
        out[name] = {"cases": len(recs), "success": len(ok), "found": sum(r["found"] for r in recs),
                     "kappa_ok": sum(r["kappa_ok"] for r in recs if r["found"]),
                     "median_time_s": t, "time_ratio_to_rgrrt3d": t / base if base > 0 else float("nan"),
                     "median_time_solved_s": _median([r["time"] for r in ok]),
                     "median_first_solution_s": _median([r.get("first_time", r["time"]) for r in recs if r["found"]]),
                     "median_risk": _median([r.get("risk") for r in ok]),
                     f"median_risk_over_{reference}": _median([a / b for a, b in both if b > 0]),
                     "median_length_over_lb": _median(lb),
                     "success_behind": sum(r["planners"][name]["valid"] for r in rows
                                           if r["behind_ventricle"] and name in r["planners"]),
                     "cases_behind": sum(1 for r in rows if r["behind_ventricle"]),
                     "success_hard": sum(r["planners"][name]["valid"] for r in rows
                                         if r.get("origin") == "hard" and name in r["planners"]),
                     "cases_hard": sum(1 for r in rows if r.get("origin") == "hard")}
    return out


#: The summary's columns: (text header, width, Markdown header, cell of a planner's summary).
COLUMNS = (
    ("success", 9, "success", lambda v: f"{v['success']}/{v['cases']}"),
    ("behind", 8, "behind a ventricle", lambda v: f"{v['success_behind']}/{v['cases_behind']}"),
    ("hard", 7, "hard cases", lambda v: f"{v.get('success_hard', 0)}/{v.get('cases_hard', 0)}"),
    ("κ ok", 8, "κ ok (of found)", lambda v: f"{v['kappa_ok']}/{v['found']}"),
    ("med t (s)", 10, "median t (s)", lambda v: f"{v['median_time_s']:.3f}"),
    ("t/rgrrt3d", 10, "t / rgrrt3d's", lambda v: f"{v['time_ratio_to_rgrrt3d']:.2f}"),
    ("t 1st", 8, "t to 1st solution (s)", lambda v: f"{v['median_first_solution_s']:.3f}"),
    ("risk", 7, "median ∫ risk ds", lambda v: f"{v['median_risk']:.2f}"),
    ("risk/RRT", 9, "risk / OMPL RRT's", lambda v: f"{v['median_risk_over_ompl-rrt']:.3f}"),
    ("L/LB", 7, "L / planar LB", lambda v: f"{v['median_length_over_lb']:.3f}"),
)


def table(summary) -> str:
    """The summary as a fixed-width text table."""
    head = f"{'planner':<18}" + "".join(f"{h:>{w}}" for h, w, _, _ in COLUMNS)
    rows = [f"{name:<18}" + "".join(f"{cell(v):>{w}}" for _, w, _, cell in COLUMNS) for name, v in summary.items()]
    return "\n".join([head, "-" * len(head), *rows])


def markdown(summary) -> str:
    """The summary as the README's Markdown table."""
    lines = ["| planner | " + " | ".join(m for _, _, m, _ in COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(cell(v) for _, _, _, cell in COLUMNS) + " |" for name, v in summary.items()]
    return "\n".join(lines)


#: Planners drawn in the figure, and their colours.
FIGURE_STYLE = {"rgrrt3d": "tab:gray", "smooth3d": "tab:green", "ompl-rrt": "tab:purple",
                "ompl-rrtstar-risk": "tab:brown", "ompl-bitstar-risk": "tab:olive", "nlp": "tab:blue"}


def pick_figure_case(rows) -> int | None:
    """The first hard case (else the first behind a ventricle, else any) whose NLP path is
    valid: the case the figure shows."""
    for want in (lambda r: r.get("origin") == "hard", lambda r: r["behind_ventricle"], lambda r: True):
        for i, r in enumerate(rows):
            if want(r) and r["planners"].get("nlp", {}).get("valid"):
                return i
    return None


def figure(row, paths, vol, probe, file) -> None:
    """Every valid path of one case: three slices through the NLP path's closest approach
    to ``avoid`` with all paths projected (top), κ(s), κ′(s) and risk along s (bottom)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stingnlp import plot3d

    fig = Figure(figsize=(15, 9), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 3)
    plot3d.slices(paths["nlp"], vol, axes=top)
    for name, path in paths.items():
        style = {"color": FIGURE_STYLE.get(name, "k"), "lw": 2.0 if name == "nlp" else 1.2, "label": name}
        for axis, ax in enumerate(top):
            if name != "nlp":
                plot3d.projection(path, axis, ax, query=False, **style)
        last = name == list(paths)[-1]
        plot3d.curvature3d(path, probe, bottom[0], bounds=last, **style)
        if name in ("smooth3d", "nlp"):                   # the κ-continuous paths
            plot3d.curvature_rate3d(path, probe, bottom[1], bounds=name == "nlp", **style)
        bottom[2].plot(path.s, vol.risk(path.points), color=style["color"], lw=style["lw"],
                       label=f"{name}: ∫ risk ds {row['planners'][name]['risk']:.1f}")
    bottom[0].set_ylim(0, 1.2 * probe.kappa_max)         # autoscaling stops at the first profile
    bottom[1].set_ylim(0, 1.2 * probe.kappa_rate_max)
    bottom[2].set_xlabel("s [mm]")
    bottom[2].set_ylabel("risk (level / 5)")
    bottom[2].legend(fontsize="small")
    top[0].legend(fontsize="small", loc="lower left")
    fig.suptitle(f"3-D benchmark case {row['name']} (rmin {row['rmin']:g} mm): every valid path")
    fig.savefig(file, dpi=80)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="first 4 cases, short OMPL budget")
    ap.add_argument("--time-limit", type=float, default=10.0, help="OMPL budget per query (s)")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--risk-time-limit", type=float, default=15.0, help="budget of the *-risk planners (s)")
    ap.add_argument("--ompl", default="RRT,RRTstar",
                    help=f"OMPL planners, comma-separated ({', '.join(PLANNERS)})")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--nlp-seeds", default="0,1,2", help="seeds of the NLP row (empty: no NLP row)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the NLP's bundled/x2 scaling runs")
    ap.add_argument("--table", metavar="RESULTS.json", help="only re-summarise a saved run and print its table")
    ap.add_argument("--figure", metavar="PNG", help="draw every valid path of one hard case (see pick_figure_case)")
    args = ap.parse_args(argv)
    if args.table:
        doc = json.loads(FsPath(args.table).read_text())
        names = list(doc["cases"][0]["planners"]) if doc["cases"] else []
        doc["summary"] = summarise(doc["cases"], names)
        FsPath(args.table).write_text(json.dumps(doc, indent=1) + "\n")
        print(table(doc["summary"]))
        print()
        print(markdown(doc["summary"]))
        return
    cases = cases3d.load()
    if args.quick:
        cases = cases[:4]
        args.time_limit = min(args.time_limit, 2.0)
        args.risk_time_limit = min(args.risk_time_limit, 2.0)
    t0 = time.perf_counter()
    vol = Volume.from_nifti(cases3d.VOLUME, probe_diameter=cases3d.PROBE_DIAMETER)
    load_time = time.perf_counter() - t0
    use_ompl = not args.no_ompl
    if use_ompl:
        try:
            from ompl import util as ou

            ou.setLogLevel(ou.LOG_NONE)
            ou.RNG.setSeed(1)
        except ImportError:
            use_ompl = False
    ompl_names = PLANNERS
    ompl_planners = [p for p in args.ompl.split(",") if p] if use_ompl else []
    for p in ompl_planners:
        if p not in ompl_names:
            ap.error(f"--ompl: expected some of {', '.join(PLANNERS)}, got {p!r}")
    names = list(METHODS) + [ompl_names[p] for p in ompl_planners] + (["nlp"] if args.nlp_seeds.strip() else [])
    field = FastField(vol) if use_ompl else None
    nlp_seeds = [int(v) for v in args.nlp_seeds.split(",") if v.strip()]
    setup = {"volume_load_s": load_time}
    if nlp_seeds:
        t1 = time.perf_counter()
        nlp3d_rows.nlp_fields(vol)
        setup["nlp_fields_s"] = time.perf_counter() - t1
    rows: list[dict] = []
    paths: list[dict] = []
    for i, c in enumerate(cases):
        probe = Probe(rmin=c["rmin"], diameter=c["probe_diameter"], kappa_rate_max=c["kappa_rate_max"])
        start, target = Pose3D(*c["start"]), Target3D(*c["target"])
        row = {"name": c["name"], "origin": c["origin"], "rmin": c["rmin"], "behind_ventricle": c["behind_ventricle"],
               "lower_bound": planar_lower_bound(start.position, start.direction, target.position, probe.rmin),
               "planners": {}}
        for m in METHODS:
            row["planners"][m] = stingnlp_case(vol, probe, start, target, m, i)
        for p in ompl_planners:
            budget = args.risk_time_limit if p.endswith("-risk") else args.time_limit
            row["planners"][ompl_names[p]] = ompl_case(vol, probe, start, target, time_limit=budget,
                                                       seed=i, field=field, planner=p)
        if nlp_seeds:
            recs, first = [], None
            for sd in nlp_seeds:
                rec, res = nlp3d_rows.nlp_case(vol, probe, start, target, sd, DS)
                recs.append(rec)
                if sd == nlp_seeds[0]:
                    first_path = res.path
                first = first or (res if rec["valid"] else None)
            row["nlp_seeds"] = recs
            row["planners"]["nlp"] = dict(recs[0])
            if recs[0]["valid"]:
                row["planners"]["nlp"]["path"] = first_path
            if first is not None:
                row["replan"] = nlp3d_rows.replan_case(vol, probe, first, target, DS)
        paths.append({k: v.pop("path") for k, v in row["planners"].items() if v.get("valid") and "path" in v})
        for v in row["planners"].values():
            v.pop("path", None)
        rows.append(row)
        print(c["name"], {k: (v["valid"], round(v["time"], 2)) for k, v in row["planners"].items()}, flush=True)
    summary = summarise(rows, names)
    doc = {"format": "stingnlp.compare3d/1", "volume": cases3d.VOLUME.name, "volume_load_s": load_time,
           "ompl_time_limit_s": args.time_limit if use_ompl else None,
           "ompl_risk_time_limit_s": args.risk_time_limit if use_ompl else None, "quick": bool(args.quick),
           "summary": summary, "cases": rows}
    if nlp_seeds:
        doc["nlp"] = nlp3d_rows.summarise_nlp(rows)
        doc["nlp"]["seeds"] = nlp_seeds
        doc["nlp_setup"] = setup
        if not args.no_scaling:
            doc["nlp_scaling"] = nlp3d_rows.scaling(cases[0])
    k = pick_figure_case(rows) if args.figure else None
    if k is not None:
        c = cases[k]
        figure(rows[k], paths[k], vol, Probe(rmin=c["rmin"], diameter=c["probe_diameter"],
                                             kappa_rate_max=c["kappa_rate_max"]), args.figure)
        doc["figure"] = {"file": args.figure, "case": rows[k]["name"]}
    out = FsPath(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print()
    print(table(summary))
    if nlp_seeds:
        print()
        print(nlp3d_rows.table_nlp(doc["nlp"]))
        print("  set-up:", {k: round(v, 2) for k, v in setup.items()})
        for sc in doc.get("nlp_scaling", []):
            print("  scaling:", sc)
    print(f"\n{len(rows)} cases; success = SOLVED and valid by validate3d; L/LB = median length over the planar "
          f"lower bound (valid paths); results -> {out}")


if __name__ == "__main__":
    main()
