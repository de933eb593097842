# %% [markdown]
# # Thesis chapter 4 on the bundled coronal map
#
# The thesis' results (chapter 4: Figures 4.2–4.8 and Table 4.1) redone with stingnlp's
# planners on `maps/coronal.png` and its default case, plus the NLP planner of this
# project. The thesis' own map (153 × 153 px, start (30, 30, π/4), target (65, 80)) is not
# bundled, so the pictures differ in detail; what is compared is what each method does.
#
# Table 4.1 is **measured** here from five seeded runs per planner (seeds 0–4), not copied:
# whether the result changes with the seed, how much κ and κ' jump between samples, whether
# |κ| ≤ κmax holds, the median time, and the costs of section 3.5.
#
# Generated from `notebooks/thesis_chapter4.py`; edit that and run `python tests/test_notebooks.py`.

# %%
import re
import statistics
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import stingnlp as sn
from stingnlp import plot

MAP = next(p for p in (Path("../maps/coronal.png"), Path("maps/coronal.png")) if p.exists())
case = sn.ConfigurationSpace.from_image(MAP).meta["default_case"]
probe = sn.Probe(rmin=case["rmin"], diameter=case["probe_diameter"], kappa_rate_max=case["kappa_rate_max"])
cspace = sn.ConfigurationSpace.from_image(MAP, probe_diameter=probe.diameter)
start, target = sn.Pose(*case["start"]), sn.Target(*case["target"])
SEEDS = range(5)
DS = 0.5
SELECTIONS = {"shortest": (1.0, 0.0, 0.0), "max clearance": (0.0, 1.0, 0.0), "min risk": (0.0, 0.0, 1.0)}
print(probe, "κmax =", round(probe.kappa_max, 5))
print("start", start, " target", target)

# %% [markdown]
# ## Five seeded runs of every planner
# Each planner is called with the same query and seeds 0–4 and timed by the wall clock.
# The gradient method (`plan_cubic`) takes the seed only for the common call shape; its
# target heading defaults to the circular-arc heading 2φ − θ0. The NLP makes its own
# RG-RRT warm starts from the seed; its IPOPT solver is built once for this map and probe
# (on the first call) and cached.

# %%
PLANNERS = {
    "Gradient method (3.1)": sn.plan_cubic,
    "RG-RRT (3.2)": sn.plan_rgrrt,
    "Locally smooth (3.3)": sn.plan_locally_smooth,
    "Globally smooth (3.4)": sn.plan_globally_smooth,
    "NLP (this project)": sn.plan_nlp,
}
runs, times = {}, {}
for name, fn in PLANNERS.items():
    runs[name], times[name] = [], []
    for seed in SEEDS:
        t0 = time.perf_counter()
        runs[name].append(fn(cspace, probe, start, target, rng=seed, ds=DS))
        times[name].append(time.perf_counter() - t0)
    print(f"{name:24s}", " ".join(f"{r.status.value}" for r in runs[name]),
          " times", " ".join(f"{t:.3f}" for t in times[name]))

# %% [markdown]
# ## Figure 4.2: the gradient method for a sweep of target headings
# The thesis sweeps the target heading over −0.2 … 1.0 rad in steps of 0.2 (absolute, with
# θ0 = π/4). With this case's start heading (0.41 rad) the circular-arc heading is
# 1.31 rad, outside that range, and none of those cubics is valid (printed below), so the
# sweep here is the arc heading ± 0.3 rad in steps of 0.1. The cubic has no curvature bound
# (thesis: "the bounded curvature constraint cannot be applied on this method"); all seven
# spirals are drawn, the validator's verdict is in the legend.

# %%
absolute = sn.heading_sweep(cspace, probe, start, target)          # the thesis' −0.2 … 1.0 rad
print("thesis' absolute headings:",
      ", ".join(f"{r.info['target_heading']:.1f}: {r.status.value}" for r in absolute))
