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
from types import SimpleNamespace
from typing import Any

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
    return bspline_function_of(name, bspline_coefficients(values, origin, spacing)[0], origin, spacing)


def bspline_function_of(name: str, coef: np.ndarray, origin: Sequence[float], spacing: Sequence[float]):
    """:func:`bspline_function` from the coefficients of :func:`bspline_coefficients`
    (for callers that also hand them to :class:`SplineTaylor`)."""
    import casadi as ca

    d = len(origin)
    knots = [(o + np.arange(-3, n + 1) * h).tolist() for o, h, n in zip(origin, spacing, coef.shape[:d])]
    # CasADi wants channels fastest, then input 0, then input 1, ...
    order = coef.transpose(tuple(range(d - 1, -1, -1)) + (d,))
    return ca.Function.bspline(name, knots, order.ravel().tolist(), [3] * d, coef.shape[-1], {})


def bspline_coefficients(values: np.ndarray, origin: Sequence[float], spacing: Sequence[float]):
    """``(coef, M, b)`` of :func:`bspline_function`'s spline: coefficients of shape
    (n_0 + 2, ..., n_{d-1} + 2, channels) — basis j = -1..n centred on node j, one
    reflected coefficient each side — and the map u = M x + b from world mm to node units
    (what :class:`SplineTaylor` reads)."""
    values = np.asarray(values, float)
    d = len(origin)
    if len(spacing) != d or values.ndim not in (d, d + 1) or d < 1:
        raise ValueError(f"bspline_function: expected {d}-D values (+ channels) and {d} spacings, "
                         f"got values of shape {values.shape} and {len(spacing)} spacings")
    chans = values if values.ndim == d + 1 else values[..., None]
    coef = np.stack([np.pad(_spline_coefficients(c), 1, mode="reflect") for c in np.moveaxis(chans, -1, 0)],
                    axis=-1)
    h = np.asarray(spacing, float)
    return coef, np.diag(1.0 / h), -np.asarray(origin, float) / h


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


def cubic_bases(t):
    """The four uniform cubic B-spline bases on a cell at offset ``t`` in [0, 1] (numpy
    arrays or CasADi SX alike) and their first and second derivatives: three lists of
    four, one per derivative order (:class:`SplineTaylor`, and its SX kernel
    :mod:`stingnlp.nlp.spline_kernel`)."""
    s = 1.0 - t
    t2 = t * t
    t3 = t2 * t
    return ([s * s * s / 6.0, 0.5 * t3 - t2 + 2.0 / 3.0, -0.5 * t3 + 0.5 * t2 + 0.5 * t + 1.0 / 6.0, t3 / 6.0],
            [-0.5 * s * s, 1.5 * t2 - 2.0 * t, -1.5 * t2 + t + 0.5, 0.5 * t2],
            [s, 3.0 * t - 2.0, 1.0 - 3.0 * t, t])


