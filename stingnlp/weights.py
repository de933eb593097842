"""Cost weights (α length, β clearance, γ risk), checked once for every user of them
(the NLP's objective and the thesis' path selection)."""

from __future__ import annotations

import math

from .errors import InputError

#: How far (absolute) α + β + γ may be from 1.
WEIGHTS_SUM_TOL = 1e-9

#: The NLP's default weights (α length, β clearance, γ risk); they sum to 1 as in the
#: thesis.  Risk first, then length; the hard margin already keeps the probe off `avoid`,
#: so clearance beyond it gets a small weight (with β = 0.1 the ventricle regression case
#: took half as much risk again, 4.3 → 6.6, for about 1 mm more clearance).  The global
#: search's cost-to-go field uses the same α and γ.
NLP_WEIGHTS = (0.25, 0.02, 0.73)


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
