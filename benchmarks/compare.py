"""stingnlp's planners against OMPL's and against each other, on the same cases, in one run.

    python benchmarks/compare.py [--quick] [--out benchmarks/results] [--seeds 3]

* Cases: ``benchmarks/cases.json`` (frozen; ``python benchmarks/cases.py`` regenerates it).
* stingnlp planners: every method of :mod:`stingnlp.planners.registry` that imports
  (``nlp``, ``globally-smooth``, ``rgrrt``, and the thesis' ``locally-smooth``, ``cubic``,
  ``quartic`` when present); a missing one is skipped with a note.
* OMPL (optional, ``pip install ompl``): RRT on ``DubinsStateSpace(rmin)`` (stops at its
  first solution, at most :data:`RRT_TIME_LIMIT` s) and BIT* with the time budget of
  stingnlp nlp's median per-query time.  See ``ompl_planners.py`` for the set-up.
* Every path from every planner is resampled at ds = 0.5 mm and checked by
  :func:`stingnlp.validate` twice: with the κ' bound and with it waived.
* nlp's per-query time: the configuration space, interpolants and the solvers are built
  before (``planner_for`` + one warm-up query per map and probe, excluded); a query
  that meets a mesh size not built yet pays its ``timings['build']``, which is moved to
  the set-up column.  Its solvers run compiled (``NLPOptions(codegen="compile")``,
  :mod:`stingnlp.nlp.codegen`; ``--codegen``): the first run on an installation compiles
  each mesh's functions once (seconds, in those build columns), later runs load them.  OMPL's time
  excludes its set-up too (``solve()`` only).
* Lengths are reported as a ratio to the Dubins lower bound of the case (shortest
  |κ| ≤ 1/rmin path ignoring obstacles, minimised over the arrival heading).

Benchmarks print; they never assert timings.  Results go to ``--out``: results.md,
results.json, paths.png, ratios.png.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import platform
import pstats
import statistics
import sys
import time
import traceback
from pathlib import Path as FsPath

HERE = FsPath(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

import stingnlp as sn  # noqa: E402
from stingnlp.nlp.codegen import MODES as CODEGEN_MODES  # noqa: E402
from stingnlp.path import Path, path_costs  # noqa: E402
from stingnlp.planners import registry  # noqa: E402

import cases as bench_cases  # noqa: E402
import risk_gap  # noqa: E402

DS = 0.5
#: RRT stops at its first solution; this caps a query that finds none.
RRT_TIME_LIMIT = 5.0
#: Budget for BIT* if nlp produced no timing (e.g. --no-nlp).
DEFAULT_BIT_BUDGET = 1.0
#: Order of the stingnlp planners in tables (others that the registry knows follow).
SN_ORDER = ("nlp", "nlp-corridors", "search", "globally-smooth", "rgrrt", "locally-smooth", "cubic", "quartic")
OMPL_PLANNERS = (("ompl-rrt", "RRT"), ("ompl-bitstar", "BITstar"), ("ompl-bitstar-risk", "BITstar-risk"))
#: Budget (s) of BIT* with the risk objective (the issue's anchor: 5 s).
BIT_RISK_BUDGET = 5.0
#: Extra stingnlp rows: nlp warm-started by the lattice search's corridors
#: (``corridor_warm_starts``, k = 3; its time is in the query time).
EXTRA_SN = ("nlp-corridors",)
#: nlp queries profiled (separately, after the timed runs).
PROFILE_QUERIES = 6
#: Cases of the --quick mode.
QUICK_CASES = ("coronal/default", "axial/default", "axial/axial_infeasible_enclosed")


# ---------------------------------------------------------------------------- machine
def machine() -> dict:
    cpu = "?"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    from importlib.metadata import PackageNotFoundError, version

    def v(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    return {
        "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
        "python": platform.python_version(), "stingnlp": sn.__version__,
        "casadi": v("casadi"), "numpy": v("numpy"), "scipy": v("scipy"), "ompl": v("ompl"),
        "loadavg_start": load_average(),
        "commit": git_commit(),
    }


def git_commit():
    """The repository's HEAD, with ``+dirty`` when stingnlp/ has uncommitted changes."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "stingnlp"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return (head + ("+dirty" if dirty else "")) or None


