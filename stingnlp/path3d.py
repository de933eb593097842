"""3-D paths sampled uniformly in arc length, their costs, and their files.

A :class:`Path3D` holds samples s_k = k·ds (k = 0..N) with the position, the unit
tangent T and the curvature vector k = dT/ds (world frame, mm, 1/mm).  Planners build
one from a dense polyline (:meth:`Path3D.from_positions`) or from exact frames
(:meth:`Path3D.from_frames`).  Files: ``stingnlp.path3d/1`` JSON (CONVENTIONS), CSV
``s,x,y,z,tx,ty,tz,kx,ky,kz``, and a 3D Slicer Markups file (:mod:`stingnlp.slicer`).
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from .errors import InputError
from .geometry3d import Pose3D, Target3D
from .path import MIN_SPACING_MM, ArcLengthSamples, check_format, reading, trapezoid, write_csv, write_json

if TYPE_CHECKING:   # pragma: no cover
    from .probe import Probe

FORMAT = "stingnlp.path3d/1"
CSV_HEADER = ("s", "x", "y", "z", "tx", "ty", "tz", "kx", "ky", "kz")
COST_NAMES = ("length", "min_clearance", "risk", "Ca", "Ca_prime", "max_kappa", "max_kappa_rate")
#: Samples of the dense parameter grid per output step when resampling by arc length.
_DENSE = 16


def _arr(name, a, shape_tail):
    try:
        a = np.asarray(a, float)
    except (TypeError, ValueError):
        raise InputError(f"path: expected numeric {name}, got {type(a).__name__}") from None
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        raise InputError(f"path: expected {name} of shape (N,{','.join(map(str, shape_tail))}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"path: expected finite {name}, got NaN or inf")
    return a


def normal_rate(s, tangents, curvature) -> np.ndarray:
    """Curvature rate per step from stored frames: |(I − T Tᵀ) Δk/Δs| (1/mm², N−1 values),
    with T the normalised mean of the step's end tangents (CONVENTIONS)."""
    h = np.diff(s)
    dk = np.diff(curvature, axis=0) / h[:, None]
    t = tangents[1:] + tangents[:-1]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    dk -= np.sum(dk * t, axis=1, keepdims=True) * t
    return np.linalg.norm(dk, axis=1)


def path3d_costs(path, volume, probe=None) -> dict:
    """The thesis' costs (section 3.5) on ``volume``.

    Returns
    -------
    dict
        ``length`` (mm); ``min_clearance`` (mm, over s ≥ diameter where the margin
        holds); ``risk`` = ∫ risk ds (raw risk level/5, mm); ``Ca`` = (1/L)∫|k|² ds
        (1/mm²); ``Ca_prime`` = (1/L)∫κ'² ds with κ' the normal-plane rate (1/mm⁴);
        ``max_kappa`` (1/mm) and ``max_kappa_rate`` (1/mm²) from the stored frames.
    """
    probe = probe if probe is not None else path.probe
    dia = probe.diameter if probe is not None else volume.probe_diameter
    s = path.s
    L = max(path.length, 1e-12)
    held = s >= dia
    if not held.any():
        held = np.ones_like(s, bool)
    k = path.kappa
    kr = path.kappa_rate
    return {
        "length": path.length,
        "min_clearance": float(np.min(volume.clearance(path.points[held]))),
        "risk": trapezoid(volume.risk(path.points), s),
        "Ca": trapezoid(k * k, s) / L,
        "Ca_prime": float(np.sum(kr * kr * np.diff(s))) / L,
        "max_kappa": float(np.max(k)),
        "max_kappa_rate": float(np.max(kr)) if len(kr) else 0.0,
    }


class CostView(dict):
    """A path's stored costs (a dict) that computes them on a volume when called."""

    def __init__(self, path):
        super().__init__(path.cost_values)
        self._path = path

    def __call__(self, volume, probe=None) -> dict:
        return path3d_costs(self._path, volume, probe)


