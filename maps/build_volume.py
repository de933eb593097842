"""Build the bundled 3-D risk volume ``maps/mni_brain.nii.gz`` (``build_maps.py volume``).

Developers only, never needed at run time (nilearn is the ``maps`` extra).
The same tissue rules as the 2-D maps (see ``build_maps.py``), applied on
the whole 1 mm MNI ICBM152 2009a volume in 3-D, cropped to the brain and
written as an 8-bit six-level NIfTI with its RAS+ affine (MNI millimetres)
plus a JSON sidecar ``maps/mni_brain.json`` (format ``stingnlp.volume/1``)
with planning cases whose feasibility is checked here by geometry.

Differences from the 2-D rules, all because the volume is 3-D:

* the black top-hat (sulci) uses a 5x5x5 cube, the connectivity of
  components is 26 (3x3x3), the "distance to extracerebral CSF" is 3-D;
* specks (components < 4 voxels) are re-labelled as in 2-D.

The script does not import ``stingnlp``.
"""
from __future__ import annotations

import json
import os

import numpy as np
from scipy import ndimage as ndi

import build_maps as bm
from reach3d import find_path3d, perp

HERE = os.path.dirname(os.path.abspath(__file__))
NAME = "mni_brain"                 #: file stem of the bundled volume
SPACING_MM = 1.0                   #: voxel size of the bundled volume (mm)
CROP_MARGIN = 3                    #: avoid voxels kept around the brain
RMIN_DEFAULT = 35.0                #: mm
TARGET_CLEARANCE = 2.5             #: mm, feasible targets' clearance (probe wall to avoid)
INFEASIBLE_TARGET_CLEARANCE = 1.0  #: mm, the same for the infeasible case's target
PATH_MARGIN = 0.1                  #: mm, clearance the builder's check paths keep
VENTRICLE_DEPTH_MM = 15.0          #: avoid deeper than this below the brain surface = ventricle
CUBE = np.ones((3, 3, 3), bool)


def classify3d(t1, gm, wm, mask, dist_out):
    """Apply the tissue rules of ``build_maps.classify`` in 3-D.

    Parameters
    ----------
    t1, gm, wm : ndarray, shape (I, J, K)
        T1 intensity and grey/white-matter probabilities.
    mask : ndarray of bool
        Brain mask.
    dist_out : ndarray
        Euclidean distance (mm) to the outside of the brain mask.

    Returns
    -------
    ndarray of uint8
        Values in ``build_maps.LEVELS``.
    """
    L = bm.LEVELS
    csf = np.where(mask, np.clip(1.0 - gm - wm, 0.0, 1.0), 1.0)
    size = (bm.TOPHAT_SIZE,) * 3
    tophat = ndi.grey_closing(t1, size=size) - t1
    sulcal = mask & (csf > bm.CSF_SULCUS) & (tophat > bm.TOPHAT_SULCUS)
    avoid = (csf > bm.CSF_AVOID) | ~mask | sulcal
    lab, _ = ndi.label(avoid, structure=CUBE)
    ext = np.isin(lab, np.unique(lab[~mask]))
    dist_ext = ndi.distance_transform_edt(~ext)
    out = np.full(gm.shape, L["accessible"], np.uint8)
    grey = gm > bm.GM_NEAR
    out[ndi.distance_transform_edt(~grey) <= bm.NEAR_GM_MM] = L["common"]
    out[(gm > bm.GM_CAREFUL) & (gm <= bm.GM_WARNING)] = L["careful"]
    out[gm > bm.GM_WARNING] = L["warning"]
    deep = (gm > bm.GM_DEEP) & (dist_out > bm.DEEP_DISTANCE_MM) & \
        (dist_ext > bm.DEEP_EXT_MM)
    out[deep] = L["dangerous"]
    out[avoid] = bm.AVOID
    return out


def remove_specks3d(vol, min_size=bm.MIN_SPECK, max_iter=10):
    """Re-label 26-connected components smaller than ``min_size`` voxels.

    Each gets the most frequent level of its 1-voxel neighbourhood (ties: the
    higher-risk level), repeated until stable.  Works on each component's
    bounding box only, so it is fast on a whole volume.
    """
    vol = vol.copy()
    for _ in range(max_iter):
        changed = False
        for v in bm.LEVELS.values():
            lab, n = ndi.label(vol == v, structure=CUBE)
            if n == 0:
                continue
            sizes = np.bincount(lab.ravel())
            small = np.nonzero(sizes[1:] < min_size)[0] + 1
            objs = ndi.find_objects(lab)
            for comp in small:
                sl = tuple(slice(max(s.start - 1, 0), s.stop + 1)
                           for s in objs[comp - 1])
                sub = vol[sl]
                sel = lab[sl] == comp
                ring = ndi.binary_dilation(sel, CUBE) & ~sel
                vals, counts = np.unique(sub[ring], return_counts=True)
                if len(vals) == 0:
                    continue
                sub[sel] = vals[counts == counts.max()].max()
                changed = True
        if not changed:
            break
    return vol


