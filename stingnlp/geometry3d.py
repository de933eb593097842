"""3-D start poses and targets (world frame RAS+, mm, rad).

CONVENTIONS (3-D): a start pose is a position (x, y, z) and a direction (dx, dy, dz),
normalised on creation; a target is a position with a free, fixed or cone-limited
arrival direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .geometry import _finite

#: Directions shorter than this (any unit) are refused as "no direction".
MIN_DIRECTION_NORM = 1e-12
#: Default arrival-direction tolerance (rad) when a target fixes the direction.
DIRECTION_TOL = 1e-3


def cross(a, b) -> np.ndarray:
    """``np.cross`` of 3-vectors along the last axis (the same products and
    differences), without its generic machinery: 5 µs against 50 µs for two vectors."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    out = np.empty(a.shape)
    np.subtract(a[..., 1] * b[..., 2], a[..., 2] * b[..., 1], out=out[..., 0])
    np.subtract(a[..., 2] * b[..., 0], a[..., 0] * b[..., 2], out=out[..., 1])
    np.subtract(a[..., 0] * b[..., 1], a[..., 1] * b[..., 0], out=out[..., 2])
    return out


def cross3(a, b) -> list:
    """The cross product of two 3-sequences (numbers or CasADi symbols) as a list, the
    products and differences of :func:`cross` (no arrays: for single vectors and symbols)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def unit_vector(name: str, v) -> np.ndarray:
    """``v`` as a finite unit 3-vector, or :class:`InputError`.

    Parameters
    ----------
    name : str
        What the vector is, for the message (e.g. ``"start direction"``).
    v : array_like of shape (3,)
    """
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected three numbers (dx, dy, dz), got {v!r}") from None
    if a.shape != (3,):
        raise InputError(f"{name}: expected three numbers (dx, dy, dz), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: expected a finite direction, got {a.tolist()!r}")
    n = float(np.linalg.norm(a))
    if n < MIN_DIRECTION_NORM:
        raise InputError(f"{name}: expected a non-zero direction, got {a.tolist()!r}")
    return a / n


@dataclass(frozen=True)
class Pose3D:
    """A probe tip pose: position (mm) and unit direction, normalised on creation.

    Parameters
    ----------
    x, y, z : float
        Position in world mm (RAS+).
    dx, dy, dz : float
        Direction (any non-zero length; stored normalised).  Zero or NaN → InputError.
    """

    x: float
    y: float
    z: float
    dx: float
    dy: float
    dz: float

    def __post_init__(self):
        for name in ("x", "y", "z"):
            object.__setattr__(self, name, _finite(f"start.{name}", getattr(self, name)))
        d = unit_vector("start direction", (self.dx, self.dy, self.dz))
        for name, v in zip(("dx", "dy", "dz"), d):
            object.__setattr__(self, name, float(v))

    @property
    def position(self) -> np.ndarray:
        """(3,) position in mm."""
        return np.array([self.x, self.y, self.z])

    @property
    def direction(self) -> np.ndarray:
        """(3,) unit direction."""
        return np.array([self.dx, self.dy, self.dz])

    def to_list(self) -> list[float]:
        """``[x, y, z, dx, dy, dz]`` (the ``start`` field of ``stingnlp.path3d/1``)."""
        return [self.x, self.y, self.z, self.dx, self.dy, self.dz]

    @classmethod
    def from_arrays(cls, position, direction) -> "Pose3D":
        """From a (3,) position and a (3,) direction."""
        p = np.asarray(position, float).ravel()
        d = np.asarray(direction, float).ravel()
        if p.shape != (3,) or d.shape != (3,):
            raise InputError(f"start: expected a 3-D position and direction, got shapes {p.shape}, {d.shape}")
        return cls(*p, *d)


@dataclass(frozen=True)
class Target3D:
    """A target position with a free, fixed or cone-limited arrival direction.

    Parameters
    ----------
    x, y, z : float
        Target position in world mm.
    direction : (dx, dy, dz) or None
        Arrival direction (normalised on creation); ``None`` leaves it free.
    cone : float or None
        Half-angle (rad, in (0, π]) of the cone of allowed arrival directions around
        ``direction``; ``None`` with a direction means fixed (within :data:`DIRECTION_TOL`).
        A cone without a direction is bad input.
    tolerance : float
        How close (mm) the path's last point must come to the target (CONVENTIONS: 0.5).
    """

    x: float
    y: float
    z: float
    direction: tuple | None = None
    cone: float | None = None
    tolerance: float = 0.5

    def __post_init__(self):
        for name in ("x", "y", "z"):
            object.__setattr__(self, name, _finite(f"target.{name}", getattr(self, name)))
        if self.direction is not None:
            d = unit_vector("target direction", self.direction)
            object.__setattr__(self, "direction", tuple(float(v) for v in d))
        if self.cone is not None:
            if self.direction is None:
                raise InputError("target.cone: expected an arrival direction with the cone, got none")
            c = _finite("target.cone", self.cone)
            if not 0.0 < c <= math.pi:
                raise InputError(f"target.cone: expected a half-angle in (0, pi] rad, got {c!r}")
            object.__setattr__(self, "cone", c)
        tol = _finite("target.tolerance", self.tolerance)
        if tol <= 0:
            raise InputError(f"target.tolerance: expected > 0 mm, got {tol!r}")
        object.__setattr__(self, "tolerance", tol)

    @property
    def position(self) -> np.ndarray:
        """(3,) position in mm."""
        return np.array([self.x, self.y, self.z])

    @property
    def has_direction(self) -> bool:
        """Whether the arrival direction is fixed or cone-limited."""
        return self.direction is not None

    def arrival_angle(self, tangent) -> float:
        """Angle (rad) between a unit arrival tangent and the target direction (0 if free)."""
        if self.direction is None:
            return 0.0
        t = np.asarray(tangent, float)
        t = t / max(float(np.linalg.norm(t)), MIN_DIRECTION_NORM)
        c = float(np.clip(np.dot(t, self.direction), -1.0, 1.0))
        return math.acos(c)

    def direction_ok(self, tangent, tol: float = DIRECTION_TOL) -> bool:
        """Whether an arrival tangent satisfies the target's direction requirement."""
        if self.direction is None:
            return True
        limit = (self.cone or 0.0) + tol
        return self.arrival_angle(tangent) <= limit

    def to_list(self) -> list[float]:
        """``[x, y, z]`` (the ``target`` field of ``stingnlp.path3d/1``)."""
        return [self.x, self.y, self.z]


def _coerce(cls, v, what: str, names: tuple):
    """``v`` if it is a ``cls``, else ``cls(*v)`` from a sequence of ``len(names)`` numbers;
    :class:`InputError` naming ``what`` otherwise."""
    if isinstance(v, cls):
        return v
    try:
        vals = [x for x in v]
    except TypeError:
        raise InputError(f"{what}: expected a {cls.__name__} or ({', '.join(names)}), got {v!r}") from None
    if len(vals) != len(names):
        raise InputError(f"{what}: expected {len(names)} numbers {', '.join(names)}, got {len(vals)}")
    return cls(*vals)


def as_pose3d(p) -> Pose3D:
    """Accept a :class:`Pose3D` or an ``(x, y, z, dx, dy, dz)`` sequence."""
    return _coerce(Pose3D, p, "start", ("x", "y", "z", "dx", "dy", "dz"))


def as_target3d(t) -> Target3D:
    """Accept a :class:`Target3D` or an ``(x, y, z)`` sequence."""
    return _coerce(Target3D, t, "target", ("x", "y", "z"))
