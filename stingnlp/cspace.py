"""Risk maps and the probe's configuration space.

A risk map is an 8-bit image with six levels (README "Conventions in brief"): 0 accessible, 51 common,
102 careful, 153 warning, 204 dangerous, 255 avoid.  Pixel (row i, column j) has its
centre at world point x = j·res, y = i·res (mm).  Everything outside the image counts
as ``avoid`` (and is dilated like it), so a probe cannot leave the map.

The configuration space dilates ``avoid`` by a disc of radius diameter/2 (every pixel
whose centre lies within diameter/2 of an ``avoid`` pixel centre, by an exact Euclidean
distance transform, so the cost does not grow with the probe) and derives two fields:

* ``clearance`` — signed distance in mm to the boundary of the dilated obstacle
  region: positive in free space, negative inside (penetration depth).  Bilinear
  interpolation of it changes sign on the pixel edges between free and obstacle
  pixels, so ``clearance_at(x, y) > 0`` agrees with the pixel test ``is_free``
  to within a fraction of a pixel at obstacle corners.
* ``risk_smooth`` — the raw risk (level/5, in 0..1) blurred with a Gaussian, for the
  NLP planners' smooth cost.  Reported costs (``Crisk``) use the raw risk.

The validator reads the clearance on the pixels (``clearance_at``, exact); the NLPs read
CasADi cubic B-splines of both fields (``clearance_function``, ``risk_function``,
``fields_function``), built lazily on first use and cached, on the *field grid*: every
``field_step``-th pixel centre, ``field_step`` = ⌊:data:`~stingnlp.fields.FIELD_SPACING_MM`
/ resolution⌋ ≥ 1 — the pixel grid itself for maps of 0.5 mm/px or coarser, about
0.5 mm on finer ones (see :mod:`stingnlp.fields`).  The grid is padded by :data:`PAD`
nodes of obstacle (clearance keeps decreasing outward, risk is 1), because CasADi's
``bspline`` returns 0 outside its grid, which would make leaving the map look free and
risk-less; planners also bound x, y to the map box.

Working arrays are bounded by :data:`MEMORY_BUDGET`: a map (or an upsampling) whose
construction would need more is refused with an :class:`InputError` before anything
is allocated.
"""

from __future__ import annotations

import math
import numbers
import os
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from . import fields as _fields
from .errors import InputError
from .geometry import Pose, PoseLike, Target, TargetLike, as_pose, as_target
from .mapcache import MapCache, cached
from .raster import (  # noqa: F401  (re-exported: the map's pixel operations)
    BYTES_PER_NODE, BYTES_PER_PIXEL, MEMORY_BUDGET, PAD, checked_number, check_budget, dilate, estimate_bytes,
    quantise, signed_clearance,
)

if TYPE_CHECKING:   # pragma: no cover
    from .probe import Probe

LEVEL_NAMES = ("accessible", "common", "careful", "warning", "dangerous", "avoid")
LEVEL_VALUES = (0, 51, 102, 153, 204, 255)
AVOID = 5

#: Standard deviation (mm) of the Gaussian that smooths the risk field for the NLPs.
#: Tried smaller (Dec 2026; the 34 feasible benchmark cases without a long detour, seed 0,
#: raw ∫risk ds against the better of BIT*-risk's two seeds): σ = 1.5 / 0.75 / 0.5 mm gave
#: cases above 1.05× 10 / 5 / 5, the largest ratio 1.40 / 1.32 / 1.17 (axial gen10, a
#: path along a staircase of 1 mm pixels between levels 0 and 1), the median 1.017 /
#: 1.002 / 1.000, the query median 0.048 / 0.052 / 0.061 s (more IPOPT iterations: up to
#: 43), all valid.  Not kept: the field points are about 2 mm apart on the 4 mm mesh, so
#: a sub-millimetre blur is sampled, not integrated (the gain is partly aliasing), and the
#: clearance reward keeps coronal/default at 1.085× whatever σ.
RISK_SIGMA_MM = 1.5