def crop_box3d(mask, margin=CROP_MARGIN):
    """Half-open index box ``[(i0, i1), (j0, j1), (k0, k1)]`` of the brain + margin."""
    box = []
    for ax in range(3):
        other = tuple(a for a in range(3) if a != ax)
        idx = np.nonzero(mask.any(axis=other))[0]
        box.append((max(int(idx[0]) - margin, 0),
                    min(int(idx[-1]) + 1 + margin, mask.shape[ax])))
    return box


def build_volume():
    """Classify the template volume, crop it and return everything needed.

    Returns
    -------
    risk : ndarray uint8 (cropped), mask : ndarray bool (cropped),
    affine : ndarray (4, 4), box : list, source : str
    """
    t1, gm, wm, source = bm.load_templates()
    mask3 = bm.brain_mask_3d(t1)
    dist3 = ndi.distance_transform_edt(mask3)
    risk = classify3d(t1, gm, wm, mask3, dist3)
    risk = remove_specks3d(risk)
    box = crop_box3d(mask3)
    sl = tuple(slice(a, b) for a, b in box)
    from nilearn import datasets
    aff0 = datasets.load_mni152_template(resolution=1).affine
    affine = aff0.copy()
    affine[:3, 3] = aff0[:3, :3] @ np.array([b[0] for b in box]) + aff0[:3, 3]
    return risk[sl].copy(), mask3[sl].copy(), affine, box, source


def write_volume(risk, affine, sidecar, name=NAME):
    """Write ``maps/<name>.nii.gz`` and ``maps/<name>.json`` and check them."""
    import nibabel as nib
    assert risk.dtype == np.uint8 and risk.ndim == 3
    assert set(np.unique(risk).tolist()) <= set(bm.LEVELS.values())
    img = nib.Nifti1Image(risk, affine)
    img.set_sform(affine, code=4)          # 4 = MNI152
    img.set_qform(affine, code=4)
    img.header.set_xyzt_units("mm")
    path = os.path.join(HERE, name + ".nii.gz")
    nib.save(img, path)
    back = nib.load(path)
    assert np.array_equal(np.asarray(back.dataobj), risk)
    assert np.allclose(back.affine, affine)
    with open(os.path.join(HERE, name + ".json"), "w") as f:
        json.dump(sidecar, f, indent=2)
        f.write("\n")
    return path


