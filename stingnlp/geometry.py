"""Poses, targets and small planar-geometry helpers (world frame, mm, rad).

Frame (README "Conventions in brief"): x to the right, y downwards, heading θ from +x towards +y,
curvature κ = dθ/ds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence, Union

import numpy as np

from .errors import InputError


#: Default tolerance (rad) of :meth:`Target.heading_ok` (the validator's HEADING_TOL).
HEADING_TOL_RAD = 1e-3


def _finite(name: str, value: Any) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(value):
        raise InputError(f"{name}: expected a finite number, got {value!r}")
    return value


def wrap_angle(a: Any) -> Any:
    """Wrap angles to [-π, π)."""
    a = np.asarray(a) + np.pi
    if a.size > 64 and a.min() >= 0.0 and a.max() < 2.0 * np.pi:
        return a - np.pi        # (the remainder below leaves these as they are; it is slow)
    return a % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Pose:
    """A probe tip pose: position (mm) and heading θ (rad)."""

    x: float
    y: float
    theta: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta"):
            object.__setattr__(self, name, _finite(f"start.{name}", getattr(self, name)))

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def to_list(self) -> list[float]:
        return [self.x, self.y, self.theta]


@dataclass(frozen=True)
class Target:
    """A target position, optionally with a heading or a heading range.

    Parameters
    ----------
    x, y : float
        Target position in mm.
    heading : float or None
        Required arrival heading (rad); ``None`` leaves it free.
    heading_range : (float, float) or None
        Allowed arrival headings ``(lo, hi)`` with lo ≤ hi (rad, not wrapped);
        exclusive with ``heading``.
    tolerance : float
        How close (mm) the path's last point must come to (x, y); README "Conventions in brief": 0.5.
    """

    x: float
    y: float
    heading: float | None = None
    heading_range: tuple[float, float] | None = None
    tolerance: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _finite("target.x", self.x))
        object.__setattr__(self, "y", _finite("target.y", self.y))
        if self.heading is not None:
            object.__setattr__(self, "heading", _finite("target.heading", self.heading))
        if self.heading_range is not None:
            if self.heading is not None:
                raise InputError("target: expected heading or heading_range, got both")
            try:
                lo, hi = (_finite("target.heading_range", v) for v in self.heading_range)
            except TypeError:
                raise InputError(f"target.heading_range: expected (lo, hi), got {self.heading_range!r}") from None
            if lo > hi:
                raise InputError(f"target.heading_range: expected lo <= hi, got {(lo, hi)!r}")
            object.__setattr__(self, "heading_range", (lo, hi))
        tol = _finite("target.tolerance", self.tolerance)
        if tol <= 0:
            raise InputError(f"target.tolerance: expected > 0, got {tol!r}")
        object.__setattr__(self, "tolerance", tol)

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    @property
    def has_heading(self) -> bool:
        """Whether the target fixes an arrival heading or a range of them."""
        return self.heading is not None or self.heading_range is not None

    def heading_ok(self, theta: float, tol: float = HEADING_TOL_RAD) -> bool:
        """Whether an arrival heading satisfies the target's heading requirement."""
        if self.heading is not None:
            return abs(float(wrap_angle(theta - self.heading))) <= tol
        if self.heading_range is not None:
            lo, hi = self.heading_range
            mid = 0.5 * (lo + hi)
            return abs(float(wrap_angle(theta - mid))) <= 0.5 * (hi - lo) + tol
        return True

    def to_list(self) -> list[float]:
        return [self.x, self.y]


def as_pose(p: "PoseLike") -> Pose:
    """Accept a :class:`Pose` or an ``(x, y, theta)`` sequence."""
    if isinstance(p, Pose):
        return p
    try:
        x, y, t = p
    except (TypeError, ValueError):
        raise InputError(f"start: expected a Pose or (x, y, theta), got {p!r}") from None
    return Pose(x, y, t)


def as_target(t: "TargetLike") -> Target:
    """Accept a :class:`Target` or an ``(x, y)`` sequence."""
    if isinstance(t, Target):
        return t
    try:
        x, y = t
    except (TypeError, ValueError):
        raise InputError(f"target: expected a Target or (x, y), got {t!r}") from None
    return Target(x, y)


#: What the API accepts as a start pose: a :class:`Pose` or ``(x, y, θ)`` (mm, rad).
PoseLike = Union[Pose, Sequence[float]]
#: What the API accepts as a target: a :class:`Target` or ``(x, y)`` (mm).
TargetLike = Union[Target, Sequence[float]]

