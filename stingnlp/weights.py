"""Cost weights (α length, β clearance, γ risk), checked once for every user of them
(the NLP's objective and the thesis' path selection)."""

from __future__ import annotations

import math

from .errors import InputError

#: How far (absolute) α + β + γ may be from 1.
WEIGHTS_SUM_TOL = 1e-9


def check_weights(weights) -> tuple:
    """``(α, β, γ)``: three finite non-negative numbers summing to 1 (within 1e-9)."""
    try:
        w = tuple(float(v) for v in weights)
    except (TypeError, ValueError):
        raise InputError(f"weights: expected three numbers (alpha, beta, gamma), got {weights!r}") from None
    if len(w) != 3:
        raise InputError(f"weights: expected three numbers (alpha, beta, gamma), got {len(w)}")
    if not all(math.isfinite(v) and v >= 0 for v in w):
        raise InputError(f"weights: expected non-negative finite numbers, got {w!r}")
    if abs(sum(w) - 1.0) > WEIGHTS_SUM_TOL:
        raise InputError(f"weights: expected alpha + beta + gamma = 1, got {w!r} (sum {sum(w):g})")
    return w