# =============================================================================
# geometry of the volume for the planning cases
# =============================================================================
class VolumeGeometry:
    """Fields of the cropped volume used to choose and check planning cases.

    World coordinates are RAS+ mm from ``affine`` (axis-aligned here).

    Parameters
    ----------
    risk : ndarray uint8, mask : ndarray bool, affine : ndarray (4, 4)
    """

    def __init__(self, risk, mask, affine):
        self.risk, self.mask, self.affine = risk, mask, affine
        self.spacing = np.abs(np.diag(affine)[:3])
        self.avoid = risk == bm.AVOID
        r = bm.PROBE_DIAMETER / 2.0
        self.dist_avoid = ndi.distance_transform_edt(~self.avoid, sampling=self.spacing)
        self.dilated = self.dist_avoid <= r + 1e-9
        self.dist_dilated = ndi.distance_transform_edt(~self.dilated, sampling=self.spacing)
        # stingnlp's clearance convention: probe wall to the nearest avoid voxel's faces
        # (distance to the avoid centres less half a voxel, less the probe radius)
        self.clear = (self.dist_avoid - 0.5 * float(self.spacing.min()) - r).astype(np.float32)
        self.depth = ndi.distance_transform_edt(mask, sampling=self.spacing)
        self.ventricle = self.avoid & (self.depth > VENTRICLE_DEPTH_MM)
        blur = ndi.gaussian_filter(mask.astype(float), 4.0)
        self.grad = np.stack(np.gradient(blur), axis=-1)     # index frame
        self.centroid = self.to_world(np.array(ndi.center_of_mass(mask)))

    def to_world(self, ijk):
        """Voxel index (..., 3) -> world mm (..., 3)."""
        return np.asarray(ijk, float) @ self.affine[:3, :3].T + self.affine[:3, 3]

    def to_index(self, xyz):
        """World mm (..., 3) -> continuous voxel index (..., 3)."""
        A = np.linalg.inv(self.affine)
        return np.asarray(xyz, float) @ A[:3, :3].T + A[:3, 3]

    def lookup(self, field, xyz, fill=True):
        """Nearest-voxel lookup of ``field`` at world points; outside -> ``fill``."""
        ijk = np.rint(self.to_index(xyz)).astype(int)
        ok = np.all((ijk >= 0) & (ijk < np.array(field.shape)), axis=-1)
        out = np.full(ijk.shape[:-1], fill, dtype=field.dtype)
        out[ok] = field[tuple(ijk[ok].T)]
        return out

    def interp(self, field, xyz):
        """Trilinear interpolation of ``field`` at world points (N, 3)."""
        return ndi.map_coordinates(field, self.to_index(xyz).T, order=1, mode="nearest")

    def surface_start(self, u):
        """Entry pose where a ray from the brain centroid along ``u`` leaves the brain.

        Walks inwards along the surface normal (gradient of the blurred mask)
        to the first non-avoid voxel, which must lie on a gyral crown (at most
        3 mm deep).  Returns ``(position, inward unit direction)`` or None.
        """
        u = np.asarray(u, float) / np.linalg.norm(u)
        s = np.arange(0.0, 150.0, 0.25)
        pts = self.centroid + s[:, None] * u
        inside = np.nonzero(self.lookup(self.mask, pts, fill=False))[0]
        if len(inside) == 0:
            return None
        b = pts[inside.max()]
        g = self.interp_vec(b)
        n = g / np.linalg.norm(g)
        for t in np.arange(-3.0, 12.0, 0.5):
            p = b + t * n
            ijk = tuple(np.rint(self.to_index(p)).astype(int))
            if not self.avoid[ijk]:
                if self.depth[ijk] > 3.0:
                    return None
                d = self.grad[ijk] @ self.affine[:3, :3].T
                pos = self.to_world(np.array(ijk, float))
                return pos, d / np.linalg.norm(d)
        return None

    def interp_vec(self, xyz):
        """Gradient of the blurred mask at one world point (world frame)."""
        g = np.array([self.interp(self.grad[..., a], xyz[None])[0] for a in range(3)])
        return g @ self.affine[:3, :3].T

    def entry_free(self, pos, d, length=5.0):
        """True if the first ``length`` mm after the burr hole are outside the dilated avoid."""
        s = np.arange(bm.BURR_HOLE_MM, bm.BURR_HOLE_MM + length + 1e-9, 0.25)
        return not self.lookup(self.dilated, pos + s[:, None] * d).any()

    def segment(self, p0, p1, step=0.25):
        """Samples (N, 3) of the segment p0 -> p1 and their arc length."""
        L = np.linalg.norm(p1 - p0)
        s = np.arange(0.0, L + 1e-9, step)
        return p0 + np.outer(s / max(L, 1e-12), p1 - p0), s

    def path_ok(self, pts, s):
        """Every sample after the burr hole keeps a positive clearance (trilinear)."""
        sel = pts[s >= bm.BURR_HOLE_MM]
        ijk = self.to_index(sel)
        inside = np.all((ijk >= 0) & (ijk <= np.array(self.risk.shape) - 1))
        return bool(inside and (self.interp(self.clear, sel) > PATH_MARGIN).all())

    def clearance(self, pts, s):
        """Min clearance (mm, probe wall to avoid voxel faces) after the burr hole."""
        return float(self.interp(self.clear, pts[s >= bm.BURR_HOLE_MM]).min())


# =============================================================================
# planning cases
# =============================================================================
#: MNI point inside the body of the left lateral ventricle (seed of its mask)
LEFT_VENTRICLE_SEED = (-15.0, -20.0, 22.0)


def lateral_ventricles(geo):
    """Mask of the lateral ventricles: the deep avoid component at the seed, above z = 5 mm.

    Deep avoid = avoid more than 10 mm below the brain surface (26-connected);
    the component holding ``LEFT_VENTRICLE_SEED`` is the ventricular system
    (both lateral ventricles, joined through the third ventricle); the part
    with |x| < 30 mm and z > 5 mm is the lateral ventricles.
    """
    lab, _ = ndi.label(geo.avoid & (geo.depth > 10.0), structure=CUBE)
    seed = tuple(np.rint(geo.to_index(np.array(LEFT_VENTRICLE_SEED))).astype(int))
    assert lab[seed] > 0, "ventricle seed is not in deep avoid"
    world = geo.to_world(np.indices(geo.risk.shape).reshape(3, -1).T).reshape(geo.risk.shape + (3,))
    return (lab == lab[seed]) & (np.abs(world[..., 0]) < 30) & (world[..., 2] > 5)