class ConfigurationSpace(MapCache):
    """A risk map together with the configuration space of one probe diameter.

    Build it with :meth:`from_image` or :meth:`from_array`.

    Parameters
    ----------
    levels : ndarray (M, N) uint8
        Risk levels 0..5.
    resolution : float
        mm per pixel, > 0.
    probe_diameter : float
        mm, ≥ 0.
    meta : dict, optional
        The map's sidecar.
    field_spacing : float, optional
        Wanted node spacing (mm) of the NLP fields (default
        :data:`~stingnlp.fields.FIELD_SPACING_MM`; 0 puts them on the pixels).
    memory_budget : int, optional
        Bytes the construction may use (default :data:`MEMORY_BUDGET`).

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
        Raw risk, level/5 (0..1) (computed on first use).
    risk_smooth : ndarray (M, N) float
        Gaussian-smoothed risk on the pixels (computed on first use).
    field_step : int
        Pixels per node of the NLP fields' grid (:attr:`field_grid`); 1 on maps of
        0.5 mm/px or coarser.
    meta : dict
        The map's sidecar (``default_case``, ``cases``, provenance), if any.

    Everything built once per map (the fields above, their interpolants, planners'
    solvers) lives in the map's own cache, :meth:`cache` (see :mod:`stingnlp.mapcache`).
    """

    def __init__(self, levels: np.ndarray, resolution: float = 1.0, probe_diameter: float = 2.0, meta: dict | None = None,
                 *, field_spacing: float | None = None, memory_budget: int | None = None) -> None:
        levels = np.asarray(levels)
        if levels.ndim != 2 or levels.dtype != np.uint8 or levels.max(initial=0) > 5:
            raise InputError("levels: expected a 2-D uint8 array of levels 0..5 (use from_array for gray values)")
        res = checked_number("resolution", resolution, "mm/px")
        dia = checked_number("probe diameter", probe_diameter, "mm", allow_zero=True)
        spacing = (_fields.FIELD_SPACING_MM if field_spacing is None
                   else checked_number("field_spacing", field_spacing, "mm", allow_zero=True))
        check_budget(levels.shape, res, spacing, memory_budget)
        self.levels = levels
        self.resolution = res
        self.probe_diameter = dia
        self.meta = dict(meta or {})
        self._build: dict[str, Any] = {"field_spacing": field_spacing, "memory_budget": memory_budget}
        #: pixels per node of the NLP fields' grid (1: the pixel grid)
        self.field_step = _fields.field_step(res, spacing)
        self.avoid = levels == AVOID
        if self.avoid.all():
            raise InputError("map: expected some free space, got a map that is all 'avoid'")
        # everything outside the image is avoid: dilate and measure on a padded grid
        avoid_p = np.pad(self.avoid, PAD, constant_values=True)
        obst_p = dilate(avoid_p, 0.5 * dia / res)
        del avoid_p
        crop = (slice(PAD, -PAD), slice(PAD, -PAD))
        self.obstacle = obst_p[crop].copy()
        if self.obstacle.all():
            raise InputError(
                f"map: expected free space for a probe of diameter {dia:g} mm, got none after dilation "
                f"(the map is {levels.shape[1] * res:g} x {levels.shape[0] * res:g} mm at {res:g} mm/px)"
            )
        self._padded_clearance = signed_clearance(obst_p, res)
        del obst_p
        self.clearance = self._padded_clearance[crop]
        for a in (self.levels, self.avoid, self.obstacle, self._padded_clearance):
            a.setflags(write=False)

    # ------------------------------------------------------------------ building
    @classmethod
    def from_array(cls, image: ArrayLike, resolution: float = 1.0, probe_diameter: float = 2.0,
                   meta: dict | None = None, **options: Any) -> "ConfigurationSpace":
        """From a 2-D array of gray values 0..255 (rounded to the six levels).

        ``options`` (``field_spacing``, ``memory_budget``) go to the constructor; the
        memory budget is checked before the image is converted.
        """
        res = checked_number("resolution", resolution, "mm/px")
        checked_number("probe diameter", probe_diameter, "mm", allow_zero=True)
        shape = np.shape(image) if isinstance(image, np.ndarray) else None
        if shape is not None and len(shape) >= 2:
            check_budget(shape[:2], res, options.get("field_spacing"), options.get("memory_budget"))
        return cls(quantise(image), res, probe_diameter, meta, **options)

    @classmethod
    def from_image(cls, path: "str | os.PathLike[str]", resolution: float | None = None, probe_diameter: float = 2.0,
                   **options: Any) -> "ConfigurationSpace":
        """From an 8-bit grayscale image file.

        A JSON sidecar with the same stem (``coronal.png`` → ``coronal.json``) is read if
        present; its ``resolution`` is used unless ``resolution`` is given.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise InputError(f"map: expected a path to an image file, got {path!r}")
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise InputError(f"map: expected an image file, got {path!r} (no such file)")
        if resolution is not None:
            checked_number("resolution", resolution, "mm/px")
        checked_number("probe diameter", probe_diameter, "mm", allow_zero=True)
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
            if isinstance(resolution, (bool, np.bool_)) or not isinstance(resolution, numbers.Real):
                raise InputError(f"map sidecar: expected 'resolution' a number > 0 mm/px, got {resolution!r}")
        meta["image_path"] = path
        return cls.from_array(img, resolution, probe_diameter, meta, **options)

    def with_diameter(self, probe_diameter: float) -> "ConfigurationSpace":
        """The same map for another probe diameter."""
        return ConfigurationSpace(self.levels, self.resolution, probe_diameter, self.meta, **self._build)

    def upsampled(self, factor: int) -> "ConfigurationSpace":
        """The same anatomy on a grid ``factor`` times finer (nearest-neighbour levels)."""
        if (isinstance(factor, (bool, np.bool_)) or not isinstance(factor, numbers.Real)
                or not float(factor).is_integer() or factor < 1):
            raise InputError(f"factor: expected an integer >= 1, got {factor!r}")
        f = int(factor)
        h, w = self.shape
        check_budget((h * f, w * f), self.resolution / f, self._build["field_spacing"],
                     self._build["memory_budget"])
        lv = np.repeat(np.repeat(np.asarray(self.levels), f, axis=0), f, axis=1)
        # pixel (i, j) becomes the f×f block from (f·i, f·j): the anatomy shifts by
        # (f − 1)/(2f) of an old pixel towards the origin, less than half a pixel
        meta = dict(self.meta, upsampled=f)
        return ConfigurationSpace(np.ascontiguousarray(lv), self.resolution / f, self.probe_diameter, meta,
                                  **self._build)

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

    def world_to_pixel(self, x: ArrayLike, y: ArrayLike) -> tuple[Any, Any]:
        """World (x, y) in mm to fractional (row, col)."""
        return np.asarray(y, float) / self.resolution, np.asarray(x, float) / self.resolution

    def pixel_to_world(self, row: ArrayLike, col: ArrayLike) -> tuple[Any, Any]:
        """(row, col) to world (x, y) in mm."""
        return np.asarray(col, float) * self.resolution, np.asarray(row, float) * self.resolution

    def inside(self, x: ArrayLike, y: ArrayLike) -> Any:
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
        ok = self.inside(x, y)                  # (False for NaN: every comparison is)
        if ok.all():
            r, c = self._nearest(x, y)
            return grid[r, c]
        r, c = self._nearest(np.where(ok, x, 0.0), np.where(ok, y, 0.0))
        return np.where(ok, grid[r, c], outside)

    # ------------------------------------------------------------------ queries
    def level_at(self, x: ArrayLike, y: ArrayLike) -> Any:
        """Risk level 0..5 of the pixel containing each point (5 outside the map)."""
        return self._lookup(self.levels, x, y, AVOID)

    def risk_at(self, x: ArrayLike, y: ArrayLike) -> Any:
        """Raw risk 0..1 of the pixel containing each point (1 outside the map)."""
        return self._lookup(self.levels, x, y, AVOID) / 5.0

    def is_free(self, x: ArrayLike, y: ArrayLike, *, dilated: bool = True) -> Any:
        """Whether each point lies in a free pixel of the configuration space.

        ``dilated=False`` tests against the raw ``avoid`` pixels instead (the entry rule).
        Points outside the map are never free.
        """
        grid = self.obstacle if dilated else self.avoid
        return ~self._lookup(grid, x, y, True).astype(bool)

    def clearance_at(self, x: ArrayLike, y: ArrayLike) -> Any:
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
    @cached
    def risk(self) -> np.ndarray:
        """Raw risk per pixel, level/5 (0..1), (M, N) float (computed on first use)."""
        r = self.levels / 5.0
        r.setflags(write=False)
        return r

    @cached
    def _padded_risk(self) -> np.ndarray:
        risk = np.pad(self.risk, PAD, constant_values=1.0)
        return ndimage.gaussian_filter(risk, RISK_SIGMA_MM / self.resolution, mode="nearest")

    @cached
    def risk_smooth(self) -> np.ndarray:
        """The raw risk blurred with a Gaussian of σ = :data:`RISK_SIGMA_MM` on the
        pixels, (M, N) float (computed on first use; the NLP's ``risk_function`` samples
        the same blur on the field grid)."""
        r = self._padded_risk[PAD:-PAD, PAD:-PAD]
        r.setflags(write=False)
        return r

    @property
    def field_grid(self) -> tuple[tuple[float, float], float, tuple[int, int]]:
        """The NLP fields' grid: ``((x0, y0), spacing, (rows, cols))`` in mm.

        Nodes at every ``field_step``-th pixel centre, from :data:`PAD` nodes before
        pixel 0 to :data:`PAD` nodes after the last pixel.
        """
        k = self.field_step
        h, w = self.shape
        x0 = -PAD * k * self.resolution
        return (x0, x0), k * self.resolution, ((h - 1) // k + 1 + 2 * PAD, (w - 1) // k + 1 + 2 * PAD)

    def _node_pixels(self):
        k = self.field_step
        _, _, (nr, nc) = self.field_grid
        return k * (np.arange(nr) - PAD), k * (np.arange(nc) - PAD)

    @cached
    def _field_clearance(self) -> np.ndarray:
        """Signed clearance (mm) at the field-grid nodes, (rows, cols): exact samples of
        the pixel clearance (nodes are pixel centres), extrapolated beyond its padding."""
        if self.field_step == 1:
            return self._padded_clearance
        rows, cols = self._node_pixels()
        y, x = np.meshgrid(rows * self.resolution, cols * self.resolution, indexing="ij")
        return self.clearance_at(x, y)

    @cached
    def _field_risk(self) -> np.ndarray:
        """Smoothed risk (0..1) at the field-grid nodes, (rows, cols); outside the map 1."""
        if self.field_step == 1:
            return self._padded_risk
        rows, cols = self._node_pixels()
        sm = _fields.smoothed_on_grid(self.levels, (rows, cols), self.field_step,
                                      RISK_SIGMA_MM / self.resolution, outside=float(AVOID))
        return sm / float(AVOID)

    def field_function(self, name: str, values: np.ndarray) -> Any:
        """A CasADi cubic B-spline ``f([x, y])`` through ``values`` on :attr:`field_grid`.

        Parameters
        ----------
        name : str
        values : ndarray of shape (rows, cols) or (rows, cols, m)
            Field values at the nodes (row = y, col = x), e.g. ``_field_clearance``.
        """
        (x0, y0), h, shape = self.field_grid
        return self._grid_function(name, values, (x0, y0), h, shape)

    def pixel_field_function(self, name: str, values: np.ndarray) -> Any:
        """A CasADi cubic B-spline ``f([x, y])`` through ``values`` given on the pixel
        grid padded by :data:`PAD` pixels, shape (M + 2·PAD, N + 2·PAD) or with a
        trailing channel axis (e.g. :meth:`window_field`)."""
        x0 = -PAD * self.resolution
        h, w = self.shape
        return self._grid_function(name, values, (x0, x0), self.resolution, (h + 2 * PAD, w + 2 * PAD))

    @staticmethod
    def _grid_function(name, values, origin, spacing, shape):
        values = np.asarray(values, float)
        if values.shape[:2] != tuple(shape):
            raise InputError(f"{name}: expected field values of shape {tuple(shape)}, got {values.shape}")
        # fields' axes are (x, y, ...): transpose (row, col) → (col, row)
        return _fields.bspline_function(name, np.swapaxes(values, 0, 1), origin, (spacing, spacing))

    @cached
    def clearance_function(self) -> Any:
        """CasADi cubic B-spline ``f([x, y]) -> clearance`` in mm on the field grid (cached)."""
        return self.field_function("clearance", self._field_clearance)

    @cached
    def fields_function(self) -> Any:
        """CasADi cubic B-spline ``f([x, y]) -> [clearance, smoothed risk]`` on the field
        grid (cached); one evaluation of both fields for the NLPs."""
        (x0, y0), h, _ = self.field_grid
        return _fields.bspline_function_of("fields", self._fields_spline[0], (x0, y0), (h, h))

    @cached
    def fields_data(self) -> Any:
        """The numpy evaluator of :attr:`fields_function`'s values, gradients and
        Hessians (:class:`~stingnlp.fields.SplineTaylor`; the NLPs' Taylor data, cached)."""
        return _fields.SplineTaylor([self._fields_spline])

    @cached
    def _fields_spline(self) -> tuple:
        """``(coef, M, b)`` of the [clearance, smoothed risk] spline on the field grid,
        shared by :attr:`fields_function` and :attr:`fields_data` (cached)."""
        (x0, y0), h, _ = self.field_grid
        values = np.stack([self._field_clearance, self._field_risk], axis=-1)
        return _fields.bspline_coefficients(np.swapaxes(values, 0, 1), (x0, y0), (h, h))

    @cached
    def risk_function(self) -> Any:
        """CasADi cubic B-spline ``f([x, y]) -> smoothed risk`` 0..1 on the field grid (cached)."""
        return self.field_function("risk", self._field_risk)

    def window_field(self, dc: float, sigma: float | None = None) -> np.ndarray:
        """O(x, y) of the thesis' eq. 3.4 on the pixel grid padded by :data:`PAD`.

        The configuration-space obstacle image I (1 obstacle, 0 free; outside the map is
        obstacle) correlated with a Gaussian G of standard deviation ``sigma`` (default
        Dc/2) truncated to the (2Dc+1)×(2Dc+1) window and normalised to sum 1, so O is the
        Gaussian-weighted obstacle fraction of the window around a point, 0..1.  G is
        separable, so two 1-D correlations compute it.

        Parameters
        ----------
        dc : float
            Window half width Dc in mm.
        sigma : float, optional
            Standard deviation in mm (default ``dc / 2``).

        Returns
        -------
        ndarray of shape (M + 2·PAD, N + 2·PAD)
        """
        res = self.resolution
        r = max(1, int(round(dc / res)))
        sig = (sigma if sigma is not None else 0.5 * dc) / res
        g1 = np.exp(-0.5 * (np.arange(-r, r + 1) / sig) ** 2)
        g1 /= g1.sum()
        img = np.pad(np.asarray(self.obstacle, float), PAD + r, constant_values=1.0)
        O = ndimage.correlate1d(img, g1, axis=0, mode="constant", cval=1.0)
        O = ndimage.correlate1d(O, g1, axis=1, mode="constant", cval=1.0)
        return np.clip(O[r:-r, r:-r], 0.0, 1.0)

    # ------------------------------------------------------------------ query checks
    def check_query(self, start: PoseLike, target: TargetLike, probe: "Probe | None" = None, *,
                    entry: bool = True) -> tuple[Pose, Target]:
        """Check a start pose and a target against this map; raise :class:`InputError`.

        The start must lie on a pixel that is not ``avoid``; for an entry (``entry=True``)
        its heading must also point into the brain: the straight entry over the first
        ``diameter`` mm stays out of ``avoid`` (the dilated margin is waived there,
        README "Conventions in brief").  ``entry=False`` is for a tip already inside the tissue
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

    def check_probe(self, probe: "Probe") -> None:
        """Raise :class:`InputError` unless ``probe`` has this space's diameter: the
        dilation (and so every collision test) is only right for that diameter."""
        if abs(probe.diameter - self.probe_diameter) > 1e-9:
            raise InputError(
                f"probe: expected the configuration space's diameter {self.probe_diameter:g} mm, "
                f"got {probe.diameter:g} mm (use cspace.with_diameter)"
            )

    def __repr__(self) -> str:
        h, w = self.shape
        return (f"ConfigurationSpace({h}x{w} px, {self.resolution:g} mm/px, probe {self.probe_diameter:g} mm, "
                f"free {100 * (1 - self.obstacle.mean()):.0f}%)")


def read_sidecar(image_path: "str | os.PathLike[str]") -> dict:
    """The JSON sidecar of a map image (same stem, ``.json``), checked, or ``{}``
    (see :mod:`stingnlp.sidecar`)."""
    from .sidecar import read_sidecar as _read_checked

    return _read_checked(image_path)
