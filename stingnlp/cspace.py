"""Risk maps and the probe's configuration space.

A risk map is an 8-bit image with six levels (CONVENTIONS): 0 accessible, 51 common,
102 careful, 153 warning, 204 dangerous, 255 avoid.  Pixel (row i, column j) has its
centre at world point x = j·res, y = i·res (mm).  Everything outside the image counts
as ``avoid`` (and is dilated like it), so a probe cannot leave the map.

The configuration space dilates ``avoid`` by a disc of radius diameter/2 and derives
two fields on the pixel grid:

* ``clearance`` — signed distance in mm to the boundary of the dilated obstacle
  region: positive in free space, negative inside (penetration depth).  Bilinear
  interpolation of it changes sign on the pixel edges between free and obstacle
  pixels, so ``clearance_at(x, y) > 0`` agrees with the pixel test ``is_free``
  to within a fraction of a pixel at obstacle corners.
* ``risk_smooth`` — the raw risk (level/5, in 0..1) blurred with a Gaussian, for the
  NLP planners' smooth cost.  Reported costs (``Crisk``) use the raw risk.

The CasADi cubic B-spline interpolants of both fields (``clearance_function``,
``risk_function``) are built lazily on first use (a few milliseconds) and cached.  They are built on a grid
padded by :data:`PAD` pixels of obstacle (clearance keeps decreasing outward, risk is
1), because CasADi's ``bspline`` returns 0 outside its grid, which would make leaving
the map look free and risk-less; planners also bound x, y to the map box.
"""

from __future__ import annotations

import math
import os
from functools import cached_property

import cv2
import numpy as np
from scipy import ndimage

from .errors import InputError
from .geometry import Pose, Target, as_pose, as_target

LEVEL_NAMES = ("accessible", "common", "careful", "warning", "dangerous", "avoid")
LEVEL_VALUES = (0, 51, 102, 153, 204, 255)
AVOID = 5

#: Pixels of obstacle padding around the grid of the CasADi interpolants.
PAD = 12

#: Standard deviation (mm) of the Gaussian that smooths the risk field for the NLPs.
RISK_SIGMA_MM = 1.5


