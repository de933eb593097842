"""Paths sampled uniformly in arc length, their costs, and their files.

A :class:`Path` holds points s_k = k·ds (k = 0..N, ds = L/N) with (x, y, θ, κ) at each.
Planners build one from a dense description of their curve with
:func:`Path.from_samples`, which resamples it uniformly (positions by cubic Hermite
interpolation with the heading as tangent, so θ and κ stay consistent with them).
"""

from __future__ import annotations

import csv
import json
import math
import os
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Iterator, Union

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicHermiteSpline

from .errors import InputError

if TYPE_CHECKING:   # pragma: no cover
    from .cspace import ConfigurationSpace
    from .probe import Probe

#: A file name or an open file.
FileLike = Union[str, "os.PathLike[str]", Any]

FORMAT = "stingnlp.path/1"
#: Smallest sample spacing of a path (mm); the planners' ``ds`` has the same floor.
MIN_SPACING_MM = 1e-3
COST_NAMES = ("length", "min_clearance", "risk", "Ca", "Ca_prime")


class ArcLengthSamples:
    """The views every path sampled in arc length has (``Path`` and
    :class:`~stingnlp.path3d.Path3D`): its length, spacing and number of samples."""

    s: np.ndarray

    @property
    def length(self) -> float:
        """Arc length of the path (mm)."""
        return float(self.s[-1])

    @property
    def ds(self) -> float:
        """The nominal spacing (the first step), mm."""
        return float(self.s[1] - self.s[0])

    def __len__(self) -> int:
        return len(self.s)


@dataclass(frozen=True)
class Path(ArcLengthSamples):
    """A path sampled in arc length.

    Attributes
    ----------
    s : ndarray of shape (N+1,)
        Arc length of each sample in mm, from 0.
    points : ndarray of shape (N+1, 4)
        Columns x (mm), y (mm), θ (rad, unwrapped), κ (1/mm).
    method : str
        Name of the planner that made it.
    costs : dict
        The thesis' costs (section 3.5) and a few extras; see :func:`path_costs`.
    """

    s: np.ndarray
    points: np.ndarray
    method: str = ""
    costs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = np.asarray(self.s, float)
        pts = np.asarray(self.points, float)
        if pts.ndim != 2 or pts.shape[1] != 4 or pts.shape[0] < 2:
            raise InputError(f"path: expected points of shape (N+1, 4) with N >= 1, got {pts.shape}")
        if s.shape != (pts.shape[0],):
            raise InputError(f"path: expected {pts.shape[0]} arc lengths, got shape {s.shape}")
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(s))):
            raise InputError("path: expected finite numbers, got NaN or inf")
        s.setflags(write=False)
        pts.setflags(write=False)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "points", pts)

    # ------------------------------------------------------------------ views
    x = property(lambda self: self.points[:, 0])
    y = property(lambda self: self.points[:, 1])
    theta = property(lambda self: self.points[:, 2])
    kappa = property(lambda self: self.points[:, 3])

    @property
    def kappa_rate(self) -> np.ndarray:
        """Stored κ differenced along s (one value per step), 1/mm²."""
        return np.diff(self.kappa) / np.diff(self.s)

    def with_costs(self, costs: dict) -> "Path":
        return replace(self, costs=dict(costs))

    # ------------------------------------------------------------------ building
    @classmethod
    def from_samples(cls, s: ArrayLike, x: ArrayLike, y: ArrayLike, theta: ArrayLike, kappa: ArrayLike, *,
                     ds: float = 0.5, method: str = "") -> "Path":
        """Resample a densely described curve uniformly in arc length.

        Parameters
        ----------
        s, x, y, theta, kappa : array_like of shape (M,)
            The curve at increasing arc lengths ``s`` (from 0), dense enough that
            cubic Hermite interpolation of (x, y) with tangent (cos θ, sin θ) is exact
            to well below a micrometre (e.g. spacing ≤ 0.1 mm, or the exact nodes of
            piecewise-polynomial curves densely sampled).
        ds : float
            Upper bound on the spacing; the path uses ds = L / ceil(L / ds).
        """
        s_arr = np.asarray(s, float)
        if not (math.isfinite(ds) and ds >= MIN_SPACING_MM):
            raise InputError(f"ds: expected a finite spacing >= {MIN_SPACING_MM:g} mm, got {ds!r}")
        if s_arr.ndim != 1 or len(s_arr) < 2 or np.any(np.diff(s_arr) <= 0):
            raise InputError("path samples: expected at least two samples with increasing s")
        s_arr = s_arr - s_arr[0]
        L = float(s_arr[-1])
        n = max(1, int(math.ceil(L / ds - 1e-9)))
        su = np.linspace(0.0, L, n + 1)
        th = np.unwrap(np.asarray(theta, float))
        spl_x = CubicHermiteSpline(s_arr, np.asarray(x, float), np.cos(th))
        spl_y = CubicHermiteSpline(s_arr, np.asarray(y, float), np.sin(th))
        pts = np.column_stack([spl_x(su), spl_y(su), np.interp(su, s_arr, th),
                               np.interp(su, s_arr, np.asarray(kappa, float))])
        return cls(su, pts, method)

    # ------------------------------------------------------------------ files
    def to_json_dict(self, *, start: Any = None, target: Any = None, probe: Any = None, valid: bool = False,
                     extra: dict | None = None) -> dict:
        d = {
            "format": FORMAT,
            "units": "mm",
            "ds": self.ds,
            "method": self.method,
            "points": self.points.tolist(),
            "s": self.s.tolist(),
        }
        if start is not None:
            d["start"] = start.to_list()
        if target is not None:
            d["target"] = target.to_list()
            if target.heading is not None:
                d["target_heading"] = target.heading
            if target.heading_range is not None:
                d["target_heading_range"] = list(target.heading_range)
        if probe is not None:
            d["probe"] = probe.to_dict()
        d["costs"] = {k: float(v) for k, v in self.costs.items()}
        d["valid"] = bool(valid)
        if extra:
            d.update(extra)
        return d

    def save_json(self, file: FileLike, **kwargs: Any) -> None:
        """Write the ``stingnlp.path/1`` JSON (numbers at full double precision)."""
        write_json(file, self.to_json_dict(**kwargs))

    def save_csv(self, file: FileLike) -> None:
        """Write ``s,x,y,theta,kappa`` rows at full double precision."""
        write_csv(file, ("s", "x", "y", "theta", "kappa"), self.s, self.points)

    @classmethod
    def load(cls, file: FileLike) -> "Path":
        """Read a path written by :meth:`save_json` or :meth:`save_csv` (by extension)."""
        file = os.fspath(file)
        with reading(file, "path file"):
            if file.lower().endswith(".csv"):
                data = np.loadtxt(file, delimiter=",", skiprows=1, ndmin=2)
                if data.shape[1] != 5:
                    raise InputError(f"path CSV: expected columns s,x,y,theta,kappa, got {data.shape[1]} columns")
                return cls(data[:, 0], data[:, 1:], "")
            with open(file) as fh:
                d = json.load(fh)
        check_format(d, FORMAT)
        if "points" not in d:
            raise InputError(f"path: expected 'points' in {file!r}, got keys {sorted(d)}")
        try:
            pts = np.asarray(d["points"], float)
        except (TypeError, ValueError):
            raise InputError(f"path: expected numeric points [[x, y, theta, kappa], ...] in {file!r}") from None
        if "s" in d:
            s = np.asarray(d["s"], float)
        else:
            seg = np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))
            s = np.concatenate([[0.0], np.cumsum(seg)])
        return cls(s, pts, d.get("method", ""), dict(d.get("costs", {})))


