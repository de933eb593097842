"""The probe's mechanical limits."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError

#: Default bound on |dκ/ds| in 1/mm².  With rmin = 35 mm it takes about 14 mm of
#: insertion to go from a straight probe to the tightest turn, which is the order
#: of the STING probe's segment-offset actuation (thesis 2.1).
DEFAULT_KAPPA_RATE_MAX = 0.002


def _finite_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)):      # True is not 1.0 mm
        raise InputError(f"{name}: expected a number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if math.isnan(value) or math.isinf(value):
        raise InputError(f"{name}: expected a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name}: expected {bound}, got {value!r}")
    return value


@dataclass(frozen=True)
class Probe:
    """Limits of a steerable probe.

    Parameters
    ----------
    rmin : float
        Minimum radius of curvature in mm; |κ| ≤ 1/rmin everywhere.
    diameter : float
        Probe diameter in mm; obstacles are dilated by diameter/2.
    kappa_rate_max : float
        Bound on |dκ/ds| in 1/mm² (default :data:`DEFAULT_KAPPA_RATE_MAX`).
    max_length : float or None
        Optional maximum insertion length in mm.
    """

    rmin: float
    diameter: float = 2.0
    kappa_rate_max: float = DEFAULT_KAPPA_RATE_MAX
    max_length: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rmin", _finite_positive("rmin", self.rmin))
        object.__setattr__(self, "diameter", _finite_positive("diameter", self.diameter, allow_zero=True))
        object.__setattr__(self, "kappa_rate_max", _finite_positive("kappa_rate_max", self.kappa_rate_max))
        if self.max_length is not None:
            object.__setattr__(self, "max_length", _finite_positive("max_length", self.max_length))

    @property
    def kappa_max(self) -> float:
        """Curvature bound 1/rmin in 1/mm."""
        return 1.0 / self.rmin

    def to_dict(self) -> dict:
        d = {"rmin": self.rmin, "diameter": self.diameter, "kappa_rate_max": self.kappa_rate_max}
        if self.max_length is not None:
            d["max_length"] = self.max_length
        return d
