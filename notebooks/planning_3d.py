# %% [markdown]
# # Planning in 3-D
#
# Plan a path for the steerable probe in the bundled risk **volume** `maps/mni_brain.nii.gz`
# (six risk levels from the MNI ICBM152 2009a templates, 1 mm voxels, RAS+ millimetres):
# load it with its default case, plan with the 3-D warm-start planners and the 3-D NLP,
# check the paths with the independent 3-D validator, replan from a perturbed tip, draw
# them, and export one for 3D Slicer.
#
# World coordinates are the volume's RAS+ mm (x to the patient's right, y anterior,
# z superior), so the paths overlay on the MNI template in any viewer.
#
# This notebook is generated from `notebooks/planning_3d.py` (the `# %%` source); edit that
# file and run `python tests/test_notebooks.py` to rewrite the `.ipynb`.

# %%
import json
import tempfile
from pathlib import Path

import numpy as np

from stingnlp import plot3d
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.planners.nlp3d import plan_nlp3d, replan3d
from stingnlp.planners.rrt3d import plan_rgrrt3d
from stingnlp.planners.smooth3d import plan_smooth3d
from stingnlp.probe import Probe
from stingnlp.validate3d import validate3d
from stingnlp.volume import Volume

VOLUME = next(p for p in (Path("../maps/mni_brain.nii.gz"), Path("maps/mni_brain.nii.gz")) if p.exists())

# %% [markdown]
# ## The volume and its default case
# The JSON sidecar next to the volume (`mni_brain.json`) holds the planning cases: a
# superior entry on the brain surface, its direction along the inward surface normal, and
# a deep target behind the left lateral ventricle (the straight line crosses it).

# %%
volume = Volume.from_nifti(VOLUME)
case = volume.meta["default_case"]
probe = Probe(rmin=case["rmin"], diameter=case["probe_diameter"], kappa_rate_max=case["kappa_rate_max"])
start, target = Pose3D(*case["start"]), Target3D(*case["target"])
print(volume)
print("set-up", {k: round(v, 2) for k, v in volume.timings.items()}, "s")
print(probe)
print("start", start.to_list(), "\ntarget", target.to_list())
print(case["note"])
print({k: v for k, v in case["check"].items() if k != "path"})

# %% [markdown]
# Three orthogonal slices through the target, with the straight line from the entry (it
# crosses the lateral ventricle, in black; the red band is the probe-radius margin).

# %%
line = Path3D.from_positions(np.linspace(start.position, target.position, 200), ds=0.5)
axes = plot3d.slices(line, volume, point=target.position)

# %% [markdown]
# ## Plan
# `rgrrt3d` grows a reachability-guided RRT of constant-curvature arcs in any plane (its
# curvature jumps at the joints, so the validator waives the curvature-rate check for it);
# `smooth3d` turns such a path into one with continuous curvature that respects the
# curvature-rate bound.  Both return a `PlanResult` whose path passed the validator.

# %%
results = {}
for name, planner in (("rgrrt3d", plan_rgrrt3d), ("smooth3d", plan_smooth3d)):
    res = planner(volume, probe, start, target, rng=0, ds=0.5)
    results[name] = res
    c = res.path.costs(volume, probe) if res.path is not None else {}
    print(f"{name:9s} {res.status.value:8s} length {c.get('length', float('nan')):6.1f} mm, "
          f"min clearance {c.get('min_clearance', float('nan')):5.2f} mm, "
          f"max κ {c.get('max_kappa', float('nan')):.4f} 1/mm, max κ' {c.get('max_kappa_rate', float('nan')):.2g} 1/mm², "
          f"{res.time:.2f} s")

# %% [markdown]
# ## Validate independently
# The validator (which imports no planner) measures κ from the turning angle between
# chords, the curvature rate as the normal-plane part of dk/ds, and the clearance on the
# trilinear distance field at ≤ 0.1 mm steps.

