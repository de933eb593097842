# %% [markdown]
# # The NLP planner
#
# `stingnlp.plan_nlp` optimises a whole path at once with CasADi/IPOPT: the curvature
# rate κ' is piecewise constant on a mesh of the free length L, so κ is continuous and
# |κ| ≤ 1/rmin, |κ'| ≤ kappa_rate_max hold everywhere, and the cost
# J = α·L/D − β·c_min/C + γ·∫risk ds/D (+ a small ∫κ'² regulariser) trades length,
# clearance and risk. The problem is declared once, as data, in `stingnlp/nlp/` (problem,
# kinematic model, transcription); `stingnlp/planners/nlp.py` plans with it. It is warm-started by
# a sampling planner (RG-RRT by default) and every path it returns has passed the
# independent validator.
#
# This notebook, on the bundled coronal map's default case: the warm start and the
# optimised path, κ(s), κ'(s) and the risk along s; the effect of the weights (α, β, γ);
# a cost term and a constraint of one's own; and replanning from a perturbed tip pose
# during insertion.
#
# Generated from `notebooks/nlp_planner.py`; edit that and run `python tests/test_notebooks.py`.

# %%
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
print(probe)
print("start", start, " target", target)

# %% [markdown]
# ## Warm start → NLP
# Without `initial=`, the planner makes its own warm starts (seeded by `rng`) and keeps
# the best valid optimum; `result.info["initial"]` is the guess that led to it.
# The first call builds (and caches) the IPOPT solver for this map and probe.

# %%
t0 = time.perf_counter()
result = sn.plan_nlp(cspace, probe, start, target, rng=0)
print(f"{result}  ({time.perf_counter() - t0:.2f} s wall, solver build included)")
print(result.message, "| attempts:", result.info["attempts"])
initial = result.info["initial"]
print("warm start:", initial)
assert result.ok and sn.validate(result.path, cspace, probe, start, target).ok

# %% [markdown]
# Map with the warm start (dashed, with its RG-RRT tree) and the optimised path; κ(s) and
# κ'(s) of the optimised path with the probe's bounds (red dashed).

# %%
fig = plot.figure(result, cspace, probe)

# %% [markdown]
# Both curves' κ(s), κ'(s) and the risk level under them. The RG-RRT warm start is made of
# circular arcs, so its κ jumps and its κ' has spikes (its κ' check is waived); the NLP's κ
# is continuous and piecewise linear, its κ' piecewise constant within ±κ'max.

# %%
fig, axs = plt.subplots(1, 3, figsize=(14, 3.6), layout="constrained")
pair, labels = [initial, result], [f"warm start ({initial.method})", "nlp"]
plot.profiles(pair, probe, axs[0], quantity="kappa", labels=labels, cmap="coolwarm")
plot.profiles(pair, probe, axs[1], quantity="kappa_rate", labels=labels, cmap="coolwarm")
axs[1].set_ylim(-6 * probe.kappa_rate_max, 6 * probe.kappa_rate_max)   # clip the warm start's κ' spikes
plot.profiles(pair, None, axs[2], quantity="risk", cs=cspace, labels=labels, cmap="coolwarm")
for ax, t in zip(axs, ("κ(s)", "κ'(s) (clipped)", "risk along s")):
    ax.set_title(t)
    ax.legend(fontsize="small")

# %%
for r in (initial, result):
    c = r.costs
    print(f"{r.method:16s} length {c['length']:6.2f} mm   min clearance {c['min_clearance']:5.2f} mm   "
          f"risk {c['risk']:6.2f} mm   max|κ| {c['max_kappa']:.4f} (≤ {probe.kappa_max:.4f})   "
          f"max|κ'| {c['max_kappa_rate']:.2e} (≤ {probe.kappa_rate_max:.0e})")

# %% [markdown]
# ## The weights (α, β, γ)
# α weights the length, β the clearance, γ the risk; they sum to 1, and
# `stingnlp.planners.nlp.NLP_WEIGHTS` = (0.25, 0.02, 0.73) is the default. Every run below starts from the same warm start, so only the weights
# differ.