def load_average():
    """The 1/5/15-minute load averages (None where the OS has none)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def ompl_module():
    """``ompl_planners`` if OMPL imports, else (None, reason)."""
    try:
        import ompl_planners
    except Exception as exc:  # noqa: BLE001 - any import failure means "skip OMPL"
        return None, f"{type(exc).__name__}: {exc}"
    return ompl_planners, ""


# ---------------------------------------------------------------------------- records
def _validate_both(path, cspace, probe, start, target):
    rep = sn.validate(path, cspace, probe, start, target, ds=DS)
    rep0 = sn.validate(path, cspace, probe, start, target, ds=DS, check_kappa_rate=False)
    return rep, rep0


def make_record(case, planner, seed, path, cspace, probe, *, time_s, claimed, status, extra=None):
    """One planner run on one case, re-validated here whatever the planner said."""
    start = sn.Pose(*case["start"])
    target = sn.Target(*case["target"])
    rec = {"case": case["id"], "map": case["map"], "rmin": case["rmin"], "feasible": case["feasible"],
           "curved": case["straight_blocked"], "planner": planner, "seed": seed, "status": status,
           "claimed": bool(claimed), "time": time_s, "has_path": path is not None,
           "valid": False, "valid_no_rate": False}
    if path is not None:
        costs = path_costs(path, cspace, probe)
        rep, rep0 = _validate_both(path, cspace, probe, start, target)
        rec.update(valid=rep.ok, valid_no_rate=rep0.ok, violations=sorted(rep.kinds()),
                   length=costs["length"], len_ratio=costs["length"] / case["dubins_lower_bound"],
                   risk=costs["risk"], min_clearance=rep.measured["min_clearance"],
                   max_kappa=rep.measured["max_kappa"], max_kappa_rate=rep.measured["max_kappa_rate"],
                   kappa_max=probe.kappa_max, kappa_rate_max=probe.kappa_rate_max)
    if extra:
        rec.update(extra)
    return rec


# ---------------------------------------------------------------------------- stingnlp
def sn_methods(skip_notes):
    names = [m for m in registry.methods()]
    names.sort(key=lambda m: (SN_ORDER.index(m) if m in SN_ORDER else len(SN_ORDER), m))
    out = []
    for m in names:
        try:
            registry.get(m)
            out.append(m)
        except sn.InputError as exc:
            skip_notes.append(f"stingnlp `{m}` skipped: {exc}")
    if "nlp" in out and "search" in out:
        out.insert(out.index("nlp") + 1, "nlp-corridors")
    for m in SN_ORDER:
        if m not in names and m not in EXTRA_SN:
            skip_notes.append(f"stingnlp `{m}` skipped: not registered")
    return out


class Env:
    """Configuration spaces and NLP planners per map / probe, with their set-up times."""

    def __init__(self, codegen: str = "compile"):
        self.codegen = codegen  # the NLP planners' NLPOptions.codegen
        self.cspaces = {}
        self.setup = {}         # map -> {stage: seconds}
        self.nlp = {}           # (map, probe) -> NLPPlanner
        self.nlp_setup = {}     # (map, rmin) -> {stage: seconds}

    def cspace(self, map_name, diameter):
        key = (map_name, diameter)
        if key not in self.cspaces:
            t0 = time.perf_counter()
            cs = sn.ConfigurationSpace.from_image(bench_cases.map_path(map_name), probe_diameter=diameter)
            t1 = time.perf_counter()
            cs.clearance_function
            cs.risk_function
            t2 = time.perf_counter()
            self.cspaces[key] = cs
            self.setup[map_name] = {"shape": "x".join(map(str, cs.shape)), "cspace": t1 - t0,
                                    "interpolants": t2 - t1}
        return self.cspaces[key]

    def nlp_planner(self, case, cspace, probe, seed):
        from stingnlp.planners.nlp import NLPOptions, planner_for

        key = (case["map"], probe)
        if key not in self.nlp:
            t0 = time.perf_counter()
            pl = planner_for(cspace, probe, options=NLPOptions(codegen=self.codegen))
            warm = pl.plan(sn.Pose(*case["start"]), sn.Target(*case["target"]), rng=10_000 + seed, ds=DS)
            self.nlp[key] = pl
            self.nlp_setup[(case["map"], case["rmin"])] = {
                "solver_build": float(warm.timings.get("build", 0.0)),
                "warmup_query": time.perf_counter() - t0,
            }
        return self.nlp[key]


def probe_of(case):
    return sn.Probe(rmin=case["rmin"], diameter=case["probe_diameter"], kappa_rate_max=case["kappa_rate_max"])


def run_sn(env, case, method, seed, profiler=None):
    probe = probe_of(case)
    cs = env.cspace(case["map"], case["probe_diameter"])
    start, target = sn.Pose(*case["start"]), sn.Target(*case["target"])
    extra = {}
    try:
        if method in ("nlp", "nlp-corridors"):
            pl = env.nlp_planner(case, cs, probe, seed)
            if profiler is not None:
                profiler.enable()
            t0 = time.perf_counter()
            if method == "nlp":
                r = pl.plan(start, target, rng=seed, ds=DS)
            else:
                from stingnlp.planners.corridors import corridor_warm_starts

                guesses = corridor_warm_starts(cs, probe, start, target, k=3, ds=DS)
                t_search = time.perf_counter() - t0
                # no corridor found: plan_nlp falls back to its RG-RRT warm starts
                r = pl.plan(start, target, initial=guesses or None, rng=seed, ds=DS)
                extra_c = {"corridors": len(guesses), "corridor_time": t_search}
            wall = time.perf_counter() - t0
            if profiler is not None:
                profiler.disable()
            build = float(r.timings.get("build", 0.0))
            extra = {"build_in_query": build, "timings": {k: float(v) for k, v in r.timings.items()},
                     "fallback": r.fallback, "message": r.message[:300], "objective": r.info.get("objective")}
            if method == "nlp-corridors":
                extra.update(extra_c)
            wall -= build
            env.nlp_setup.setdefault((case["map"], case["rmin"]), {}).setdefault("solver_build_later", 0.0)
            env.nlp_setup[(case["map"], case["rmin"])]["solver_build_later"] += build
        else:
            fn = registry.get(method)
            t0 = time.perf_counter()
            r = fn(cs, probe, start, target, rng=seed, ds=DS)
            wall = time.perf_counter() - t0
            extra = {"fallback": r.fallback, "message": r.message[:300]}
    except Exception as exc:  # noqa: BLE001 - a crashing planner is a result, not a harness failure
        return make_record(case, method, seed, None, cs, probe, time_s=float("nan"), claimed=False,
                           status=f"error: {type(exc).__name__}: {exc}"[:200],
                           extra={"traceback": traceback.format_exc(limit=3)})
    claimed = r.status is sn.Status.SOLVED
    return make_record(case, method, seed, r.path, cs, probe, time_s=wall, claimed=claimed,
                       status=r.status.value, extra=extra), r


def resolve_from(env, case, seed, path):
    """The nlp planner of the run warm-started from ``path`` alone: (J, raw risk) or None."""
    cs = env.cspace(case["map"], case["probe_diameter"])
    probe = probe_of(case)
    r = env.nlp_planner(case, cs, probe, seed).plan(sn.Pose(*case["start"]), sn.Target(*case["target"]),
                                                    initial=[path], rng=seed, ds=DS)
    if r.status is not sn.Status.SOLVED or r.fallback:
        return None
    return float(r.info["objective"]), float(path_costs(r.path, cs, probe)["risk"])


def run_ompl(om, setups, env, case, name, planner, seed, budget):
    probe = probe_of(case)
    cs = env.cspace(case["map"], case["probe_diameter"])
    key = (case["map"], probe)
    if key not in setups:
        setups[key] = om.OMPLSetup(cs, probe)
    st = setups[key]
    start, target = sn.Pose(*case["start"]), sn.Target(*case["target"])
    limit = RRT_TIME_LIMIT if planner == "RRT" else BIT_RISK_BUDGET if planner == "BITstar-risk" else budget
    out = st.solve(planner, start, target, time_limit=limit, rng_seed=seed)
    path = None
    if out["poses"]:
        path = Path.from_samples(*st.samples(out["poses"]), ds=DS, method=name)
    return make_record(case, name, seed, path, cs, probe, time_s=out["time"], claimed=out["exact"],
                       status=out["status"], extra={"ompl_length": out["length"], "ompl_cost": out.get("cost"),
                                                    "time_limit": limit}), path


# ---------------------------------------------------------------------------- summary
def _med(v):
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return statistics.median(v) if v else float("nan")


def summarise(records, planners):
    feas = [r for r in records if r["feasible"]]
    inf = [r for r in records if not r["feasible"]]
    base = {(r["case"], r["seed"]): r for r in records if r["planner"] == "ompl-rrt"}
    bit = {(r["case"], r["seed"]): r for r in records if r["planner"] == "ompl-bitstar"}
    bitr = {(r["case"], r["seed"]): r for r in records if r["planner"] == "ompl-bitstar-risk"}
    rows = []
    for p in planners:
        R = [r for r in feas if r["planner"] == p]
        I = [r for r in inf if r["planner"] == p]
        if not R and not I:
            continue
        # a fallback (nlp returning its valid warm start after IPOPT failed) is not the
        # planner's answer: it counts as neither success nor valid
        own = [r for r in R if not r.get("fallback")]
        ok = [r for r in own if r["valid_no_rate"]]
        row = {
            "planner": p, "runs": len(R), "fallbacks": len(R) - len(own),
            "success": sum(r["claimed"] for r in own) / max(len(R), 1),
            "valid": sum(r["valid"] for r in own) / max(len(R), 1),
            "valid_no_rate": sum(r["valid_no_rate"] for r in own) / max(len(R), 1),
            "infeasible_reported": (sum(not r["has_path"] for r in I) / len(I)) if I else float("nan"),
            "time": _med([r["time"] for r in ok]),
            "len_ratio": _med([r["len_ratio"] for r in ok]),
            "risk": _med([r["risk"] for r in ok]),
            "min_clearance": _med([r["min_clearance"] for r in ok]),
            "max_kappa_rel": max([r["max_kappa"] / r["kappa_max"] for r in ok], default=float("nan")),
            "max_kappa_rate_rel": _med([r["max_kappa_rate"] / r["kappa_rate_max"] for r in ok]),
        }
        for tag, ref in (("rrt", base), ("bit", bit), ("bitrisk", bitr)):
            pairs = [(r, ref[(r["case"], r["seed"])]) for r in ok if (r["case"], r["seed"]) in ref
                     and ref[(r["case"], r["seed"])]["valid_no_rate"]]
            row[f"time_vs_{tag}"] = _med([a["time"] / b["time"] for a, b in pairs if b["time"] > 0])
            row[f"len_vs_{tag}"] = _med([a["length"] / b["length"] for a, b in pairs])
            risk_ratios = [a["risk"] / b["risk"] for a, b in pairs if b["risk"] > 0]
            row[f"risk_vs_{tag}"] = _med(risk_ratios)
            row[f"risk_vs_{tag}_max"] = max(risk_ratios, default=float("nan"))
            row[f"pairs_{tag}"] = len(pairs)
        # runs on (case, seed)s that some OMPL planner solved (valid with κ' off): solved here?
        solved_by_ompl = {(r["case"], r["seed"]) for r in feas if r["planner"].startswith("ompl")
                          and r["valid_no_rate"]}
        mine = [r for r in R if (r["case"], r["seed"]) in solved_by_ompl]
        row["ompl_solved_runs"] = len(mine)
        # the NLP's paths must hold the κ' bound; the others are held to κ only
        ok_key = "valid" if p.startswith("nlp") else "valid_no_rate"
        row["solved_where_ompl"] = sum(bool(r[ok_key] and not r.get("fallback")) for r in mine)
        rows.append(row)
    return rows


def _f(v, fmt="{:.2f}"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return fmt.format(v)


def table(rows) -> str:
    head = ("| planner | runs | success | valid (κ′ on) | valid (κ′ off) | infeasible → no path | "
            "median time s | len / Dubins LB | risk ∫r ds | min clear mm | max κ/κmax | med max κ′/κ′max | "
            "time / RRT | len / RRT | risk / RRT | risk / BIT* | risk / BIT*-risk (med, max) | "
            "solved where OMPL solved |")
    sep = "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join([
            r["planner"], str(r["runs"]), _f(100 * r["success"], "{:.0f} %"), _f(100 * r["valid"], "{:.0f} %"),
            _f(100 * r["valid_no_rate"], "{:.0f} %"), _f(100 * r["infeasible_reported"], "{:.0f} %"),
            _f(r["time"], "{:.3f}"), _f(r["len_ratio"], "{:.3f}"), _f(r["risk"], "{:.1f}"),
            _f(r["min_clearance"]), _f(r["max_kappa_rel"], "{:.3f}"), _f(r["max_kappa_rate_rel"], "{:.2f}"),
            _f(r["time_vs_rrt"]), _f(r["len_vs_rrt"], "{:.3f}"), _f(r["risk_vs_rrt"]), _f(r["risk_vs_bit"]),
            f"{_f(r['risk_vs_bitrisk'])}, {_f(r['risk_vs_bitrisk_max'])}",
            f"{r['solved_where_ompl']}/{r['ompl_solved_runs']}",
        ]) + " |")
    return "\n".join(lines)


def goals(rows) -> list[str]:
    """The issue's goals for nlp, each MET / NOT MET with the measured value and the margin."""
    by = {r["planner"]: r for r in rows}
    nlp, rrt, bit = by.get("nlp"), by.get("ompl-rrt"), by.get("ompl-bitstar")
    out = []

    def line(name, met, detail):
        out.append(f"- {'MET' if met else 'NOT MET'} — {name}: {detail}")

    def nan(v):
        return v is None or (isinstance(v, float) and math.isnan(v))

    def ratio_goal(name, v, limit, what):
        if nan(v):
            line(name, False, f"not measured ({what})")
            return
        rel = v / limit - 1.0
        by_how = f"{abs(100 * rel):.0f} % {'under' if rel <= 0 else 'over'} the {limit:g}× limit"
        line(name, v <= limit, f"{what} {v:.3f}×, {by_how}")

    if nlp is None:
        return ["- nlp did not run: no goals evaluated"]
    if rrt is not None:
        d = 100 * (nlp["valid"] - rrt["valid_no_rate"])
        line("nlp success ≥ OMPL RRT success", nlp["valid"] >= rrt["valid_no_rate"],
             f"nlp {100 * nlp['valid']:.1f} % valid with κ′ on vs RRT {100 * rrt['valid_no_rate']:.1f} % valid "
             f"with κ′ off ({d:+.1f} points; RRT {100 * rrt['valid']:.1f} % with κ′ on)")
    nrun = nlp["runs"]
    miss = round(nrun * (1 - nlp["valid"]))
    line("nlp 100 % valid with the κ′ bound", nlp["valid"] >= 1.0,
         f"{100 * nlp['valid']:.1f} % ({miss} of {nrun} feasible runs not valid)")
    if rrt is not None:
        ratio_goal("nlp per-query time ≤ 1.0× OMPL RRT's time to first solution", nlp["time_vs_rrt"], 1.0,
                   f"median per-(case, seed) ratio over {nlp['pairs_rrt']} pairs "
                   f"(nlp median {_f(nlp['time'], '{:.3f}')} s, RRT median {_f(rrt['time'], '{:.3f}')} s):")
    ratio_goal("nlp median length ≤ 1.05× Dubins lower bound", nlp["len_ratio"], 1.05, "median")
    if bit is not None:
        ratio_goal("nlp median risk ≤ 0.8× OMPL BIT*'s", nlp["risk_vs_bit"], 0.8,
                   f"median per-(case, seed) ratio over {nlp['pairs_bit']} pairs:")
    for name in ("nlp", "nlp-corridors"):
        row = by.get(name)
        if row is None or by.get("ompl-bitstar-risk") is None:
            continue
        ratio_goal(f"{name} median risk ≤ 0.90× OMPL BIT*-risk's ({BIT_RISK_BUDGET:g} s)", row["risk_vs_bitrisk"],
                   0.90, f"median per-(case, seed) ratio over {row['pairs_bitrisk']} pairs:")
        ratio_goal(f"{name} risk ≤ 1.05× OMPL BIT*-risk's on every case", row["risk_vs_bitrisk_max"], 1.05,
                   "max ratio")
        line(f"{name} solves every run that some OMPL planner solves",
             row["solved_where_ompl"] == row["ompl_solved_runs"],
             f"{row['solved_where_ompl']} of {row['ompl_solved_runs']} runs valid (κ′ on, no fallback)")
    return out


