"""Pixel operations of a risk map: levels, dilation, signed clearance, memory budget.

Dimension-agnostic where OpenCV allows; :class:`stingnlp.cspace.ConfigurationSpace`
composes them.
"""

from __future__ import annotations

import math
import numbers
import os

import cv2
import numpy as np

from . import fields as _fields
from .errors import InputError

#: Pixels of obstacle padding around the map (and nodes around the NLP fields' grid).
PAD = 12

#: Bytes a configuration space may use while it is built and planned on (2 GiB); the
#: environment variable ``STINGNLP_MEMORY_BUDGET`` (bytes) or the ``memory_budget``
#: argument overrides it.  Maps needing more are refused before allocating.
MEMORY_BUDGET = 2 * 2 ** 30

#: Peak bytes per (padded) pixel of building a configuration space and planning on it:
#: levels and masks (1 B each), two float32 distance transforms, the float64
#: clearance; then the planners' per-pixel arrays (RG-RRT's free-pixel sampler).
#: Measured on the 4000² map (``benchmarks/scaling.py``): 15.5 B/px for the build
#: (tracemalloc), 25 B/px peak RSS growth end to end; rounded up.
BYTES_PER_PIXEL = 32

#: Bytes per field-grid node and channel of a CasADi B-spline while it is built (the
#: Python list of coefficients and CasADi's copies: 190 B measured by RSS).
BYTES_PER_NODE = 200

#: Radii (px) below which the dilation is exactly the disc {i² + j² ≤ r²}: the float32
#: distance transform separates √n from √(n+1) up to n ≈ 4·10⁶.
_EXACT_RADIUS_PX = 2000.0