# %%
report = validate3d(results["smooth3d"].path, volume, probe, start, target, ds=0.5)
print(report.ok, {k: round(v, 5) for k, v in report.measured.items()})

# %% [markdown]
# ## The NLP
# `plan_nlp3d` (method `nlp`, the 3-D command line's default) solves the same problem as
# in 2-D — length, clearance reward, ∫ risk ds and a regulariser, with hard κ and κ'
# bounds — with the non-twisting spatial model: position, the rotation-minimising frame
# and the curvature (κ1, κ2) in it, the controls (κ1', κ2') constant per interval.  Its
# warm start is a `smooth3d` path; the solvers are built once per volume, probe and mesh
# size (the first call below includes that set-up, the second does not).  A 3-D plan keeps
# 10 % of κmax in reserve for the path follower (`NLPOptions(kappa_reserve=...)`,
# `info["kappa_reserve"]`): its curvature stays within 0.9 κmax, so that a replan from a
# tip off the plan, whose curvature cannot jump, still has room to correct; replans use
# the full κmax.

# %%
nlp = plan_nlp3d(volume, probe, start, target, rng=0)
again = plan_nlp3d(volume, probe, start, target, rng=1)
warm = nlp.info["initial"]
print(nlp.status.value, nlp.message, f"first call {nlp.time:.2f} s (set-up included), second {again.time:.2f} s")
print("terms of J:", {k: round(v, 4) for k, v in nlp.info["terms"].items()})
print(f"curvature reserve {nlp.info['kappa_reserve']:g} of κmax: max κ / κmax "
      f"{max(nlp.path.kappa) / probe.kappa_max:.3f}")
for name, r in (("warm start", warm), ("NLP", nlp)):
    c = r.path.costs
    print(f"{name:10s} length {c['length']:6.1f} mm, risk {c['risk']:6.2f}, min clearance {c['min_clearance']:.2f} mm, "
          f"max κ' {c['max_kappa_rate']:.2g}")
print("valid:", validate3d(nlp.path, volume, probe, start, target, ds=0.5).ok)

# %% [markdown]
# κ(s), κ'(s) (the normal-plane rate of CONVENTIONS) and the risk along s, the NLP
# against its warm start: the NLP trades a little length for much less risk, and its
# curvature rate sits on the bound where it turns.

# %%
import matplotlib.pyplot as plt

fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
for name, r in (("warm start (smooth3d)", warm), ("NLP", nlp)):
    p = r.path
    ax[0].plot(p.s, p.kappa, label=name)
    ax[1].plot(0.5 * (p.s[1:] + p.s[:-1]), p.kappa_rate, label=name)
    ax[2].plot(p.s, volume.risk(p.points), label=name)
ax[0].axhline(probe.kappa_max, color="k", ls="--", lw=0.8)
ax[0].axhline((1 - nlp.info["kappa_reserve"]) * probe.kappa_max, color="k", ls=":", lw=0.8)
ax[1].axhline(probe.kappa_rate_max, color="k", ls="--", lw=0.8)
ax[0].set_ylabel("κ (1/mm)")
ax[1].set_ylabel("κ' (1/mm²)")
ax[2].set_ylabel("risk (0..1)")
ax[2].set_xlabel("s (mm)")
ax[0].legend()
fig.tight_layout()

# %% [markdown]
# ## Replanning during insertion
# The tip is tracked 0.3 mm and 0.5° off the plan at a third of the way in: `replan3d`
# first projects the previous optimum onto the tip ((κ1, κ2) and the length moved the
# least, the κ and κ' discs held; not re-optimised, `info["projected"]`), and where that is
# not valid warm-starts IPOPT from the previous solution and its multipliers
# (`info["attempt"]`), on the same solver.  κ(0) stays the plan's curvature there; a
# controller that measures the probe's curvature vector at the tip passes it as
# `tip_curvature=` instead.

