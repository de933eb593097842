"""Smooth fields on regular grids for the NLPs, and their CasADi B-splines.

Dimension-generic: a field is an array whose axis k is the grid's k-th world coordinate,
with node ``i_k`` at ``origin[k] + i_k · spacing[k]`` (mm), optionally with a trailing
axis of channels.  2-D maps (:mod:`stingnlp.cspace`) pass their (row, col) arrays
transposed to (x, y); a 3-D volume passes (x, y, z) or its voxel axes the same way.

Why a grid coarser than the pixels (``python benchmarks/scaling.py``): the NLPs only
read the fields through cubic B-splines between mesh points ~2 mm apart, the risk is
smoothed with σ = 1.5 mm (:data:`stingnlp.cspace.RISK_SIGMA_MM`) and the hard
clearance constraint has a 0.3 mm margin checked afterwards by the exact validator on
the pixels; a field built at image resolution over a 4000² map holds 16 M nodes per
channel and took two minutes and gigabytes to hand to CasADi for detail nobody reads.
:func:`field_step` picks the grid (an integer multiple of the pixel, so nodes stay on
pixel centres and a 1 mm map keeps its pixel grid exactly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from scipy import ndimage

#: Node spacing (mm) the NLP fields aim for on maps finer than it: a quarter of the
#: default 2 mm probe, a third of the risk smoothing σ, well inside the 0.3 mm + mesh
#: refinement the NLP uses against the exact validator.
FIELD_SPACING_MM = 0.5


def field_step(resolution: float, target: float = FIELD_SPACING_MM) -> int:
    """Pixels per field node: the largest integer k ≥ 1 with k · resolution ≤ ``target``.

    Parameters
    ----------
    resolution : float
        mm per pixel (voxel).
    target : float
        Wanted node spacing in mm (:data:`FIELD_SPACING_MM`).

    Returns
    -------
    int
        1 for maps of ``resolution`` ≥ ``target`` (fields on the pixel grid).
    """
    return max(1, int(math.floor(target / resolution + 1e-9)))


def bspline_function(name: str, values: np.ndarray, origin: Sequence[float], spacing: Sequence[float]):
    """The cubic B-spline interpolating ``values`` on a regular grid, as a CasADi Function.

    Parameters
    ----------
    name : str
        Name of the CasADi Function.
    values : ndarray of shape (n_0, ..., n_{d-1}) or (n_0, ..., n_{d-1}, m)
        Field values at the grid nodes; axis k is the k-th input coordinate; an extra
        trailing axis holds m channels (``d = len(origin)`` tells them apart).
    origin : sequence of d floats
        World coordinates (mm) of node (0, ..., 0).
    spacing : sequence of d floats
        Node spacing (mm) along each axis, > 0.

    Returns
    -------
    casadi.Function
        ``f(p) -> v`` with ``p`` a d-vector (mm) and ``v`` the m values; it interpolates
        the nodes exactly (to rounding) and is 0 beyond three knots outside the grid,
        so callers pad their fields (e.g. with obstacle) and bound the query box.

    Notes
    -----
    The interpolating coefficients come from ``scipy.ndimage.spline_filter`` (a
    recursive filter, milliseconds, mirror boundary) and go straight into
    ``casadi.Function.bspline``; ``casadi.interpolant(..., "bspline")`` solves the same
    fit as a sparse linear system (about 0.5 s on a 170×190 grid).
    """
    import casadi as ca

    values = np.asarray(values, float)
    d = len(origin)
    if len(spacing) != d or values.ndim not in (d, d + 1) or d < 1:
        raise ValueError(f"bspline_function: expected {d}-D values (+ channels) and {d} spacings, "
                         f"got values of shape {values.shape} and {len(spacing)} spacings")
    chans = values if values.ndim == d + 1 else values[..., None]
    # basis j (j = -1..n) is centred on node j: one reflected coefficient each side
    coef = np.stack([np.pad(_spline_coefficients(c), 1, mode="reflect") for c in np.moveaxis(chans, -1, 0)],
                    axis=-1)
    knots = [(o + np.arange(-3, n + 3) * h).tolist() for o, h, n in zip(origin, spacing, values.shape[:d])]
    # CasADi wants channels fastest, then input 0, then input 1, ...
    order = coef.transpose(tuple(range(d - 1, -1, -1)) + (d,))
    return ca.Function.bspline(name, knots, order.ravel().tolist(), [3] * d, coef.shape[-1], {})


def _spline_coefficients(values: np.ndarray) -> np.ndarray:
    """``ndimage.spline_filter(values, 3, mode="mirror")``, filtering the last axis first
    (for 2-D maps passed as (x, y), the rows' order of the pixel arrays)."""
    c = np.array(values, float)
    for ax in reversed(range(c.ndim)):
        ndimage.spline_filter1d(c, 3, axis=ax, output=c, mode="mirror")
    return c


def box_mean(image: np.ndarray, centres: Sequence[np.ndarray], half: int, outside: float) -> np.ndarray:
    """Mean of ``image`` over the (2·half+1)^d box around each node of a grid.

    Parameters
    ----------
    image : ndarray of d dimensions
        Pixel (voxel) values.
    centres : sequence of d int arrays
        Pixel index of the nodes along each axis (the grid is their outer product);
        they may lie outside the image.
    half : int
        Half width of the box in pixels (≥ 0).
    outside : float
        Value of every pixel outside the image.

    Returns
    -------
    ndarray of shape (len(centres[0]), ..., len(centres[d-1]))

    Notes
    -----
    One summed-area table of the image (exact in float64 for 8-bit-like values) and
    2^d corner look-ups per node: O(pixels + nodes), with no padding of the image, so
    the cost does not grow with ``half``.
    """
    img = np.asarray(image)
    d = img.ndim
    if d == 2 and img.dtype == np.uint8:
        # exact sums with the leading zero row and column; int32 while they cannot overflow
        depth = cv2.CV_32S if img.size * 255 < 2 ** 31 else cv2.CV_64F
        sat = cv2.integral(img, sdepth=depth)
    else:
        sat = img.astype(np.int64 if np.issubdtype(img.dtype, np.integer) else float)
        for ax in range(d):
            sat = np.cumsum(sat, axis=ax)
        sat = np.pad(sat, [(1, 0)] * d)   # sat[i] = sum of img[:i] along every axis
    lo = [np.clip(np.asarray(c) - half, 0, n) for c, n in zip(centres, img.shape)]
    hi = [np.clip(np.asarray(c) + half + 1, 0, n) for c, n in zip(centres, img.shape)]
    total = np.zeros(tuple(len(c) for c in centres))
    if half == 0:                         # plain samples (exact: no differences of sums)
        inside = np.ones((), bool)
        for ax in range(d):
            inside = np.logical_and.outer(inside, hi[ax] > lo[ax])
        idx = [np.clip(np.asarray(c), 0, n - 1) for c, n in zip(centres, img.shape)]
        return np.where(inside, img[np.ix_(*idx)].astype(float), float(outside))
    for corner in range(2 ** d):
        idx, sign = [], 1
        for ax in range(d):
            if corner >> ax & 1:
                idx.append(lo[ax])
                sign = -sign
            else:
                idx.append(hi[ax])
        total += sign * sat[np.ix_(*idx)]
    inside = np.ones(())
    for ax in range(d):
        inside = np.multiply.outer(inside, (hi[ax] - lo[ax]).astype(float))
    area = float(2 * half + 1) ** d
    return (total + outside * (area - inside)) / area


def smoothed_on_grid(image: np.ndarray, centres: Sequence[np.ndarray], step: int, sigma_px: float,
                     outside: float) -> np.ndarray:
    """``image`` blurred with a Gaussian of ``sigma_px`` pixels, sampled at grid nodes
    ``step`` pixels apart: a box mean of one node spacing, then the rest of the Gaussian
    on the node grid (variances add; the box's is ((2·⌊step/2⌋+1)² − 1)/12 px²).

    ``step == 1`` is ``gaussian_filter`` of the image padded with ``outside`` to the
    grid (``mode="nearest"`` beyond it), exactly.

    Parameters
    ----------
    image : ndarray of d dimensions
    centres : sequence of d int arrays
        Pixel index of the nodes along each axis (see :func:`box_mean`).
    step : int
        Node spacing in pixels.
    sigma_px : float
        Standard deviation of the Gaussian in pixels.
    outside : float
        Value of every pixel outside the image.

    Returns
    -------
    ndarray of shape (len(centres[0]), ..., len(centres[d-1]))
    """
    half = step // 2
    grid = box_mean(image, centres, half, outside)
    var = sigma_px ** 2 - ((2 * half + 1) ** 2 - 1) / 12.0
    if var <= 0:
        return grid
    return ndimage.gaussian_filter(grid, math.sqrt(var) / step, mode="nearest")
