"""Ready-made extra terms for the NLP (``NLPOptions(extra_costs=…, extra_constraints=…)``),
and examples of writing one's own: each is a few lines on the public
:class:`~stingnlp.nlp.PathConstraint` / :func:`~stingnlp.nlp.integral`.
"""

from __future__ import annotations

import casadi as ca

from .problem import CostTerm, PathConstraint, integral


def keep_away(point, distance: float, *, name: str = "keep_away") -> PathConstraint:
    """A hard constraint: every point of the path at least ``distance`` mm from ``point``
    (x, y in mm), at the field points and on the dense solved path.

    Written on the squared distance (smooth everywhere).
    """
    px, py = (float(v) for v in point)
    d2 = float(distance) ** 2
    return PathConstraint(name, lambda pt: (pt.x - px) ** 2 + (pt.y - py) ** 2, lower=d2)


def near_point_cost(point, sigma: float, weight: float, *, name: str = "near_point") -> CostTerm:
    """A soft cost: ``weight · ∫ exp(−d²/2σ²) ds / D`` with d the distance (mm) to
    ``point`` — an extra risk bump of width ``sigma`` mm that the path is pushed away
    from (e.g. an eloquent area the risk map does not show)."""
    px, py = (float(v) for v in point)
    two_s2 = 2.0 * float(sigma) ** 2
    return integral(name, float(weight), lambda pt: ca.exp(-((pt.x - px) ** 2 + (pt.y - py) ** 2) / two_s2))
