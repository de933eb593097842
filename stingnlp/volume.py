"""Risk volumes (NIfTI) and the probe's 3-D configuration space.

A volume holds the six risk levels of CONVENTIONS per voxel, either from 8-bit gray
values (0, 51, …, 255, rounded to the nearest level) or from a *label* volume (a
segmentation) and a table label → level (:func:`load_label_table`;
``stingnlp/data/labels/aseg.json`` is one for FreeSurfer's ``aseg``).

Frame: voxel (i, j, k) has its centre at world point ``affine @ (i, j, k, 1)``, RAS+ mm
(the NIfTI sform, else the qform).  The affine may rotate, reflect and scale
anisotropically, but not shear (:class:`InputError`).  Everything outside the volume is
``avoid``.

Configuration space (set up once per volume, in :meth:`Volume.__init__`):

* ``avoid`` voxels are cubes; the exact Euclidean distance transform on the voxel
  spacing (``scipy.ndimage.distance_transform_edt(sampling=spacing)``) gives the signed
  distance ``sdf`` of every voxel centre to the avoid region: on free voxels the exact
  distance to the nearest avoid centre less half the smallest spacing (so that the zero
  level of its trilinear interpolant lies on the faces between avoid and free voxels);
  inside avoid minus the depth (within one voxel of exact).  One transform serves both
  sides (see ``__init__``).
* ``clearance = sdf - diameter/2``: the distance from the probe's wall to the nearest
  avoid voxel, negative inside the dilated avoid region (the configuration-space
  obstacle, ``obstacle``).  Queries interpolate it trilinearly.
* The CasADi cubic B-spline fields (:meth:`Volume.casadi_fields`) are built on first use
  on a grid of step :data:`FIELD_STEP_MM` (≈ the probe's and the curvature's scale:
  a 2 mm probe, radii of curvature ≥ 20 mm), not at the full voxel resolution, so a
  volume twice as fine costs the same to set up for the NLP.

Measured (``benchmarks/volume_setup.py``, results in ``benchmarks/results/``; 2 cores
shared with other jobs, load ≈ 6): the bundled volume (151×187×158) and the same anatomy
in the full MNI grid (197×233×189) set up in ≈ 4 s wall (0.6–0.7 of one scipy EDT of that
grid in the same process: ≈ 1.7 s configuration space, ≈ 2.2 s CasADi fields) at 525 MiB
peak; twice as fine (×8 voxels) ×7–8 the time in the same units and ×2 the memory
(≈ 23 s, 1.1 GiB), the exact distance transform at full resolution being the cost.
"""

from __future__ import annotations

from typing import Any

import math
import os
from functools import cached_property

import numpy as np
from scipy import ndimage

from .errors import InputError
from .labels import ASEG_TABLE, LABELS_FORMAT, apply_labels, load_label_table  # noqa: F401  (re-exported)
from .volume_input import (SHEAR_TOL, _edt32, _nifti_affine, _sidecar, check_affine,  # noqa: F401  (re-exported)
                           quantise3d)

AVOID = 5
#: Step (mm) of the grid of the CasADi B-spline fields (at least one voxel).
FIELD_STEP_MM = 1.0
#: Step (mm) of the grid of the smoothed-risk B-spline (at least the clearance step): the
#: Gaussian of RISK_SIGMA_MM leaves ~6 % of a level step at this grid's Nyquist frequency.
RISK_FIELD_STEP_MM = 2.0
#: Nodes of obstacle padding (at the field step) around the volume, so that the
#: B-splines (0 outside their grid in CasADi) keep decreasing outward.
FIELD_PAD = 4
#: Standard deviation (mm) of the Gaussian smoothing the risk field for the NLPs (as 2-D).
RISK_SIGMA_MM = 1.5


