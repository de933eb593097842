"""The benchmark's fixed set of planning cases, generated from the bundled maps.

Run ``python benchmarks/cases.py`` to regenerate ``benchmarks/cases.json`` (only when the
maps change: the file is frozen so that runs stay comparable).  Generation is
deterministic (fixed seeds, no timing) and uses only numpy/scipy and stingnlp's
configuration space.

Each map contributes

* the sidecar's ``default_case`` and ``cases`` (origin ``"sidecar"``), as written by
  ``maps/build_maps.py``;
* generated cases (origin ``"generated"``): entry points on the brain surface — the
  first non-``avoid`` pixel met walking inwards along rays from the brain's centroid —
  with the heading along the inward normal of the Gaussian-smoothed brain mask, and
  deep targets (clearance ≥ :data:`TARGET_CLEARANCE` mm to the dilated obstacle and
  ≥ :data:`TARGET_DEPTH` mm inside the brain) at 35–75 mm, one per rmin in
  :data:`RMINS`.  Half of them are picked so that the straight line is blocked (they
  need a curved path).  A case is kept only if a collision-free Dubins path with the
  larger radius ``FEASIBILITY_SLACK·rmin`` exists (so a κ'-bounded path very likely
  exists too): ``"dubins_check": true``;
* one infeasible case: a target in a free pocket of the configuration space not
  connected to the entry (``"feasible": false``);
* held-out cases (origin ``"held-out"``, :func:`held_out`), picked the way a user would
  and never tuned on: entries on the surface as above (inward heading), deep targets
  (clearance ≥ :data:`TARGET_CLEARANCE` mm, depth ≥ :data:`TARGET_DEPTH` mm) of two kinds —
  ``detour``: the straight line is blocked (by a ventricle or a sulcus: on the bundled
  maps few straight lines cross an obstacle component that does not touch the border, so
  that is not required) and the shortest collision-free path ignoring curvature (fast
  marching) is ≥ :data:`DETOUR_RATIO` × the straight distance, rmin 35 mm; ``narrow``: rmin 80 mm, straight line blocked, target clearance ≤
  :data:`NARROW_CLEARANCE` mm.  A candidate is kept when OMPL's RRT on the Dubins space
  (an independent planner; seeded, :data:`HELD_OUT_RRT_TIME` s) finds a path
  (``"feasibility_check": "ompl-rrt"``).  ``python benchmarks/cases.py --append-held-out``
  adds them to the frozen file without touching the other cases.

``python benchmarks/cases.py --fresh SEED --out FILE`` draws a new set of the generated and
held-out kinds (:func:`fresh`: another seed, the entry rays turned between the frozen
ones) for a one-off check that numbers measured on the frozen set carry over.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path as FsPath

import numpy as np
from scipy import ndimage

HERE = FsPath(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import dubins  # noqa: E402

MAPS = ("coronal", "axial")
RMINS = (35.0, 50.0, 80.0)
PROBE_DIAMETER = 2.0
KAPPA_RATE_MAX = 0.002
TARGET_CLEARANCE = 3.0
TARGET_DEPTH = 12.0
DIST_RANGE = (35.0, 75.0)
#: Feasibility is checked with Dubins paths of radius FEASIBILITY_SLACK·rmin.
FEASIBILITY_SLACK = 1.3
#: Entry rays per map (every 360/N_RAYS degrees, kept where the entry is valid).
N_RAYS = 48
#: Generated entry points per map (spread over the valid rays).
N_STARTS = 5
#: Random targets tried per (entry, rmin).
TRIES = 150
SEED = 20240531
#: Held-out cases: seed, kinds, counts and thresholds (see the module doc).
HELD_OUT_SEED = 20261216
HELD_OUT_PER_KIND = 3
DETOUR_RATIO = 1.5
DETOUR_RMIN = 35.0
NARROW_RMIN = 80.0
NARROW_CLEARANCE = 4.0
HELD_OUT_DIST = (40.0, 100.0)
HELD_OUT_TRIES = 3
#: Entries (in the spread-out order) looked at per map.
HELD_OUT_ENTRIES = 12
HELD_OUT_RRT_TIME = 3.0
CASES_FILE = HERE / "cases.json"


def maps_dir() -> FsPath:
    """The bundled maps (``$STINGNLP_MAPS_DIR`` overrides, for testing new maps)."""
    return FsPath(os.environ.get("STINGNLP_MAPS_DIR", ROOT / "maps"))


def map_path(name: str) -> FsPath:
    return maps_dir() / f"{name}.png"


def _spread_rank(e, n):
    """Bit-reversed index: visiting 0..n-1 by this rank spreads them out (0, n/2, n/4, ...)."""
    bits = max(1, (n - 1).bit_length())
    return int(format(e, f"0{bits}b")[::-1], 2)


def _brain_mask(cspace):
    brain = ndimage.binary_fill_holes(~cspace.avoid)
    lab, n = ndimage.label(brain)
    if n > 1:
        sizes = ndimage.sum(brain, lab, range(1, n + 1))
        brain = lab == (1 + int(np.argmax(sizes)))
    return brain


def _entry_ok(cspace, probe_d, x, y, th):
    step = max(probe_d, cspace.resolution)
    s = np.linspace(0.0, step, 9)
    return bool(np.all(cspace.is_free(x + s * math.cos(th), y + s * math.sin(th), dilated=False)))


#: Per map, the largest allowed sin(ray angle): rays go clockwise from +x in the image
#: (y down), so sin > 0 points down.  Coronal maps have superior at the top: no entries
#: through the skull base (more than 30 degrees below the horizontal).
MAX_RAY_SIN = {"coronal": 0.5}


def surface_entries(cspace, n_rays=N_RAYS, sigma=3.0, max_sin=1.0, phase=0.0):
    """Entry poses on the brain surface along rays from the brain's centroid (every
    360/``n_rays`` degrees from ``phase`` rad).

    Returns a list of (x, y, θ, ray angle) with θ the inward normal of the smoothed
    brain mask at the first non-avoid pixel met walking inwards.
    """
    brain = _brain_mask(cspace)
    sm = ndimage.gaussian_filter(brain.astype(float), sigma)
    gy, gx = np.gradient(sm)              # per pixel: d/drow, d/dcol
    ci, cj = ndimage.center_of_mass(brain)
    h, w = cspace.shape
    res = cspace.resolution
    out = []
    for a in phase + np.linspace(0.0, 2 * math.pi, n_rays, endpoint=False):
        di, dj = math.sin(a), math.cos(a)
        if di > max_sin + 1e-12:
            continue
        rmax = math.hypot(h, w)
        hit = None
        for r in np.arange(rmax, 0.0, -0.5):     # from outside inwards
            i, j = int(round(ci + r * di)), int(round(cj + r * dj))
            if 0 <= i < h and 0 <= j < w and not cspace.avoid[i, j]:
                hit = (i, j)
                break
        if hit is None:
            continue
        i, j = hit
        g = np.array([gx[i, j], gy[i, j]])
        if np.hypot(*g) < 1e-6:
            continue
        th = math.atan2(g[1], g[0])
        x, y = j * res, i * res
        if _entry_ok(cspace, cspace.probe_diameter, x, y, th):
            out.append((x, y, th, float(a)))
    return out


def _segment_blocked(cspace, p, q, skip):
    n = int(math.ceil(math.hypot(q[0] - p[0], q[1] - p[1]) / (0.25 * cspace.resolution))) + 1
    t = np.linspace(0, 1, n)
    x, y = p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])
    s = t * math.hypot(q[0] - p[0], q[1] - p[1])
    free = np.where(s < skip, cspace.is_free(x, y, dilated=False), cspace.is_free(x, y))
    return not bool(np.all(free))


def dubins_feasible(cspace, start, target, radius, n_headings=72):
    """Whether some single shortest Dubins path (radius ``radius``, any of
    ``n_headings`` arrival headings) from ``start`` to ``target`` is collision free."""
    for th in np.linspace(-math.pi, math.pi, n_headings, endpoint=False):
        word, L = dubins.shortest(start, (target[0], target[1], th), radius)
        s, x, y, *_ = dubins.sample(start, word, L, radius, step=0.25 * cspace.resolution)
        free = np.where(s < cspace.probe_diameter, cspace.is_free(x, y, dilated=False), cspace.is_free(x, y))
        if np.all(free):
            return True
    return False


def _targets(cspace):
    brain = _brain_mask(cspace)
    depth = ndimage.distance_transform_edt(brain) * cspace.resolution
    ok = (cspace.clearance >= TARGET_CLEARANCE) & (depth >= TARGET_DEPTH)
    ii, jj = np.nonzero(ok)
    return np.column_stack([jj, ii]).astype(float) * cspace.resolution


def _entry_component(cspace, start):
    lab, _ = ndimage.label(~cspace.obstacle)
    for s in np.arange(cspace.probe_diameter, cspace.probe_diameter + 6.0, 0.25):
        x, y = start[0] + s * math.cos(start[2]), start[1] + s * math.sin(start[2])
        i, j = int(round(y / cspace.resolution)), int(round(x / cspace.resolution))
        if lab[i, j]:
            return lab, lab[i, j]
    return lab, 0


def infeasible_target(cspace, start):
    """A target with clearance ≥ 1 mm in a free component not connected to the entry."""
    lab, comp = _entry_component(cspace, start)
    cand = (lab > 0) & (lab != comp) & (cspace.clearance >= 1.0)
    if not cand.any():
        return None
    ii, jj = np.nonzero(cand)
    k = int(np.argmax(cspace.clearance[ii, jj]))
    return (float(jj[k] * cspace.resolution), float(ii[k] * cspace.resolution))


def _record(map_name, name, origin, start, target, rmin, feasible, note, cspace, kappa_rate_max=KAPPA_RATE_MAX,
            probe_diameter=PROBE_DIAMETER, dubins_check=None):
    start = [float(v) for v in start[:3]]
    target = [float(v) for v in target[:2]]
    lb, lb_heading = dubins.lower_bound(start, target, float(rmin))
    skip = probe_diameter
    return {
        "id": f"{map_name}/{name}",
        "map": map_name,
        "name": name,
        "origin": origin,
        "start": start,
        "target": target,
        "rmin": float(rmin),
        "probe_diameter": float(probe_diameter),
        "kappa_rate_max": float(kappa_rate_max),
        "feasible": bool(feasible),
        "dubins_check": dubins_check,
        "straight_blocked": _segment_blocked(cspace, start, target, skip),
        "distance": math.hypot(target[0] - start[0], target[1] - start[1]),
        "dubins_lower_bound": lb,
        "note": note,
    }


#: Sidecar cases left out because the project's query check rejects them (filled by generate).
EXCLUDED: list[dict] = []


def generate(maps=MAPS, seed=SEED, phase=0.0, sidecar=True, prefix="", origin="generated") -> list[dict]:
    """All cases of all maps (deterministic); sidecar cases that fail
    ``cspace.check_query`` are left out and listed in :data:`EXCLUDED`.  ``seed``,
    ``phase`` (of the entry rays), ``prefix`` (of the generated names) and ``origin``
    make another set (:func:`fresh`); ``sidecar=False`` leaves the sidecars' cases out."""
    import stingnlp as sn

    cases = []
    for mi, name in enumerate(maps):
        png = map_path(name)
        cspace = sn.ConfigurationSpace.from_image(png, probe_diameter=PROBE_DIAMETER)
        meta = cspace.meta
        # -- the sidecar's cases
        side = []
        if sidecar and meta.get("default_case"):
            side.append(dict(meta["default_case"], name="default"))
        side += [c for c in meta.get("cases", []) if sidecar and c.get("name") != "default"]
        seen = set()
        for c in side:
            key = (tuple(c["start"]), tuple(c["target"]), float(c.get("rmin", 35.0)))
            if key in seen:
                continue
            seen.add(key)
            try:
                cspace.check_query(c["start"], c["target"])
            except sn.InputError as exc:
                EXCLUDED.append({"id": f"{name}/{c.get('name')}", "reason": str(exc)})
                continue
            cases.append(_record(name, c.get("name", f"sidecar{len(seen)}"), "sidecar", c["start"], c["target"],
                                 c.get("rmin", 35.0), c.get("feasible", True), c.get("note", ""), cspace,
                                 c.get("kappa_rate_max", KAPPA_RATE_MAX), c.get("probe_diameter", PROBE_DIAMETER)))
        # -- generated cases
        rng = np.random.default_rng(seed + mi)
        entries = surface_entries(cspace, max_sin=MAX_RAY_SIN.get(name, 1.0), phase=phase)
        if not entries:
            continue
        # visit the entries in a spread-out order (bit-reversal-like stride) until
        # N_STARTS of them gave at least two cases
        order_e = sorted(range(len(entries)), key=lambda e: (_spread_rank(e, len(entries)), e))
        targets = _targets(cspace)
        k = 0
        productive = 0
        pick = []
        for ei in order_e:
            if productive >= N_STARTS:
                break
            x, y, th, ray = entries[ei]
            start = (x, y, th)
            d = np.hypot(targets[:, 0] - x, targets[:, 1] - y)
            # in front of the entry (within ±70° of the heading)
            ang = np.arctan2(targets[:, 1] - y, targets[:, 0] - x) - th
            front = np.abs((ang + np.pi) % (2 * np.pi) - np.pi) < math.radians(70)
            pool = targets[(d >= DIST_RANGE[0]) & (d <= DIST_RANGE[1]) & front]
            if len(pool) == 0:
                continue
            found = []
            for rmin in RMINS:
                want_curve = (k + len(found)) % 2 == 0
                chosen = None
                for t in rng.permutation(len(pool))[:TRIES]:
                    tgt = pool[t]
                    if _segment_blocked(cspace, start, tgt, PROBE_DIAMETER) != want_curve:
                        continue
                    if dubins_feasible(cspace, start, tgt, FEASIBILITY_SLACK * rmin):
                        chosen = tgt
                        break
                if chosen is not None:
                    found.append((rmin, want_curve, chosen))
            if len(found) < 2:
                continue
            productive += 1
            pick.append(ei)
            for rmin, want_curve, chosen in found:
                k += 1
                kind = "curved" if want_curve else "straight"
                cases.append(_record(name, f"{prefix}gen{k:02d}_{kind}_r{int(rmin)}", origin, start, chosen, rmin,
                                     True, f"ray {math.degrees(ray):.0f} deg; straight line "
                                     f"{'blocked' if want_curve else 'free'}", cspace, dubins_check=True))
        # -- one infeasible case from the first entry
        if not any(not c["feasible"] for c in cases if c["map"] == name):
            x, y, th, _ = entries[pick[0] if pick else 0]
            tgt = infeasible_target(cspace, (x, y, th))
            if tgt is not None:
                cases.append(_record(name, f"{prefix}infeasible_pocket", origin, (x, y, th), tgt, 35.0, False,
                                     "target in a free pocket not connected to the entry", cspace))
    return cases


