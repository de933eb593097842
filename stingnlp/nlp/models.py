"""Kinematic models of the probe for the NLP: state, control, exact per-interval propagation.

A model tells the transcription (:mod:`stingnlp.nlp.transcription`) what a node holds and
how one mesh interval carries it on; it knows nothing of costs, constraints or solvers.
Its interface (what :class:`PlanarModel` implements, and a spatial model would too):

``states``, ``controls``
    names of the node (N + 1 values each) and interval (N values each) quantities,
    which are also the names of the decision blocks;
``bounds(name)``
    the box of a state or control;
``propagate(nodes, controls, h, frac)``
    the states at fraction ``frac`` of every interval, from the nodes at its start
    (symbolic; the interval-end values give the continuity defects);
``position(values)``
    the coordinates at which the map's fields are evaluated (a list, one per axis);
``start_residual``, ``target_residual``, ``pinned``
    the boundary conditions (start pose fixed, target position fixed, heading and
    entry curvature bounds) in terms of the parameters ``start`` and ``target``
    (``start_size``, ``target_size`` values, from ``start_values``, ``target_values``);
``distance``, ``rates``
    the straight-line start–target distance D (mm) that normalises the cost, and the
    control-derived quantities an integrand may use (``kappa_rate``);
``guess(path, n)``, ``resize(values, n)``, ``curve(values)``
    numeric: a mesh initial point from a path, onto another mesh, and the dense
    evaluator of a solution.

A non-twisting spatial model (position p, frame (T, M1, M2), curvatures (κ1, κ2),
controls (κ1', κ2')) is another class with the same members; the problem and the
transcription do not change.

The planar model
----------------
State (x, y, θ, κ) at nodes, control κ' = u_i piecewise constant, so on interval i

    κ(σ) = κ_i + u_i σ,    θ(σ) = θ_i + κ_i σ + u_i σ²/2      (exact),

and x(σ) = x_i + ∫₀^σ cos θ, y likewise, by ``quadrature``-point Gauss–Legendre on the
exact quadratic θ (3 points: position defect ≤ 1e-6 mm against a 12-point integration,
``python benchmarks/nlp.py --transcription``).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..geometry import wrap_angle

#: Gauss–Legendre points of the NLP's position quadrature per interval (see above).
GAUSS_POINTS = 3
#: Gauss–Legendre points of the dense evaluator (:class:`PlanarCurve`): exact to
#: rounding for the quadratic θ over one interval at the mesh sizes used.
DENSE_GAUSS_POINTS = 6
#: Dense samples per mesh interval handed to the validator.
SAMPLES_PER_INTERVAL = 8
#: Sampling step (mm) of a warm start's κ before smoothing it (:meth:`PlanarModel.guess`).
GUESS_KAPPA_STEP = 0.25


def gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


#: The dense evaluator's nodes and weights (computed once: numpy's leggauss takes 0.4 ms).
_DENSE_GAUSS = gauss(DENSE_GAUSS_POINTS)

#: A solved curve's positions are chained (:func:`chain_points`, :meth:`PlanarCurve.__call__`,
#: :meth:`~stingnlp.nlp.models3d.SpatialCurve.__call__`) on grids this fine (mm):
#: Simpson's rule for the tangent between consecutive samples, whose error on one step
#: is of order step⁵·κ⁴/2880, far below rounding for any bounded curvature.
CHAIN_STEP = 0.05


def chain_points(s, i, sig) -> tuple[bool, Any, Any]:
    """Whether the arc lengths ``s`` (in intervals ``i``, at offsets ``sig`` in them) are
    sorted and fine enough to chain (steps ≤ :data:`CHAIN_STEP`); then each sample's
    ``lo``, the offset of the sample before it in its interval (0 for an interval's
    first sample: its node), and the mask of those first samples."""
    ds = np.diff(s)
    if not (s.size > 1 and bool(np.all(ds >= 0.0)) and float(ds.max()) <= CHAIN_STEP):
        return False, None, None
    first = np.ones(s.size, bool)
    first[1:] = i[1:] != i[:-1]
    lo = np.where(first, 0.0, np.concatenate([[0.0], sig[:-1]]))
    return True, lo, first


def tangents_before(first, t_at, t_node):
    """The tangent at each sample's ``lo`` (:func:`chain_points`): the sample before's
    (``t_at``, (m,) or (d, m)), or at an interval's ``first`` sample its node's
    (``t_node``, read there; broadcast to ``t_at``'s shape)."""
    t_node = np.broadcast_to(t_node, np.shape(t_at))
    starts = np.flatnonzero(first)
    t_lo = np.empty(np.shape(t_at))
    t_lo[..., 1:] = t_at[..., :-1]
    t_lo[..., starts] = t_node[..., starts]
    return t_lo


def chained_displacement(sig, lo, first, t_at, t_mid, t_lo):
    """Displacement of each sample from its interval's node: Simpson's rule for the unit
    tangent over [lo, σ] from each sample to the next, summed within each interval.
    ``t_at``, ``t_mid``, ``t_lo``: tangent components (m,) or (d, m) (samples along the
    last axis) at the samples, at the midpoints (lo + σ)/2 and at lo
    (:func:`tangents_before`)."""
    starts = np.flatnonzero(first)
    step = (sig - lo) / 6.0 * (t_lo + 4.0 * t_mid + t_at)
    run = np.cumsum(step, axis=-1)
    # less each interval's sum before its first sample (one value an interval, repeated)
    before = run[..., starts] - step[..., starts]
    return run - np.repeat(before, np.diff(np.append(starts, np.size(sig))), axis=-1)


def rechained_nodes(first, u, h: float):
    """The nodes ``(x, y, θ, κ)`` (N + 1 each) that the controls ``u`` (N, 1/mm²) steer
    from the ``first`` node over intervals of ``h`` mm: κ and θ exactly, the positions
    by :data:`DENSE_GAUSS_POINTS`-point quadrature of each interval (exact to rounding
    for the quadratic θ), summed."""
    x0, y0, th0, k0 = first
    u = np.asarray(u, float)
    kappa = k0 + np.concatenate([[0.0], np.cumsum(u * h)])
    theta = th0 + np.concatenate([[0.0], np.cumsum(kappa[:-1] * h + 0.5 * u * h * h)])
    tau, w = _DENSE_GAUSS
    q = h * tau[None, :]
    th = theta[:-1, None] + kappa[:-1, None] * q + 0.5 * u[:, None] * q ** 2
    x = x0 + np.concatenate([[0.0], np.cumsum(h * (np.cos(th) @ w))])
    y = y0 + np.concatenate([[0.0], np.cumsum(h * (np.sin(th) @ w))])
    return x, y, theta, kappa


class PlanarModel:
    """The planar probe: state (x, y, θ, κ), control κ' (see the module docstring).

    Parameters
    ----------
    probe : Probe
        κmax = 1/rmin (1/mm) and κ'max (1/mm²) bound κ and the control.
    extent : (xmin, xmax, ymin, ymax)
        The map's box (mm); the positions stay inside it.
    quadrature : int
        Gauss–Legendre points per interval for the positions.
    """

    states = ("x", "y", "theta", "kappa")
    controls = ("u",)
    #: sizes of the boundary-condition parameter blocks
    start_size, target_size = 3, 2

    def __init__(self, probe, extent, quadrature: int = GAUSS_POINTS):
        self.kappa_max = probe.kappa_max
        self.kappa_rate_max = probe.kappa_rate_max
        self.extent = tuple(float(v) for v in extent)
        self.quadrature = int(quadrature)

    # ------------------------------------------------------------------ symbolic
    def bounds(self, name: str) -> tuple[float, float]:
        """The box of a state or control (mm, rad, 1/mm, 1/mm²)."""
        xmin, xmax, ymin, ymax = self.extent
        return {"x": (xmin, xmax), "y": (ymin, ymax), "theta": (-math.inf, math.inf),
                "kappa": (-self.kappa_max, self.kappa_max),
                "u": (-self.kappa_rate_max, self.kappa_rate_max)}[name]

    def propagate(self, nodes: dict, controls: dict, h, frac: float) -> dict:
        """States at ``frac`` · h into every interval (vectors of N), exact in θ and κ."""
        x, y, th, k = (nodes[n][:-1] for n in self.states)
        u = controls["u"]
        sig_end = frac * h
        sx = sy = 0
        for tj, wj in zip(*gauss(self.quadrature)):
            sig = sig_end * tj
            t = th + k * sig + 0.5 * u * sig * sig
            sx = sx + wj * ca.cos(t)
            sy = sy + wj * ca.sin(t)
        return {"x": x + sig_end * sx, "y": y + sig_end * sy,
                "theta": th + k * sig_end + 0.5 * u * sig_end * sig_end, "kappa": k + u * sig_end}

    def position(self, values: dict) -> list:
        """Where the fields are evaluated: ``[x, y]``."""
        return [values["x"], values["y"]]

    def start_residual(self, nodes: dict, start) -> list:
        """Start pose fixed: (x, y, θ) at node 0 minus the ``start`` parameters."""
        return [nodes["x"][0] - start[0], nodes["y"][0] - start[1], nodes["theta"][0] - start[2]]

    def target_residual(self, nodes: dict, target) -> list:
        """Target position fixed at the last node."""
        return [nodes["x"][-1] - target[0], nodes["y"][-1] - target[1]]

    # ------------------------------------------------------------------ numeric
    @staticmethod
    def distance(start, target) -> float:
        """Straight-line distance (mm) from the start to the target."""
        return math.hypot(target.x - start.x, target.y - start.y)

    @staticmethod
    def rates(controls: dict) -> dict:
        """Control-derived quantities an integrand may use: ``kappa_rate`` (1/mm²)."""
        return {"kappa_rate": controls["u"]}

    @staticmethod
    def start_values(pose) -> np.ndarray:
        return np.array([pose.x, pose.y, pose.theta])

    @staticmethod
    def target_values(target) -> np.ndarray:
        return np.array([target.x, target.y])

    def pinned(self, target, kappa0, guess: dict) -> list[tuple[str, int, float, float]]:
        """Bounds on single node values: ``(block, index, lower, upper)``.

        κ(0) = ``kappa0`` when given; the arrival heading fixed or within a range, on the
        branch of θ nearest the guess's final heading (θ is not wrapped along a path).
        """
        out = []
        if kappa0 is not None:
            out.append(("kappa", 0, kappa0, kappa0))
        th_end = float(guess["theta"][-1])
        if target.heading is not None:
            th = th_end + float(wrap_angle(target.heading - th_end))
            out.append(("theta", -1, th, th))
        elif target.heading_range is not None:
            lo, hi = target.heading_range
            mid = 0.5 * (lo + hi)
            shift = th_end + float(wrap_angle(mid - th_end)) - mid
            out.append(("theta", -1, lo + shift, hi + shift))
        return out

    def guess(self, path, n: int) -> dict:
        """A path resampled onto an N-interval mesh as a consistent initial point.

        κ is smoothed over the length a rate-limited probe needs to change curvature (so
        that u = Δκ/h respects κ'max where possible), then clipped; θ and (x, y) are
        taken from the path.  Returns ``{"L", "x", "y", "theta", "kappa", "u"}``.
        """
        L = path.length
        s = np.linspace(0.0, L, n + 1)
        sd = np.linspace(0.0, L, max(2, int(L / GUESS_KAPPA_STEP)) + 1)
        kd = np.interp(sd, path.s, path.kappa)
        ramp = 2 * self.kappa_max / self.kappa_rate_max
        win = max(1, int(round(min(ramp, 0.5 * L) / (sd[1] - sd[0]))))
        kd = np.convolve(np.pad(kd, win, mode="edge"), np.ones(2 * win + 1) / (2 * win + 1), mode="same")[win:-win]
        k = np.clip(np.interp(s, sd, kd), -self.kappa_max, self.kappa_max)
        return {"L": L, "x": np.interp(s, path.s, path.x), "y": np.interp(s, path.s, path.y),
                "theta": np.interp(s, path.s, np.unwrap(path.theta)), "kappa": k,
                "u": self._rate(k, L / n)}

    def resize(self, values: dict, n_new: int) -> dict:
        """A solution interpolated onto an ``n_new``-interval mesh (same L)."""
        n_old = len(values["x"]) - 1
        so, sn = np.linspace(0, 1, n_old + 1), np.linspace(0, 1, n_new + 1)
        out = {k: np.interp(sn, so, values[k]) for k in self.states}
        out["u"] = self._rate(out["kappa"], float(np.ravel(values["L"])[0]) / n_new)
        return out

    def _rate(self, k, h):
        return np.clip(np.diff(k) / h, -self.kappa_rate_max, self.kappa_rate_max)

    def curve(self, values: dict) -> "PlanarCurve":
        return PlanarCurve(values)


class PlanarCurve:
    """The solved curve: κ(s) piecewise linear, θ(s) piecewise quadratic, exact.

    Evaluate at any arc length (mm) with ``curve(s) -> (x, y, θ, κ)``; positions by
    Gauss–Legendre quadrature from the interval's start node.

    The curve is the one the controls u steer from the first node: the nodes after it
    are re-chained (:func:`rechained_nodes`) rather than read from the solution, whose
    continuity defects IPOPT meets only to its tolerance.  Read as they are, the nodes
    left the positions 1e-7–5e-7 mm off across each node, which the validator's
    chord-turning κ' (chords 0.1 mm) saw as up to 3.8 % over the bound (5 of the 36
    benchmark cases' first solves, each re-solved on 2N or 4N).

    Parameters
    ----------
    values : dict
        ``L`` and the node values ``x, y, theta, kappa`` (N + 1) and ``u`` (N); of the
        nodes only the first is used.
    """

    def __init__(self, values: dict):
        self.length = float(np.ravel(values["L"])[0])
        self.u = np.asarray(values["u"], float).copy()
        self.n = len(self.u)
        self.h = self.length / self.n
        self._tau, self._w = _DENSE_GAUSS
        first = [float(np.ravel(values[k])[0]) for k in ("x", "y", "theta", "kappa")]
        self.x, self.y, self.theta, self.kappa = rechained_nodes(first, self.u, self.h)
        self._tangents = np.array([np.cos(self.theta), np.sin(self.theta)])

    def kappa_rate(self, s) -> np.ndarray:
        """κ'(s) (1/mm²), piecewise constant."""
        return self.u[self._interval(np.asarray(s, float))]

    def _interval(self, s):
        return np.clip((s // self.h).astype(int), 0, self.n - 1)

    def _sorted_intervals(self, s):
        """:meth:`_interval` of sorted ``s`` by where the nodes fall among them (a node's
        own arc length starts its interval)."""
        starts = np.searchsorted(s, self.h * np.arange(1, self.n), side="left")
        return np.repeat(np.arange(self.n), np.diff(np.concatenate([[0], starts, [s.size]])))

    def __call__(self, s):
        """``(x, y, θ, κ)`` at arc lengths ``s`` (mm, clipped to [0, L]).  On a dense
        grid (sorted, steps ≤ :data:`CHAIN_STEP`) the positions are the node's plus the
        chained Simpson integrals of the tangent (:func:`chained_displacement`); the
        tangent at each midpoint is the bisector of those at the step's ends, turned by
        the quadratic θ's offset from their mean, u·(σ − lo)²/8 (one angle a sample).
        Otherwise the interval's Gauss quadrature over [0, σ] for each sample
        (:data:`DENSE_GAUSS_POINTS` angles a sample)."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        ordered = s.size > 1 and bool(np.all(s[1:] >= s[:-1]))
        i = self._sorted_intervals(s) if ordered else self._interval(s)
        sig = s - i * self.h
        chained, lo, first = chain_points(s, i, sig)
        if not chained:
            return self._eval(i, sig)
        k0, u = self.kappa[i], self.u[i]
        th = self.theta[i] + k0 * sig + 0.5 * u * sig ** 2
        t_at = np.empty((2, s.size))
        np.cos(th, out=t_at[0]), np.sin(th, out=t_at[1])
        t_lo = tangents_before(first, t_at, self._tangents[:, i])
        # the midpoint's angle is the ends' mean less δ = u·(σ − lo)²/8 (θ quadratic);
        # the bisector has the mean angle (the ends turn far less than π apart)
        b = t_lo + t_at
        b /= np.sqrt(b[0] * b[0] + b[1] * b[1])
        delta = 0.125 * u * (sig - lo) ** 2
        d2 = delta * delta          # (the series to rounding for |δ| < 4e-3: |u| < 13 /mm²)
        c, sn = 1.0 - d2 * (0.5 - d2 / 24.0), delta * (1.0 - d2 / 6.0)
        t_mid = np.array([c * b[0] + sn * b[1], c * b[1] - sn * b[0]])
        d = chained_displacement(sig, lo, first, t_at, t_mid, t_lo)
        return self.x[i] + d[0], self.y[i] + d[1], th, k0 + u * sig

    def _eval(self, i, sig):
        q = sig[:, None] * self._tau[None, :]
        thq = self.theta[i, None] + self.kappa[i, None] * q + 0.5 * self.u[i, None] * q ** 2
        x = self.x[i] + sig * (np.cos(thq) @ self._w)
        y = self.y[i] + sig * (np.sin(thq) @ self._w)
        th = self.theta[i] + self.kappa[i] * sig + 0.5 * self.u[i] * sig ** 2
        return x, y, th, self.kappa[i] + self.u[i] * sig

    def samples(self, per_interval: int = SAMPLES_PER_INTERVAL):
        """Dense ``(s, x, y, θ, κ)``: ``per_interval`` points per interval from each node, and the end node."""
        i = np.repeat(np.arange(self.n), per_interval)
        sig = np.tile(np.arange(per_interval) / per_interval * self.h, self.n)
        x, y, th, k = self._eval(i, sig)
        return (np.append(i * self.h + sig, self.length), np.append(x, self.x[-1]), np.append(y, self.y[-1]),
                np.append(th, self.theta[-1]), np.append(k, self.kappa[-1]))
