"""Path helpers of the 2-D NLP front end (:mod:`stingnlp.planners.nlp`): the warm-start
reader shared with 3-D, the replanning guess and the homotopy test."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..path import Path
from ..result import PlanResult
from ._common import Curve


def same_homotopy(cspace, a: Path, b: Path) -> bool:
    """Whether two paths with the same end points enclose no obstacle between them
    (:func:`stingnlp.planners.corridors.same_class`)."""
    from .corridors import same_class

    return same_class(cspace, a, b)


def _with_corridors(res: PlanResult, previous: PlanResult) -> PlanResult:
    """``res`` keeping the previous query's corridors (``info["corridors"]``) for the next replan."""
    if res.info.get("corridors") or not previous.info.get("corridors"):
        return res
    return replace(res, info=dict(res.info, corridors=previous.info["corridors"]))


def _remainder(p: Path, start) -> Path:
    """The part of ``p`` from its point nearest to ``start`` on, shifted so that it
    starts at the ``start`` pose, the offset blended out along s."""
    i = int(np.argmin(np.hypot(p.x - start.x, p.y - start.y)))
    s0 = p.s[i]
    rest = p.s >= s0
    dx, dy, dth = start.x - p.x[i], start.y - p.y[i], start.theta - p.theta[i]
    sr = p.s[rest] - s0
    fade = np.clip(1 - sr / max(sr[-1], 1e-9), 0, 1)
    return Path(sr, np.column_stack([p.x[rest] + dx * fade, p.y[rest] + dy * fade,
                                     p.theta[rest] + dth * fade, p.kappa[rest]]), "replan-guess")


def _as_paths(initial, path_type=Path):
    """The warm starts in ``initial`` (None, a PlanResult or a ``path_type``, or a list
    of them) as a list; results without a path are dropped."""
    if initial is None:
        return []
    items = initial if isinstance(initial, (list, tuple)) else [initial]
    out = []
    for g in items:
        if isinstance(g, PlanResult):
            if g.path is not None:
                out.append(g)
        elif isinstance(g, path_type):
            out.append(g)
        else:
            raise InputError(f"initial: expected a PlanResult or {path_type.__name__} (or a list of them), "
                             f"got {type(g).__name__}")
    return out


def exact_curve(curve) -> Curve:
    """A solved :class:`~stingnlp.nlp.models.PlanarCurve` (or a window replan's
    :class:`~stingnlp.planners.nlp_replan.SplicedCurve`) as the exact
    :class:`~stingnlp.planners._common.Curve` that :func:`~stingnlp.planners._common.finish`
    samples at s_k = k·ds and validates at the validator's dense step (not
    re-interpolated from a few samples per interval: on a 4 mm mesh, eight samples per
    interval left θ off by up to h²κ'/8 = 6e-5 rad between them and the path's positions
    off the curve by 2e-8 mm, which the validator's chord-turning κ' on a resampling at
    0.1 mm saw as 1.2 % over the bound)."""
    def columns(s):
        s = np.clip(s, 0.0, curve.length)
        return (s, *curve(s))

    return Curve(curve.length, lambda s: np.column_stack(columns(s)), columns)