# %%
WEIGHTS = [(0.9, 0.05, 0.05), (0.3, 0.1, 0.6), (0.05, 0.05, 0.9), (0.1, 0.8, 0.1)]
by_weights = []
for w in WEIGHTS:
    t0 = time.perf_counter()
    r = sn.plan_nlp(cspace, probe, start, target, initial=initial, weights=w)
    by_weights.append((w, r, time.perf_counter() - t0))
labels = [f"(α, β, γ) = {w}" for w in WEIGHTS]
fig = plot.comparison([r for _, r, _ in by_weights], cspace, probe, labels=labels, cmap="plasma",
                      title="NLP paths for four weightings")

# %%
print("| α, β, γ | status | length (mm) | min clearance (mm) | risk ∫risk ds (mm) | max abs κ (1/mm) | time (s) |")
print("|---|---|---|---|---|---|---|")
for w, r, dt in by_weights:
    c = r.costs
    print(f"| {w} | {r.status.value} | {c.get('length', np.nan):.2f} | {c.get('min_clearance', np.nan):.2f} | "
          f"{c.get('risk', np.nan):.2f} | {c.get('max_kappa', np.nan):.4f} | {dt:.2f} |")

# %% [markdown]
# Only the length-heavy weighting changes the path on this case, and that is measured, not
# a plotting slip: the risk-minimising path already turns at |κ| = κmax over most of its
# length (the curvature bound, not the cost, shapes it), and the smallest clearance is at
# s ≈ 2.5 mm, just past the burr-hole waiver, where the fixed entry pose leaves no freedom,
# so the β term (which rewards the *smallest* clearance) cannot buy anything further on.

# %%
for w, r, _ in by_weights:
    p = r.path
    held = p.s >= probe.diameter
    j = int(np.argmin(np.where(held, cspace.clearance_at(p.x, p.y), np.inf)))
    at_bound = np.mean(np.abs(p.kappa) > 0.99 * probe.kappa_max)
    print(f"{w}: min clearance at s = {p.s[j]:5.2f} mm; |κ| within 1 % of κmax on {100 * at_bound:3.0f} % of the path")

# %% [markdown]
# ## A cost term and a constraint of one's own
# `NLPOptions(extra_costs=[...], extra_constraints=[...])` adds terms to the NLP without
# touching the package. A cost term is `weight · ∫ f ds / D` (`stingnlp.nlp.integral`) or
# any `CostTerm(name, weight, fn(stage))`; a path constraint `lower ≤ fn(points) ≤ upper`
# holds at every node and interval midpoint *and* is checked on the dense returned path
# (where it dips between the points, the NLP is solved again with the bound tightened by
# twice the dip). `fn` gets the states `pt.x, pt.y, pt.theta, pt.kappa`, the arc length
# `pt.s`, the map's `pt.clearance` (mm) and smoothed `pt.risk`; write it with operators and
# `casadi` functions so that it applies to symbols and numbers alike.
#
# Say an eloquent area that the risk map does not show sits 1 mm to the right of the
# optimised path, 30 mm in. First as an extra risk bump (a Gaussian of σ = 3 mm), then as a
# hard rule: stay at least 3 mm from it. (`stingnlp.nlp.near_point_cost` and
# `stingnlp.nlp.keep_away` are these two, ready-made.)

# %%
import casadi as ca

from stingnlp.nlp import PathConstraint, integral

j = int(np.searchsorted(result.path.s, 30.0))
th = result.path.theta[j]
area = (result.path.x[j] + np.sin(th), result.path.y[j] - np.cos(th))     # 1 mm to the right
bump = integral("eloquent_area", 0.5,
                lambda pt: ca.exp(-((pt.x - area[0]) ** 2 + (pt.y - area[1]) ** 2) / (2 * 3.0 ** 2)))