# ---------------------------------------------------------------------------- figures
def figures(out_dir, env, plot_cases, paths_by_case, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(SN_ORDER) + [n for n, _ in OMPL_PLANNERS]
    names += sorted({m for d in paths_by_case.values() for m in d} - set(names))
    colours = {m: f"C{i % 10}" for i, m in enumerate(names)}   # one colour per planner in every panel
    n = len(plot_cases)
    if n:
        fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.8), squeeze=False)
        for ax, case in zip(axes[0], plot_cases):
            cs = env.cspace(case["map"], case["probe_diameter"])
            xmin, xmax, ymin, ymax = cs.extent
            ax.imshow(cs.levels, cmap="gray_r", vmin=0, vmax=5, extent=(xmin, xmax, ymax, ymin),
                      interpolation="nearest")
            for name, path in paths_by_case.get(case["id"], {}).items():
                ax.plot(path.x, path.y, lw=1.4, label=name, color=colours.get(name))
            sx, sy, st = case["start"]
            ax.plot(sx, sy, "go", ms=5)
            ax.arrow(sx, sy, 6 * math.cos(st), 6 * math.sin(st), color="g", head_width=2)
            ax.plot(*case["target"], "r*", ms=9)
            ax.set_title(f"{case['id']}  (rmin {case['rmin']:.0f} mm)", fontsize=9)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
        handles = {}
        for ax in axes[0]:
            for hd, lb in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(lb, hd)
        fig.legend(handles.values(), handles.keys(), fontsize=8, loc="lower center", ncol=len(handles))
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        fig.savefig(out_dir / "paths.png", dpi=110)
        plt.close(fig)

    labels = [r["planner"] for r in rows if r["planner"] != "ompl-rrt"]
    if labels:
        keys = (("time_vs_rrt", "time / RRT"), ("len_vs_rrt", "length / RRT"), ("risk_vs_rrt", "risk / RRT"))
        fig, ax = plt.subplots(figsize=(1.4 * len(labels) + 3, 4))
        w = 0.8 / len(keys)
        xs = np.arange(len(labels))
        by = {r["planner"]: r for r in rows}
        for k, (key, lab) in enumerate(keys):
            vals = [by[p][key] for p in labels]
            ax.bar(xs + (k - 1) * w, [0 if math.isnan(v) else v for v in vals], w, label=lab)
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_yscale("log")
        ax.set_xticks(xs, labels, rotation=20)
        ax.set_ylabel("median per-case ratio to OMPL RRT")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out_dir / "ratios.png", dpi=110)
        plt.close(fig)


