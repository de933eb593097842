#!/usr/bin/env python
"""Build the bundled 2-D risk maps of :mod:`stingnlp` from the MNI ICBM152 template.

Run from the repository root (developers only; never needed at run time)::

    python maps/build_maps.py

This regenerates ``maps/coronal.png``, ``maps/axial.png`` and their JSON
sidecars ``maps/coronal.json`` and ``maps/axial.json``.  ``python
maps/build_maps.py volume`` builds the 3-D volume ``maps/mni_brain.nii.gz`` and
its sidecar instead, with the same rules in 3-D (see ``build_volume.py``).  The script is
deterministic: it only depends on the template files shipped inside
``nilearn`` (no network access) and uses numpy, scipy and OpenCV.  It does not
import ``stingnlp``.

Source data
-----------
``nilearn.datasets.load_mni152_template``, ``load_mni152_gm_template`` and
``load_mni152_wm_template`` (resolution 1 mm), i.e. the ICBM152 2009a
symmetric non-linear templates (``mni_icbm152_{t1,gm,wm}_tal_nlin_sym_09a``)
of shape (197, 233, 189) with voxel index ``(i, j, k)`` <-> MNI
``(x, y, z) = (i - 98, j - 134, k - 72)`` mm.  The T1 template is already
skull stripped; ``load_mni152_brain_mask`` is simply ``T1 > 0.2``.

Map format
----------
8-bit single-channel PNG, 1 mm per pixel, pixel (row i, col j) centred at
world ``x = j * res``, ``y = i * res`` (x right, y down).  Six levels:

======  ==========  =====
level   name        value
======  ==========  =====
0       accessible  0
1       common      51
2       careful     102
3       warning     153
4       dangerous   204
5       avoid       255
======  ==========  =====

Orientation: coronal map -- superior at the top (row 0), image right =
patient right (neurological convention); axial map -- anterior at the top,
image right = patient right.

Tissue rules
------------
Applied on the 2-D slice, in increasing order of precedence (a later rule
overrides an earlier one):

1. ``accessible`` -- white matter (everything inside the brain that no other
   rule claims): deep white matter.
2. ``common`` -- white matter within 3 mm of grey matter (GM prob > 0.5).
3. ``careful`` -- moderately grey tissue, 0.4 < GM prob <= 0.7.
4. ``warning`` -- grey matter, GM prob > 0.7 (cortex).
5. ``dangerous`` -- deep grey matter: GM prob > 0.5, more than 18 mm
   (3-D Euclidean distance) from the outside of the brain, and more than
   10 mm (2-D) from extracerebral CSF (avoid connected to the outside; the
   enclosed ventricles do not count).  This captures the caudate,
   putamen/pallidum and thalamus, and keeps the medial frontal/cingulate
   cortex next to the interhemispheric fissure out.
6. ``avoid`` -- outside the brain mask; CSF prob ``1 - GM - WM > 0.5``
   inside the mask (lateral and third ventricles, fissures); sulcal CSF:
   CSF prob > 0.2 where the 5x5 black top-hat of T1 exceeds 0.04 (narrow
   dark valleys = sulci, interhemispheric fissure).

The brain mask is ``T1 > 0.2`` (same as nilearn's brain mask) with holes
filled, the largest 3-D connected component kept.

Clean-up: connected components (8-connectivity) of any level smaller than
4 pixels are re-labelled with the most frequent level of their 1-pixel
neighbourhood (repeated until stable), so the map has no salt-and-pepper
specks.

Finally the slice is cropped to the brain with a 5-pixel avoid margin and
padded symmetrically with avoid to at least 150 pixels per side.

Cases
-----
Each map gets planning cases (start pose on the brain surface, heading normal
to the surface, deep target).  The start pixel is the first non-avoid pixel
met when walking inwards along the surface normal (computed from the
gradient of a Gaussian-blurred brain mask; heading = direction of increasing
mask), and it must lie on a gyral crown (at most 3 px inside the mask
boundary).  Targets are free pixels with >= 3 mm clearance from the dilated
avoid region.

Reachability is verified cheaply by shooting: paths made of a straight
segment, a constant-curvature arc (|kappa| <= 1/rmin) and a final straight
segment ending at the target (and, optionally, the same with clothoid
ramps respecting ``kappa_rate_max``).  A path is collision free if no sample
after the first 2 mm (burr hole) falls in the avoid region dilated by the
probe radius (disc of radius 1 mm for a 2 mm probe).
"""
from __future__ import annotations

import json
import os
import sys

import cv2
import numpy as np
from scipy import ndimage as ndi

HERE = os.path.dirname(os.path.abspath(__file__))

#: level name -> 8-bit pixel value (project convention)
LEVELS = {"accessible": 0, "common": 51, "careful": 102, "warning": 153,
          "dangerous": 204, "avoid": 255}
AVOID = LEVELS["avoid"]

# ---- tissue-rule thresholds -------------------------------------------------
T1_MASK_THRESHOLD = 0.2      # brain mask: T1 > 0.2 (nilearn's brain mask)
CSF_AVOID = 0.5              # CSF prob above which tissue is avoid
GM_DEEP = 0.5                # GM prob for deep grey nuclei
DEEP_DISTANCE_MM = 18.0      # 3-D distance to outside above which GM is "deep"
DEEP_EXT_MM = 10.0           # ... and 2-D distance to extracerebral CSF > this
CSF_SULCUS = 0.2             # sulcal CSF: CSF prob > 0.2 and ...
TOPHAT_SULCUS = 0.04         # ... T1 black top-hat (5x5) > 0.04
TOPHAT_SIZE = 5
GM_WARNING = 0.7             # cortical GM prob > this -> warning
GM_CAREFUL = 0.4             # cortical GM prob in (0.4, 0.7] -> careful
GM_NEAR = 0.5                # GM prob defining "grey matter" for adjacency
NEAR_GM_MM = 3.0             # WM within this distance of GM -> common
MIN_SPECK = 4                # components smaller than this are removed
MARGIN = 5                   # avoid margin around the brain in the crop (px)
MIN_SIDE = 150               # pad the crop to at least this many px per side

