"""Inputs of a volume: gray values, the affine, NIfTI frames and sidecars, and the exact
distance transform the configuration space is built from (used by :mod:`stingnlp.volume`).
"""

from __future__ import annotations

import json
from pathlib import Path as _FsPath

import numpy as np
from scipy import ndimage

from .errors import InputError

#: Shear tolerance: |cos| of the angle between two affine columns above this is a shear.
SHEAR_TOL = 1e-4


def quantise3d(data) -> np.ndarray:
    """Round gray values 0..255 of a 3-D array to the six levels (uint8 0..5)."""
    a = np.asarray(data)
    if a.ndim != 3:
        raise InputError(f"volume: expected a 3-D array, got shape {a.shape}")
    if min(a.shape) < 2:
        raise InputError(f"volume: expected at least 2 voxels per axis, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise InputError(f"volume: expected numeric gray values, got dtype {a.dtype}")
    if a.dtype != np.uint8:
        a = a.astype(np.float32)
        if not np.all(np.isfinite(a)):
            raise InputError("volume: expected finite gray values, got NaN or inf")
        lo, hi = float(a.min()), float(a.max())
        if lo < 0 or hi > 255:
            raise InputError(f"volume: expected gray values in 0..255, got {lo:g}..{hi:g}")
        return np.rint(a / 51.0).astype(np.uint8)
    lut = np.rint(np.arange(256) / 51.0).astype(np.uint8)
    return lut[a]


def check_affine(affine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check a 4×4 voxel → world affine; return (affine, spacing (3,), unit columns (3,3)).

    Rotations, reflections and anisotropic spacing are fine; a shear (non-orthogonal
    columns), a singular matrix or a bad last row is :class:`InputError`.
    """
    try:
        A = np.asarray(affine, float)
    except (TypeError, ValueError):
        raise InputError(f"affine: expected a 4x4 matrix, got {affine!r}") from None
    if A.shape != (4, 4):
        raise InputError(f"affine: expected a 4x4 matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise InputError("affine: expected finite numbers, got NaN or inf")
    if not np.allclose(A[3], [0, 0, 0, 1]):
        raise InputError(f"affine: expected last row [0, 0, 0, 1], got {A[3].tolist()}")
    M = A[:3, :3]
    spacing = np.linalg.norm(M, axis=0)
    if np.any(spacing <= 1e-9):
        raise InputError(f"affine: expected non-zero voxel spacing, got {spacing.tolist()}")
    U = M / spacing
    G = U.T @ U
    off = np.abs(G - np.eye(3)).max()
    if off > SHEAR_TOL:
        raise InputError(f"affine: expected orthogonal voxel axes (rotation and scaling only), got a shear "
                         f"(largest |cos| between axes {off:.3g}); resample the volume without shear")
    return A, spacing, U


def _edt32(mask, spacing) -> np.ndarray:
    """Exact Euclidean distance (mm, float32) of each True voxel to the nearest False one.

    ``scipy.ndimage.distance_transform_edt`` from its feature transform, with the
    distances summed axis by axis in float32 in place: about 20 bytes per voxel at peak
    instead of scipy's ~60 (its index grid and float64 offsets).
    """
    ft = ndimage.distance_transform_edt(mask, sampling=spacing, return_distances=False, return_indices=True)
    d2 = np.zeros(mask.shape, np.float32)
    for ax in range(mask.ndim):
        shape = [1] * mask.ndim
        shape[ax] = -1
        off = ft[ax]
        off -= np.arange(mask.shape[ax], dtype=off.dtype).reshape(shape)
        f = off.astype(np.float32)
        f *= np.float32(spacing[ax])
        f *= f
        d2 += f
        del f
    del ft
    return np.sqrt(d2, out=d2)


def _nifti_affine(img) -> np.ndarray:
    aff, code = img.get_sform(coded=True)
    if aff is not None and int(code) > 0:
        return aff
    aff, code = img.get_qform(coded=True)
    if aff is not None and int(code) > 0:
        return aff
    return img.affine  # neither set: nibabel's fallback (voxel sizes, centred)


def _sidecar(path: str) -> dict:
    p = _FsPath(path)
    stem = p.name[:-7] if p.name.lower().endswith(".nii.gz") else p.stem
    side = p.with_name(stem + ".json")
    if not side.is_file():
        return {}
    try:
        return json.loads(side.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"volume sidecar: expected valid JSON in {str(side)!r}, got {exc}") from None