def entry(geo, elevation_deg, azimuth_deg):
    """Surface entry of the ray from the centroid at (elevation, azimuth) in degrees."""
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    u = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    st = geo.surface_start(u)
    assert st is not None and geo.entry_free(*st), (elevation_deg, azimuth_deg)
    return st


def _r(v, nd=6):
    return [round(float(x), nd) for x in v]


def make_case3d(geo, name, start, d, target, rmin, feasible, note, vent=None):
    """Check a case by geometry and return its sidecar record."""
    pts, s = geo.segment(start, target)
    blocked = not geo.path_ok(pts, s)
    rec = {"name": name, "start": _r(np.r_[start, d]), "target": _r(target),
           "rmin": rmin, "probe_diameter": bm.PROBE_DIAMETER,
           "kappa_rate_max": bm.KAPPA_RATE_MAX, "feasible": feasible, "note": note}
    check = {"straight_line_blocked": bool(blocked),
             "start_level": int(geo.lookup(geo.risk, start[None])[0]),
             "target_level": int(geo.lookup(geo.risk, target[None])[0]),
             "target_clearance_mm": round(float(geo.interp(geo.clear, target[None])[0]), 2),
             "distance_mm": round(float(np.linalg.norm(target - start)), 2)}
    if vent is not None:
        hit = geo.lookup(vent, pts[s >= bm.BURR_HOLE_MM], fill=False)
        check["straight_line_crosses_lateral_ventricle_mm"] = round(0.25 * int(hit.sum()), 2)
    res = find_path3d(geo, start, d, target, rmin)
    check["path_found"] = res is not None
    if res is not None:
        check.update({"path_length_mm": round(res["length"], 2),
                      "path_min_clearance_mm": round(res["clearance"], 2),
                      "path": {k: round(v, 6) for k, v in res["params"].items()}})
    assert check["start_level"] != bm.AVOID, name
    assert res is not None if feasible else res is None, name
    if feasible:
        assert check["target_clearance_mm"] >= TARGET_CLEARANCE, name
    rec["check"] = check
    return rec


def pick_target(geo, start, d, rmin, rng, vent=None, dist=(45.0, 80.0),
                same_side=True, max_tries=40, below=None, min_cross_mm=5.0):
    """A feasible deep target whose straight line from the entry is blocked.

    With ``vent`` the straight line must cross at least ``min_cross_mm`` of it
    (a target behind a ventricle).  Candidates are shuffled by ``rng`` (deterministic).
    """
    cand = np.argwhere((geo.clear >= TARGET_CLEARANCE) & (geo.depth >= 25.0)
                       & (geo.risk <= bm.LEVELS["warning"]))
    cw = geo.to_world(cand)
    D = np.linalg.norm(cw - start, axis=1)
    ok = (D > dist[0]) & (D < dist[1])
    if same_side:
        ok &= cw[:, 0] * np.sign(start[0]) > 5.0
    if below is not None:
        ok &= cw[:, 2] < below
    sel = np.nonzero(ok)[0]
    rng.shuffle(sel)
    for i in sel[:2000]:
        q = cw[i]
        pts, s = geo.segment(start, q)
        keep = s >= bm.BURR_HOLE_MM
        if geo.path_ok(pts, s):
            continue
        if vent is not None and 0.25 * geo.lookup(vent, pts[keep], fill=False).sum() < min_cross_mm:
            continue
        max_tries -= 1
        if find_path3d(geo, start, d, q, rmin) is not None:
            return q
        if max_tries == 0:
            break
    raise RuntimeError("no target found")


def straight_target(geo, start, d, depths=np.arange(55.0, 34.0, -1.0)):
    """A target on the entry normal whose straight line is free."""
    for depth in depths:
        q = np.rint(geo.to_index(start + depth * d))
        q = geo.to_world(q)
        if geo.interp(geo.clear, q[None])[0] < TARGET_CLEARANCE:
            continue
        v = q - start
        # keep the direction exact: the target must lie on the entry ray
        d_exact = v / np.linalg.norm(v)
        pts, s = geo.segment(start, q)
        if geo.path_ok(pts, s):
            return q, d_exact
    raise RuntimeError("no straight target")