keep_out = PathConstraint("keep_out", lambda pt: (pt.x - area[0]) ** 2 + (pt.y - area[1]) ** 2, lower=3.0 ** 2)
extended = {}
for label, opts in (("extra cost term", sn.NLPOptions(extra_costs=[bump])),
                    ("extra constraint ≥ 3 mm", sn.NLPOptions(extra_constraints=[keep_out]))):
    r = sn.plan_nlp(cspace, probe, start, target, initial=initial, options=opts)
    assert r.ok and sn.validate(r.path, cspace, probe, start, target).ok
    extended[label] = r
for label, r in {"as planned": result, **extended}.items():
    d = np.min(np.hypot(r.path.x - area[0], r.path.y - area[1]))
    print(f"{label:24s} closest approach {d:5.3f} mm   length {r.costs['length']:6.2f} mm   "
          f"risk {r.costs['risk']:6.2f} mm   J terms {', '.join(f'{k} {v:.4f}' for k, v in r.info['terms'].items())}")
assert np.min(np.hypot(extended["extra constraint ≥ 3 mm"].path.x - area[0],
                       extended["extra constraint ≥ 3 mm"].path.y - area[1])) >= 3.0 - 1e-6

# %%
fig, ax = plt.subplots(figsize=(6, 6), layout="constrained")
plot.plot_cspace(cspace, ax)
plot.plot_path(result.path, ax, color="0.3", ls="--", lw=1.2, label="as planned")
for (label, r), c in zip(extended.items(), ("tab:orange", "tab:blue")):
    plot.plot_path(r.path, ax, color=c, label=label)
ax.add_patch(plt.Circle(area, 3.0, fill=False, color="tab:red", lw=1.2, label="3 mm around the area"))
ax.plot(*area, "x", color="tab:red")
ax.set_xlim(area[0] - 15, area[0] + 15)
ax.set_ylim(area[1] + 15, area[1] - 15)
ax.legend(fontsize="small")
ax.set_title("an extra cost term and an extra constraint (zoomed)")

# %% [markdown]
# ## Replanning during insertion
# `planner_for(cspace, probe)` is the cached planner behind `plan_nlp`; its `replan`
# starts from a new tip pose. First it projects the previous optimum onto the tip (κ and
# the length moved the least to start there and reach the target, every bound held: a few
# milliseconds, not re-optimised, `info["projected"]`); where that path is not valid it
# re-solves with IPOPT from the previous solution (primal and dual) on the same solver.
# Here the tip is 5 mm along the path but displaced 0.6 mm sideways and turned by
# 0.05 rad, as a tracked needle tip might be. The tip's curvature is the one the probe had
# there (`entry_curvature`), so κ stays continuous across the replan.

# %%
planner = sn.planner_for(cspace, probe)
p = result.path
i = int(np.searchsorted(p.s, 5.0))
normal = np.array([-np.sin(p.theta[i]), np.cos(p.theta[i])])
tip = sn.Pose(p.x[i] + 0.6 * normal[0], p.y[i] + 0.6 * normal[1], p.theta[i] + 0.05)
t0 = time.perf_counter()
again = planner.replan(result, tip, entry_curvature=float(p.kappa[i]))
print(f"tip {tip}\n{again}  ({time.perf_counter() - t0:.2f} s wall) - {again.message}")
assert again.ok and sn.validate(again.path, cspace, probe, tip, target).ok

# %%
fig, axs = plt.subplots(1, 2, figsize=(12, 5), layout="constrained")
ax = plot.plot_cspace(cspace, axs[0])
plot.plot_path(result.path, ax, color="0.4", ls="--", lw=1.2, label="original plan")
plot.plot_path(again.path, ax, color="tab:blue", label="replanned from the tip")
plot.query(tip, target, ax)
ax.set_xlim(0, 70)
ax.set_ylim(110, 35)
ax.legend(fontsize="small")
ax.set_title("replan from a perturbed tip (zoomed)")
plot.curvature(result.path, probe, axs[1], color="0.4", ls="--", label="original")
axs[1].plot(again.path.s + p.s[i], again.path.kappa, color="tab:blue", label="replanned (s + 5 mm)")
axs[1].legend(fontsize="small")
axs[1].set_title("κ(s)")