RULES_TEXT = (
    "brain mask = T1>0.2 (holes filled); outside mask -> avoid; "
    "CSF prob (1-GM-WM) > 0.5 -> avoid (ventricles, sulci, fissures); "
    "sulcal CSF (CSF prob > 0.2 and 5x5 black top-hat of T1 > 0.04) -> avoid; "
    "GM prob > 0.5, 3-D distance to outside brain > 18 mm and 2-D distance "
    "to extracerebral CSF > 10 mm -> dangerous "
    "(caudate, putamen, pallidum, thalamus); "
    "GM prob > 0.7 -> warning; 0.4 < GM prob <= 0.7 -> careful; "
    "white matter within 3 mm of GM (prob > 0.5) -> common; "
    "other (deep) white matter -> accessible; "
    "connected specks < 4 px re-labelled to their neighbourhood majority.")

# ---- probe / planner defaults -------------------------------------------------
RES = 1.0                    # mm per pixel
PROBE_DIAMETER = 2.0         # mm
KAPPA_RATE_MAX = 0.002       # 1/mm^2
BURR_HOLE_MM = 2.0           # collisions ignored on the first 2 mm
TARGET_CLEARANCE = 3.0       # mm from dilated avoid
TARGET_TOL = 0.5             # mm


# =============================================================================
# template loading and risk classification
# =============================================================================
def load_templates():
    """Load the MNI152 T1, GM and WM templates bundled with nilearn.

    Returns
    -------
    t1, gm, wm : ndarray, shape (197, 233, 189)
        Float volumes in [0, 1].
    source : str
        Human-readable description of the template files and nilearn version.
    """
    import nilearn
    from nilearn import datasets
    from nilearn.datasets import struct

    t1 = datasets.load_mni152_template(resolution=1).get_fdata()
    gm = datasets.load_mni152_gm_template(resolution=1).get_fdata()
    wm = datasets.load_mni152_wm_template(resolution=1).get_fdata()
    names = [os.path.basename(p) for p in (
        struct.MNI152_FILE_PATH, struct.GM_MNI152_FILE_PATH,
        struct.WM_MNI152_FILE_PATH)]
    source = ("MNI ICBM152 2009a symmetric templates bundled with nilearn %s "
              "(load_mni152_template / load_mni152_gm_template / "
              "load_mni152_wm_template, resolution=1 mm): %s"
              % (nilearn.__version__, ", ".join(names)))
    return t1, gm, wm, source


def brain_mask_3d(t1):
    """Brain mask: ``T1 > 0.2``, holes filled, largest component.

    Parameters
    ----------
    t1 : ndarray
        T1 template volume.

    Returns
    -------
    ndarray of bool
    """
    m = t1 > T1_MASK_THRESHOLD
    lab, n = ndi.label(m)
    if n > 1:
        sizes = ndi.sum(m, lab, np.arange(1, n + 1))
        m = lab == (1 + int(np.argmax(sizes)))
    return ndi.binary_fill_holes(m)


def orient_slice(vol, plane, index):
    """Extract a 2-D slice in radiological viewing orientation.

    Parameters
    ----------
    vol : ndarray, shape (I, J, K)
        Volume indexed (x, y, z) in MNI voxel space.
    plane : {"coronal", "axial"}
    index : int
        Voxel index of the slice (j for coronal, k for axial).

    Returns
    -------
    ndarray
        Coronal: ``out[r, c] = vol[c, index, K-1-r]`` (superior up,
        image right = patient right).  Axial: ``out[r, c] =
        vol[c, J-1-r, index]`` (anterior up, image right = patient right).
    """
    if plane == "coronal":
        return vol[:, index, :].T[::-1, :]
    if plane == "axial":
        return vol[:, :, index].T[::-1, :]
    raise ValueError(plane)


def remove_specks(img, min_size=MIN_SPECK, max_iter=10):
    """Re-label connected components smaller than ``min_size`` pixels.

    Every component (8-connectivity) of a single level with fewer than
    ``min_size`` pixels gets the most frequent level among the pixels bordering
    it.  Repeated until no such component is left.

    Parameters
    ----------
    img : ndarray of uint8
        Label image with values in ``LEVELS``.
    min_size : int
    max_iter : int

    Returns
    -------
    ndarray of uint8
    """
    img = img.copy()
    eight = np.ones((3, 3), bool)
    for _ in range(max_iter):
        changed = False
        for v in LEVELS.values():
            lab, n = ndi.label(img == v, structure=eight)
            if n == 0:
                continue
            sizes = ndi.sum(np.ones_like(lab), lab, np.arange(1, n + 1))
            for comp in np.nonzero(sizes < min_size)[0] + 1:
                sel = lab == comp
                ring = ndi.binary_dilation(sel, eight) & ~sel
                vals, counts = np.unique(img[ring], return_counts=True)
                if len(vals) == 0:
                    continue
                # ties -> the higher-risk level (conservative)
                best = vals[counts == counts.max()].max()
                img[sel] = best
                changed = True
        if not changed:
            break
    return img


def classify(t1, gm, wm, mask, dist_out):
    """Apply the tissue rules on a 2-D slice.

    Parameters
    ----------
    t1, gm, wm : ndarray
        T1 intensity and grey/white-matter probability slices.
    mask : ndarray of bool
        Brain mask slice.
    dist_out : ndarray
        3-D Euclidean distance (mm) to the outside of the brain mask, sliced.

    Returns
    -------
    ndarray of uint8
        Risk map with values in ``LEVELS`` (before clean-up and crop).
    """
    csf = np.where(mask, np.clip(1.0 - gm - wm, 0.0, 1.0), 1.0)
    # sulci / fissures: narrow dark valleys of T1 (black top-hat) with some CSF
    tophat = ndi.grey_closing(t1, size=(TOPHAT_SIZE, TOPHAT_SIZE)) - t1
    sulcal = mask & (csf > CSF_SULCUS) & (tophat > TOPHAT_SULCUS)
    avoid = (csf > CSF_AVOID) | ~mask | sulcal
    # extracerebral space = outside + avoid connected to it (sulci, fissures);
    # the ventricles are enclosed and do not belong to it
    lab, _ = ndi.label(avoid, structure=np.ones((3, 3), bool))
    ext = np.isin(lab, np.unique(lab[~mask]))
    dist_ext = ndi.distance_transform_edt(~ext)
    out = np.full(gm.shape, LEVELS["accessible"], np.uint8)
    grey = gm > GM_NEAR
    near_grey = ndi.distance_transform_edt(~grey) <= NEAR_GM_MM
    out[near_grey] = LEVELS["common"]
    out[(gm > GM_CAREFUL) & (gm <= GM_WARNING)] = LEVELS["careful"]
    out[gm > GM_WARNING] = LEVELS["warning"]
    deep = (gm > GM_DEEP) & (dist_out > DEEP_DISTANCE_MM) & \
        (dist_ext > DEEP_EXT_MM)
    out[deep] = LEVELS["dangerous"]
    out[avoid] = AVOID
    return out