# ---------------------------------------------------------------------------- profile
def profile_text(profiler, top=18, header="") -> str:
    s = io.StringIO()
    s.write(header)
    total, items = hot_spots(profiler, top=12)
    s.write(f"Hot spots by own time (tottime), share of the {total:.3f} s profiled:\n")
    for tt, ct, nc, name in items:
        s.write(f"  {100 * tt / total:5.1f} %  {tt:7.3f} s  cum {ct:7.3f} s  {nc:>7} calls  {name}\n")
    st0 = pstats.Stats(profiler)
    cum = sorted(((ct, f"{FsPath(f).name}:{ln}({fn})") for (f, ln, fn), (cc, nc, tt, ct, cl) in st0.stats.items()
                  if "stingnlp" in f or "casadi" in f), reverse=True)[:15]
    s.write("\nstingnlp / casadi functions by cumulative time (share of the profiled total):\n")
    for ct, name in cum:
        s.write(f"  {100 * ct / total:5.1f} %  {ct:7.3f} s  {name}\n")
    s.write("\n")
    st = pstats.Stats(profiler, stream=s)
    st.sort_stats("tottime").print_stats(top)
    s.write("\n--- by cumulative time ---\n")
    st.sort_stats("cumulative").print_stats(top)
    return s.getvalue()