OFFSETS = np.round(np.arange(-0.3, 0.301, 0.1), 2)
sweep = sn.heading_sweep(cspace, probe, start, target, headings=OFFSETS, relative=True)
sweep_paths, sweep_labels = [], []
for r in sweep:
    spiral = r.info["spiral"]
    sweep_paths.append(sn.Path.from_samples(*spiral.samples(0.1), ds=DS, method="cubic"))
    verdict = "valid" if r.ok else "fails " + ", ".join(sorted(r.report.kinds()))
    sweep_labels.append(f"θT = {r.info['target_heading']:.2f}: {verdict}")
fig = plot.comparison(sweep_paths, cspace, probe, labels=sweep_labels, cmap="viridis",
                      title="Fig. 4.2: cubic spirals for 7 target headings")
fig.axes[0].set_xlim(0, 75)
fig.axes[0].set_ylim(115, 30)
fig.axes[2].set_ylim(-8 * probe.kappa_rate_max, 8 * probe.kappa_rate_max)
n_kappa_ok = sum(bool(r.info["satisfies_kappa_bound"]) for r in sweep)
print(f"{n_kappa_ok} of {len(sweep)} spirals have |κ| ≤ κmax; {sum(r.ok for r in sweep)} pass the validator")

# %% [markdown]
# ## Figure 4.3: path selection among gradient-method paths
# Eq. 3.12 needs valid candidates; of the unbounded sweep only one is valid, so the
# candidates are the sweep with the bounds imposed (`bounded=True`: |κ| ≤ κmax and
# |κ'| ≤ κ'max as IPOPT constraints on the cubic, an extension of the thesis' method).

# %%
bounded = sn.heading_sweep(cspace, probe, start, target, headings=OFFSETS, relative=True, bounded=True)
print("bounded sweep:", ", ".join(f"{r.info['target_heading']:.2f}: {r.status.value}" for r in bounded))


def selection_figure(candidates, title):
    fig, axs = plt.subplots(1, 3, figsize=(15, 5), layout="constrained")
    for ax, (what, w) in zip(axs, SELECTIONS.items()):
        sel = sn.select_paths(candidates, w)
        plot.selection(sel, cspace, ax, title=f"{what}: (α, β, γ) = {w}")
        ax.set_xlim(5, 55)
        ax.set_ylim(100, 45)
    fig.suptitle(title)
    return fig


fig = selection_figure(bounded, "Fig. 4.3: selection among the bounded gradient-method paths")
print(sn.select_paths(bounded, SELECTIONS["min risk"]).table())

# %% [markdown]
# ## Figure 4.4: RG-RRT
# The tree of circular arcs (green), the path (blue), κ(s) (a step function) and κ'(s)
# (spikes at the arc junctions: the validator's κ' check is waived for this method).

# %%
fig = plot.figure(runs["RG-RRT (3.2)"][0], cspace, probe)
fig.axes[2].set_ylim(-8 * probe.kappa_rate_max, 8 * probe.kappa_rate_max)
fig.suptitle("Fig. 4.4: RG-RRT, seed 0 (κ' axis clipped)")

# %% [markdown]
# ## Figure 4.5: path selection among five RG-RRT runs

# %%
fig = selection_figure(runs["RG-RRT (3.2)"], "Fig. 4.5: RG-RRT, five seeded runs")
print(sn.select_paths(runs["RG-RRT (3.2)"], SELECTIONS["shortest"]).table())

# %% [markdown]
# ## Figure 4.6: locally smooth planner
# RG-RRT whose edges are cubic spirals. On this case the first connection attempt, one
# spiral from the start straight to the target, is already valid for every seed, so the
# tree has two nodes; the seed only picks the arrival heading from the heading spread
# (three distinct paths in five runs, Table 4.1), and κ' is continuous because there is
# no junction between spirals where it could jump.

# %%
ls = runs["Locally smooth (3.3)"][0]
fig = plot.figure(ls, cspace, probe)
fig.suptitle(f"Fig. 4.6: locally smooth, seed 0 ({ls.message})")

# %% [markdown]
# ## Figure 4.7: globally smooth planner
# RG-RRT of line segments whose branch is the control polygon of one Bézier curve: the
# tree, the control points (orange), the curve (blue), κ(s), κ'(s), and a zoom (thesis
# Fig. 4.7(d)).