class SplineTaylor:
    """Values, gradients and Hessians of d-D cubic B-spline fields at many points, in numpy.

    The same splines as ``casadi.Function.bspline`` with integer knots -3..n+2 (the
    coefficients of :func:`bspline_coefficients` or
    :meth:`~stingnlp.volume.Volume._bspline_coefficients`) composed with the affine map
    u = M x + b, including CasADi's convention beyond the grid (an order-k derivative
    along an axis is 0 more than 3 - k knots outside it; the value there is the edge
    polynomial's): on the bundled volume they agree with CasADi's to 3e-12 of the
    field's range at 20 000 points in and around the box.  They are the NLPs' second-order
    Taylor data (:mod:`stingnlp.nlp.taylor`): one call at 33 points of the bundled volume
    costs 0.47 ms where CasADi's mapped derivative splines took 3 ms; at 65 points of
    the coronal map 0.27 ms (2-D, :attr:`stingnlp.cspace.ConfigurationSpace.fields_data`).
    On an axis-aligned grid the chain rule is elementwise, and inside the second
    derivative's range no basis is masked: at 33 points of the coronal map 0.24 ms
    against 0.31 ms (Dec 2026, the same values bit for bit).

    Parameters
    ----------
    grids : sequence of ``(coefficients, M, b)``
        ``coefficients`` of shape (n_0 + 2, ..., n_{d-1} + 2, channels); ``M`` (d, d) and
        ``b`` (d,) map world mm to node units.  The channels of all grids, in order, are
        the fields.
    """

    def __init__(self, grids):
        self._grids = []
        for coef, M, b in grids:
            M = np.atleast_2d(np.asarray(M, float))
            d = M.shape[0]
            c = np.asarray(coef, float)
            c = c[..., None] if c.ndim == d else c
            n = np.array(c.shape[:d]) - 2
            strides = np.array([int(np.prod(c.shape[k + 1:d])) for k in range(d)])
            o = np.indices((4,) * d).reshape(d, -1).T            # (4^d, d) basis offsets
            k = np.arange(3.0)[:, None, None]
            self._grids.append(SimpleNamespace(
                d=d, flat=np.ascontiguousarray(c).reshape(-1, c.shape[d]), strides=strides, off=o @ strides,
                M=M, MT=np.ascontiguousarray(M.T), b=np.asarray(b, float).reshape(d), top=(n - 2).astype(float),
                lo=-3.0 + k + 0 * n, hi=n + 2.0 - k,
                # an axis-aligned map (M diagonal): the chain rule elementwise, with the same
                # products as the matrix one (its other terms are exact zeros)
                diag=np.diag(M).copy() if np.array_equal(M, np.diag(np.diag(M))) else None))
        self.dim = self._grids[0].d
        self.nf = sum(g.flat.shape[1] for g in self._grids)
        d = self.dim
        # derivative multi-indices: the value, the d first derivatives, the d² second ones
        eye = np.eye(d, dtype=int)
        self._alpha = np.vstack([np.zeros((1, d), int), eye, (eye[:, None, :] + eye[None, :, :]).reshape(d * d, d)])

    def _one(self, g, x):
        m, d = x.shape
        u, i0, C = _cells(g, x)
        B = np.empty((3, 4, m, d))           # derivative order, basis, point, axis
        for k, order in enumerate(cubic_bases(u - i0)):
            for j, v in enumerate(order):
                B[k, j] = v
        # CasADi's convention beyond the grid; inside the second derivative's range
        # (the narrowest) every basis counts
        if not ((u >= g.lo[2]).all() and (u <= g.hi[2]).all()):
            B *= ((u >= g.lo) & (u <= g.hi))[:, None]
        # tensor products over the axes for every multi-index: W (A, 4^d, m)
        A = self._alpha
        W = B[A[:, 0], :, :, 0]
        for ax in range(1, d):
            W = (W[:, :, None, :] * B[A[:, ax], :, :, ax][:, None, :, :]).reshape(len(A), -1, m)
        R = W.transpose(2, 0, 1) @ C                                           # (m, A, channels)
        H = R[:, 1 + d:, :].reshape(m, d, d, -1).transpose(0, 3, 1, 2)         # (m, channels, d, d)
        if g.diag is not None:
            return R[:, 0, :], R[:, 1:1 + d, :] * g.diag[:, None], (H * g.diag) * g.diag[:, None]
        return R[:, 0, :], g.MT @ R[:, 1:1 + d, :], g.MT @ (H @ g.M)

    def __call__(self, x) -> np.ndarray:
        """The data at points ``x`` (m, d), world mm: an array ((1 + d + d²) nf, m) whose
        column is the values (rows f), the Jacobian (row nf + nf·i + f is ∂F_f/∂x_i,
        CasADi's ``vec``) and the Hessians (row (1 + d) nf + d² f + d i + j is ∂²F_f/∂x_i∂x_j)."""
        x = np.asarray(x, float).reshape(-1, self.dim)
        out = np.empty((x.shape[0], (1 + self.dim + self.dim ** 2) * self.nf))
        self.fill(x, out)
        return out.T

    def filler(self, m: int, codegen: str = "cached", vm: bool = False):
        """:meth:`fill` at ``m`` points, by the compiled SX kernel of
        :mod:`stingnlp.nlp.spline_kernel` where ``codegen`` has it (numpy only looks the
        coefficients up and reads the result through the kernel's buffers; the same data
        to rounding, 1e-13 of the fields' range), else :meth:`fill` itself (also for
        fields on several grids: the kernel takes one).  ``vm``: the kernel in CasADi's
        virtual machine where it is not compiled (the same numbers as compiled)."""
        if len(self._grids) != 1:
            return self.fill
        from .nlp.spline_kernel import kernel

        f = kernel(self.dim, self.nf, m, codegen)
        if f.class_name() != "External" and not vm:   # in the virtual machine numpy is as fast
            return self.fill                 # (2-D) or faster (3-D: 0.12 against 0.29 ms)
        return _KernelFill(self._grids[0], f, m, self.dim, self.nf)

    def fill(self, x, out) -> None:
        """:meth:`__call__`'s data at points ``x`` (m, d) written into ``out[:, -rows:]``
        (m × at least (1 + d + d²) nf, C order: the transpose, point by point)."""
        d = self.dim
        parts = [self._one(g, x) for g in self._grids]
        val, grad, hess = parts[0] if len(parts) == 1 else \
            (np.concatenate(p, axis=-1 if k < 2 else 1) for k, p in enumerate(zip(*parts)))
        m, nf = x.shape[0], self.nf
        k0 = out.shape[1] - (1 + d + d * d) * nf
        out[:, k0:k0 + nf] = val
        out[:, k0 + nf:k0 + (1 + d) * nf] = grad.reshape(m, d * nf)
        out[:, k0 + (1 + d) * nf:] = hess.reshape(m, d * d * nf)