def sharp_turn_target(geo, start, d, rmin):
    """A free target ~25 mm away, ~85 degrees off the entry direction, unreachable."""
    m1, m2 = perp(d)
    for dist, ang_deg in ((25.0, 85.0), (22.0, 85.0), (28.0, 85.0), (25.0, 80.0), (30.0, 80.0)):
        for phi in np.linspace(0, 2 * np.pi, 16, endpoint=False):
            side = np.cos(phi) * m1 + np.sin(phi) * m2
            ang = np.radians(ang_deg)
            q = geo.to_world(np.rint(geo.to_index(start + dist * (np.cos(ang) * d + np.sin(ang) * side))))
            if geo.lookup(geo.avoid, q[None])[0] or \
                    geo.interp(geo.clear, q[None])[0] < INFEASIBLE_TARGET_CLEARANCE:
                continue
            if find_path3d(geo, start, d, q, rmin) is None:
                return q
    raise RuntimeError("no sharp-turn target")


def main_volume():
    """Build ``maps/mni_brain.nii.gz`` + ``maps/mni_brain.json`` and print the cases."""
    risk, mask, affine, box, source = build_volume()
    geo = VolumeGeometry(risk, mask, affine)
    vent = lateral_ventricles(geo)
    rng = np.random.default_rng(0)
    recs = []
    # default: superior-left entry, deep target behind the left lateral ventricle
    p, d = entry(geo, 70, 180)
    q = pick_target(geo, p, d, RMIN_DEFAULT, rng, vent=vent, below=10.0)
    recs.append(make_case3d(
        geo, "default", p, d, q, RMIN_DEFAULT, True,
        "Superior-left entry on a gyral crown, direction along the inward "
        "surface normal; the straight line to the deep target crosses the "
        "left lateral ventricle, a curved path (R >= 35 mm) around it exists.",
        vent))
    p2, d2 = entry(geo, 60, 180)
    q2, d2 = straight_target(geo, p2, d2)
    recs.append(make_case3d(geo, "straight_superior_left", p2, d2, q2, 50.0, True,
                            "Target on the entry direction: a straight line works."))
    p3, d3 = entry(geo, 70, 0)
    q3 = pick_target(geo, p3, d3, 50.0, rng, vent=vent, below=10.0)
    recs.append(make_case3d(
        geo, "curved_r50_right", p3, d3, q3, 50.0, True,
        "Superior-right entry; the straight line crosses the right lateral "
        "ventricle; reachable with R >= 50 mm.", vent))
    q4 = sharp_turn_target(geo, p, d, 80.0)
    recs.append(make_case3d(
        geo, "infeasible_sharp_turn", p, d, q4, 80.0, False,
        "Free target ~25 mm from the default entry, 85 deg off its direction: "
        "inside the R = 80 mm turning circles, and a loop around them does "
        "not fit in the brain; no path exists."))
    default = {k: v for k, v in recs[0].items() if k != "name"}
    sidecar = {
        "format": "stingnlp.volume/1", "volume": NAME + ".nii.gz",
        "units": "mm", "frame": "RAS", "source": source,
        "shape": list(risk.shape), "spacing": _r(geo.spacing),
        "affine": [_r(row) for row in affine],
        "crop": {"i": list(box[0]), "j": list(box[1]), "k": list(box[2])},
        "voxel_to_mni": "x = i + %d, y = j + %d, z = k + %d (mm)"
                        % tuple(int(v) for v in affine[:3, 3]),
        "levels": bm.LEVELS,
        "rules": bm.RULES_TEXT.replace("5x5", "5x5x5").replace("2-D distance", "3-D distance")
        + " All rules in 3-D (26-connectivity).",
        "default_case": default, "cases": recs,
    }
    path = write_volume(risk, affine, sidecar)
    print("%s: shape %s, spacing %s mm, %d bytes" % (path, risk.shape, geo.spacing,
                                                    os.path.getsize(path)))
    for rec in recs:
        c = rec["check"]
        print("%-24s feas=%-5s rmin=%3.0f start=%s target=%s blocked=%s found=%s L=%s clr=%s"
              % (rec["name"], rec["feasible"], rec["rmin"], _r(rec["start"][:3], 1),
                 _r(rec["target"], 1), c["straight_line_blocked"], c["path_found"],
                 c.get("path_length_mm"), c.get("path_min_clearance_mm")))