def _holes(cspace):
    """Obstacle pixels of components that do not touch the map's border (ventricles)."""
    lab, n = ndimage.label(cspace.obstacle)
    border = set(np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))) - {0}
    return (lab > 0) & ~np.isin(lab, list(border))


def _crosses(mask, cspace, p, q):
    n = int(math.ceil(math.hypot(q[0] - p[0], q[1] - p[1]) / (0.25 * cspace.resolution))) + 1
    t = np.linspace(0, 1, n)
    i = np.rint((p[1] + t * (q[1] - p[1])) / cspace.resolution).astype(int)
    j = np.rint((p[0] + t * (q[0] - p[0])) / cspace.resolution).astype(int)
    return bool(mask[i, j].any())


def _rrt_solves(cspace, start, target, rmin, seed):
    try:
        import ompl_planners as om
    except Exception:  # noqa: BLE001 - no OMPL: no certificate
        return False
    import stingnlp as sn

    probe = sn.Probe(rmin=rmin, diameter=PROBE_DIAMETER, kappa_rate_max=KAPPA_RATE_MAX)
    out = om.OMPLSetup(cspace, probe).solve("RRT", sn.Pose(*start), sn.Target(*target),
                                            time_limit=HELD_OUT_RRT_TIME, rng_seed=seed)
    return out["exact"]