@dataclass(frozen=True)
class Path3D(ArcLengthSamples):
    """A 3-D path sampled uniformly in arc length.

    Attributes
    ----------
    s : ndarray (N,)
        Arc length of each sample (mm), from 0.
    points : ndarray (N, 3)
        Positions (world mm).
    tangents : ndarray (N, 3)
        Unit tangents T.
    curvature : ndarray (N, 3)
        Curvature vectors k = dT/ds (1/mm), normal to T.
    method : str
    start, target : Pose3D, Target3D or None
    probe : Probe or None
    waived : tuple of str
        Validator checks waived for this path (e.g. ``("kappa_rate",)`` for arcs).
    cost_values : dict
        Costs stored with the path (e.g. read from a file, or set by a planner with
        :meth:`with_costs`); :meth:`costs` recomputes them on a volume.
    """

    s: np.ndarray
    points: np.ndarray
    tangents: np.ndarray
    curvature: np.ndarray
    method: str = ""
    start: Pose3D | None = None
    target: Target3D | None = None
    probe: Probe | None = None
    waived: tuple = ()
    cost_values: dict = field(default_factory=dict)

    def __post_init__(self):
        pts = _arr("points", self.points, (3,))
        n = len(pts)
        if n < 2:
            raise InputError(f"path: expected at least 2 samples, got {n}")
        s = _arr("s", self.s, ())
        tan = _arr("tangents", self.tangents, (3,))
        cur = _arr("curvature", self.curvature, (3,))
        if not (len(s) == len(tan) == len(cur) == n):
            raise InputError(f"path: expected {n} samples of s, tangents and curvature, got {len(s)}, {len(tan)}, {len(cur)}")
        if np.any(np.diff(s) <= 0):
            raise InputError("path: expected increasing arc lengths s")
        for a in (s, pts, tan, cur):
            a.setflags(write=False)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "tangents", tan)
        object.__setattr__(self, "curvature", cur)
        object.__setattr__(self, "waived", tuple(self.waived))

    # ------------------------------------------------------------------ views
    @property
    def kappa(self) -> np.ndarray:
        """|k| per sample (1/mm)."""
        return np.linalg.norm(self.curvature, axis=1)

    @property
    def kappa_rate(self) -> np.ndarray:
        """Normal-plane curvature rate per step from the stored frames (1/mm², N−1)."""
        return normal_rate(self.s, self.tangents, self.curvature)

    def with_costs(self, costs: dict) -> "Path3D":
        out = copy.copy(self)           # (the arrays are checked and read-only already)
        object.__setattr__(out, "cost_values", dict(costs))
        return out

    def with_meta(self, **meta) -> "Path3D":
        """A copy with ``method``, ``start``, ``target``, ``probe`` or ``waived`` replaced."""
        return replace(self, **meta)

    # ------------------------------------------------------------------ building
    @classmethod
    def from_frames(cls, s, points, tangents, curvature, **meta) -> "Path3D":
        """From samples already uniform in arc length with exact frames."""
        return cls(s, points, tangents, curvature, **meta)

    @classmethod
    def from_positions(cls, positions, *, ds: float = 0.5, **meta) -> "Path3D":
        """Resample a dense polyline uniformly in arc length.

        A C² cubic spline (not-a-knot) through ``positions`` (parameterised by chord length) is
        re-parameterised by its arc length; T and k come from its derivatives.  The
        polyline should be dense (spacing ≲ ds/4) for the spline to follow the curve.

        Parameters
        ----------
        positions : array_like (M, 3)
        ds : float
            Upper bound on the spacing; the path uses ds = L / ceil(L / ds).
        **meta
            ``method``, ``start``, ``target``, ``probe``, ``waived``.
        """
        p = _arr("positions", positions, (3,))
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-12])
        p = p[keep]
        if len(p) < 2:
            raise InputError("path: expected at least two distinct positions")
        u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        # not-a-knot ends: the spline's curvature at the ends follows the polyline's
        # (natural ends would force κ = 0 there)
        return cls._from_spline(CubicSpline(u, p, axis=0, bc_type="not-a-knot"), u[-1], ds, meta)

    @classmethod
    def _from_spline(cls, spl, umax: float, ds: float, meta) -> "Path3D":
        if not (math.isfinite(ds) and ds >= MIN_SPACING_MM):
            raise InputError(f"ds: expected a finite spacing >= {MIN_SPACING_MM:g} mm, got {ds!r}")
        # arc length of the spline by Simpson's rule on a dense grid
        m = max(64, int(math.ceil(umax / ds)) * _DENSE)
        ug = np.linspace(0.0, umax, 2 * m + 1)
        sp = np.linalg.norm(spl(ug, 1), axis=1)
        h = ug[2] - ug[0]
        inc = h / 6.0 * (sp[:-2:2] + 4 * sp[1:-1:2] + sp[2::2])
        sg = np.concatenate([[0.0], np.cumsum(inc)])
        uc = ug[::2]
        L = float(sg[-1])
        n = max(1, int(math.ceil(L / ds - 1e-9)))
        su = np.linspace(0.0, L, n + 1)
        us = np.interp(su, sg, uc)
        # refine u(s) by Newton steps on s(u) = ∫|r'|, with the cubic interpolant of sg
        s_of_u = CubicSpline(uc, sg)
        for _ in range(3):
            us = us - (s_of_u(us) - su) / np.maximum(np.linalg.norm(spl(us, 1), axis=1), 1e-300)
            us = np.clip(us, 0.0, umax)
        r1, r2 = spl(us, 1), spl(us, 2)
        v = np.linalg.norm(r1, axis=1, keepdims=True)
        T = r1 / v
        k = (r2 - np.sum(r2 * T, axis=1, keepdims=True) * T) / v ** 2
        return cls(su, spl(us), T, k, **meta)

    def resampled(self, ds: float) -> "Path3D":
        """The same curve at another spacing (a C² spline through the samples, clamped to
        the end tangents)."""
        spl = CubicSpline(self.s, self.points, axis=0,
                          bc_type=((1, self.tangents[0]), (1, self.tangents[-1])))
        return self._from_spline(spl, self.length, ds, self._meta())

    def _meta(self) -> dict:
        return dict(method=self.method, start=self.start, target=self.target, probe=self.probe, waived=self.waived)

    # ------------------------------------------------------------------ costs
    @property
    def costs(self) -> "CostView":
        """The stored costs as a dict (like 2-D ``Path.costs``), callable to compute them.

        ``path.costs(volume, probe=None)`` returns the thesis' costs (section 3.5) on
        ``volume`` (see :func:`path3d_costs`); ``path.costs["length"]`` reads the costs
        stored with :meth:`with_costs` (or from a file), so ``PlanResult.costs`` works
        as in 2-D.
        """
        return CostView(self)

    # ------------------------------------------------------------------ files
    def table(self) -> np.ndarray:
        """(N, 9) rows x, y, z, tx, ty, tz, kx, ky, kz."""
        return np.hstack([self.points, self.tangents, self.curvature])

    def to_json(self, volume=None, valid: bool = False, waived=None, costs=None, extra=None) -> dict:
        """The ``stingnlp.path3d/1`` document (numbers at full double precision).

        ``costs`` defaults to :meth:`costs` on ``volume`` when given, else the stored
        ``cost_values``; ``waived`` to the path's own.
        """
        if costs is None:
            costs = path3d_costs(self, volume) if volume is not None else self.cost_values
        d = {
            "format": FORMAT,
            "units": "mm",
            "frame": "RAS",
            "volume": getattr(volume, "name", "") if volume is not None else "",
            "ds": self.ds,
            "method": self.method,
            "points": self.table().tolist(),
            "s": self.s.tolist(),
        }
        if self.start is not None:
            d["start"] = self.start.to_list()
        if self.target is not None:
            d["target"] = self.target.to_list()
            if self.target.direction is not None:
                d["target_direction"] = list(self.target.direction)
            if self.target.cone is not None:
                d["target_cone"] = self.target.cone
        if self.probe is not None:
            d["probe"] = self.probe.to_dict()
        d["costs"] = {k: float(v) for k, v in dict(costs).items()}
        d["valid"] = bool(valid)
        d["waived"] = list(self.waived if waived is None else waived)
        if extra:
            d.update(extra)
        return d

    def save(self, path, **kw) -> None:
        """Write ``stingnlp.path3d/1`` JSON (keywords as :meth:`to_json`)."""
        write_json(path, self.to_json(**kw))

    def save_csv(self, path) -> None:
        """Write rows ``s,x,y,z,tx,ty,tz,kx,ky,kz`` at full double precision."""
        write_csv(path, CSV_HEADER, self.s, self.table())

    def save_slicer(self, path, volume=None, **kw) -> None:
        """Write a 3D Slicer Markups JSON file (see :func:`stingnlp.slicer.save_slicer`)."""
        from .slicer import save_slicer

        save_slicer(self, path, volume=volume, **kw)

    @classmethod
    def load(cls, path) -> "Path3D":
        """Read a path written by :meth:`save` or :meth:`save_csv` (by extension)."""
        path = os.fspath(path)
        with reading(path, "3-D path file"):
            if path.lower().endswith(".csv"):
                with open(path) as fh:
                    head = fh.readline().strip().split(",")
                if tuple(head) != CSV_HEADER:
                    raise InputError(f"path CSV: expected header {','.join(CSV_HEADER)}, got {','.join(head)}")
                data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
                return cls(data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10])
            with open(path) as fh:
                d = json.load(fh)
        return cls.from_json(d)

    @classmethod
    def from_json(cls, d: dict) -> "Path3D":
        """From a ``stingnlp.path3d/1`` document."""
        from .probe import Probe

        check_format(d, FORMAT)
        pts = _arr("points", d.get("points"), (9,))
        if "s" in d:
            s = np.asarray(d["s"], float)
        else:
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, :3], axis=0), axis=1))])
        start = Pose3D(*d["start"]) if d.get("start") is not None else None
        target = None
        if d.get("target") is not None:
            tx, ty, tz = (float(v) for v in d["target"])
            target = Target3D(tx, ty, tz, direction=d.get("target_direction"), cone=d.get("target_cone"))
        probe = Probe(**d["probe"]) if isinstance(d.get("probe"), dict) else None
        return cls(s, pts[:, :3], pts[:, 3:6], pts[:, 6:9], method=d.get("method", ""), start=start,
                   target=target, probe=probe, waived=tuple(d.get("waived", ())),
                   cost_values=dict(d.get("costs", {})))