def interior_avoid_area(avoid):
    """Area of avoid components not connected to the image border (ventricles).

    Parameters
    ----------
    avoid : ndarray of bool

    Returns
    -------
    int
    """
    lab, n = ndi.label(avoid)
    border = set(np.unique(np.r_[lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    keep = [l for l in range(1, n + 1) if l not in border]
    return int(np.isin(lab, keep).sum())


def crop_box(mask2d, margin=MARGIN, min_side=MIN_SIDE):
    """Bounding box of the brain + margin, padded to ``min_side``.

    Returns
    -------
    dict
        ``row0, row1, col0, col1`` (half-open, in the oriented slice; may
        extend beyond the slice, the outside is filled with avoid).
    """
    rows = np.nonzero(mask2d.any(axis=1))[0]
    cols = np.nonzero(mask2d.any(axis=0))[0]
    r0, r1 = rows[0] - margin, rows[-1] + 1 + margin
    c0, c1 = cols[0] - margin, cols[-1] + 1 + margin
    if r1 - r0 < min_side:
        extra = min_side - (r1 - r0)
        r0 -= extra // 2
        r1 += extra - extra // 2
    if c1 - c0 < min_side:
        extra = min_side - (c1 - c0)
        c0 -= extra // 2
        c1 += extra - extra // 2
    return {"row0": int(r0), "row1": int(r1), "col0": int(c0), "col1": int(c1)}


def apply_crop(img, box, fill):
    """Crop ``img`` to ``box``; regions outside ``img`` are set to ``fill``."""
    h, w = box["row1"] - box["row0"], box["col1"] - box["col0"]
    out = np.full((h, w), fill, dtype=img.dtype)
    rs, re_ = max(box["row0"], 0), min(box["row1"], img.shape[0])
    cs, ce = max(box["col0"], 0), min(box["col1"], img.shape[1])
    out[rs - box["row0"]:re_ - box["row0"], cs - box["col0"]:ce - box["col0"]] = \
        img[rs:re_, cs:ce]
    return out


# =============================================================================
# geometry helpers for the planning cases
# =============================================================================
class MapGeometry:
    """Pre-computed fields of a risk map used to define and verify cases.

    Parameters
    ----------
    risk : ndarray of uint8
        Final (cropped) risk map.
    mask : ndarray of bool
        Brain mask on the same grid.
    """

    def __init__(self, risk, mask):
        self.risk = risk
        self.mask = mask
        self.avoid = risk == AVOID
        r = PROBE_DIAMETER / 2.0
        # dilation by a disc of radius r: all pixels within distance r
        self.dist_avoid = ndi.distance_transform_edt(~self.avoid)
        self.dilated = self.dist_avoid <= r + 1e-9
        self.dist_dilated = ndi.distance_transform_edt(~self.dilated)
        self.depth = ndi.distance_transform_edt(mask)
        blur = ndi.gaussian_filter(mask.astype(float), 4.0)
        self.gy, self.gx = np.gradient(blur)
        lab, _ = ndi.label(~self.dilated)
        self.free_labels = lab
        # ventricles: avoid components not connected to the outside, of at
        # least 30 px, centred within 25 mm of the mid-sagittal line
        alab, n = ndi.label(self.avoid)
        outside = set(np.unique(alab[~mask])) - {0}
        xs = np.nonzero(mask.any(axis=0))[0]
        xmid = 0.5 * (xs[0] + xs[-1])
        keep = []
        self.enclosed = np.isin(alab, [l for l in range(1, n + 1)
                                       if l not in outside])
        for l in range(1, n + 1):
            if l in outside:
                continue
            ii, jj = np.nonzero(alab == l)
            if len(ii) >= 30 and abs(jj.mean() - xmid) < 25:
                keep.append(l)
        self.interior = np.isin(alab, keep)

    # -- sampling helpers ----------------------------------------------------
    def lookup(self, field, pts):
        """Nearest-pixel lookup of ``field`` at world points (N, 2) = (x, y)."""
        j = np.clip(np.rint(pts[:, 0] / RES).astype(int), 0, field.shape[1] - 1)
        i = np.clip(np.rint(pts[:, 1] / RES).astype(int), 0, field.shape[0] - 1)
        return field[i, j]

    def interp(self, field, pts):
        """Bilinear interpolation of ``field`` at world points (x, y)."""
        return ndi.map_coordinates(field, [pts[:, 1] / RES, pts[:, 0] / RES],
                                   order=1, mode="nearest")

    # -- start poses ---------------------------------------------------------
    def surface_start(self, angle_deg):
        """Entry pose on the brain surface seen from the brain centroid.

        A ray is cast from the mask centroid at ``angle_deg`` (image angle,
        0 = +x, 90 = +y i.e. downwards) to the mask boundary.  From there we
        walk inwards along the surface normal (gradient of the blurred mask)
        and take the first pixel that is not avoid.

        Parameters
        ----------
        angle_deg : float

        Returns
        -------
        tuple or None
            ``(x, y, theta, depth)``, or None when the entry falls into a
            sulcus (first non-avoid pixel deeper than 3 px).
        """
        cy, cx = ndi.center_of_mass(self.mask)
        a = np.deg2rad(angle_deg)
        d = np.array([np.cos(a), np.sin(a)])
        s = np.arange(0, 200, 0.25)
        pts = np.c_[cx + s * d[0], cy + s * d[1]]
        inside = self.lookup(self.mask, pts)
        last = np.nonzero(inside)[0]
        if len(last) == 0:
            return None
        bx, by = pts[last.max()]
        g = np.array([self.interp(self.gx, np.array([[bx, by]]))[0],
                      self.interp(self.gy, np.array([[bx, by]]))[0]])
        n = g / np.linalg.norm(g)
        # walk inwards from 3 px outside the boundary along the normal
        for t in np.arange(-3.0, 12.0, 0.5):
            p = np.array([bx, by]) + t * n
            i, j = int(round(p[1])), int(round(p[0]))
            if not self.avoid[i, j]:
                if self.depth[i, j] > 3.0:
                    return None        # sulcus, not a gyral crown
                # heading from the normal at the start pixel itself
                gg = np.array([self.gx[i, j], self.gy[i, j]])
                theta = float(np.arctan2(gg[1], gg[0]))
                return (float(j), float(i), theta, float(self.depth[i, j]))
        return None

    def entry_free(self, start, length=5.0):
        """True if the first ``length`` mm along the heading are free.

        Samples between 2 mm (burr hole) and ``2 + length`` mm must not touch
        the dilated avoid region.
        """
        x, y, th = start
        s = np.arange(BURR_HOLE_MM, BURR_HOLE_MM + length + 1e-9, 0.25)
        pts = np.c_[x + s * np.cos(th), y + s * np.sin(th)]
        return not self.lookup(self.dilated, pts).any()

    def segment_hits(self, p0, p1, field=None, skip=BURR_HOLE_MM):
        """Number of samples (0.25 mm) of segment p0->p1 inside ``field``."""
        field = self.dilated if field is None else field
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        L = np.linalg.norm(p1 - p0)
        s = np.arange(skip, L, 0.25)
        pts = p0 + np.outer(s / max(L, 1e-9), p1 - p0)
        return int(self.lookup(field, pts).sum()) if len(pts) else 0

    def path_ok(self, pts, s):
        """Collision check of sampled path points ``pts`` at arc length ``s``."""
        sel = s >= BURR_HOLE_MM
        return not self.lookup(self.dilated, pts[sel]).any()

    def clearance(self, pts, s):
        """Min distance (mm) from path samples (after 2 mm) to avoid pixels."""
        sel = s >= BURR_HOLE_MM
        return float(self.interp(self.dist_avoid, pts[sel]).min())


# =============================================================================
# cheap reachability check (shooting over straight-arc-straight paths)
# =============================================================================
def _integrate(x0, y0, th0, kappa, ds):
    """Integrate a planar curve with curvature samples ``kappa`` (..., N).

    Uses the midpoint heading on each step (exact for piecewise-constant
    curvature up to O(ds^2)).  Returns x, y, theta with one more sample than
    ``kappa`` along the last axis.
    """
    th = th0 + np.concatenate([np.zeros(kappa.shape[:-1] + (1,)),
                               np.cumsum(kappa * ds, axis=-1)], axis=-1)
    thm = 0.5 * (th[..., 1:] + th[..., :-1])
    z = np.zeros(kappa.shape[:-1] + (1,))
    x = x0 + np.concatenate([z, np.cumsum(np.cos(thm) * ds, axis=-1)], axis=-1)
    y = y0 + np.concatenate([z, np.cumsum(np.sin(thm) * ds, axis=-1)], axis=-1)
    return x, y, th


def _profile(L0, k1, Lh, rate, ds):
    """Curvature samples: straight L0, ramp to k1, hold Lh, ramp to 0.

    ``rate=None`` means instantaneous curvature jumps (pure arcs).
    ``Lh`` may be an array; returns array (len(Lh), N) padded with zeros.
    """
    Lh = np.atleast_1d(Lh)
    Lr = 0.0 if rate is None else abs(k1) / rate
    total = L0 + 2 * Lr + Lh.max()
    s = (np.arange(int(np.ceil(total / ds)) + 1) + 0.5) * ds
    S = s[None, :]
    a, b = L0, L0 + Lr
    c = b + Lh[:, None]
    d = c + Lr
    if rate is None:
        k = np.where((S >= b) & (S < c), k1, 0.0)
    else:
        up = np.clip((S - a) / max(Lr, 1e-12), 0, 1)
        down = np.clip((d - S) / max(Lr, 1e-12), 0, 1)
        k = k1 * np.minimum(up, down) * (S < d)
    return k, d[:, 0]


def _path_to_target(start, target, L0, k1, Lh, rate, ds=0.1):
    """Sample the full path (profile + final straight to the target's foot).

    Returns
    -------
    pts : ndarray (N, 2), s : ndarray (N,), miss : float
        Path samples, arc length, and perpendicular miss distance.
    """
    k, send = _profile(L0, k1, np.array([Lh]), rate, ds)
    n = int(np.ceil(send[0] / ds))
    x, y, th = _integrate(start[0], start[1], start[2], k[:, :n], ds)
    pe = np.array([x[0, -1], y[0, -1]])
    u = np.array([np.cos(th[0, -1]), np.sin(th[0, -1])])
    v = np.asarray(target, float) - pe
    along = float(v @ u)
    miss = float(abs(u[0] * v[1] - u[1] * v[0]))
    sl = np.arange(ds, max(along, 0.0) + 1e-9, ds)
    pts = np.r_[np.c_[x[0], y[0]], pe + np.outer(sl, u)]
    s = np.r_[np.arange(n + 1) * ds, n * ds + sl]
    return pts, s, miss, along


def find_path(geo, start, target, rmin, rate=None):
    """Search for a collision-free curvature-bounded path to ``target``.

    The path family is: straight segment of length ``L0`` (0..40 mm), a turn
    of curvature ``k1`` (|k1| <= 1/rmin, several magnitudes, both signs) held
    for ``Lh`` mm (with clothoid ramps of slope ``rate`` if given), and a final
    straight segment ending at the target.  ``Lh`` is found by bisection so
    that the final straight passes through the target.

    Parameters
    ----------
    geo : MapGeometry
    start : (x, y, theta)
    target : (x, y)
    rmin : float
        Minimum radius of curvature (mm).
    rate : float or None
        Max curvature rate (1/mm^2); None for pure arcs.

    Returns
    -------
    dict or None
        Best path found (largest minimum clearance) with keys ``length``,
        ``clearance``, ``L0``, ``kappa``, ``hold``, ``miss``, ``pts``.
    """
    start = tuple(float(v) for v in start)
    tgt = np.asarray(target, float)
    best = None

    def consider(L0, k1, Lh):
        nonlocal best
        pts, s, miss, along = _path_to_target(start, tgt, L0, k1, Lh, rate)
        if miss > TARGET_TOL or along < 0 or not geo.path_ok(pts, s):
            return
        cl = geo.clearance(pts, s)
        cand = {"length": float(s[-1]), "clearance": cl, "L0": float(L0),
                "kappa": float(k1), "hold": float(Lh), "miss": miss,
                "pts": pts}
        if best is None or (cl, -cand["length"]) > (best["clearance"],
                                                   -best["length"]):
            best = cand

    # straight line
    d = tgt - start[:2]
    if abs(np.arctan2(d[1], d[0]) - start[2]) % (2 * np.pi) < 1e-9 or \
            abs(np.cos(start[2]) * d[1] - np.sin(start[2]) * d[0]) < TARGET_TOL:
        consider(0.0, 0.0, 0.0)
    kmax = 1.0 / rmin
    mags = kmax * np.array([1.0, 0.85, 0.7, 0.55, 0.4, 0.3, 0.2, 0.12, 0.06])
    ds = 0.5
    Lh_grid = np.arange(0.0, 150.0, 1.0)
    for L0 in np.arange(0.0, 40.1, 2.5):
        for k1 in np.r_[mags, -mags]:
            k, send = _profile(L0, k1, Lh_grid, rate, ds)
            x, y, th = _integrate(start[0], start[1], start[2], k, ds)
            # state at the end of each profile (index of send)
            idx = np.minimum(np.ceil(send / ds).astype(int), x.shape[1] - 1)
            r = np.arange(len(Lh_grid))
            px, py, pth = x[r, idx], y[r, idx], th[r, idx]
            vx, vy = tgt[0] - px, tgt[1] - py
            cross = np.cos(pth) * vy - np.sin(pth) * vx
            along = np.cos(pth) * vx + np.sin(pth) * vy
            turned = np.abs(pth - start[2]) < np.pi      # no looping
            for q in np.nonzero((np.sign(cross[:-1]) != np.sign(cross[1:]))
                                & (along[:-1] > 0) & turned[:-1])[0]:
                lo, hi = Lh_grid[q], Lh_grid[q + 1]
                clo = cross[q]
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    kk, se = _profile(L0, k1, np.array([mid]), rate, ds)
                    xx, yy, tt = _integrate(start[0], start[1], start[2],
                                            kk, ds)
                    ii = min(int(np.ceil(se[0] / ds)), xx.shape[1] - 1)
                    c = (np.cos(tt[0, ii]) * (tgt[1] - yy[0, ii])
                         - np.sin(tt[0, ii]) * (tgt[0] - xx[0, ii]))
                    if np.sign(c) == np.sign(clo):
                        lo, clo = mid, c
                    else:
                        hi = mid
                consider(L0, k1, 0.5 * (lo + hi))
    return best


# =============================================================================
# case selection
# =============================================================================
def make_case(geo, name, start, target, rmin, feasible, note, check=True):
    """Verify a case and return its sidecar record plus diagnostics."""
    start = (float(start[0]), float(start[1]), round(float(start[2]), 6))
    target = (float(target[0]), float(target[1]))
    straight_hits = geo.segment_hits(start[:2], target)
    info = {"straight_hits": straight_hits,
            "straight_crosses_avoid": straight_hits > 0,
            "target_clearance": float(geo.dist_dilated[int(target[1]),
                                                       int(target[0])]),
            "distance": float(np.hypot(target[0] - start[0],
                                       target[1] - start[1])),
            "entry_free": geo.entry_free(start),
            "start_level": int(geo.risk[int(start[1]), int(start[0])])}
    path = find_path(geo, start, target, rmin) if check else None
    smooth = find_path(geo, start, target, rmin, rate=KAPPA_RATE_MAX) \
        if check else None
    info["path"] = path
    info["smooth"] = smooth
    rec = {"name": name, "start": [start[0], start[1], start[2]],
           "target": [target[0], target[1]], "rmin": float(rmin),
           "probe_diameter": PROBE_DIAMETER, "kappa_rate_max": KAPPA_RATE_MAX,
           "feasible": bool(feasible), "note": note}
    if path is not None:
        rec["check"] = {
            "straight_line_crosses_avoid": bool(info["straight_crosses_avoid"]),
            "arc_path_length_mm": round(path["length"], 2),
            "arc_path_min_clearance_mm": round(path["clearance"], 2),
            "arc_path": {"straight_mm": round(path["L0"], 2),
                         "kappa_per_mm": round(path["kappa"], 6),
                         "arc_mm": round(path["hold"], 2)},
            "kappa_rate_limited_path_found": smooth is not None}
    else:
        rec["check"] = {
            "straight_line_crosses_avoid": bool(info["straight_crosses_avoid"]),
            "arc_path_found": False}
    return rec, info


def add_case(geo, recs, infos, name, rmin, note, sel):
    """Verify and append a feasible case picked by a ``pick_*`` function."""
    if sel is None:
        print("WARNING: no case found for %s" % name)
        return
    st, tg, _ = sel
    rec, inf = make_case(geo, name, st[:3], tg, rmin, True, note)
    if inf["path"] is None:
        print("WARNING: %s not verified, dropped" % name)
        return
    recs.append(rec)
    infos.append(inf)


def candidate_targets(geo, min_depth=20.0):
    """Free pixels with >= 3 mm clearance and depth >= ``min_depth``."""
    ok = (geo.dist_dilated >= TARGET_CLEARANCE) & (geo.depth >= min_depth)
    i, j = np.nonzero(ok)
    return np.c_[j, i].astype(float)


def pick_curved_case(geo, angles, rmin, dist_range=(40.0, 65.0),
                     want_interior=True, prefer=None, max_tries=150,
                     exclude=()):
    """Pick a (start, target) pair whose straight line crosses a ventricle.

    Candidates are ranked by: how much of the straight line runs through
    interior avoid (ventricles), closeness of the target to the ventricle, and
    closeness of the distance to the middle of ``dist_range``; the first one
    that passes the reachability check is returned.
    """
    targets = candidate_targets(geo)
    if prefer is not None:
        targets = targets[prefer(targets)]
    dvent = ndi.distance_transform_edt(~geo.interior)
    ranked = []
    for a in angles:
        st = geo.surface_start(a)
        if st is None or not geo.entry_free(st[:3]):
            continue
        x, y, th = st[:3]
        d = np.hypot(targets[:, 0] - x, targets[:, 1] - y)
        sel = (d >= dist_range[0]) & (d <= dist_range[1])
        for tx, ty in targets[sel][::3]:
            if (tx, ty) in exclude:
                continue
            # single-bend geometry: the target lies 10-70 deg off the
            # heading and the heading ray is free for 30 % of the distance
            dd = np.hypot(tx - x, ty - y)
            off = np.angle(np.exp(1j * (np.arctan2(ty - y, tx - x) - th)))
            if not np.deg2rad(10) <= abs(off) <= np.deg2rad(70):
                continue
            if geo.segment_hits((x, y), (x + 0.3 * dd * np.cos(th),
                                         y + 0.3 * dd * np.sin(th))):
                continue
            field = {True: geo.interior, False: geo.avoid,
                     "enclosed": geo.enclosed}[want_interior]
            hits = geo.segment_hits((x, y), (tx, ty), field=field)
            if hits < 8:           # at least 2 mm through the obstacle
                continue
            dv = dvent[int(ty), int(tx)]
            score = min(hits, 20) / 4.0 - 0.5 * dv - 0.2 * abs(
                dd - np.mean(dist_range))
            ranked.append((-score, a, tx, ty, st))
    ranked.sort(key=lambda r: r[:4])
    tried = 0
    for _, a, tx, ty, st in ranked:
        if tried >= max_tries:
            break
        tried += 1
        p = find_path(geo, st[:3], (tx, ty), rmin)
        if p is not None:
            return st, (tx, ty), a
    return None


def pick_straight_case(geo, angles, depth=(40.0, 60.0)):
    """Entry whose normal ray reaches a deep target through free space."""
    for a in angles:
        st = geo.surface_start(a)
        if st is None or not geo.entry_free(st[:3]):
            continue
        x, y, th = st[:3]
        for L in np.arange(depth[1], depth[0] - 1e-9, -1.0):
            tx, ty = x + L * np.cos(th), y + L * np.sin(th)
            # round to 0.1 mm and re-check
            tx, ty = round(tx, 1), round(ty, 1)
            if geo.dist_dilated[int(round(ty)), int(round(tx))] < \
                    TARGET_CLEARANCE:
                continue
            if geo.segment_hits((x, y), (tx, ty)) == 0:
                return st, (tx, ty), a
    return None


def sharp_turn_case(geo, starts, rmin=80.0, max_tries=5):
    """Infeasible case: a free deep target too far off the heading for rmin.

    For each start pose in turn, targets 25-45 mm away and 60-120 deg off the
    heading (inside the turning circle of radius ``rmin``) are tried; the
    first one for which neither check finds a path is returned.
    """
    for start in starts:
        x, y, th = start
        T = candidate_targets(geo, min_depth=10.0)
        d = np.hypot(T[:, 0] - x, T[:, 1] - y)
        off = np.abs(np.angle(np.exp(
            1j * (np.arctan2(T[:, 1] - y, T[:, 0] - x) - th))))
        sel = (d >= 25) & (d <= 45) & (off >= np.deg2rad(60)) & \
            (off <= np.deg2rad(120))
        for tx, ty, dd, oo in list(zip(T[sel, 0], T[sel, 1], d[sel],
                                       off[sel]))[:max_tries]:
            rec, inf = make_case(
                geo, "infeasible_sharp_turn", start, (tx, ty), rmin, False,
                "Free target %.0f mm from the entry, %.0f deg off the "
                "heading: unreachable with R >= %.0f mm."
                % (dd, np.rad2deg(oo), rmin))
            if inf["path"] is None and inf["smooth"] is None:
                return rec, inf
    raise RuntimeError("no infeasible case found")


def pick_enclosed_target(geo, start):
    """Deepest free pixel in a free-space pocket not connected to the start.

    Returns the pixel of the largest enclosed pocket (after probe dilation)
    with the highest distance to the dilated avoid region.
    """
    lab = geo.free_labels
    # the start's component: component reached after the burr hole
    x, y, th = start
    p = (x + 4 * np.cos(th), y + 4 * np.sin(th))
    own = lab[int(round(p[1])), int(round(p[0]))]
    best = None
    for l in range(1, lab.max() + 1):
        if l == own:
            continue
        sel = (lab == l) & geo.mask
        if sel.sum() < 3:
            continue
        # must be deep (not a cut-off gyrus on the surface)
        if geo.depth[sel].max() < 12:
            continue
        cl = np.where(sel, geo.dist_dilated, 0)
        i, j = np.unravel_index(np.argmax(cl), cl.shape)
        key = (sel.sum(), cl[i, j])
        if best is None or key > best[0]:
            best = (key, (float(j), float(i)))
    return None if best is None else best[1]


# =============================================================================
# main
# =============================================================================
def build_plane(t1, gm, wm, mask3, dist3, plane, index_range):
    """Build the cropped risk map for one plane.

    Returns
    -------
    risk : ndarray uint8, mask : ndarray bool, t1c : ndarray float,
    index : int, box : dict
    """
    axis = {"coronal": 1, "axial": 2}[plane]
    offset = {"coronal": 134, "axial": 72}[plane]
    best = None
    for c in index_range:
        idx = c + offset
        m2 = orient_slice(mask3, plane, idx)
        r = classify(orient_slice(t1, plane, idx), orient_slice(gm, plane, idx), orient_slice(wm, plane, idx),
                     m2, orient_slice(dist3, plane, idx))
        area = interior_avoid_area(r == AVOID)
        if best is None or area > best[0]:
            best = (area, idx)
    idx = best[1]
    m2 = orient_slice(mask3, plane, idx)
    risk = classify(orient_slice(t1, plane, idx), orient_slice(gm, plane, idx), orient_slice(wm, plane, idx),
                    m2, orient_slice(dist3, plane, idx))
    risk = remove_specks(risk)
    box = crop_box(m2)
    risk_c = apply_crop(risk, box, AVOID)
    mask_c = apply_crop(m2.astype(np.uint8), box, 0).astype(bool)
    t1_c = apply_crop(orient_slice(t1, plane, idx), box, 0.0)
    assert axis in (1, 2)
    return risk_c, mask_c, t1_c, idx, box


def check_connectivity(geo):
    """Free space (after dilation) must connect the surface to deep WM."""
    lab = geo.free_labels
    deep = (geo.risk == LEVELS["accessible"]) & (geo.depth > 25) & (lab > 0)
    surface = (geo.depth <= 4) & (lab > 0) & geo.mask
    deep_l = set(np.unique(lab[deep]))
    surf_l = set(np.unique(lab[surface]))
    both = deep_l & surf_l
    if not both:
        raise RuntimeError("no free corridor from the surface to deep WM")
    return len(both)


def write_map(name, risk, sidecar):
    """Write ``maps/<name>.png`` and ``maps/<name>.json``."""
    vals = set(np.unique(risk).tolist())
    assert vals <= set(LEVELS.values()), vals
    assert risk.dtype == np.uint8 and risk.ndim == 2
    cv2.imwrite(os.path.join(HERE, name + ".png"), risk)
    back = cv2.imread(os.path.join(HERE, name + ".png"), cv2.IMREAD_UNCHANGED)
    assert back.shape == risk.shape and (back == risk).all()
    with open(os.path.join(HERE, name + ".json"), "w") as f:
        json.dump(sidecar, f, indent=2)
        f.write("\n")


def summary(plane, recs, infos):
    """Print a summary table of the cases."""
    print("\n%s cases" % plane)
    print("%-22s %5s %-20s %-12s %5s %7s %6s %6s %7s %7s %6s" % (
        "name", "feas", "start", "target", "rmin", "dist", "lineX",
        "tclr", "arcLen", "minClr", "kdot"))
    for r, inf in zip(recs, infos):
        p, q = inf["path"], inf["smooth"]
        print("%-22s %5s %-20s %-12s %5.0f %7.1f %6s %6.1f %7s %7s %6s" % (
            r["name"], r["feasible"],
            "(%.0f,%.0f,%.3f)" % tuple(r["start"]),
            "(%.1f,%.1f)" % tuple(r["target"]), r["rmin"], inf["distance"],
            "yes" if inf["straight_crosses_avoid"] else "no",
            inf["target_clearance"],
            "-" if p is None else "%.1f" % p["length"],
            "-" if p is None else "%.2f" % p["clearance"],
            "-" if q is None else "ok"))


def quicklook(path, panels):
    """Save a quick-look figure (developer aid, not part of the package)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(panels), 2, figsize=(14, 7 * len(panels)))
    axes = np.atleast_2d(axes)
    for row, (title, risk, t1c, infos, recs) in zip(axes, panels):
        row[0].imshow(t1c, cmap="gray", origin="upper")
        row[0].set_title(title + " T1")
        row[1].imshow(risk, cmap="viridis", origin="upper", vmin=0, vmax=255)
        row[1].set_title(title + " risk")
        for ax in row:
            for r, inf in zip(recs, infos):
                x, y, th = r["start"]
                tx, ty = r["target"]
                col = "r" if r["name"] == "default" else (
                    "m" if not r["feasible"] else "c")
                ax.plot([x, tx], [y, ty], col + ":", lw=1)
                ax.arrow(x, y, 8 * np.cos(th), 8 * np.sin(th), color=col,
                         head_width=2)
                ax.plot(tx, ty, col + "x", ms=8)
                ax.text(tx + 2, ty, r["name"], color=col, fontsize=7)
                if inf["path"] is not None:
                    pts = inf["path"]["pts"]
                    ax.plot(pts[:, 0], pts[:, 1], col + "-", lw=1.2)
    plt.tight_layout()
    plt.savefig(path, dpi=70)
    plt.close(fig)


def main():
    """Regenerate all bundled maps, sidecars and print the case summary."""
    t1, gm, wm, source = load_templates()
    mask3 = brain_mask_3d(t1)
    dist3 = ndi.distance_transform_edt(mask3)
    panels = []

    # ------------------------------------------------------------- coronal
    risk, mask, t1c, idx, box = build_plane(t1, gm, wm, mask3, dist3,
                                            "coronal", range(-5, 6))
    geo = MapGeometry(risk, mask)
    ncorr = check_connectivity(geo)
    H, W = risk.shape
    cx = W / 2.0
    recs, infos = [], []

    # default: upper-left entry, target below/lateral to the left ventricle
    left = lambda T: T[:, 0] < cx - 4          # noqa: E731
    # (on this slice no single-bend path around the lateral ventricles exists
    # from the upper-left surface, so the obstacle is any enclosed avoid
    # region -- in practice the sylvian fissure / insular CSF)
    sel = pick_curved_case(geo, np.arange(-160, -103, 2.0), 35.0,
                           dist_range=(35.0, 75.0), prefer=left,
                           want_interior="enclosed")
    if sel is None:
        raise RuntimeError("no default case found")
    st, tg, _ = sel
    rec, inf = make_case(
        geo, "default", st[:3], tg, 35.0, True,
        "Entry on a gyral crown, upper left, heading normal to the surface; "
        "the straight line to the deep target (near the putamen) crosses "
        "enclosed CSF (sylvian fissure / insula), a curved path (R >= 35 mm) "
        "around it exists.")
    recs.append(rec)
    infos.append(inf)
    default = rec

    add_case(geo, recs, infos, "straight_superior", 50.0,
             "Target on the entry normal: a straight line works.",
             pick_straight_case(geo, np.arange(-100, -80, 2.0)))

    # mirror image of the default case (the 2009a template is symmetric and
    # the crop is symmetric about the mid-sagittal line MNI x = 0)
    mid = 98 - box["col0"]
    x, y, th = default["start"]
    tx, ty = default["target"]
    mst = (2 * mid - x, y, float(np.angle(-np.exp(-1j * th))))
    rec, inf = make_case(geo, "default_mirror", mst,
                         (2 * mid - tx, ty), 35.0, True,
                         "Mirror image of the default case (patient right): "
                         "straight line crosses avoid, curved path around "
                         "it.")
    if inf["path"] is not None and inf["entry_free"] and \
            inf["start_level"] != AVOID:
        recs.append(rec)
        infos.append(inf)

    add_case(geo, recs, infos, "curved_r50", 50.0,
             "Superior-left entry, straight line blocked by avoid (CSF), "
             "reachable with R >= 50 mm.",
             pick_curved_case(geo, np.arange(-120, -99, 2.0), 50.0,
                              dist_range=(40.0, 70.0), want_interior=False,
                              exclude={tuple(default["target"])}))

    enc = pick_enclosed_target(geo, default["start"])
    if enc is not None:
        rec, inf = make_case(geo, "infeasible_enclosed", default["start"],
                             enc, 35.0, False,
                             "Target in a free pocket completely enclosed by "
                             "the (dilated) avoid region: no path exists.")
    else:
        rec, inf = sharp_turn_case(geo, [r["start"] for r in recs])
    assert inf["path"] is None
    recs.append(rec)
    infos.append(inf)

    for inf, rec in zip(infos, recs):
        assert inf["start_level"] != AVOID and inf["entry_free"], rec["name"]
        if rec["feasible"]:
            assert inf["target_clearance"] >= TARGET_CLEARANCE, rec["name"]
    assert infos[0]["straight_crosses_avoid"]

    side = coronal_sidecar = {
        "format": "stingnlp.map/1", "image": "coronal.png",
        "resolution": RES, "units": "mm", "source": source,
        "plane": "coronal", "slice_index": int(idx),
        "mni_coordinate_mm": float(idx - 134), "mni_axis": "y",
        "crop": box, "shape": [H, W],
        "orientation": {"up": "superior", "down": "inferior",
                        "right": "patient right", "left": "patient left",
                        "convention": "neurological (image right = patient "
                                      "right)"},
        "pixel_to_mni": "x_mni = col + %d - 98; z_mni = 188 - (row + %d) - 72"
                        % (box["col0"], box["row0"]),
        "levels": LEVELS, "rules": RULES_TEXT,
        "default_case": {k: v for k, v in default.items() if k != "name"},
        "cases": recs,
    }
    write_map("coronal", risk, coronal_sidecar)
    summary("coronal (slice j=%d, MNI y=%d, %dx%d, %d surface-deep corridors)"
            % (idx, idx - 134, H, W, ncorr), recs, infos)
    panels.append(("coronal", risk, t1c, infos, recs))
    del side

    # --------------------------------------------------------------- axial
    risk, mask, t1c, idx, box = build_plane(t1, gm, wm, mask3, dist3,
                                            "axial", range(15, 21))
    geo = MapGeometry(risk, mask)
    ncorr = check_connectivity(geo)
    H, W = risk.shape
    cx = W / 2.0
    recs, infos = [], []
    left = lambda T: T[:, 0] < cx - 4          # noqa: E731
    sel = pick_curved_case(geo, np.arange(-140, -109, 2.0), 35.0,
                           dist_range=(45.0, 65.0), prefer=left,
                           max_tries=40)
    name, note = ("axial_curved_ventricle",
                  "Anterior-left entry; straight line crosses the left "
                  "lateral ventricle; curved path around it.")
    if sel is None:
        sel = pick_curved_case(geo, np.arange(-140, -109, 2.0), 35.0,
                               dist_range=(45.0, 65.0), prefer=left,
                               want_interior="enclosed")
        name, note = ("axial_curved_csf",
                      "Anterior-left entry; straight line crosses enclosed "
                      "sulcal CSF (avoid); curved path around it.")
    st, tg, _ = sel
    rec, inf = make_case(geo, name, st[:3], tg, 35.0, True, note)
    recs.append(rec)
    infos.append(inf)
    add_case(geo, recs, infos, "axial_straight_lateral", 50.0,
             "Target on the entry normal: a straight line works.",
             pick_straight_case(geo, np.arange(-150, -179, -2.0)))
    add_case(geo, recs, infos, "axial_gentle_r80_posterior", 80.0,
             "Posterior entry, straight line blocked, gentle curve "
             "R >= 80 mm.",
             pick_curved_case(geo, np.arange(40, 81, 3.0), 80.0,
                              dist_range=(35.0, 70.0), want_interior=False,
                              max_tries=60))
    enc = pick_enclosed_target(geo, recs[0]["start"])
    if enc is not None:
        rec, inf = make_case(geo, "axial_infeasible_enclosed", recs[0]["start"],
                             enc, 35.0, False,
                             "Target in a free pocket completely enclosed by "
                             "the (dilated) avoid region: no path exists.")
        assert inf["path"] is None
        recs.append(rec)
        infos.append(inf)
    for inf, rec in zip(infos, recs):
        assert inf["start_level"] != AVOID and inf["entry_free"], rec["name"]
    axial_default = recs[0]
    axial_sidecar = {
        "format": "stingnlp.map/1", "image": "axial.png",
        "resolution": RES, "units": "mm", "source": source,
        "plane": "axial", "slice_index": int(idx),
        "mni_coordinate_mm": float(idx - 72), "mni_axis": "z",
        "crop": box, "shape": [H, W],
        "orientation": {"up": "anterior", "down": "posterior",
                        "right": "patient right", "left": "patient left",
                        "convention": "neurological (image right = patient "
                                      "right)"},
        "pixel_to_mni": "x_mni = col + %d - 98; y_mni = 232 - (row + %d) - 134"
                        % (box["col0"], box["row0"]),
        "levels": LEVELS, "rules": RULES_TEXT,
        "default_case": {k: v for k, v in axial_default.items()
                         if k != "name"},
        "cases": recs,
    }
    write_map("axial", risk, axial_sidecar)
    summary("axial (slice k=%d, MNI z=%d, %dx%d, %d surface-deep corridors)"
            % (idx, idx - 72, H, W, ncorr), recs, infos)
    panels.append(("axial", risk, t1c, infos, recs))

    ql = os.environ.get("STINGNLP_QUICKLOOK")
    if ql:
        quicklook(ql, panels)
        print("quick-look written to", ql)


if __name__ == "__main__":
    if sys.argv[1:] == ["volume"]:          # the 3-D volume: build_volume.py
        sys.path.insert(0, HERE)
        from build_volume import main_volume
        sys.exit(main_volume())
    sys.exit(main())