# %%
gs = runs["Globally smooth (3.4)"][0]
fig = plt.figure(figsize=(15, 5.5), layout="constrained")
grid = fig.add_gridspec(2, 3, width_ratios=(1.2, 1.0, 1.0))
ax_map, ax_zoom = fig.add_subplot(grid[:, 0]), fig.add_subplot(grid[:, 2])
ax_k, ax_r = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
plot.plot_plan(gs, cspace, ax_map)
plot.curvature(gs.path, probe, ax_k)
plot.curvature_rate(gs.path, probe, ax_r)
plot.plot_plan(gs, cspace, ax_zoom, legend=False)
ax_zoom.set_xlim(5, 55)
ax_zoom.set_ylim(100, 45)
ax_zoom.set_title("zoom")
fig.suptitle(f"Fig. 4.7: globally smooth, seed 0 ({gs.message})")

# %% [markdown]
# ## Figure 4.8: path selection among five globally smooth runs
# The shortest (α, β, γ) = (1, 0, 0), the one furthest from `avoid` (0, 1, 0) and the least
# risky (0, 0, 1) of the five seeded runs, by eq. 3.12 (`select_paths`).

# %%
fig = selection_figure(runs["Globally smooth (3.4)"], "Fig. 4.8: globally smooth, five seeded runs")
for what, w in SELECTIONS.items():
    sel = sn.select_paths(runs["Globally smooth (3.4)"], w)
    print(f"{what:14s} (α, β, γ) = {w}: run {sel.best.index}, ranking {sel.ranking}")
print(sn.select_paths(runs["Globally smooth (3.4)"], SELECTIONS["min risk"]).table())

# %% [markdown]
# ## The NLP planner on the same case (not in the thesis)

# %%
nlp = runs["NLP (this project)"][0]
fig = plot.figure(nlp, cspace, probe)
fig.suptitle(f"NLP, seed 0, warm-started by {nlp.info['initial'].method} ({nlp.message})")

# %% [markdown]
# ## Table 4.1, measured
# From the five runs of each planner above:
#
# * **nature**: *deterministic* if all five paths are identical (every sample within
#   1e-9 mm); *same optimum* if they differ (random warm starts) but by less than
#   0.01 mm; else *random* with the number of distinct paths and their largest spread
#   (the largest distance between two runs' points at the same fraction of the length).
# * **κ jump**: the largest |κ(s_k+1) − κ(s_k)| between neighbouring samples (ds ≤ 0.5 mm)
#   over the runs; *continuous* if below 10 % of κmax (a rate-bounded κ changes by at most
#   κ'max·ds = 3.5 % of κmax per step).
# * **κ' jump**: the largest change of κ' = Δκ/Δs between neighbouring steps; *continuous*
#   if below 10 % of κ'max.
# * **κ bound**: max |κ| ≤ κmax (within the validator's 1e-3 relative tolerance) on all runs.
# * **time**: median wall-clock seconds per call. **length, clearance, risk**: median
#   over the solved runs (costs of section 3.5; clearance to the dilated `avoid`).
#
# The inputs are what each call above needed (not measured).

# %%
INPUTS = {
    "Gradient method (3.1)": "start pose, target posture (heading: arc heading by default; κ0 = κT = 0)",
    "RG-RRT (3.2)": "start pose, target position",
    "Locally smooth (3.3)": "start pose, target position (node κ set, heading spread)",
    "Globally smooth (3.4)": "start pose, target position",
    "NLP (this project)": "start pose, target position (+ weights; RG-RRT warm start)",
}
KAPPA_TOL = 1e-3           # the validator's relative tolerance on κmax
JUMP_FRACTION = 0.1        # "continuous": no jump above 10 % of the bound between samples
SAME_PATH = 0.01           # mm: paths closer than this everywhere count as the same path


def spread(paths):
    """Largest distance (mm) between two paths' points at the same fraction of the length."""
    f = np.linspace(0.0, 1.0, 201)
    xy = [np.column_stack([np.interp(f * p.length, p.s, p.x), np.interp(f * p.length, p.s, p.y)]) for p in paths]
    return max((float(np.max(np.hypot(*(a - b).T))) for a in xy for b in xy), default=0.0)


def identical(a, b):
    return a.points.shape == b.points.shape and float(np.max(np.abs(a.points - b.points))) <= 1e-9


