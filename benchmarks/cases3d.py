"""The 3-D benchmark's fixed planning cases, generated once from the bundled volume.

Run ``python benchmarks/cases3d.py`` to regenerate the hard cases of
``benchmarks/cases3d.json`` (the others stay as frozen), ``--all`` to regenerate every
case (only when ``maps/mni_brain.nii.gz`` changes: the file is frozen so that runs stay
comparable; the sidecar's cases have moved since it was frozen, so ``--all`` would change
``sidecar_default`` and ``sidecar_curved_r50_right``).
Generation is deterministic (seed :data:`SEED`, no timing, no planner) and uses numpy,
scipy and stingnlp's :class:`~stingnlp.volume.Volume` only.

* The sidecar's ``default_case`` and ``cases`` that are marked feasible (origin
  ``"sidecar"``).
* Generated cases (origin ``"generated"``), :data:`PER_RMIN` per rmin in :data:`RMINS`:
  entries are brain-surface voxels (``Volume.surface_points``) on the upper half of the
  brain (inward normal pointing down by at least :data:`MIN_DOWN`), the direction the
  inward normal, the straight first ``diameter`` mm out of ``avoid``; targets are voxels
  with clearance ≥ :data:`TARGET_CLEARANCE` mm, ≥ :data:`TARGET_DEPTH` mm inside the
  brain mask (non-``avoid`` closed over the sulci, holes filled: deep tissue), :data:`DIST_RANGE` mm from the entry, and
  reachable in free space by one arc of radius ≥ :data:`FEASIBILITY_SLACK`·rmin (outside
  the entry's horn torus).  Half of each rmin's cases are *behind a ventricle*: the
  straight segment crosses ``avoid`` that is not connected to the outside (the
  ventricles), so a detour is needed; the other half have a clear straight line.

* Hard cases (origin ``"hard"``, added by issue 12, appended after the others with their
  own seed :data:`SEED_HARD`, so the older cases are unchanged), :data:`HARD_PER_RMIN`
  per rmin: targets are voxels of the deep grey nuclei — level ``dangerous`` in the
  bundled volume (caudate, putamen, pallidum, thalamus; ``maps/mni_brain.json``'s
  rules) — with clearance ≥ :data:`HARD_TARGET_CLEARANCE` mm and within
  :data:`HARD_NEAR_VENTRICLE` mm of a ventricle (``avoid`` not connected to the outside),
  so the last stretch runs in the narrow strip between a ventricle and the nuclei;
  entries are brain-surface voxels with inward normal z ≤ −:data:`HARD_MIN_DOWN`
  (superior and lateral) in the target's hemisphere (both at least
  :data:`HARD_SAME_SIDE_MM` off the midline), :data:`HARD_DIST_RANGE` mm from the target, reachable by one
  free-space arc of radius ≥ rmin (no slack), and the straight segment must cross a
  ventricle: every hard case needs a detour.  Entries of two hard cases are at least
  :data:`HARD_MIN_SEPARATION` mm apart (else the draws cluster on a few burr holes).  A user picking a deep target and a
  convenient burr hole would make such a case; mostly rmin = 80 mm (a stiff probe).

Nothing here knows the planners, so nothing is tuned on them; whether a case is solvable
at all is not checked (``"feasible": null``) beyond the free-space arc test.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path as FsPath

import numpy as np
from scipy import ndimage

HERE = FsPath(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from stingnlp.planners.arcs3d import reachable  # noqa: E402
from stingnlp.volume import Volume  # noqa: E402

VOLUME = ROOT / "maps" / "mni_brain.nii.gz"
CASES_FILE = HERE / "cases3d.json"
RMINS = (35.0, 50.0, 80.0)
PER_RMIN = 8
PROBE_DIAMETER = 2.0
KAPPA_RATE_MAX = 0.002
TARGET_CLEARANCE = 3.0      #: mm
TARGET_DEPTH = 20.0         #: mm inside the brain mask
CLOSING = 6                 #: voxels: the brain mask is the non-avoid closed by this, holes filled
DIST_RANGE = (45.0, 85.0)   #: mm, entry to target
FEASIBILITY_SLACK = 1.3
MIN_DOWN = 0.5              #: entries' inward normal z-component ≤ −MIN_DOWN (superior entries)
TRIES = 40000
SEED = 20261216
#: Hard cases: at most how many per rmin (mm) — fewer when :data:`HARD_TRIES` draws find
#: fewer (4 at 80 mm on the bundled volume) — their seed and rule (see the module doc).
HARD_PER_RMIN = {80.0: 8, 50.0: 4}
SEED_HARD = 20261217
DANGEROUS = 4                   #: level of the deep grey nuclei
HARD_TARGET_CLEARANCE = 1.5     #: mm
HARD_NEAR_VENTRICLE = 6.0       #: mm, target to the nearest ventricle voxel
HARD_MIN_DOWN = 0.3
HARD_DIST_RANGE = (50.0, 90.0)  #: mm, entry to target
HARD_TRIES = 400000
HARD_SAME_SIDE_MM = 5.0         #: entry and target both ≥ this far (x, mm) on one side of the midline
HARD_MIN_SEPARATION = 10.0      #: mm between the entries of any two hard cases


def _exterior_avoid(vol: Volume) -> np.ndarray:
    """``avoid`` voxels connected to the outside of the volume (26-connectivity)."""
    lab, _ = ndimage.label(np.pad(vol.avoid, 1, constant_values=True), structure=np.ones((3, 3, 3)))
    return (lab == lab[0, 0, 0])[1:-1, 1:-1, 1:-1]


def _segment(p, q, step=0.25):
    n = max(2, int(math.ceil(np.linalg.norm(q - p) / step)) + 1)
    return p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)


def generate() -> list[dict]:
    """The cases (see the module docstring)."""
    vol = Volume.from_nifti(VOLUME, probe_diameter=PROBE_DIAMETER)
    rng = np.random.default_rng(SEED)
    out = []
    meta = vol.meta
    sidecar = [dict(meta["default_case"], name="default")] + list(meta.get("cases") or [])
    seen = set()
    for c in sidecar:
        if not c.get("feasible", False) or c["name"] in seen:
            continue
        seen.add(c["name"])
        out.append({"name": f"sidecar_{c['name']}", "origin": "sidecar", "start": c["start"], "target": c["target"],
                    "rmin": c["rmin"], "probe_diameter": c["probe_diameter"],
                    "kappa_rate_max": c.get("kappa_rate_max", KAPPA_RATE_MAX), "feasible": True,
                    "behind_ventricle": bool(c.get("check", {}).get("straight_line_blocked", False))})
    ext = _exterior_avoid(vol)
    interior = vol.avoid & ~ext
    brain = ndimage.binary_fill_holes(ndimage.binary_closing(~vol.avoid, iterations=CLOSING, border_value=0))
    depth = ndimage.distance_transform_edt(brain, sampling=vol.spacing)
    pts, normals = vol.surface_points()
    ok = normals[:, 2] <= -MIN_DOWN
    pts, normals = pts[ok], normals[ok]
    ijk = np.argwhere((depth >= TARGET_DEPTH) & ~vol.avoid)
    deep = vol.voxel_to_world(ijk)
    deep = deep[vol.clearance(deep) >= TARGET_CLEARANCE]

    def interior_hit(line):
        v = np.rint(vol.world_to_voxel(line)).astype(int)
        return bool(interior[v[:, 0], v[:, 1], v[:, 2]].any())

    for rmin in RMINS:
        want = {True: PER_RMIN // 2, False: PER_RMIN - PER_RMIN // 2}
        for _ in range(TRIES):
            if not any(want.values()):
                break
            i = int(rng.integers(len(pts)))
            p, t = pts[i], normals[i]
            if vol.in_avoid(p + np.linspace(0, PROBE_DIAMETER, 9)[:, None] * t).any():
                continue
            q = deep[int(rng.integers(len(deep)))]
            dist = float(np.linalg.norm(q - p))
            if not DIST_RANGE[0] <= dist <= DIST_RANGE[1]:
                continue
            if not bool(reachable(p, t, q, FEASIBILITY_SLACK * rmin)):
                continue
            line = _segment(p, q)
            beyond = np.linalg.norm(line - p, axis=1) > PROBE_DIAMETER
            blocked = bool((vol.clearance(line[beyond]) <= 0).any())
            behind = blocked and interior_hit(line)
            if blocked and not behind:
                continue            # blocked by a sulcus or the surface: neither kind
            if want[behind] == 0:
                continue
            want[behind] -= 1
            k = sum(1 for c in out if c["origin"] == "generated" and c["rmin"] == rmin)
            out.append({"name": f"r{int(rmin)}_{k:02d}{'_behind' if behind else ''}", "origin": "generated",
                        "start": [round(float(v), 6) for v in (*p, *t)], "target": [round(float(v), 6) for v in q],
                        "rmin": rmin, "probe_diameter": PROBE_DIAMETER, "kappa_rate_max": KAPPA_RATE_MAX,
                        "feasible": None, "behind_ventricle": behind, "distance_mm": round(dist, 3)})
    out += hard_cases(vol)
    return out


def hard_cases(vol: Volume) -> list[dict]:
    """The hard cases (see the module doc): deep-nucleus targets behind a ventricle."""
    interior = vol.avoid & ~_exterior_avoid(vol)

    def interior_hit(line):
        v = np.rint(vol.world_to_voxel(line)).astype(int)
        return bool(interior[v[:, 0], v[:, 1], v[:, 2]].any())

    rng = np.random.default_rng(SEED_HARD)
    pts, normals = vol.surface_points()
    ok = normals[:, 2] <= -HARD_MIN_DOWN
    pts, normals = pts[ok], normals[ok]
    near = ndimage.distance_transform_edt(~interior, sampling=vol.spacing) <= HARD_NEAR_VENTRICLE
    ijk = np.argwhere((vol.levels == DANGEROUS) & near)
    deep = vol.voxel_to_world(ijk)
    deep = deep[vol.clearance(deep) >= HARD_TARGET_CLEARANCE]
    out: list[dict] = []
    for rmin, want in HARD_PER_RMIN.items():
        k = 0
        for _ in range(HARD_TRIES):
            if k == want:
                break
            i = int(rng.integers(len(pts)))
            p, t = pts[i], normals[i]
            q = deep[int(rng.integers(len(deep)))]
            dist = float(np.linalg.norm(q - p))
            if min(abs(p[0]), abs(q[0])) < HARD_SAME_SIDE_MM or p[0] * q[0] < 0:
                continue            # entry and target in the same hemisphere, as a surgeon picks them
            if not HARD_DIST_RANGE[0] <= dist <= HARD_DIST_RANGE[1] or not bool(reachable(p, t, q, rmin)):
                continue
            if vol.in_avoid(p + np.linspace(0, PROBE_DIAMETER, 9)[:, None] * t).any():
                continue
            if not interior_hit(_segment(p, q)):
                continue
            if any(np.linalg.norm(p - c["start"][:3]) < HARD_MIN_SEPARATION for c in out):
                continue
            out.append({"name": f"hard_r{int(rmin)}_{k:02d}", "origin": "hard",
                        "start": [round(float(v), 6) for v in (*p, *t)], "target": [round(float(v), 6) for v in q],
                        "rmin": rmin, "probe_diameter": PROBE_DIAMETER, "kappa_rate_max": KAPPA_RATE_MAX,
                        "feasible": None, "behind_ventricle": True, "distance_mm": round(dist, 3)})
            k += 1
    return out


def load(file=CASES_FILE) -> list[dict]:
    """The frozen cases."""
    return json.loads(FsPath(file).read_text())["cases"]


def main(argv=None) -> None:
    if "--all" in (sys.argv[1:] if argv is None else argv):
        cases = generate()
    else:
        frozen = [c for c in load() if c["origin"] != "hard"]
        cases = frozen + hard_cases(Volume.from_nifti(VOLUME, probe_diameter=PROBE_DIAMETER))
    doc = {"format": "stingnlp.cases3d/1", "volume": VOLUME.name, "seed": SEED, "seed_hard": SEED_HARD,
           "generator": "benchmarks/cases3d.py", "cases": cases}
    CASES_FILE.write_text(json.dumps(doc, indent=1) + "\n")
    n_behind = sum(c["behind_ventricle"] for c in cases)
    print(f"{len(cases)} cases ({n_behind} behind a ventricle) -> {CASES_FILE}")


if __name__ == "__main__":
    main()