def quantise(image) -> np.ndarray:
    """Round an 8-bit risk image to its six levels.

    Parameters
    ----------
    image : array_like of shape (M, N)
        Gray values in 0..255.

    Returns
    -------
    levels : ndarray of shape (M, N), dtype uint8
        Level 0..5 per pixel (value / 51, rounded to the nearest level).
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        raise InputError(f"map: expected a 2-D grayscale image, got shape {img.shape} (colour?)")
    if img.ndim != 2:
        raise InputError(f"map: expected a 2-D array, got shape {img.shape}")
    if img.size == 0 or min(img.shape) < 2:
        raise InputError(f"map: expected a non-empty image of at least 2x2 pixels, got shape {img.shape}")
    if not np.issubdtype(img.dtype, np.number) or np.issubdtype(img.dtype, np.complexfloating):
        raise InputError(f"map: expected numeric gray values, got dtype {img.dtype}")
    is_float = np.issubdtype(img.dtype, np.floating)
    img = img.astype(float)
    if not np.all(np.isfinite(img)):
        raise InputError("map: expected finite gray values, got NaN or inf")
    if is_float and img.max() <= 1.0 and np.any(img != np.round(img)):
        raise InputError("map: expected gray values 0..255, got floats in 0..1 "
                         "(an image read by matplotlib? multiply by 255)")
    if img.min() < 0 or img.max() > 255:
        raise InputError(f"map: expected gray values in 0..255, got {img.min():g}..{img.max():g}")
    return np.clip(np.rint(img / 51.0), 0, 5).astype(np.uint8)


def _disc(radius_px: float) -> np.ndarray:
    r = int(math.floor(radius_px + 1e-9))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return ((xx * xx + yy * yy) <= radius_px * radius_px + 1e-9).astype(np.uint8)


def _signed_clearance(obstacle: np.ndarray, res: float) -> np.ndarray:
    """Signed distance (mm) to the edge between obstacle and free pixels."""
    free = (~obstacle).astype(np.uint8)
    d_free = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d_obst = cv2.distanceTransform(obstacle.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    # distance from a pixel centre to the nearest centre of the other kind, less half
    # a pixel: ±0.5 px on either side of an edge, so the zero crossing is the edge.
    return np.where(obstacle, -(d_obst - 0.5), d_free - 0.5).astype(float) * res


class ConfigurationSpace:
    """A risk map together with the configuration space of one probe diameter.

    Build it with :meth:`from_image` or :meth:`from_array`.

    Attributes
    ----------
    levels : ndarray (M, N) uint8
        Risk level 0..5 per pixel.
    resolution : float
        mm per pixel.
    probe_diameter : float
        mm; ``avoid`` is dilated by a disc of radius diameter/2.
    avoid : ndarray (M, N) bool
        Raw ``avoid`` pixels.
    obstacle : ndarray (M, N) bool
        Dilated ``avoid`` (the configuration-space obstacle).
    clearance : ndarray (M, N) float
        Signed clearance in mm (positive free, negative inside).
    risk : ndarray (M, N) float
        Raw risk, level/5 (0..1).
    risk_smooth : ndarray (M, N) float
        Gaussian-smoothed risk for the NLP cost.
    meta : dict
        The map's sidecar (``default_case``, ``cases``, provenance), if any.
    """

    def __init__(self, levels, resolution: float = 1.0, probe_diameter: float = 2.0, meta: dict | None = None):
        levels = np.asarray(levels)
        if levels.ndim != 2 or levels.dtype != np.uint8 or levels.max(initial=0) > 5:
            raise InputError("levels: expected a 2-D uint8 array of levels 0..5 (use from_array for gray values)")
        res = float(resolution)
        if not math.isfinite(res) or res <= 0:
            raise InputError(f"resolution: expected a finite number > 0 mm/px, got {resolution!r}")
        dia = float(probe_diameter)
        if not math.isfinite(dia) or dia < 0:
            raise InputError(f"probe diameter: expected a finite number >= 0 mm, got {probe_diameter!r}")
        self.levels = levels
        self.resolution = res
        self.probe_diameter = dia
        self.meta = dict(meta or {})
        self.avoid = levels == AVOID
        if self.avoid.all():
            raise InputError("map: expected some free space, got a map that is all 'avoid'")
        # everything outside the image is avoid: dilate and measure on a padded grid
        radius_px = 0.5 * dia / res
        avoid_p = np.pad(self.avoid, PAD, constant_values=True)
        if radius_px >= 0.5:
            obst_p = cv2.dilate(avoid_p.astype(np.uint8), _disc(radius_px)).astype(bool)
        else:
            obst_p = avoid_p
        crop = (slice(PAD, -PAD), slice(PAD, -PAD))
        self.obstacle = obst_p[crop].copy()
        if self.obstacle.all():
            raise InputError(
                f"map: expected free space for a probe of diameter {dia:g} mm, got none after dilation"
            )
        self._padded_clearance = _signed_clearance(obst_p, res)
        self.clearance = self._padded_clearance[crop].copy()
        self.risk = levels.astype(float) / 5.0
        self.risk_smooth = self._padded_risk[crop].copy()
        for a in (self.levels, self.avoid, self.obstacle, self.clearance, self.risk, self.risk_smooth):
            a.setflags(write=False)

    # ------------------------------------------------------------------ building
    @classmethod
    def from_array(cls, image, resolution: float = 1.0, probe_diameter: float = 2.0, meta=None):
        """From a 2-D array of gray values 0..255 (rounded to the six levels)."""
        return cls(quantise(image), resolution, probe_diameter, meta)

    @classmethod
    def from_image(cls, path, resolution: float | None = None, probe_diameter: float = 2.0):
        """From an 8-bit grayscale image file.

        A JSON sidecar with the same stem (``coronal.png`` → ``coronal.json``) is read if
        present; its ``resolution`` is used unless ``resolution`` is given.
        """
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise InputError(f"map: expected an image file, got {path!r} (no such file)")
        img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(f"map: expected an image OpenCV can read, got unreadable file {path!r}")
        if img.ndim == 3:
            chans = img[..., :3]
            if not (np.all(chans == chans[..., :1])):
                raise InputError(f"map: expected a grayscale image, got colour image {path!r}")
            img = chans[..., 0]
        if img.dtype != np.uint8:
            raise InputError(f"map: expected an 8-bit image, got dtype {img.dtype} in {path!r}")
        meta = read_sidecar(path)
        if resolution is None:
            resolution = meta.get("resolution", 1.0)
        meta["image_path"] = path
        return cls.from_array(img, resolution, probe_diameter, meta)

    def with_diameter(self, probe_diameter: float) -> "ConfigurationSpace":
        """The same map for another probe diameter."""
        return ConfigurationSpace(self.levels, self.resolution, probe_diameter, self.meta)

    def upsampled(self, factor: int) -> "ConfigurationSpace":
        """The same anatomy on a grid ``factor`` times finer (nearest-neighbour levels)."""
        f = int(factor)
        if f < 1:
            raise InputError(f"factor: expected an integer >= 1, got {factor!r}")
        lv = np.repeat(np.repeat(np.asarray(self.levels), f, axis=0), f, axis=1)
        # pixel (i, j) becomes the f×f block from (f·i, f·j): the anatomy shifts by
        # (f − 1)/(2f) of an old pixel towards the origin, less than half a pixel
        meta = dict(self.meta, upsampled=f)
        return ConfigurationSpace(np.ascontiguousarray(lv), self.resolution / f, self.probe_diameter, meta)

    # ------------------------------------------------------------------ frames
    @property
    def shape(self) -> tuple[int, int]:
        return self.levels.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World box (xmin, xmax, ymin, ymax) covered by the pixels' squares, in mm."""
        h, w = self.shape
        r = self.resolution
        return (-0.5 * r, (w - 0.5) * r, -0.5 * r, (h - 0.5) * r)

    def world_to_pixel(self, x, y):
        """World (x, y) in mm to fractional (row, col)."""
        return np.asarray(y, float) / self.resolution, np.asarray(x, float) / self.resolution

    def pixel_to_world(self, row, col):
        """(row, col) to world (x, y) in mm."""
        return np.asarray(col, float) * self.resolution, np.asarray(row, float) * self.resolution

    def inside(self, x, y):
        """Whether points lie within the map's box."""
        xmin, xmax, ymin, ymax = self.extent
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        return (x >= xmin) & (x < xmax) & (y >= ymin) & (y < ymax)

    def _nearest(self, x, y):
        row, col = self.world_to_pixel(x, y)
        return np.rint(row).astype(int), np.rint(col).astype(int)

    def _lookup(self, grid, x, y, outside):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        ok = self.inside(x, y) & np.isfinite(x) & np.isfinite(y)
        r, c = self._nearest(np.where(ok, x, 0.0), np.where(ok, y, 0.0))
        return np.where(ok, grid[r, c], outside)

    # ------------------------------------------------------------------ queries
    def level_at(self, x, y):
        """Risk level 0..5 of the pixel containing each point (5 outside the map)."""
        return self._lookup(self.levels, x, y, AVOID)

    def risk_at(self, x, y):
        """Raw risk 0..1 of the pixel containing each point (1 outside the map)."""
        return self._lookup(self.risk, x, y, 1.0)

    def is_free(self, x, y, *, dilated: bool = True):
        """Whether each point lies in a free pixel of the configuration space.

        ``dilated=False`` tests against the raw ``avoid`` pixels instead (the entry rule).
        Points outside the map are never free.
        """
        grid = self.obstacle if dilated else self.avoid
        return ~self._lookup(grid, x, y, True).astype(bool)

    def clearance_at(self, x, y):
        """Bilinearly interpolated signed clearance in mm (negative outside the map)."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        row, col = self.world_to_pixel(x, y)
        h, w = self.shape
        val = ndimage.map_coordinates(self._padded_clearance, [np.ravel(row) + PAD, np.ravel(col) + PAD],
                                      order=1, mode="nearest")
        val = val.reshape(np.shape(row))
        # beyond the padded grid keep decreasing with the distance to the map box
        dr = np.maximum(np.maximum(-row - PAD, row - (h - 1 + PAD)), 0)
        dc = np.maximum(np.maximum(-col - PAD, col - (w - 1 + PAD)), 0)
        return val - np.hypot(dr, dc) * self.resolution

    # ------------------------------------------------------------------ fields for NLPs
    @cached_property
    def _padded_risk(self) -> np.ndarray:
        risk = np.pad(self.risk, PAD, constant_values=1.0)
        return ndimage.gaussian_filter(risk, RISK_SIGMA_MM / self.resolution, mode="nearest")

    def _interpolant(self, name: str, field: np.ndarray):
        """A cubic B-spline through ``field`` on the padded grid, as a CasADi Function.

        The interpolating coefficients come from ``scipy.ndimage.spline_filter`` (a
        recursive filter, milliseconds) and go straight into ``casadi.Function.bspline``;
        ``casadi.interpolant(..., "bspline")`` solves the same fit as a sparse linear
        system and takes about 0.5 s on a 170×190 grid.
        """
        import casadi as ca

        fields = field if field.ndim == 3 else field[..., None]
        coef = np.stack([np.pad(ndimage.spline_filter(f, order=3, mode="mirror"), 1, mode="reflect")
                         for f in np.moveaxis(fields, -1, 0)], axis=-1)
        h, w = field.shape[:2]
        r = self.resolution
        # basis j (j = -1..n) is centred on grid node j: knots at (j - 2)·r - PAD·r
        kx = ((np.arange(-3, w + 3) - PAD) * r).tolist()
        ky = ((np.arange(-3, h + 3) - PAD) * r).tolist()
        # CasADi wants the first grid axis (x = column) varying fastest: C-order ravel
        return ca.Function.bspline(name, [kx, ky], coef.ravel(order="C").tolist(), [3, 3], coef.shape[-1], {})

    @cached_property
    def clearance_function(self):
        """CasADi cubic B-spline ``f([x, y]) -> clearance`` in mm (cached)."""
        return self._interpolant("clearance", self._padded_clearance)

    @cached_property
    def fields_function(self):
        """CasADi cubic B-spline ``f([x, y]) -> [clearance, smoothed risk]`` (cached);
        one evaluation of both fields for the NLPs."""
        return self._interpolant("fields", np.stack([self._padded_clearance, self._padded_risk], axis=-1))

    @cached_property
    def risk_function(self):
        """CasADi cubic B-spline ``f([x, y]) -> smoothed risk`` 0..1 (cached)."""
        return self._interpolant("risk", self._padded_risk)

    # ------------------------------------------------------------------ query checks
    def check_query(self, start, target, probe=None, *, entry: bool = True) -> tuple[Pose, Target]:
        """Check a start pose and a target against this map; raise :class:`InputError`.

        The start must lie on a pixel that is not ``avoid``; for an entry (``entry=True``)
        its heading must also point into the brain: the straight entry over the first
        ``diameter`` mm stays out of ``avoid`` (the dilated margin is waived there,
        CONVENTIONS).  ``entry=False`` is for a tip already inside the tissue
        (replanning).  The target must be in free space of the dilated configuration
        space.
        """
        start = as_pose(start)
        target = as_target(target)
        if probe is not None:
            self.check_probe(probe)
        for name, p in (("start", start), ("target", target)):
            if not bool(self.inside(p.x, p.y)):
                xmin, xmax, ymin, ymax = self.extent
                raise InputError(
                    f"{name}: expected a point inside the map x in [{xmin:g}, {xmax:g}), y in [{ymin:g}, {ymax:g}) mm, "
                    f"got ({p.x:g}, {p.y:g})"
                )
        if not bool(self.is_free(start.x, start.y, dilated=False)):
            raise InputError(f"start: expected a point outside 'avoid', got ({start.x:g}, {start.y:g}) inside it")
        step = max(self.probe_diameter, self.resolution)
        s = np.linspace(0.0, step, 9)
        ex = start.x + s * math.cos(start.theta)
        ey = start.y + s * math.sin(start.theta)
        if entry and not np.all(self.is_free(ex, ey, dilated=False)):
            raise InputError(
                f"start: expected a heading into the brain, got θ={start.theta:g} rad, which leaves "
                f"through 'avoid' within {step:g} mm"
            )
        if not bool(self.is_free(target.x, target.y)):
            what = "inside 'avoid'" if not self.is_free(target.x, target.y, dilated=False) else "inside the dilated margin of 'avoid'"
            raise InputError(f"target: expected a point in free space, got ({target.x:g}, {target.y:g}) {what}")
        return start, target

    def check_probe(self, probe) -> None:
        """Raise :class:`InputError` unless ``probe`` has this space's diameter: the
        dilation (and so every collision test) is only right for that diameter."""
        if abs(probe.diameter - self.probe_diameter) > 1e-9:
            raise InputError(
                f"probe: expected the configuration space's diameter {self.probe_diameter:g} mm, "
                f"got {probe.diameter:g} mm (use cspace.with_diameter)"
            )

    def __repr__(self):
        h, w = self.shape
        return (f"ConfigurationSpace({h}x{w} px, {self.resolution:g} mm/px, probe {self.probe_diameter:g} mm, "
                f"free {100 * (1 - self.obstacle.mean()):.0f}%)")


def read_sidecar(image_path) -> dict:
    """The JSON sidecar of a map image (same stem, ``.json``), checked, or ``{}``
    (see :mod:`stingnlp.sidecar`)."""
    from .sidecar import read_sidecar as _read_checked

    return _read_checked(image_path)