@contextmanager
def reading(file: str, what: str) -> Iterator[None]:
    """Turn an unreadable file (``OSError``, or a ``ValueError`` that is not already an
    :class:`InputError`) into one :class:`InputError`: "expected a readable ``what``"."""
    try:
        yield
    except InputError:
        raise
    except (OSError, ValueError) as exc:
        raise InputError(f"path: expected a readable {what}, got {file!r}: {exc}") from None


def write_json(file: FileLike, doc: dict) -> None:
    """Write a path document as JSON (full double precision, one space indent)."""
    with open(file, "w") as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def write_csv(file: FileLike, header: tuple, s: np.ndarray, rows: np.ndarray) -> None:
    """Write ``header`` then one row ``s_k, *rows[k]`` per sample at full double precision."""
    with open(file, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for sk, row in zip(s, rows):
            w.writerow([repr(float(sk))] + [repr(float(v)) for v in row])


def check_format(d: Any, fmt: str) -> None:
    """Raise :class:`InputError` unless ``d`` is a dict whose ``format`` is ``fmt``."""
    if not isinstance(d, dict) or d.get("format") != fmt:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise InputError(f"path: expected format {fmt!r}, got {got!r}")


def trapezoid(f: ArrayLike, s: ArrayLike) -> float:
    f = np.asarray(f, float)
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(s)))


def path_costs(path: Path, cspace: "ConfigurationSpace", probe: "Probe") -> dict:
    """The thesis' path costs (section 3.5) and a few extras.

    Returns
    -------
    dict with
        ``length`` (Cpath, mm); ``min_clearance`` (Cobstacle: the smallest signed
        clearance to the dilated obstacles, mm, over s ≥ diameter where the margin
        holds); ``risk`` (Crisk = ∫ risk ds on the raw risk map, risk = level/5, mm);
        ``Ca`` = (1/L)∫κ² ds (1/mm²); ``Ca_prime`` = (1/L)∫κ'² ds (1/mm⁴);
        ``max_kappa`` and ``max_kappa_rate`` from the stored κ.
    """
    cspace.check_probe(probe)
    s, x, y, k = path.s, path.x, path.y, path.kappa
    L = max(path.length, 1e-12)
    held = s >= probe.diameter
    if not held.any():
        held = np.ones_like(s, bool)
    clear = cspace.clearance_at(x[held], y[held])
    kr = path.kappa_rate
    return {
        "length": path.length,
        "min_clearance": float(np.min(clear)),
        "risk": trapezoid(cspace.risk_at(x, y), s),
        "Ca": trapezoid(k * k, s) / L,
        "Ca_prime": float(np.sum(kr * kr * np.diff(s))) / L,
        "max_kappa": float(np.max(np.abs(k))),
        "max_kappa_rate": float(np.max(np.abs(kr))),
    }