def _cells(g, x, u=None, C=None):
    """Points ``x`` (m, d) on grid ``g``: their node coordinates u = M x + b, their cells'
    first nodes and the cells' 4^d coefficients (m, 4^d, channels); into ``u`` and ``C``
    where given."""
    u = np.matmul(x, g.MT, out=u)
    np.add(u, g.b, out=u)
    i0 = np.minimum(np.maximum(np.floor(u), 0.0), g.top)
    C = np.take(g.flat, (i0.astype(np.int64) @ g.strides)[:, None] + g.off, axis=0, out=C)
    return u, i0, C


class _KernelFill:
    """:meth:`SplineTaylor.fill` by the SX kernel ``f`` of one grid ``g`` at ``m``
    points: numpy writes the node coordinates and each point's 4^d × nf coefficients
    into the buffers the kernel reads in place, and copies its result out."""

    def __init__(self, g, f, m: int, d: int, nf: int):
        self.g = g
        buffers: Any = f.buffer()           # (CasADi's stubs know no numpy buffers)
        self._buf, self._run = buffers
        # u point by point, the coefficients point by point, the grid size, M
        # column-major, the data point by point: the kernel's arguments and result
        self._u, self._C = np.zeros((m, d)), np.zeros((m, 4 ** d, nf))
        self._n, self._M = g.top + 2.0, np.asfortranarray(g.M)
        self._data = np.zeros((m, (1 + d + d * d) * nf))
        flat: tuple[Any, ...] = (self._u.reshape(-1), self._C.reshape(-1), self._n,
                                 self._M.reshape(-1, order="F"), self._data.reshape(-1))
        if not all(np.shares_memory(a, b) for a, b in zip(flat, (self._u, self._C, self._n, self._M, self._data))):
            raise RuntimeError("SplineTaylor.filler: a kernel buffer is not a view of its array")
        for k, a in enumerate(flat[:4]):
            self._buf.set_arg(k, memoryview(a))
        self._buf.set_res(0, memoryview(flat[4]))
        self._flat = flat                   # (the buffers point into these)

    def __call__(self, x, out) -> None:
        _cells(self.g, x, self._u, self._C)
        self._run()
        out[:, out.shape[1] - self._data.shape[1]:] = self._data