def measure(results, secs):
    paths = [r.path for r in results if r.ok]
    row = {"solved": f"{len(paths)}/{len(results)}", "time": statistics.median(secs)}
    if not paths:
        return row
    distinct = []
    for p in paths:
        if not any(identical(p, q) for q in distinct):
            distinct.append(p)
    gap = spread(paths)
    if len(distinct) == 1 and len(paths) == len(results):
        row["nature"] = "deterministic"
    elif gap < SAME_PATH:
        row["nature"] = f"same optimum from random warm starts (spread {gap:.0e} mm)"
    else:
        row["nature"] = f"random: {len(distinct)} distinct, spread {gap:.1f} mm"
    dk = max(float(np.max(np.abs(np.diff(p.kappa)))) for p in paths)
    dr = max(float(np.max(np.abs(np.diff(p.kappa_rate)))) if len(p.s) > 2 else 0.0 for p in paths)
    row["kappa"] = ("continuous" if dk < JUMP_FRACTION * probe.kappa_max else "jumps") + f" (max Δκ {dk:.1e})"
    row["kappa_rate"] = ("continuous" if dr < JUMP_FRACTION * probe.kappa_rate_max else "jumps") + f" (max Δκ' {dr:.1e})"
    kmax = max(float(np.max(np.abs(p.kappa))) for p in paths)
    row["bound"] = ("yes" if kmax <= probe.kappa_max * (1 + KAPPA_TOL) else "no") + f" (max abs κ {kmax:.4f})"
    for key in ("length", "min_clearance", "risk"):
        row[key] = statistics.median(p.costs[key] for p in paths)
    return row


table = {name: measure(runs[name], times[name]) for name in PLANNERS}
# the cubic does not enforce the bound; at the arc heading it happens to hold
table["Gradient method (3.1)"]["bound"] += f"; not enforced: {n_kappa_ok} of {len(sweep)} sweep cubics within"
COLUMNS = [("nature", "nature (5 seeds)"), ("kappa", "κ"), ("kappa_rate", "κ'"), ("inputs", "inputs"),
           ("bound", f"κ ≤ κmax = {probe.kappa_max:.4f}"), ("solved", "solved"), ("time", "median time (s)"),
           ("length", "length (mm)"), ("min_clearance", "min clearance (mm)"), ("risk", "risk ∫risk ds (mm)")]


def cell(v):
    if isinstance(v, float):
        return f"{v:.3f}" if v < 10 else f"{v:.2f}"
    return "–" if v is None else str(v)


lines = ["| method | " + " | ".join(h for _, h in COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
for name, row in table.items():
    row = dict(row, inputs=INPUTS[name])
    lines.append(f"| {name} | " + " | ".join(cell(row.get(k)) for k, _ in COLUMNS) + " |")
print("\n".join(lines))
print(f"\nGradient-method sweep (Fig. 4.2): {n_kappa_ok} of {len(sweep)} unbounded cubics within κmax; "
      f"NLP: first call {times['NLP (this project)'][0]:.2f} s includes building the IPOPT solver.")

# %% [markdown]
# ## What the thesis' Table 4.1 says, and what was measured

# %%
THESIS = {  # (nature, κ, κ', curvature constraint, comparative efficiency) from Table 4.1
    "Gradient method (3.1)": ("deterministic", "continuous", "continuous", "no", "low"),
    "RG-RRT (3.2)": ("probabilistic", "step function", "discontinuous", "yes", "high"),
    "Locally smooth (3.3)": ("probabilistic", "continuous", "continuous", "yes", "low"),
    "Globally smooth (3.4)": ("probabilistic", "continuous", "continuous", "yes", "high"),
}
print("| method | thesis: nature / κ / κ' / κ bound / efficiency | measured: nature / κ / κ' / κ bound / median time |")
print("|---|---|---|")
for name, claim in THESIS.items():
    row = table[name]
    got = [re.sub(r" \(.*?\)", "", row.get(k, "–")) for k in ("nature", "kappa", "kappa_rate", "bound")]
    got.append(f"{row['time']:.3f} s")
    print(f"| {name} | {' / '.join(claim)} | {' / '.join(got)} |")