# %%
p = nlp.path
i = int(np.searchsorted(p.s, p.length / 3))
t = p.tangents[i] / np.linalg.norm(p.tangents[i])
side = np.cross(t, [1.0, 0.0, 0.0])
side /= np.linalg.norm(side)
tip = Pose3D(*(p.points[i] + 0.3 * side), *(t * np.cos(np.radians(0.5)) + side * np.sin(np.radians(0.5))))
re = replan3d(nlp, volume, probe, tip, rng=0)
print(re.status.value, re.message, f"{re.time:.2f} s;", "valid:", validate3d(re.path, volume, probe, tip, target).ok)
print(f"remaining length {re.path.length:.1f} mm, risk {re.path.costs['risk']:.2f}")

# %% [markdown]
# The warm start, the NLP and the replan from the tracked tip, in coronal (x–z) and
# sagittal (y–z) projection, and the replan's κ(s) continuing the plan's from the tip.

# %%
fig, ax = plt.subplots(1, 3, figsize=(11, 3.6))
for name, path_, style in (("warm start", warm.path, ":"), ("NLP", nlp.path, "-"), ("replan", re.path, "--")):
    ax[0].plot(path_.points[:, 0], path_.points[:, 2], style, label=name)
    ax[1].plot(path_.points[:, 1], path_.points[:, 2], style, label=name)
for a in ax[:2]:
    a.plot(*tip.position[[0 if a is ax[0] else 1, 2]], "k^", label="tracked tip")
    a.set_aspect("equal")
ax[0].set_xlabel("x (mm)")
ax[1].set_xlabel("y (mm)")
ax[0].set_ylabel("z (mm)")
ax[1].legend(fontsize=8)
ax[2].plot(nlp.path.s, nlp.path.kappa, label="NLP")
ax[2].plot(p.s[i] + re.path.s, re.path.kappa, "--", label="replan (from the tip)")
ax[2].axhline(probe.kappa_max, color="k", ls="--", lw=0.8)
ax[2].set_xlabel("s (mm)")
ax[2].set_ylabel("κ (1/mm)")
ax[2].legend(fontsize=8)
fig.tight_layout()

# %%
best = nlp
report = validate3d(best.path, volume, probe, start, target, ds=0.5)

# %% [markdown]
# ## Pictures
# One call: sagittal, coronal and axial slices through the path's closest approach to
# `avoid` with the path projected on each, κ(s) and κ'(s) with their bounds, and a 3-D view
# of the path with the `avoid` surface within 10 mm of it.

# %%
fig = plot3d.figure3d(best, volume, probe)

# %% [markdown]
# ## Export: JSON, CSV and 3D Slicer
# `stingnlp.path3d/1` JSON and CSV as on the command line, and a Markups file for 3D Slicer
# (a `Curve` in LPS, control points ≤ 1 mm apart with curvature and risk per point, and a
# `Fiducial` markup with the entry and the target).  Drag the `.mrk.json` into Slicer over
# the MNI template.

# %%
out = Path(tempfile.mkdtemp(prefix="stingnlp-3d-"))
best.path.save(out / "path.json", volume=volume, valid=report.ok)
best.path.save_csv(out / "path.csv")
best.path.save_slicer(out / "path.mrk.json", volume=volume)
mrk = json.loads((out / "path.mrk.json").read_text())
for m in mrk["markups"]:
    print(m["type"], m["coordinateSystem"], len(m["controlPoints"]), "control points")
back = Path3D.load(out / "path.json")
print("reloaded:", len(back), "samples, max |Δ| =", float(np.abs(back.points - best.path.points).max()), "mm")

# %% [markdown]
# The same from the command line (exit status 0: a valid path was written):
#
#     stingnlp plan maps/mni_brain.nii.gz --out path.json --plot path.png --slicer path.mrk.json
#
# Other cases of the sidecar: `--case straight_superior_left`, `--case curved_r50_right`,
# `--case infeasible_sharp_turn` (exit status 3, no path).

# %%
for c in volume.meta["cases"]:
    print(f"{c['name']:24s} rmin {c['rmin']:4.0f}  feasible {c['feasible']!s:5s}  {c['note']}")