def nlp_stages(records) -> dict:
    """Median seconds of each stage of nlp's valid per-query runs (``PlanResult.timings``)."""
    R = [r for r in records if r["planner"] == "nlp" and r["valid"] and r.get("timings")]
    if not R:
        return {}
    keys = sorted({k for r in R for k in r["timings"] if k != "build"})
    out = {k: _med([r["timings"].get(k, 0.0) for r in R]) for k in keys}
    out["query (wall, build excluded)"] = _med([r["time"] for r in R])
    return out


def hot_spots(profiler, top=10):
    st = pstats.Stats(profiler)
    items = []
    for (file, line, fn), (cc, nc, tt, ct, callers) in st.stats.items():
        items.append((tt, ct, nc, f"{FsPath(file).name}:{line}({fn})"))
    items.sort(reverse=True)
    total = sum(i[0] for i in items)
    return total, items[:top]


# ---------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 cases, 1 seed, no scaling, no profile (CI)")
    ap.add_argument("--out", default=str(HERE / "results"), help="output directory")
    ap.add_argument("--cases", default=str(bench_cases.CASES_FILE), help="frozen cases file")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per case for every planner")
    ap.add_argument("--planners", default=None, help="comma-separated subset (e.g. nlp,ompl-rrt)")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--scaling-factors", default="1,2,4,7")
    ap.add_argument("--bit-budget", type=float, default=None,
                    help="BIT* time budget in s (default: nlp's median per-query time of this run)")
    ap.add_argument("--codegen", default="compile", choices=CODEGEN_MODES,
                    help="the NLP planners' NLPOptions.codegen (default: compile what the cache lacks)")
    args = ap.parse_args(argv)

    out_dir = FsPath(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    mach = machine()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in mach.items()), flush=True)

    all_cases = bench_cases.load(args.cases)
    if args.quick:
        cases = [c for c in all_cases if c["id"] in QUICK_CASES] or all_cases[:3]
        seeds = [0]
    else:
        cases = all_cases
        seeds = list(range(args.seeds))
    print(f"{len(cases)} cases x {len(seeds)} seed(s)", flush=True)

    notes = []
    methods = sn_methods(notes)
    om, why = (None, "--no-ompl") if args.no_ompl else ompl_module()
    if om is None:
        notes.append(f"OMPL skipped: {why}")
    wanted = set(args.planners.split(",")) if args.planners else None
    if wanted:
        methods = [m for m in methods if m in wanted]
    ompl_list = [(n, p) for n, p in OMPL_PLANNERS if om is not None and (not wanted or n in wanted)]
    for n in notes:
        print("note: " + n, flush=True)
    if om is not None:
        om.seed(12345)

    env = Env(args.codegen)
    records = []
    profiler = None if (args.quick or args.no_profile) else cProfile.Profile()
    profiled = 0
    profiled_ids = []
    plot_ids = [c["id"] for c in cases if c["feasible"]][:1] + \
        [c["id"] for c in cases if c["feasible"] and c["straight_blocked"] and c["origin"] == "generated"][:2] + \
        [c["id"] for c in cases if c["map"] == "axial" and c["feasible"]][:1]
    plot_ids = list(dict.fromkeys(plot_ids))
    paths_by_case = {}
    gap_paths = {}          # (case, seed, planner) -> path, for risk_gap

    loads = []              # 1-minute load average, sampled after each case

    def sample_load():
        la = load_average()
        if la:
            loads.append(la[0])

    t_all = time.perf_counter()
    for case in cases:
        for seed in seeds:
            for m in methods:
                out = run_sn(env, case, m, seed)
                rec, res = out if isinstance(out, tuple) else (out, None)
                records.append(rec)
                if m in risk_gap.GAP_PLANNERS and res is not None and res.path is not None:
                    gap_paths[(case["id"], seed, m)] = res.path
                if seed == seeds[0] and case["id"] in plot_ids and res is not None and res.path is not None:
                    paths_by_case.setdefault(case["id"], {})[m] = res.path
        print(f"  {case['id']:<38} " + "  ".join(
            f"{r['planner']}:{'V' if r['valid'] else ('v' if r['valid_no_rate'] else '-')}"
            for r in records if r["case"] == case["id"] and r["seed"] == seeds[0]), flush=True)
        sample_load()

    # profile a few nlp queries in a separate pass (cProfile's overhead stays out of the timings)
    if profiler is not None and "nlp" in methods:
        curved = [c for c in cases if c["feasible"] and c["straight_blocked"]]
        half = PROFILE_QUERIES // 2     # spread over the maps: the first curved cases of each
        pick = [c for c in curved if c["map"] == "coronal"][:half]
        pick += [c for c in curved if c not in pick][:PROFILE_QUERIES - len(pick)] if len(pick) < half else \
            [c for c in curved if c["map"] != "coronal"][:PROFILE_QUERIES - half]
        for case in pick:
            rec = run_sn(env, case, "nlp", 1000 + profiled, profiler)
            rec = rec[0] if isinstance(rec, tuple) else rec
            profiled_ids.append(f"{case['id']} ({rec['status']}, {rec['time']:.3f} s)")
            profiled += 1

    nlp_times = [r["time"] for r in records if r["planner"] == "nlp" and r["valid"]]
    budget = _med(nlp_times) if nlp_times else DEFAULT_BIT_BUDGET
    if math.isnan(budget):
        budget = DEFAULT_BIT_BUDGET
    if args.bit_budget is not None:
        budget = args.bit_budget
    ompl_setup = {}
    if ompl_list:
        print(f"OMPL: RRT (first solution, ≤ {RRT_TIME_LIMIT:g} s), BIT* budget {budget:.3f} s "
              + ("(--bit-budget)" if args.bit_budget is not None else "(= nlp median per-query time)"), flush=True)
        setups = {}
        for case in cases:
            for seed in seeds:
                for name, planner in ompl_list:
                    rec, path = run_ompl(om, setups, env, case, name, planner, seed, budget)
                    records.append(rec)
                    if name in risk_gap.GAP_PLANNERS and path is not None:
                        gap_paths[(case["id"], seed, name)] = path
                    if seed == seeds[0] and case["id"] in plot_ids and path is not None:
                        paths_by_case.setdefault(case["id"], {})[name] = path
            print(f"  {case['id']:<38} " + "  ".join(
                f"{r['planner']}:{'V' if r['valid'] else ('v' if r['valid_no_rate'] else '-')}"
                for r in records if r["case"] == case["id"] and r["seed"] == seeds[0]
                and r["planner"].startswith("ompl")), flush=True)
            sample_load()
        for (mp, probe), st in setups.items():
            ompl_setup[f"{mp} rmin {probe.rmin:g}"] = st.setup_time
    t_run = time.perf_counter() - t_all
    mach["loadavg_end"] = load_average()
    mach["load_1min_during"] = ({"min": min(loads), "median": statistics.median(loads), "max": max(loads)}
                                if loads else None)

    planners = methods + [n for n, _ in ompl_list]
    rows = summarise(records, planners)
    by_id = {c["id"]: c for c in cases}
    gap = risk_gap.attribute(records, gap_paths,
                             lambda cid: env.cspace(by_id[cid]["map"], by_id[cid]["probe_diameter"]),
                             resolve=lambda cid, seed, q: resolve_from(env, by_id[cid], seed, q))
    scaling = []
    if not (args.quick or args.no_scaling):
        import scaling as bench_scaling

        print("scaling (one subprocess per size):", flush=True)
        scaling = bench_scaling.run(tuple(int(f) for f in args.scaling_factors.split(",")))

    prof_txt, hs = "", None
    if profiler is not None and profiled:
        prof_txt = profile_text(profiler, header=(
            f"cProfile of {profiled} nlp queries (solver already built; seeds 1000+), run after the timed "
            f"runs, so cProfile's overhead is not in the benchmark's timings.\n"
            f"Machine: {mach['cpu']}, load average at the end {load_average()}.\nQueries: "
            + "; ".join(profiled_ids) + "\n\n"))
        hs = hot_spots(profiler)

    md = render_md(mach, notes, cases, seeds, rows, records, env, ompl_setup, scaling, hs, profiled, budget, t_run)
    md = md.replace("\n## Set-up (one-time", "\n".join(risk_gap.render(gap)) + "\n\n## Set-up (one-time", 1)
    print()
    print(md)
    (out_dir / "results.md").write_text(md)
    if prof_txt:
        (out_dir / "profile.txt").write_text(prof_txt)
    doc = {"format": "stingnlp.bench-results/1", "machine": mach, "notes": notes, "quick": args.quick,
           "seeds": seeds, "bitstar_budget": budget, "summary": rows, "setup": env.setup,
           "nlp_setup": {f"{k[0]} rmin {k[1]:g}": v for k, v in env.nlp_setup.items()},
           "ompl_setup": ompl_setup, "scaling": scaling, "risk_gap": gap,
           "records": [{k: v for k, v in r.items() if k != "traceback"} for r in records]}
    (out_dir / "results.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    figures(out_dir, env, [c for c in cases if c["id"] in plot_ids], paths_by_case, rows)
    print(f"\nwrote {out_dir}/results.md, results.json, paths.png, ratios.png"
          + (", profile.txt" if prof_txt else ""), flush=True)
    return 0


def render_md(mach, notes, cases, seeds, rows, records, env, ompl_setup, scaling, hs, profiled, budget, t_run):
    L = []
    L.append("# stingnlp benchmark: stingnlp vs OMPL vs the thesis' planners\n")
    L.append("Generated by `python benchmarks/compare.py` — do not edit by hand.\n")
    L.append(f"Machine: {mach['cpu']}, {mach['cores']} cores, {mach['platform']}; Python {mach['python']}, "
             f"stingnlp {mach['stingnlp']}, casadi {mach['casadi']}, numpy {mach['numpy']}, "
             f"ompl {mach['ompl'] or 'not installed'}; stingnlp at commit {mach.get('commit') or '?'}.\n")
    ld = mach.get("load_1min_during")
    if ld:
        L.append(f"Load average (1 min) during the timed runs: median {ld['median']:.2f}, max {ld['max']:.2f} "
                 f"(start {mach.get('loadavg_start')}, end {mach.get('loadavg_end')}; {mach['cores']} cores).\n")
    nf = sum(c["feasible"] for c in cases)
    nc = sum(c["straight_blocked"] for c in cases if c["feasible"])
    L.append(f"{len(cases)} cases ({nf} feasible, {nc} of them with the straight line blocked; "
             f"{len(cases) - nf} infeasible) × {len(seeds)} seed(s); run time {t_run:.0f} s. "
             f"Rates are over feasible runs; *infeasible → no path* is over the infeasible ones. "
             f"Medians are over runs that are valid with κ′ off. Ratios are medians of per-(case, seed) "
             f"ratios where both planners produced a valid (κ′ off) path. BIT* budget {budget:.3f} s; "
             f"BIT*-risk budget {BIT_RISK_BUDGET:g} s.\n")
    for n in notes:
        L.append(f"- {n}")
    L.append("")
    L.append(table(rows))
    L.append("\n## Goals (from the issue)\n")
    L += goals(rows)
    L.append("\n## Set-up (one-time, per map / probe)\n")
    L.append("| map | shape | configuration space s | interpolants s |")
    L.append("|---|---|---|---|")
    for m, s in env.setup.items():
        L.append(f"| {m} | {s['shape']} | {s['cspace']:.3f} | {s['interpolants']:.3f} |")
    L.append("\n| nlp planner | solver build (warm-up) s | warm-up query s | solver builds met later s |")
    L.append("|---|---|---|---|")
    for (m, r), s in env.nlp_setup.items():
        L.append(f"| {m} rmin {r:g} | {s.get('solver_build', 0):.2f} | {s.get('warmup_query', 0):.2f} | "
                 f"{s.get('solver_build_later', 0):.2f} |")
    if ompl_setup:
        L.append("\n| OMPL set-up (space + validity checker) | s |")
        L.append("|---|---|")
        for k, v in ompl_setup.items():
            L.append(f"| {k} | {v:.4f} |")
    # violations of κ'-bounded check by planner
    L.append("\n## Why paths fail the validator (feasible runs, κ′ on)\n")
    L.append("| planner | violation kinds (count of runs) |")
    L.append("|---|---|")
    for r in rows:
        cnt = {}
        for rec in records:
            if rec["planner"] == r["planner"] and rec["feasible"]:
                if not rec["has_path"]:
                    cnt["no path"] = cnt.get("no path", 0) + 1
                for v in rec.get("violations", []):
                    cnt[v] = cnt.get(v, 0) + 1
        L.append(f"| {r['planner']} | " + (", ".join(f"{k} ({v})" for k, v in sorted(cnt.items())) or "none") + " |")
    if scaling:
        L.append("\n## Scaling: coronal default case, map upsampled (nlp)\n")
        keys = ("cspace", "interpolants", "build", "warm_start", "solve", "validate", "query")
        L.append("| factor | pixels | " + " | ".join(f"{k} s" for k in keys) + " | peak RSS MiB | status |")
        L.append("|" + "---|" * (len(keys) + 4))
        for s in scaling:
            if "error" in s:
                L.append(f"| ×{s['factor']} | – | " + " | ".join("–" for _ in keys) + f" | – | {s['error']} |")
                continue
            t = s["timings"]
            L.append(f"| ×{s['factor']} | {s['shape'][0]}×{s['shape'][1]} | " +
                     " | ".join(f"{t.get(k, float('nan')):.3f}" for k in keys) +
                     f" | {s['peak_rss_mib']:.0f} | {s['status']} |")
        L.append("\n`query` is a second plan() with everything built (warm start + solve + validate).")
    st = nlp_stages(records)
    if st:
        L.append("\n## nlp per-query time by stage (median over valid runs, s)\n")
        L.append("| " + " | ".join(st) + " |")
        L.append("|" + "---|" * len(st))
        L.append("| " + " | ".join(f"{v:.3f}" for v in st.values()) + " |")
    if hs:
        total, items = hs
        L.append(f"\n## Profile: cProfile over {profiled} nlp queries (tottime, total {total:.2f} s)\n")
        L.append("| tottime s | share | cumtime s | calls | function |")
        L.append("|---|---|---|---|---|")
        for tt, ct, nc, name in items:
            L.append(f"| {tt:.3f} | {100 * tt / total:.0f} % | {ct:.3f} | {nc} | `{name}` |")
        L.append("\nFull listing in `profile.txt`.")
    L.append("")
    return "\n".join(L)


if __name__ == "__main__":
    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # os._exit skips interpreter teardown, which silences nanobind's leak warnings
    # about OMPL objects still referenced from Python at exit.
    os._exit(rc)