# ---------------------------------------------------------------------------- the volume
class Volume:
    """A risk volume and the configuration space of one probe diameter.

    Build it with :meth:`from_nifti` or :meth:`from_array`.

    Attributes
    ----------
    shape : (int, int, int)
    affine : ndarray (4, 4)
        Voxel index → world RAS+ mm.
    spacing : ndarray (3,)
        Voxel size along i, j, k in mm.
    probe_diameter : float
        mm; ``avoid`` is dilated by a ball of radius diameter/2.
    levels : ndarray (shape) uint8
        Risk level 0..5 per voxel.
    avoid : ndarray (shape) bool
        Raw ``avoid`` voxels.
    obstacle : ndarray (shape) bool
        The configuration-space obstacle: voxels whose centre has clearance ≤ 0.
    name : str
        File name (or the given name).
    meta : dict
        The volume's JSON sidecar (``default_case``, ``cases``, …), if any.
    timings : dict
        Seconds spent in each set-up stage.
    """

    def __init__(self, levels, affine, probe_diameter: float = 2.0, *, name: str | None = None, meta=None):
        import time

        t0 = time.perf_counter()
        levels = np.asarray(levels)
        if levels.ndim != 3 or levels.dtype != np.uint8 or levels.max(initial=0) > AVOID:
            raise InputError("levels: expected a 3-D uint8 array of levels 0..5 (use from_array for gray values)")
        if min(levels.shape) < 2:
            raise InputError(f"volume: expected at least 2 voxels per axis, got shape {levels.shape}")
        self.affine, self.spacing, self._axes = check_affine(affine)
        self._inv = np.linalg.inv(self.affine)
        dia = float(probe_diameter)
        if not math.isfinite(dia) or dia < 0:
            raise InputError(f"probe diameter: expected a finite number >= 0 mm, got {probe_diameter!r}")
        self.probe_diameter = dia
        self.levels = np.ascontiguousarray(levels)
        self.name = name or ""
        self.meta = dict(meta or {})
        self.shape = tuple(int(n) for n in levels.shape)
        self.avoid = self.levels == AVOID
        # The fields live on a grid around the free voxels: their bounding box grown by
        # FIELD_PAD field steps (+1 voxel), reaching outside the volume where needed
        # (outside is avoid).  Every free voxel is on it, so the distances are exact on it.
        self._stride = np.maximum(1, np.rint(FIELD_STEP_MM / self.spacing)).astype(int)
        self._risk_stride = self._stride * np.maximum(1, np.rint(RISK_FIELD_STEP_MM / (self._stride * self.spacing))).astype(int)
        # FIELD_PAD clearance nodes and two risk nodes of padding (+1 voxel)
        margin = np.maximum(FIELD_PAD * self._stride, 2 * self._risk_stride) + 1
        free_lo, free_hi = self._free_box()
        self._origin = free_lo - margin   # voxel index of grid node (0, 0, 0)
        gshape = free_hi + margin + 1 - self._origin
        avoid_g = self._on_grid(self.avoid, True, gshape)
        half = 0.5 * float(self.spacing.min())
        if avoid_g.all():
            sdf = np.full(avoid_g.shape, -float(np.linalg.norm(self.spacing * self.shape)), np.float32)
        else:
            # One exact EDT to the avoid voxels that touch free space (6-neighbours): the
            # nearest avoid voxel of a free voxel is always one of them, so free voxels
            # get their exact distance to 'avoid'; avoid voxels get the distance to
            # that boundary plus the smallest spacing, within one voxel of their exact
            # depth and always negative after the offset.
            boundary = avoid_g & ~ndimage.binary_erosion(avoid_g, border_value=1)
            d = _edt32(~boundary, self.spacing)
            del boundary
            sdf = np.where(avoid_g, np.float32(-half) - d, d - np.float32(half))
            del d
        sdf -= np.float32(0.5 * dia)
        self._clear_p = sdf  # clearance on the grid, float32
        self.obstacle = np.ones(self.shape, bool)
        src, dst = self._overlap(gshape)
        self.obstacle[src] = self._clear_p[dst] <= 0
        for a in (self.levels, self.avoid, self.obstacle, self._clear_p):
            a.setflags(write=False)
        self.timings = {"cspace": time.perf_counter() - t0}

    def _free_box(self):
        """Index bounding box (lo, hi inclusive) of the non-avoid voxels (the centre if none)."""
        lo, hi = [], []
        for ax in range(3):
            other = tuple(a for a in range(3) if a != ax)
            hit = np.flatnonzero(~np.all(self.avoid, axis=other))
            if len(hit) == 0:
                return np.array(self.shape) // 2, np.array(self.shape) // 2
            lo.append(hit[0])
            hi.append(hit[-1])
        return np.array(lo), np.array(hi)

    def _overlap(self, gshape):
        """Slices (volume, grid) of the part of the volume covered by the field grid."""
        lo = np.maximum(self._origin, 0)
        hi = np.minimum(self._origin + gshape, self.shape)
        vol = tuple(slice(a, b) for a, b in zip(lo, hi))
        grid = tuple(slice(a - o, b - o) for a, b, o in zip(lo, hi, self._origin))
        return vol, grid

    def _on_grid(self, array, fill, gshape=None):
        """A per-voxel array on the field grid, ``fill`` where the grid leaves the volume."""
        gshape = self._clear_p.shape if gshape is None else gshape
        out = np.full(tuple(gshape), fill, dtype=array.dtype)
        src, dst = self._overlap(gshape)
        out[dst] = array[src]
        return out

    # ------------------------------------------------------------------ building
    @classmethod
    def from_array(cls, data, affine, *, probe_diameter: float = 2.0, labels=None, name=None, meta=None) -> "Volume":
        """From a 3-D array and its 4×4 affine.

        Parameters
        ----------
        data : array_like of shape (I, J, K)
            Gray values 0..255 (rounded to the six levels), or integer labels when
            ``labels`` is given.
        affine : array_like (4, 4)
            Voxel → world RAS+ mm; no shear.
        probe_diameter : float
            mm.
        labels : dict, str or path, optional
            A label → level table (see :func:`load_label_table`).
        """
        a = np.asarray(data)
        if a.ndim == 4 and a.shape[3] == 1:
            a = a[..., 0]
        if a.ndim != 3:
            raise InputError(f"volume: expected a 3-D volume, got {a.ndim}-D data of shape {a.shape}")
        levels = apply_labels(a, labels) if labels is not None else quantise3d(a)
        return cls(levels, affine, probe_diameter, name=name, meta=meta)

    @classmethod
    def from_nifti(cls, path, *, probe_diameter: float = 2.0, labels=None) -> "Volume":
        """From a NIfTI file (``.nii`` or ``.nii.gz``); world frame from its sform, else qform.

        A 4-D volume (more than one volume in the 4th dimension) is bad input.  A JSON
        sidecar with the same stem (``head.nii.gz`` → ``head.json``) goes to ``meta``.
        """
        import nibabel as nib

        path = os.fspath(path)
        if not os.path.isfile(path):
            raise InputError(f"volume: expected a NIfTI file, got {path!r} (no such file)")
        try:
            img: Any = nib.load(path)
            shape = img.shape
        except Exception as exc:  # nibabel raises many kinds on a bad file
            raise InputError(f"volume: expected a NIfTI file nibabel can read, got {path!r}: {exc}") from None
        if len(shape) == 4 and shape[3] == 1:
            shape = shape[:3]
        if len(shape) != 3:
            raise InputError(f"volume: expected a 3-D NIfTI volume, got shape {tuple(shape)} in {path!r}")
        data = np.asanyarray(img.dataobj).reshape(shape)
        meta = _sidecar(path)
        meta["volume_path"] = path
        return cls.from_array(data, _nifti_affine(img), probe_diameter=probe_diameter, labels=labels,
                              name=os.path.basename(path), meta=meta)

    def with_diameter(self, probe_diameter: float) -> "Volume":
        """The same volume for another probe diameter."""
        return Volume(self.levels, self.affine, probe_diameter, name=self.name, meta=self.meta)

    # ------------------------------------------------------------------ frames
    def voxel_to_world(self, ijk) -> np.ndarray:
        """(…, 3) voxel indices (continuous) → (…, 3) world mm."""
        ijk = np.asarray(ijk, float)
        return ijk @ self.affine[:3, :3].T + self.affine[:3, 3]

    def world_to_voxel(self, xyz) -> np.ndarray:
        """(…, 3) world mm → (…, 3) continuous voxel indices."""
        xyz = np.asarray(xyz, float)
        return xyz @ self._inv[:3, :3].T + self._inv[:3, 3]

    def inside(self, xyz) -> np.ndarray:
        """Whether points lie in the volume's box (voxel cubes' union), (…,) bool."""
        return self._inside_voxel(self.world_to_voxel(xyz))

    def _inside_voxel(self, v):
        """:meth:`inside` of continuous voxel indices ``v`` (NaN: outside)."""
        n = self._shape_f
        return ((v[..., 0] >= -0.5) & (v[..., 0] < n[0] - 0.5) & (v[..., 1] >= -0.5) & (v[..., 1] < n[1] - 0.5)
                & (v[..., 2] >= -0.5) & (v[..., 2] < n[2] - 0.5))

    @cached_property
    def _shape_f(self) -> tuple:
        return tuple(float(k) for k in self.shape)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned box (lo, hi) of the volume's voxel cubes, mm."""
        n = np.asarray(self.shape, float)
        corners = np.array([[a, b, c] for a in (-0.5, n[0] - 0.5) for b in (-0.5, n[1] - 0.5)
                            for c in (-0.5, n[2] - 0.5)])
        w = self.voxel_to_world(corners)
        return w.min(axis=0), w.max(axis=0)

    # ------------------------------------------------------------------ queries
    def _nearest(self, xyz):
        v = self.world_to_voxel(xyz)
        ok = self._inside_voxel(v)
        idx = np.where(ok[..., None], np.rint(v), 0).astype(int)    # (NaN: not ok)
        return ok, idx

    def level_at(self, xyz) -> np.ndarray:
        """Risk level 0..5 of the voxel containing each point (5 outside)."""
        ok, idx = self._nearest(xyz)
        lv = self.levels[idx[..., 0], idx[..., 1], idx[..., 2]]
        return np.where(ok, lv, AVOID)

    def in_avoid(self, xyz) -> np.ndarray:
        """Whether each point lies in a raw (undilated) ``avoid`` voxel, or outside."""
        return self.level_at(xyz) == AVOID

    def is_free(self, xyz) -> np.ndarray:
        """Whether each point's trilinear clearance is positive (free configuration space)."""
        return self.clearance(xyz) > 0

    def _trilinear(self, grid, xyz, pad):
        xyz = np.asarray(xyz, float)
        v = self.world_to_voxel(xyz).reshape(-1, 3) + pad
        if not np.isfinite(v).all():
            v = np.nan_to_num(v, nan=-1e9)
        val = ndimage.map_coordinates(grid, v.T, order=1, mode="nearest", output=np.float64)
        return val.reshape(xyz.shape[:-1]), v

    def clearance(self, xyz) -> np.ndarray:
        """Signed clearance (mm) of points to the dilated avoid set, trilinear.

        The distance from the probe's wall (centre line + diameter/2) to the nearest
        ``avoid`` voxel; negative inside the configuration-space obstacle.  Beyond the
        padded grid it keeps decreasing with the distance outside.
        """
        val, v = self._trilinear(self._clear_p, xyz, -self._origin)
        hi = np.asarray(self._clear_p.shape, float) - 1
        excess = (np.maximum(-v, 0) + np.maximum(v - hi, 0)) * self.spacing
        return val - np.linalg.norm(excess, axis=-1).reshape(val.shape)

    @cached_property
    def _levels_p(self) -> np.ndarray:
        return np.pad(self.levels, 1, constant_values=AVOID)

    def risk(self, xyz) -> np.ndarray:
        """Raw risk 0..1 (trilinear on level/5); 1 outside the volume."""
        val, v = self._trilinear(self._levels_p, xyz, 1)
        return np.where(self._inside_voxel(v - 1).reshape(val.shape), val / AVOID, 1.0)

    # ------------------------------------------------------------------ CasADi fields
    @cached_property
    def _risk_smooth_p(self) -> np.ndarray:
        """Risk smoothed by a Gaussian of RISK_SIGMA_MM, at the field nodes only: one axis
        at a time, filtered then subsampled (the same values as smoothing at full
        resolution and subsampling, at a fraction of the cost on a fine volume)."""
        r = self._on_grid(self.levels.astype(np.float32) / AVOID, np.float32(1.0), self._clear_p.shape)
        for ax in range(3):
            r = ndimage.gaussian_filter1d(r, RISK_SIGMA_MM / self.spacing[ax], axis=ax, mode="nearest",
                                          output=np.float32)
            r = np.ascontiguousarray(np.take(r, np.arange(0, r.shape[ax], self._risk_stride[ax]), axis=ax))
        return r

    def _bspline_coefficients(self, field: np.ndarray, origin, stride, *, at_nodes: bool = False):
        """``(coef, M, b)`` of the cubic B-spline through ``field`` (a box of the field grid
        whose node (0, 0, 0) is voxel ``origin``) subsampled at the field stride:
        coefficients by ``ndimage.spline_filter`` (a recursive filter), padded by one
        reflected node each side, in Fortran order (basis j = -1..n centred on node j,
        knots at the integers -3..n+2); world (x, y, z) mm -> node units u = M x + b."""
        st = np.asarray(stride)
        g = field if at_nodes else field[:: st[0], :: st[1], :: st[2]]
        m = g.shape
        # coefficients padded by one node (reflect), in Fortran order: CasADi wants the
        # first grid axis varying fastest, and the ravel below is then a view, not a copy
        coef = np.empty(tuple(n + 2 for n in m), dtype=np.float64, order="F")
        coef[1:-1, 1:-1, 1:-1] = ndimage.spline_filter(np.asarray(g, np.float64), order=3, mode="mirror")
        for ax in range(3):
            lo: list[Any] = [slice(None)] * 3
            hi: list[Any] = [slice(None)] * 3
            lo[ax], hi[ax] = 0, -1
            src_lo: list[Any] = [slice(None)] * 3
            src_hi: list[Any] = [slice(None)] * 3
            src_lo[ax], src_hi[ax] = 2, -3
            coef[tuple(lo)] = coef[tuple(src_lo)]
            coef[tuple(hi)] = coef[tuple(src_hi)]
        M = self._inv[:3, :3] / st[:, None]
        b = (self._inv[:3, 3] - np.asarray(origin, float)) / st
        return coef, M, b

    def _bspline(self, name: str, field: np.ndarray, origin, stride, *, at_nodes: bool = False):
        """A cubic B-spline through ``field`` (:meth:`_bspline_coefficients`) as a CasADi
        Function of world (x, y, z) mm."""
        return self._bspline_of(name, self._bspline_coefficients(field, origin, stride, at_nodes=at_nodes))

    @staticmethod
    def _bspline_of(name: str, coefficients):
        """The CasADi Function of world (x, y, z) mm of a spline's ``(coef, M, b)``
        (:meth:`_bspline_coefficients`): the coefficients straight into
        ``casadi.Function.bspline``, as in the 2-D configuration space."""
        import casadi as ca

        coef, M, b = coefficients
        # basis j (j = -1..m) is centred on node j: knots at the integers -3..m+2
        knots = [np.arange(-3, n + 1, dtype=float).tolist() for n in coef.shape]
        bs = ca.Function.bspline(name + "_grid", knots, coef.ravel(order="F"), [3, 3, 3], 1, {})
        # world -> field-node units: u = (A^-1 x - origin) / stride
        x = ca.MX.sym("xyz", 3)
        u = ca.mtimes(ca.DM(M), x) + ca.DM(b)
        return ca.Function(name, [x], [bs(u)], ["xyz"], [name])

    def _region_box(self, region):
        """Grid index box [lo, hi) covering a world box plus FIELD_PAD field steps."""
        gshape = np.asarray(self._clear_p.shape)
        if region is None:
            return np.zeros(3, int), gshape
        try:
            lo, hi = (np.asarray(v, float).reshape(3) for v in region)
        except (TypeError, ValueError):
            raise InputError(f"region: expected a world box (lo, hi) of two 3-vectors, got {region!r}") from None
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo)):
            raise InputError(f"region: expected finite lo <= hi, got {lo.tolist()}, {hi.tolist()}")
        corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
        idx = self.world_to_voxel(corners) - self._origin
        st = self._risk_stride  # a multiple of the clearance stride
        margin = (FIELD_PAD + 1) * st
        a = np.clip((np.floor(idx.min(axis=0)).astype(int) - margin) // st * st, 0, gshape - 1)
        a = a // st * st  # on both fields' node lattices
        b = np.clip(np.ceil(idx.max(axis=0)).astype(int) + margin + 1, a + 4 * st, gshape)
        return a, b

    def casadi_fields(self, region=None):
        """CasADi cubic B-spline fields ``(clearance_fn, risk_fn)``, each R³ (world mm) → R.

        ``clearance_fn`` interpolates the signed clearance (mm), ``risk_fn`` the risk
        smoothed by a Gaussian of :data:`RISK_SIGMA_MM` (0..1, 1 outside).  Built once on
        grids of step ≈ :data:`FIELD_STEP_MM` (clearance) and :data:`RISK_FIELD_STEP_MM`
        (risk), never finer than the voxels, padded by
        :data:`FIELD_PAD` nodes of obstacle around the free voxels' bounding box (the
        region a query can reach), and cached on the volume.

        Parameters
        ----------
        region : (lo, hi) of world 3-vectors (mm), optional
            Build the fields only on this box (plus :data:`FIELD_PAD` + 1 field steps),
            e.g. around a warm start: much faster on a large volume.  CasADi's B-splines
            are 0 outside their grid, so a planner using a region must bound its
            variables to it.  Cached per box.
        """
        a, b = self._region_box(region)
        key = (tuple(a), tuple(b))
        cache = self.__dict__.setdefault("_casadi_cache", {})
        if key not in cache:
            import time

            t0 = time.perf_counter()
            box = tuple(slice(i, j) for i, j in zip(a, b))
            origin = self._origin + a
            rst = self._risk_stride
            nodes = tuple(slice(i // k, i // k + -(-(j - i) // k)) for i, j, k in zip(a, b, rst))
            cache[key] = (self._bspline("clearance", self._clear_p[box], origin, self._stride),
                          self._bspline("risk", self._risk_smooth_p[nodes], origin, rst, at_nodes=True))
            self.timings["casadi_fields" if region is None else "casadi_fields_region"] = time.perf_counter() - t0
        return cache[key]

    @property
    def field_step(self) -> np.ndarray:
        """(3,) grid step (mm) of the CasADi clearance field along i, j, k."""
        return self._stride * self.spacing

    @property
    def risk_field_step(self) -> np.ndarray:
        """(3,) grid step (mm) of the CasADi risk field along i, j, k."""
        return self._risk_stride * self.spacing

    # ------------------------------------------------------------------ surface
    def surface_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Brain-surface voxels and inward unit normals, world frame.

        Surface voxels are non-``avoid`` voxels 6-adjacent to the ``avoid`` region that
        is connected to the outside of the volume (not the ventricles).  The normal is
        the normalised world gradient of the clearance field (pointing into the brain).

        Returns
        -------
        points, normals : ndarrays of shape (N, 3)
        """
        if getattr(self, "_surface", None) is None:
            lab, _ = ndimage.label(np.pad(self.avoid, 1, constant_values=True))
            outside = (lab == lab[0, 0, 0])[1:-1, 1:-1, 1:-1]
            near = ndimage.binary_dilation(outside) & ~self.avoid
            ijk = np.argwhere(near)
            c = self._clear_p
            p = ijk - self._origin
            grad = np.stack([(c[tuple((p + e).T)] - c[tuple((p - e).T)]) / (2 * h)
                             for e, h in zip(np.eye(3, dtype=int), self.spacing)], axis=-1)
            # index-space gradient per mm along each axis -> world: rotate by the unit axes
            gw = grad @ self._axes.T
            n = np.linalg.norm(gw, axis=-1, keepdims=True)
            ok = n[:, 0] > 1e-9
            self._surface = (self.voxel_to_world(ijk[ok]), gw[ok] / n[ok])
        return self._surface

    # ------------------------------------------------------------------ checks
    def check_probe(self, probe) -> None:
        """Raise :class:`InputError` unless ``probe`` has this volume's diameter."""
        if abs(probe.diameter - self.probe_diameter) > 1e-9:
            raise InputError(f"probe: expected the volume's diameter {self.probe_diameter:g} mm, "
                             f"got {probe.diameter:g} mm (use volume.with_diameter)")

    def check_query(self, start, target, probe=None, *, entry: bool = True):
        """Check a start pose and a target against this volume; raise :class:`InputError`.

        The start and the target must lie inside the volume; the start not in ``avoid``
        and, for an entry, pointing into the brain (the straight first ``diameter`` mm
        stay out of ``avoid``); the target in free configuration space (clearance > 0).

        Returns
        -------
        (Pose3D, Target3D)
        """
        from .geometry3d import as_pose3d, as_target3d

        start, target = as_pose3d(start), as_target3d(target)
        if probe is not None:
            self.check_probe(probe)
        for what, p, ok in zip(("start", "target"), (start.position, target.position),
                               self.inside(np.array([start.position, target.position]))):
            if not ok:
                lo, hi = self.bounds
                raise InputError(f"{what}: expected a point inside the volume (box {np.round(lo, 1).tolist()} .. "
                                 f"{np.round(hi, 1).tolist()} mm), got {p.tolist()}")
        # the start and, for an entry, the straight first step from it
        step = max(self.probe_diameter, float(self.spacing.max()))
        line = start.position + np.linspace(0.0, step, 9 if entry else 1)[:, None] * start.direction
        hit = self.in_avoid(line)
        if hit[0]:
            raise InputError(f"start: expected a point outside 'avoid', got {start.position.tolist()} inside it")
        if hit.any():
            raise InputError(f"start: expected a direction into the brain, got {start.direction.tolist()}, "
                             f"which leaves through 'avoid' within {step:g} mm")
        if not bool(self.clearance(target.position) > 0):
            what = "inside 'avoid'" if bool(self.in_avoid(target.position)) else "inside the dilated margin of 'avoid'"
            raise InputError(f"target: expected a point in free space, got {target.position.tolist()} {what}")
        return start, target

    def __repr__(self):
        sp = "x".join(f"{h:g}" for h in self.spacing)
        return (f"Volume({self.name or 'array'}: {'x'.join(map(str, self.shape))} voxels of {sp} mm, "
                f"probe {self.probe_diameter:g} mm, free {100 * (1 - self.obstacle.mean()):.0f}%)")
