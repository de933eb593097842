# %% [markdown]
# # stingnlp quickstart
#
# Plan a path for a steerable needle on the bundled coronal risk map: load the map and its
# default case, plan a globally smooth path (RG-RRT + continuous-curvature Bézier curves),
# refine it with the NLP, check both with the independent validator, and plot them.
#
# Units are mm and rad; x to the right, y downwards (as the image is shown).
#
# This notebook is generated from `notebooks/quickstart.py` (the `# %%` source); edit that
# file and run `python tests/test_notebooks.py` to rewrite the `.ipynb`.

# %%
from pathlib import Path

import stingnlp as sn
from stingnlp import plot
from stingnlp.planners.registry import available_methods, plan

MAP = next(p for p in (Path("../maps/coronal.png"), Path("maps/coronal.png")) if p.exists())
available_methods()

# %% [markdown]
# ## The map and its default case
# The JSON sidecar next to the PNG (`coronal.json`) gives the resolution and planning cases.

# %%
meta = sn.ConfigurationSpace.from_image(MAP).meta
case = meta["default_case"]
probe = sn.Probe(rmin=case["rmin"], diameter=case.get("probe_diameter", 2.0),
                 kappa_rate_max=case.get("kappa_rate_max", sn.DEFAULT_KAPPA_RATE_MAX))
cspace = sn.ConfigurationSpace.from_image(MAP, probe_diameter=probe.diameter)
start, target = sn.Pose(*case["start"]), sn.Target(*case["target"])
print(cspace)
print(probe)
print("start", start, "target", target)

# %%
ax = plot.plot_cspace(cspace, colorbar=True)
plot.query(start, target, ax)

# %% [markdown]
# ## Globally smooth path, then the NLP
# `plan` takes a method name; every planner has the same call shape and returns a
# `PlanResult` whose `status` is `SOLVED` only with a path that passed the validator.

# %%
smooth = plan(cspace, probe, start, target, method="globally-smooth", rng=0)
print(smooth, "-", smooth.message)

# %%
result = plan(cspace, probe, start, target, method="nlp", initial=smooth, rng=0)
print(result, "-", result.message)

# %%
fig = plot.figure(result, cspace, probe, initial=smooth)

# %% [markdown]
# ## Costs and the validator's verdict

# %%
for r in (smooth, result):
    c = r.costs
    print(f"{r.method:16s} {r.status.value:8s} length {c.get('length', float('nan')):7.2f} mm  "
          f"min clearance {c.get('min_clearance', float('nan')):6.3f} mm  risk {c.get('risk', float('nan')):7.3f} mm  "
          f"Ca {c.get('Ca', float('nan')):.3e}  Ca' {c.get('Ca_prime', float('nan')):.3e}")
    if r.path is not None:
        print("   validator:", sn.validate(r.path, cspace, probe, start, target))

# %%
assert result.ok or smooth.ok, "no valid path on the default case"