def checked_number(name: str, value, unit: str, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (≥ 0 with ``allow_zero``); booleans and strings
    are not numbers."""
    bound = ">= 0" if allow_zero else "> 0"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(f"{name}: expected a number {bound} {unit}, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{name}: expected a finite number {bound} {unit}, got {value!r}")
    return v


def _budget(memory_budget) -> int:
    if memory_budget is not None:
        return int(checked_number("memory_budget", memory_budget, "bytes"))
    env = os.environ.get("STINGNLP_MEMORY_BUDGET")
    if env is None:
        return MEMORY_BUDGET
    value: object
    try:
        value = float(env)
    except ValueError:
        value = env
    return int(checked_number("STINGNLP_MEMORY_BUDGET", value, "bytes"))


def estimate_bytes(shape, resolution: float, field_spacing: float | None = None) -> int:
    """Peak working memory (bytes) of building a configuration space of ``shape`` pixels
    and its NLP fields, without allocating anything.

    Parameters
    ----------
    shape : (int, int)
        Rows and columns of the map.
    resolution : float
        mm per pixel.
    field_spacing : float, optional
        Wanted field-grid spacing in mm (default :data:`~stingnlp.fields.FIELD_SPACING_MM`).
    """
    h, w = (int(n) for n in shape)
    pixels = (h + 2 * PAD) * (w + 2 * PAD)
    spacing = (_fields.FIELD_SPACING_MM if field_spacing is None
               else checked_number("field_spacing", field_spacing, "mm", allow_zero=True))
    k = _fields.field_step(checked_number("resolution", resolution, "mm/px"), spacing)
    nodes = ((h - 1) // k + 1 + 2 * PAD) * ((w - 1) // k + 1 + 2 * PAD)
    return pixels * BYTES_PER_PIXEL + 2 * nodes * BYTES_PER_NODE


def check_budget(shape, resolution: float, field_spacing: float | None = None, memory_budget=None) -> None:
    """Raise :class:`InputError` if :func:`estimate_bytes` exceeds the memory budget."""
    need = estimate_bytes(shape, resolution, field_spacing)
    budget = _budget(memory_budget)
    if need > budget:
        h, w = (int(n) for n in shape)
        raise InputError(
            f"map: expected a configuration space within the memory budget of {budget / 2**30:.3g} GiB, "
            f"got {h}x{w} px needing about {need / 2**30:.3g} GiB (use a coarser map or resolution, or pass "
            f"memory_budget= / set STINGNLP_MEMORY_BUDGET in bytes)"
        )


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
    try:
        img = np.asarray(image)
    except (ValueError, TypeError) as exc:
        raise InputError(f"map: expected a rectangular 2-D array of gray values, got {type(image).__name__} "
                         f"that numpy cannot make an array of ({exc})") from None
    if img.dtype == object:
        raise InputError(f"map: expected a rectangular 2-D array of numbers, got {type(image).__name__} "
                         "of mixed or ragged items")
    if img.ndim == 3 and img.shape[2] in (3, 4):
        raise InputError(f"map: expected a 2-D grayscale image, got shape {img.shape} (colour?)")
    if img.ndim != 2:
        raise InputError(f"map: expected a 2-D array, got shape {img.shape}")
    if img.size == 0 or min(img.shape) < 2:
        raise InputError(f"map: expected a non-empty image of at least 2x2 pixels, got shape {img.shape}")
    if (not np.issubdtype(img.dtype, np.number) or np.issubdtype(img.dtype, np.complexfloating)
            or img.dtype == np.bool_):
        raise InputError(f"map: expected numeric gray values, got dtype {img.dtype}")
    if np.issubdtype(img.dtype, np.integer):
        lo, hi = int(img.min()), int(img.max())
        if lo < 0 or hi > 255:
            raise InputError(f"map: expected gray values in 0..255, got {lo}..{hi}")
        # rint(v / 51) for integers: no ties (51·k + 25.5 is never an integer)
        return ((img.astype(np.uint16) + 25) // 51).astype(np.uint8)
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


def dilate(avoid: np.ndarray, radius_px: float) -> np.ndarray:
    """Pixels whose centre lies within ``radius_px`` of an ``avoid`` pixel centre.

    The same set as a dilation by the disc {i² + j² ≤ r²}, computed by thresholding an
    exact Euclidean distance transform (OpenCV's ``DIST_MASK_PRECISE``, Felzenszwalb's
    algorithm), so time and memory do not depend on the radius.  Squared distances are
    integers; below :data:`_EXACT_RADIUS_PX` the float32 transform tells them apart,
    so the comparison with r² + 1e-9 is exact.

    Parameters
    ----------
    avoid : ndarray (M, N) bool
        Must contain at least one True.
    radius_px : float
        Radius in pixels, ≥ 0.
    """
    if radius_px < 1.0:
        return avoid.copy()
    d = cv2.distanceTransform((~avoid).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if radius_px < _EXACT_RADIUS_PX:
        # squared distances are integers n: n ≤ n_max ⇔ d below the midpoint of √n_max
        # and √(n_max + 1), a gap wider than the float32 rounding of d while r < 2000
        n_max = math.floor(radius_px * radius_px + 1e-9)
        return d <= np.float64(0.5 * (math.sqrt(n_max) + math.sqrt(n_max + 1)))
    return d <= radius_px * (1 + 1e-6)


def signed_clearance(obstacle: np.ndarray, res: float) -> np.ndarray:
    """Signed distance (mm) to the edge between obstacle and free pixels."""
    d = cv2.distanceTransform((~obstacle).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d_obst = cv2.distanceTransform(obstacle.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    # distance from a pixel centre to the nearest centre of the other kind, less half
    # a pixel: ±0.5 px on either side of an edge, so the zero crossing is the edge
    # (in place, float32 as before, to keep the peak memory down).
    np.subtract(d, 0.5, out=d)
    np.subtract(d_obst, 0.5, out=d_obst)
    np.negative(d_obst, out=d_obst)
    np.copyto(d, d_obst, where=obstacle)
    del d_obst
    out = d.astype(float)
    out *= res
    return out