def held_out(maps=MAPS, seed=HELD_OUT_SEED, phase=0.0, prefix="", origin="held-out") -> list[dict]:
    """The held-out cases (module doc); deterministic up to OMPL RRT's time limit.
    ``seed``, ``phase``, ``prefix`` and ``origin`` as in :func:`generate`."""
    import stingnlp as sn
    from stingnlp.planners.cost_to_go import cost_to_go

    try:
        import ompl_planners as om

        om.seed(seed)
    except Exception:  # noqa: BLE001
        pass
    cases = []
    for mi, name in enumerate(maps):
        cspace = sn.ConfigurationSpace.from_image(map_path(name), probe_diameter=PROBE_DIAMETER)
        rng = np.random.default_rng(seed + mi)
        entries = surface_entries(cspace, max_sin=MAX_RAY_SIN.get(name, 1.0), phase=phase)
        order_e = sorted(range(len(entries)), key=lambda e: (_spread_rank(e, len(entries)), e))
        targets = _targets(cspace)
        holes = _holes(cspace)
        tclear = cspace.clearance[np.rint(targets[:, 1] / cspace.resolution).astype(int),
                                  np.rint(targets[:, 0] / cspace.resolution).astype(int)]
        count = {"detour": 0, "narrow": 0}
        for ei in order_e[:HELD_OUT_ENTRIES]:
            if all(v >= HELD_OUT_PER_KIND for v in count.values()):
                break
            x, y, th, ray = entries[ei]
            start = (x, y, th)
            inside = (x + 3.0 * math.cos(th), y + 3.0 * math.sin(th))
            geo = cost_to_go(cspace, inside, (1.0, 0.0, 0.0))        # shortest free-path length
            gi = np.rint(targets[:, 1] / cspace.resolution).astype(int)
            gj = np.rint(targets[:, 0] / cspace.resolution).astype(int)
            d = np.hypot(targets[:, 0] - x, targets[:, 1] - y)
            near = (d >= HELD_OUT_DIST[0]) & (d <= HELD_OUT_DIST[1]) & np.isfinite(geo[gi, gj])
            for kind in ("detour", "narrow"):
                if count[kind] >= HELD_OUT_PER_KIND:
                    continue
                if kind == "detour":
                    pool = np.flatnonzero(near & (geo[gi, gj] >= DETOUR_RATIO * d))
                    rmin = DETOUR_RMIN
                else:
                    pool = np.flatnonzero(near & (tclear <= NARROW_CLEARANCE))
                    rmin = NARROW_RMIN
                for t in rng.permutation(pool)[:HELD_OUT_TRIES]:
                    tgt = targets[t]
                    if not _segment_blocked(cspace, start, tgt, PROBE_DIAMETER):
                        continue
                    if not _rrt_solves(cspace, start, tgt, rmin, int(t)):
                        continue
                    count[kind] += 1
                    rec = _record(name, f"{prefix}held{count[kind]:02d}_{kind}_r{int(rmin)}", origin, start, tgt, rmin,
                                  True, f"ray {math.degrees(ray):.0f} deg; {kind}: free path "
                                  f"{geo[gi[t], gj[t]]:.0f} mm vs straight {d[t]:.0f} mm", cspace)
                    rec["feasibility_check"] = "ompl-rrt"
                    rec["crosses_enclosed_obstacle"] = _crosses(holes, cspace, start, tgt)
                    cases.append(rec)
                    break
    return cases


