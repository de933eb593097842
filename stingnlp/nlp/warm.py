"""Warm starts for a replan: the previous solution's primal and dual values moved onto
the mesh of the remaining path.

A replan solves the same NLP from a tip a little way along the previous path.  Its mesh
covers the remaining length, so node k of the new mesh is not node k of the old one;
resampling only the states (and dropping the multipliers) leaves IPOPT to rediscover the
active set and the adjoint.  Here both are interpolated along the arc length:

* states at the new nodes from the previous solved curve (exact, so the continuity
  defects start near zero), controls as the differences of the resampled curvature;
* every multiplier block by what it is attached to — nodes (N + 1 values), intervals
  (N), field points (2N + 1: nodes, then midpoints), the continuity defects (one row of
  N per state, at the interval ends) — by linear interpolation in s; multipliers of
  point-wise inequalities and bounds are quadrature-like (a density times the spacing),
  so they are scaled by h_new / h_old; the defects' (an adjoint) are not.  Blocks of any
  other size (start, target, arrival, scalars) are copied.

A model with ``normal_pairs`` (the spatial one) has a frame the start pose fixes only up
to a rotation about the tangent; the remaining part is turned by that rotation so that
node 0 matches the tip's start frame, and the multipliers of the mixed blocks with it.
"""

from __future__ import annotations

import numpy as np

#: The continuity-defect block of the constraint layout (:class:`~.transcription.Transcription`).
DYNAMICS = "dynamics"


def _grids(n: int, length: float, s0: float = 0.0):
    nodes = s0 + np.linspace(0.0, length, n + 1)
    return nodes, 0.5 * (nodes[:-1] + nodes[1:])


def _move(vec, layout, n_old, old, new, ratio, n_states, scale=1.0):
    """One multiplier vector on ``layout`` (old mesh) → the new mesh's, block by block."""
    (on, om), (nn, nm) = old, new
    out = []
    for b in layout.blocks:
        v = np.asarray(vec[layout.slices[b.name]], float) * scale
        if b.name == DYNAMICS and v.size == n_states * n_old:
            rows = v.reshape(n_states, n_old)
            out.append(np.concatenate([np.interp(nn[1:], on[1:], r) for r in rows]))
        elif v.size == n_old + 1:
            out.append(ratio * np.interp(nn, on, v))
        elif v.size == n_old:
            out.append(ratio * np.interp(nm, om, v))
        elif v.size == 2 * n_old + 1:
            out.append(ratio * np.concatenate([np.interp(nn, on, v[:n_old + 1]), np.interp(nm, om, v[n_old + 1:])]))
        else:
            out.append(v.copy())
    return np.concatenate(out) if out else np.zeros(0)


def _rotate(blocks: dict, pairs, cs) -> dict:
    c, s = cs
    out = dict(blocks)
    for a, b in pairs:
        if a in out and b in out:
            va, vb = np.asarray(out[a], float), np.asarray(out[b], float)
            out[a], out[b] = c * va + s * vb, -s * va + c * vb
    return out


def moved_duals(attempt, previous, current, s0: float, length: float, twist=(1.0, 0.0), scale=1.0):
    """``(lam_x, lam_g)`` of ``attempt`` (solved on the transcription ``previous``) moved
    onto the mesh of the transcription ``current`` over [s0, s0 + length] of the previous
    path, turned by ``twist`` = (cos ψ, sin ψ) and multiplied by ``scale`` (the ratio of
    the objectives' scales, e.g. D_old / D_new) (module doc)."""
    n_old, n = attempt.n, current.n
    L_old = float(np.ravel(attempt.values["L"])[0])
    old, new = _grids(n_old, L_old), _grids(n, length, s0)
    ratio = (length / n) / max(L_old / n_old, 1e-12)
    states = previous.model.states
    lam_x = _move(attempt.lam_x, previous.x, n_old, old, new, ratio, len(states), scale)
    lam_g = _move(attempt.lam_g, previous.g, n_old, old, new, ratio, len(states), scale)
    # the start constraint's multipliers are the costate at the new start: the defect
    # multipliers of the old interval ending there (the tail of an optimum is optimal)
    first = getattr(current.model, "start_states", ())
    if first and "start" in current.g and DYNAMICS in previous.g:
        rows = dict(zip(states, attempt.lam_g[previous.g.slices[DYNAMICS]].reshape(len(states), n_old)))
        sl = current.g.slices["start"]
        lam_g[sl] = [scale * np.interp(s0, old[0][1:], rows[k]) for k in first]
    pairs = getattr(current.model, "normal_pairs", ())
    if pairs:
        if first:
            sl = current.g.slices["start"]
            lam_g[sl] = list(_rotate(dict(zip(first, lam_g[sl])), pairs, twist).values())
        lam_x = current.x.pack(_rotate(current.x.unpack(lam_x), pairs, twist))
        sl = current.g.slices[DYNAMICS]
        rows = dict(zip(states, lam_g[sl].reshape(len(states), n)))
        lam_g[sl] = np.concatenate([r for r in _rotate(rows, pairs, twist).values()])
    return lam_x, lam_g


def remaining_kappa(model, curve, s0: float, n: int, tip) -> dict:
    """``{"k1", "k2"}`` of :func:`remaining_values` of the spatial ``curve`` with the
    ``tip`` pose, alone (the same numbers: the curvature at the nodes turned to the tip's
    start frame), without the states it does not need."""
    k1, k2 = curve.kappa(s0 + np.linspace(0.0, curve.length - s0, n + 1))
    twist = model.twist_to(curve.frame_states(np.array([s0])), tip)
    return _rotate({"k1": k1, "k2": k2}, model.normal_pairs, twist)


def remaining_values(model, curve, s0: float, n: int, tip=None) -> tuple[dict, tuple]:
    """Block values of the previous solved ``curve`` from arc length ``s0`` to its end on
    an ``n``-interval mesh, and the twist (cos ψ, sin ψ) applied; with the ``tip`` pose
    the position offset of the tip from the curve at ``s0`` is blended out linearly
    along the remaining length and the frame turned to its start frame."""
    length = curve.length - s0
    s = s0 + np.linspace(0.0, length, n + 1)
    st = curve.states(s)
    values = {k: np.asarray(st[k], float) for k in model.states}
    twist = (1.0, 0.0)
    if tip is not None:
        fade = 1.0 - np.linspace(0.0, 1.0, n + 1)
        for j, k in enumerate(("x", "y", "z")[:len(model.position(values))]):
            values[k] = values[k] + (float(tip.position[j]) - values[k][0]) * fade
        if getattr(model, "normal_pairs", ()):
            twist = model.twist_to(values, tip)
            values = _rotate(values, model.normal_pairs, twist)
    values.update(model.resize(dict(values, L=length), n))
    values["L"] = length
    return values, twist