def fresh(seed: int, maps=MAPS) -> list[dict]:
    """A new set of cases for a check that the frozen set was not overfitted: the
    generated and held-out kinds (no sidecar cases) drawn with ``seed``, their entry
    rays turned by a ``seed``-drawn phase (a fraction of the ray spacing, so that no entry
    is a frozen case's), names prefixed ``f<seed>_``, origin ``"fresh"``.  Run it once,
    benchmark it, and do not tune on it."""
    phase = float(np.random.default_rng(seed).uniform(0.25, 0.75)) * 2 * math.pi / N_RAYS
    tag = f"f{seed}_"
    return (generate(maps, seed=seed, phase=phase, sidecar=False, prefix=tag, origin="fresh")
            + held_out(maps, seed=seed + 1, phase=phase, prefix=tag, origin="fresh"))


def load(file=CASES_FILE) -> list[dict]:
    """The frozen cases (run this module to create them)."""
    file = FsPath(file)
    if not file.is_file():
        raise FileNotFoundError(f"{file} not found: run `python benchmarks/cases.py` to generate it")
    return json.loads(file.read_text())["cases"]


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(CASES_FILE))
    ap.add_argument("--append-held-out", action="store_true",
                    help="keep the frozen non-held-out cases of --out as they are; (re)generate the held-out ones")
    ap.add_argument("--fresh", type=int, metavar="SEED",
                    help="write a new set drawn with SEED (fresh) to --out, which must not be the frozen file")
    args = ap.parse_args(argv)
    if args.fresh is not None:
        if FsPath(args.out).resolve() == CASES_FILE.resolve():
            ap.error("--fresh needs --out: the frozen cases.json stays as it is")
        cases = fresh(args.fresh)
    elif args.append_held_out:
        old = json.loads(FsPath(args.out).read_text())
        EXCLUDED[:] = old.get("excluded", [])
        cases = [c for c in old["cases"] if c.get("origin") != "held-out"] + held_out()
    else:
        cases = generate() + held_out()
    doc = {
        "format": "stingnlp.bench-cases/1",
        "generator": "benchmarks/cases.py" + (f" --fresh {args.fresh}" if args.fresh is not None else ""),
        "maps": {m: f"maps/{m}.png" for m in MAPS},
        "excluded": EXCLUDED,
        "cases": cases,
    }
    FsPath(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    feas = sum(c["feasible"] for c in cases)
    curved = sum(c["straight_blocked"] for c in cases if c["feasible"])
    print(f"{len(cases)} cases ({feas} feasible, {curved} of them need a curved path, "
          f"{len(cases) - feas} infeasible) -> {args.out}")
    for e in EXCLUDED:
        print(f"  excluded {e['id']}: {e['reason']}")
    for c in cases:
        print(f"  {c['id']:<40} rmin {c['rmin']:>4.0f}  d {c['distance']:5.1f}  LB {c['dubins_lower_bound']:6.1f}"
              f"  {'blocked' if c['straight_blocked'] else 'free   '}  {'feasible' if c['feasible'] else 'INFEASIBLE'}")


if __name__ == "__main__":
    main()
