"""The spatial probe that does not twist: the 3-D kinematic model of the NLP.

The same interface as :class:`~stingnlp.nlp.models.PlanarModel` (see the docstring of
:mod:`stingnlp.nlp.models`), so :func:`~stingnlp.nlp.problem.standard_problem` and
:class:`~stingnlp.nlp.transcription.Transcription` are used unchanged.

State at a node: position p = (x, y, z) (mm), the rotation-minimising frame R = [T M1 M2]
(nine entries ``t*``, ``a*`` (M1), ``b*`` (M2)), curvature (κ1, κ2) (1/mm) in that frame;
controls (κ1', κ2') = (u1, u2) (1/mm²) constant per interval, so κ is linear in s.  The
frame equations T' = κ1 M1 + κ2 M2, M1' = −κ1 T, M2' = −κ2 T are R' = R Â(ω) with the
body angular velocity ω(σ) = (0, −κ2(σ), κ1(σ)), linear in σ on an interval.

The integrator (a Lie-group step on SO(3))
-------------------------------------------
The rotation over [0, σ] of an interval is R(σ) = R_i exp(Ω(σ)) with the 4th-order Magnus
expansion, which for a linear ω = ω0 + σ ω_u is closed-form:

    Ω(σ) = σ ω(σ/2) + σ³/12 · ω0 × ω_u

(ω0 × ω_u lies along the tangent: the body-frame twist a rotation-minimising frame picks
up when the curvature direction turns).  exp is Rodrigues' formula with sin θ/θ and
(1 − cos θ)/θ² as Taylor series in θ² (smooth at θ = 0; exact to rounding for
θ = |Ω| ≤ 0.5 rad, i.e. h·κmax ≤ 0.5).  The position is p_i + ∫₀^σ R(τ) e1 dτ by
``quadrature``-point Gauss–Legendre, each point's rotation by the same Magnus formula.
The step preserves orthonormality exactly, so the frame needs no re-orthonormalisation
and no norm constraint.

Why this one (``python -m stingnlp.nlp.models3d``; defects at the interval end against
an RK4 integration with 4000 steps, worst over random intervals with |κ| = κmax,
|κ'| = κ'max, rmin 35 mm, κ'max 0.002 /mm², h = 2 mm / 4 mm):

=============================  ==================  ==================
step                           position (mm)       frame (−)
=============================  ==================  ==================
Magnus-2 (κ frozen at mid)     1.3e-03 / 1.1e-02   3.6e-05 / 2.8e-04
Magnus-4 (this, 3 GL points)   3.9e-09 / 2.6e-07   1.3e-08 / 4.2e-07
RK4, one step, re-normalised   5.6e-07 / 2.0e-05   1.4e-08 / 5.2e-07
=============================  ==================  ==================

Magnus-4 with 3 points is below IPOPT's constraint tolerance (1e-6) at both mesh sizes
(h ≤ 4 mm is the 3-D planner's spacing), orthonormal by construction, and costs one cross product more
than the frozen-curvature step, which is three orders worse in position; one RK4 step
is 100× worse in position and leaves the frame off SO(3) (a re-orthonormalisation the
NLP cannot express smoothly).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import casadi as ca
import numpy as np

# CHAIN_STEP is re-exported: the 3-D curve's chaining step is the 2-D one's
from ..geometry3d import cross, cross3
from .models import CHAIN_STEP, GAUSS_POINTS, chain_points, chained_displacement, gauss, tangents_before  # noqa: F401

#: Taylor terms (in θ²) of sin θ/θ and (1 − cos θ)/θ²: error < 3e-10 for θ ≤ 0.5 rad.
TAYLOR_TERMS = 5
#: Largest rotation (rad) per interval for which the series are exact to rounding.
MAX_STEP_ANGLE = 0.5
#: Gauss–Legendre points of the dense evaluator (:class:`SpatialCurve`).
DENSE_GAUSS_POINTS = 6
#: Floor (1/mm², squared) under the rate's square root, so that |κ'| is smooth at 0.
RATE_EPS = 1e-20
#: Sampling step (mm) of a warm start's curvature before smoothing (as planar).
GUESS_KAPPA_STEP = 0.25

#: The κ components' box, in κmax: wider than the disc κ1² + κ2² ≤ κmax² that bounds
#: them (a box at κmax touches the disc, and two barriers then hold the same point); the
#: Magnus series stay exact to 1e-9 up to this (h·κ ≤ 0.52 rad).  Together with free
#: frame entries (they were boxed in [−1, 1], redundant for an orthonormal frame, and an
#: entry near ±1 — a tangent near an axis — pinned the barrier's steps) and κ, κ' scaled
#: by their bounds (:meth:`SpatialModel.scale`), on 19 bundled-volume cases × seeds 0-2
#: (57 queries, interleaved in one process): IPOPT iterations 1256 -> 771 in total, IPOPT
#: time 6.8 -> 4.2 s (sidecar_straight_superior_left 33 -> 8, r35_01 45 -> 12, r35_00
#: 25 -> 15; the worst increase 13 -> 14 iterations, and r50_01 seed 1, 11 -> 15, where
#: the old one refined its mesh to 64 intervals and this does not), every path valid, J
#: within 3.4e-4 relative (sidecar_curved_r50_right seed 2 now refines, risk 0.06 lower).  Scaling alone: 410 -> ~330 iterations on seed 0; free frames
#: without scaling: 443; the κ' box dropped too: a mesh refinement on
#: sidecar_curved_r50_right.
KAPPA_BOX = 1.3

FRAME = ("tx", "ty", "tz", "ax", "ay", "az", "bx", "by", "bz")


def _series(t2, sign_fact):
    """Σ_k c_k t2^k with c_k = (−1)^k / fact(k) (a Horner sum; works on symbols)."""
    out = 0.0
    for k in reversed(range(TAYLOR_TERMS)):
        out = out * t2 + (-1.0) ** k / sign_fact(k)
    return out


def _sinc(t2):          # sin θ / θ = Σ (−1)^k θ^2k / (2k+1)!
    return _series(t2, lambda k: math.factorial(2 * k + 1))


def _cosc(t2):          # (1 − cos θ) / θ² = Σ (−1)^k θ^2k / (2k+2)!
    return _series(t2, lambda k: math.factorial(2 * k + 2))


def magnus_rotation(k1, k2, u1, u2, sig):
    """exp(Ω(σ)) as nine entries (row-major) of the body rotation over [0, σ] with
    κ(τ) = (k1 + u1 τ, k2 + u2 τ) (works on numbers, numpy arrays and CasADi symbols;
    on arrays by :func:`magnus_rotation_array`, the same values)."""
    if isinstance(sig, np.ndarray):
        return magnus_rotation_array(k1, k2, u1, u2, sig)
    return _magnus(k1, k2, u1, u2, sig)


def _magnus(k1, k2, u1, u2, sig):
    """:func:`magnus_rotation`'s formulas, term by term (what the NLP's symbols hold)."""
    w0 = [0.0 * k1, -k2, k1]
    wu = [0.0 * u1, -u2, u1]
    c = cross3(w0, wu)
    # (on arrays as products: numpy's power was a fifth of a dense curve's rotations)
    s3 = (sig * sig * sig if isinstance(sig, np.ndarray) else sig ** 3) / 12.0
    om = [sig * (w0[j] + 0.5 * sig * wu[j]) + s3 * c[j] for j in range(3)]
    t2 = om[0] * om[0] + om[1] * om[1] + om[2] * om[2]
    a, b = _sinc(t2), _cosc(t2)
    x, y, z = om
    # exp(K) = I + a K + b K², K the skew matrix of om
    return [1 + b * (-y * y - z * z), a * -z + b * x * y, a * y + b * x * z,
            a * z + b * x * y, 1 + b * (-x * x - z * z), a * -x + b * y * z,
            a * -y + b * x * z, a * x + b * y * z, 1 + b * (-x * x - y * y)]


def magnus_rotation_array(k1, k2, u1, u2, sig):
    """:func:`magnus_rotation` on numpy arrays, with the same operations on the same
    operands (the same values) less those on its exact zeros (Ω's first two terms have
    no T component, the cross term only one) and its repeated products (b·x, a·z, ...):
    a third of the arithmetic of a dense curve's rotations."""
    c0 = -k2 * u1 - k1 * -u2                     # (w0 × wu)[0]; its other two are zero
    s3 = sig * sig * sig / 12.0
    x = s3 * c0
    y = sig * (-k2 + 0.5 * sig * -u2)
    z = sig * (k1 + 0.5 * sig * u1)
    t2 = x * x + y * y + z * z
    a, b = _sinc(t2), _cosc(t2)
    xx, yy, zz = x * x, y * y, z * z
    ax, ay, az = a * x, a * y, a * z
    bx, by = b * x, b * y
    bxy, bxz, byz = bx * y, bx * z, by * z
    return [1 + b * (-yy - zz), -az + bxy, ay + bxz,
            az + bxy, 1 + b * (-xx - zz), -ax + byz,
            -ay + bxz, ax + byz, 1 + b * (-xx - yy)]


def _apply(R, E):
    """R (9, row-major) times E (9, row-major): a list of nine."""
    return [sum(R[3 * r + m] * E[3 * m + c] for m in range(3)) for r in range(3) for c in range(3)]


def transposed(v):
    """Nine entries of a 3×3 matrix, row-major ↔ column-major (the state's order
    T, M1, M2 is column-major; the algebra here is row-major)."""
    return [v[3 * (i % 3) + i // 3] for i in range(9)]


def step(p, R, k1, k2, u1, u2, sig, quadrature: int = GAUSS_POINTS):
    """Position, frame (row-major nine) and curvature ``sig`` mm into an interval."""
    E = magnus_rotation(k1, k2, u1, u2, sig)
    Rn = _apply(R, E)
    disp = [0.0, 0.0, 0.0]
    for tj, wj in zip(*gauss(quadrature)):
        Ej = magnus_rotation(k1, k2, u1, u2, sig * tj)
        # R Ej e1 = R · (first column of Ej)
        col = [Ej[0], Ej[3], Ej[6]]
        for r in range(3):
            disp[r] = disp[r] + wj * sum(R[3 * r + m] * col[m] for m in range(3))
    pos = [p[r] + sig * disp[r] for r in range(3)]
    return pos, Rn, k1 + u1 * sig, k2 + u2 * sig


def rmf(points, t0, m0):
    """Rotation-minimising frames along a polyline by double reflection (Wang et al.
    2008): unit tangents T (n, 3) and first normals M1 (n, 3) from T(0) = ``t0``,
    M1(0) = ``m0``; tangents from central chord differences."""
    P = np.asarray(points, float)
    T = np.gradient(P, axis=0)
    T /= np.maximum(np.linalg.norm(T, axis=1, keepdims=True), 1e-300)
    T[0] = t0
    # the recurrence on Python floats: numpy's per-call cost on 3-vectors made this loop
    # most of a warm start's mesh guess (2.9 of 3.8 ms on a 90-sample path)
    Pl, Tl = P.tolist(), T.tolist()
    m = [float(v) for v in np.asarray(m0, float).reshape(3)]
    out = [m]

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    for i in range(len(Pl) - 1):
        p, q, t, tn = Pl[i], Pl[i + 1], Tl[i], Tl[i + 1]
        v1 = [q[0] - p[0], q[1] - p[1], q[2] - p[2]]
        c1 = dot(v1, v1)
        if c1 < 1e-30:
            out.append(m)
            continue
        a, b = (2 / c1) * dot(v1, m), (2 / c1) * dot(v1, t)
        rL = [m[j] - a * v1[j] for j in range(3)]
        v2 = [tn[j] - (t[j] - b * v1[j]) for j in range(3)]
        c2 = dot(v2, v2)
        if c2 > 1e-30:
            a = (2 / c2) * dot(v2, rL)
            rL = [rL[j] - a * v2[j] for j in range(3)]
        a = dot(rL, tn)
        rL = [rL[j] - a * tn[j] for j in range(3)]
        r = math.sqrt(dot(rL, rL))
        m = [v / r for v in rL]
        out.append(m)
    return T, np.array(out)


class SpatialModel:
    """The non-twisting spatial probe (see the module docstring).

    Parameters
    ----------
    probe : Probe
        κmax = 1/rmin bounds |κ| (a disc, :meth:`constraints`); κ'max bounds |κ'|.
    box : (lo, hi)
        World box (mm) the positions stay in (the volume's).
    quadrature : int
        Gauss–Legendre points per interval for the positions.
    """

    states = ("x", "y", "z", *FRAME, "k1", "k2")
    controls = ("u1", "u2")
    start_size, target_size = 12, 3

    def __init__(self, probe, box, quadrature: int = GAUSS_POINTS):
        self.kappa_max = probe.kappa_max
        self.kappa_rate_max = probe.kappa_rate_max
        self.lo, self.hi = (np.asarray(v, float).reshape(3) for v in box)
        self.quadrature = int(quadrature)

    # ------------------------------------------------------------------ symbolic
    def bounds(self, name: str) -> tuple[float, float]:
        """Boxes: the positions in the volume, κ components within :data:`KAPPA_BOX` κmax
        and κ' components within κ'max (the discs are :meth:`constraints`); the frame's
        entries are free (the start constraint and the defects keep it orthonormal)."""
        if name in ("x", "y", "z"):
            j = "xyz".index(name)
            return float(self.lo[j]), float(self.hi[j])
        if name in FRAME:
            return -math.inf, math.inf
        if name in ("k1", "k2"):
            return -KAPPA_BOX * self.kappa_max, KAPPA_BOX * self.kappa_max
        return -self.kappa_rate_max, self.kappa_rate_max

    def scale(self, name: str) -> float:
        """The unit IPOPT sees a state or control in (:class:`~stingnlp.nlp.transcription.
        Transcription`): κ in κmax, κ' in κ'max, the rest as they are."""
        if name in ("k1", "k2"):
            return self.kappa_max
        if name in ("u1", "u2"):
            return self.kappa_rate_max
        return 1.0

    def _split(self, d, sl=slice(None)):
        return ([d[k][sl] for k in "xyz"], [d[k][sl] for k in FRAME], d["k1"][sl], d["k2"][sl])

    def propagate(self, nodes: dict, controls: dict, h, frac: float) -> dict:
        """States at ``frac`` · h into every interval (vectors of N), by the Magnus step."""
        p, R, k1, k2 = self._split(nodes, slice(0, -1))
        pos, Rn, k1n, k2n = step(p, transposed(R), k1, k2, controls["u1"], controls["u2"], frac * h,
                                 self.quadrature)
        out = dict(zip("xyz", pos))
        out.update(zip(FRAME, transposed(Rn)))
        out.update(k1=k1n, k2=k2n)
        return out

    def position(self, values: dict) -> list:
        return [values["x"], values["y"], values["z"]]

    def start_residual(self, nodes: dict, start) -> list:
        """Start position and frame (hence direction) fixed: 12 residuals."""
        return [nodes[k][0] - start[j] for j, k in enumerate(self.start_states)]

    def target_residual(self, nodes: dict, target) -> list:
        return [nodes[k][-1] - target[j] for j, k in enumerate("xyz")]

    def constraints(self):
        """The disc bounds, as problem constraints: κ1² + κ2² ≤ κmax² at the nodes — κ
        is linear on an interval and the disc is convex, so it holds between them —
        and κ1'² + κ2'² ≤ κ'max² per interval (κ' is constant there).  The κ disc's
        bound is the setting ``"kappa_disc_max"``, (κ/κmax)² (1: the probe's κmax; a plan
        that keeps a curvature reserve r sets (1 - r)²)."""
        from .problem import Constraint

        # scaled to O(1), so that IPOPT's absolute constraint tolerance is relative here
        km, rm = self.kappa_max, self.kappa_rate_max
        return (Constraint("kappa_disc", lambda st: (st.nodes["k1"] / km) ** 2 + (st.nodes["k2"] / km) ** 2,
                           -math.inf, "kappa_disc_max"),
                Constraint("kappa_rate_disc",
                           lambda st: (st.controls["u1"] / rm) ** 2 + (st.controls["u2"] / rm) ** 2, -math.inf, 1.0))

    # ------------------------------------------------------------------ numeric
    @staticmethod
    def distance(start, target) -> float:
        return float(np.linalg.norm(target.position - start.position))

    @staticmethod
    def rates(controls: dict) -> dict:
        """``kappa_rate`` = |κ'| (1/mm²), smooth at 0."""
        return {"kappa_rate": ca.sqrt(controls["u1"] ** 2 + controls["u2"] ** 2 + RATE_EPS)}

    @staticmethod
    def start_frame(direction) -> np.ndarray:
        """The start frame (3, 3), columns T, M1, M2 (M1 ⟂ T chosen as the planners do);
        read-only (a query asks for it several times: cached per direction)."""
        return _start_frame(tuple(float(v) for v in np.ravel(np.asarray(direction, float))))

    def start_values(self, pose) -> np.ndarray:
        F = self.start_frame(pose.direction)
        return np.concatenate([pose.position, F[:, 0], F[:, 1], F[:, 2]])

    @staticmethod
    def target_values(target) -> np.ndarray:
        return target.position

    #: Blocks that a rotation of the frame about T by a constant angle mixes (M1, M2 and
    #: κ, κ' components): a rotation-minimising frame stays one, and the path is the same.
    #: The states the start constraint fixes, in its order (:meth:`start_residual`).
    start_states = ("x", "y", "z", *FRAME)
    normal_pairs = (("ax", "bx"), ("ay", "by"), ("az", "bz"), ("k1", "k2"), ("u1", "u2"))

    def twist_to(self, values: dict, pose) -> tuple[float, float]:
        """(cos ψ, sin ψ) of the rotation about T that takes node 0's M1 in ``values`` to
        the start frame's M1 of ``pose`` (its direction within a small angle of T)."""
        m1 = self.start_frame(pose.direction)[:, 1]
        a = np.array([values[k][0] for k in FRAME[3:6]])
        b = np.array([values[k][0] for k in FRAME[6:]])
        c, s = float(a @ m1), float(b @ m1)
        r = math.hypot(c, s)
        return (c / r, s / r) if r > 1e-12 else (1.0, 0.0)

    def pinned(self, target, kappa0, guess: dict) -> list:
        """κ(0) = ``kappa0`` (a pair (κ1, κ2) in the start frame) when given."""
        if kappa0 is None:
            return []
        return [("k1", 0, kappa0[0], kappa0[0]), ("k2", 0, kappa0[1], kappa0[1])]

    def guess(self, path, n: int) -> dict:
        """A :class:`~stingnlp.path3d.Path3D` on an N-interval mesh: its rotation-minimising
        frame from the start frame, κ = k·M1, k·M2 smoothed over the ramp length of a
        rate-limited probe and clipped into the disc; u = Δκ/h clipped likewise."""
        L = float(path.length)
        s = np.linspace(0.0, L, n + 1)
        F0 = self.start_frame(path.tangents[0] / np.linalg.norm(path.tangents[0]))
        T, M = rmf(path.points, F0[:, 0], F0[:, 1])
        B = cross(T, M)
        kv = path.curvature
        sd = np.linspace(0.0, L, max(2, int(L / GUESS_KAPPA_STEP)) + 1)
        ramp = 2 * self.kappa_max / self.kappa_rate_max
        win = max(1, int(round(min(ramp, 0.5 * L) / (sd[1] - sd[0]))))
        out: dict = {"L": L}
        for name, axis in (("k1", M), ("k2", B)):
            kd = np.interp(sd, path.s, np.sum(kv * axis, axis=1))
            kd = np.convolve(np.pad(kd, win, mode="edge"), np.ones(2 * win + 1) / (2 * win + 1), mode="same")[win:-win]
            out[name] = np.interp(s, sd, kd)
        for j, k in enumerate("xyz"):
            out[k] = np.interp(s, path.s, path.points[:, j])
        for cols, names in ((T, FRAME[:3]), (M, FRAME[3:6]), (B, FRAME[6:])):
            for j, k in enumerate(names):
                out[k] = np.interp(s, path.s, cols[:, j])
        scale = np.minimum(1.0, self.kappa_max / np.maximum(np.hypot(out["k1"], out["k2"]), 1e-300))
        out["k1"], out["k2"] = out["k1"] * scale, out["k2"] * scale
        out.update(self._rates(out, L / n))
        return out

    def resize(self, values: dict, n_new: int) -> dict:
        n_old = len(values["x"]) - 1
        if n_new == n_old:      # (np.interp at its own nodes: the same values)
            out = {k: np.array(values[k], float) for k in self.states}
        else:
            so, sn = np.linspace(0, 1, n_old + 1), np.linspace(0, 1, n_new + 1)
            out = {k: np.interp(sn, so, values[k]) for k in self.states}
        out.update(self._rates(out, float(np.ravel(values["L"])[0]) / n_new))
        return out

    def _rates(self, v, h):
        u1, u2 = np.diff(v["k1"]) / h, np.diff(v["k2"]) / h
        scale = np.minimum(1.0, self.kappa_rate_max / np.maximum(np.hypot(u1, u2), 1e-300))
        return {"u1": u1 * scale, "u2": u2 * scale}

    def curve(self, values: dict, start=None) -> "SpatialCurve":
        return SpatialCurve(values, self.start_values(start) if start is not None else None)


_DENSE_GAUSS = gauss(DENSE_GAUSS_POINTS)
#: T at a node in the node's own frame (components × samples, broadcast)
_NODE_TANGENT = np.array([[1.0], [0.0], [0.0]])


@functools.lru_cache(maxsize=256)
def _start_frame(direction: tuple) -> np.ndarray:
    from ..planners.arcs3d import perpendicular

    t = np.array(direction)
    a = perpendicular(t)
    F = np.column_stack([t, a, cross(t, a)])
    F.setflags(write=False)
    return F


def _world(Rt, v0, v1, v2):
    """(n, 3) world vectors R v of body-frame vectors with components (v0, v1, v2),
    ``Rt`` the frames' nine entries (column-major) per sample."""
    return np.stack([Rt[r] * v0 + Rt[3 + r] * v1 + Rt[6 + r] * v2 for r in range(3)], axis=-1)


def _frames(Rt, E):
    """(n, 3, 3) frames R E of the nodes' frames (``Rt``, as :func:`_world`) and the
    samples' rotations ``E`` (nine arrays, row-major)."""
    return np.stack([_world(Rt, E[c], E[3 + c], E[6 + c]) for c in range(3)], axis=-1)


def _frame_states(F) -> dict:
    """(n, 3, 3) frames → name (:data:`FRAME`) → samples."""
    return dict(zip(FRAME, F.transpose(0, 2, 1).reshape(-1, 9).T))


class SpatialCurve:
    """The solved curve, evaluated exactly as the NLP propagates it (finer quadrature).

    ``curve(s) -> (points, frames (n, 3, 3) columns T M1 M2, (κ1, κ2) (n, 2))`` at arc
    lengths ``s`` (mm), from the interval's start node.  With ``start`` (the 12 start
    values) interval 0 starts from the exact start pose rather than node 0 (which
    matches it to the solver's tolerance).
    """

    def __init__(self, values: dict, start=None):
        self.length = float(np.ravel(values["L"])[0])
        self.P = np.column_stack([values[k] for k in "xyz"]).astype(float)
        self.R = np.column_stack([values[k] for k in FRAME]).astype(float)   # T, M1, M2 per node
        self.k = np.column_stack([values["k1"], values["k2"]]).astype(float)
        self.u = np.column_stack([values["u1"], values["u2"]]).astype(float)
        if start is not None:
            self.P[0] = start[:3]
            self.R[0] = start[3:12]
        self.n = len(self.u)
        self.h = self.length / self.n
        # the nodes' frames and (κ, κ') gathered per sample by np.take (a third of the
        # time of fancy indexing on a dense curve): entry rows contiguous
        self._Rt = np.ascontiguousarray(self.R.T)
        self._ku = np.ascontiguousarray(np.hstack([self.k[:self.n], self.u]).T)     # k1, k2, u1, u2

    def kappa_rate(self, s) -> np.ndarray:
        """|κ'|(s) (1/mm²), piecewise constant."""
        return np.hypot(*self.u[self._interval(np.asarray(s, float))].T)

    def _interval(self, s):
        return np.clip((s // self.h).astype(int), 0, self.n - 1)

    def _located(self, s):
        """``(s, interval, offset in it)``, s clipped to [0, L]."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        i = self._interval(s)
        return s, i, s - i * self.h

    def kappa(self, s) -> tuple[np.ndarray, np.ndarray]:
        """(κ1, κ2) at ``s`` (linear in each interval), as :meth:`__call__` gives them."""
        _, i, sig = self._located(s)
        return self.k[i, 0] + self.u[i, 0] * sig, self.k[i, 1] + self.u[i, 1] * sig

    def __call__(self, s):
        """:func:`step` on arrays: every sample's rotation from its interval's node by
        :func:`magnus_rotation` (the NLP's arithmetic).  Positions: on a dense grid
        (samples at most :data:`CHAIN_STEP` mm apart, sorted), the node's plus the
        chained Simpson integrals of T between consecutive samples (2 rotations a
        sample: at the sample and at the midpoint before it); otherwise
        :data:`DENSE_GAUSS_POINTS`-point Gauss over [0, σ] for each sample (7 rotations a
        sample)."""
        Rt, E, pos, k = self._evaluate(s)
        return pos, _frames(Rt, E), k

    def frame_states(self, s) -> dict:
        """Name → samples of the frame's states alone at ``s`` (:meth:`states`' values)."""
        s, i, sig = self._located(s)
        E = magnus_rotation(self.k[i, 0], self.k[i, 1], self.u[i, 0], self.u[i, 1], sig)
        return _frame_states(_frames(self.R.T[:, i], E))

    def samples(self, s):
        """``(points, tangents, curvature vectors κ1 M1 + κ2 M2)`` at ``s``: what a path
        stores, without the frames' third column."""
        Rt, E, pos, k = self._evaluate(s)
        k1, k2 = k[:, 0], k[:, 1]
        curv = _world(Rt, E[1] * k1 + E[2] * k2, E[4] * k1 + E[5] * k2, E[7] * k1 + E[8] * k2)
        return pos, _world(Rt, E[0], E[3], E[6]), curv

    def _evaluate(self, s):
        """The nodes' frames at the samples (nine rows, column-major), the samples'
        rotations from them (nine arrays, row-major), positions and (κ1, κ2) (the
        arithmetic of :meth:`__call__`, on one array per matrix entry: numpy's
        products of stacked 3×3 matrices cost more than the rotations)."""
        s, i, sig = self._located(s)
        k1, k2, u1, u2 = np.take(self._ku, i, axis=1)
        chained, lo, first = chain_points(s, i, sig)
        Rt = np.take(self._Rt, i, axis=1)       # entry 3c + r: column c (T, M1, M2), world axis r
        if chained:
            # the rotations at the samples and at the midpoints; T in the node's frame
            E = magnus_rotation(k1, k2, u1, u2, np.vstack([sig, 0.5 * (lo + sig)]))
            t_at = np.array([E[0][0], E[3][0], E[6][0]])
            local = chained_displacement(sig, lo, first, t_at, np.array([E[0][1], E[3][1], E[6][1]]),
                                         tangents_before(first, t_at, _NODE_TANGENT))
        else:
            tj, wj = _DENSE_GAUSS
            E = magnus_rotation(k1, k2, u1, u2, np.vstack([sig[None, :], sig[None, :] * tj[:, None]]))
            local = [sig * (wj @ E[c][1:]) for c in (0, 3, 6)]
        E = [e[0] for e in E]
        pos = np.take(self.P, i, axis=0) + _world(Rt, *local)
        return Rt, E, pos, np.column_stack([k1 + u1 * sig, k2 + u2 * sig])

    def states(self, s) -> dict:
        """Name → samples of every model state at ``s`` (and ``s``)."""
        pts, F, k = self(s)
        out = {"s": np.atleast_1d(np.asarray(s, float)), "k1": k[:, 0], "k2": k[:, 1]}
        out.update(zip("xyz", pts.T))
        out.update(_frame_states(F))
        return out


def _fine(p, F, k, u, h, steps=4000):
    """RK4 of the frame equations with many steps (the reference for the defects)."""
    y = np.concatenate([p, F.T.ravel()])
    dt = h / steps

    def f(y, sig):
        k1, k2 = k + u * sig
        T, A, B = y[3:6], y[6:9], y[9:12]
        return np.concatenate([T, k1 * A + k2 * B, -k1 * T, -k2 * T])

    for j in range(steps):
        sig = j * dt
        a = f(y, sig)
        b = f(y + 0.5 * dt * a, sig + 0.5 * dt)
        c = f(y + 0.5 * dt * b, sig + 0.5 * dt)
        d = f(y + dt * c, sig + dt)
        y = y + dt / 6 * (a + 2 * b + 2 * c + d)
    return y[:3], y[3:].reshape(3, 3).T


def defects(h: float, rmin: float = 35.0, rate: float = 0.002, trials: int = 20, seed: int = 0) -> dict:
    """Worst position (mm) and frame defects of the Magnus-4 step, the midpoint step and
    one re-normalised RK4 step against :func:`_fine`, over random intervals with
    |κ| = 1/rmin and |κ'| = ``rate`` (the table of the module docstring)."""
    rng = np.random.default_rng(seed)
    worst: dict[str, Any] = {"magnus4": [0.0, 0.0], "midpoint": [0.0, 0.0], "rk4": [0.0, 0.0]}
    for _ in range(trials):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        F = q * np.sign(np.linalg.det(q))
        a, b = rng.uniform(0, 2 * np.pi, 2)
        k = np.array([np.cos(a), np.sin(a)]) / rmin
        u = np.array([np.cos(b), np.sin(b)]) * rate
        p = rng.normal(size=3)
        pr, Fr = _fine(p, F, k, u, h)
        R = F.ravel().tolist()
        pos, Rn, _, _ = step(list(p), R, k[0], k[1], u[0], u[1], h)
        worst["magnus4"] = np.maximum(worst["magnus4"], [np.abs(np.array(pos) - pr).max(),
                                                         np.abs(np.array(Rn).reshape(3, 3) - Fr).max()])
        # the midpoint step: κ frozen at its mid value, exact arc
        km = k + 0.5 * h * u
        pos, Rn, _, _ = step(list(p), R, km[0], km[1], 0.0, 0.0, h)
        worst["midpoint"] = np.maximum(worst["midpoint"], [np.abs(np.array(pos) - pr).max(),
                                                           np.abs(np.array(Rn).reshape(3, 3) - Fr).max()])
        p4, F4 = _fine(p, F, k, u, h, steps=1)
        F4, _r = np.linalg.qr(F4)
        F4 = F4 * np.sign(np.diag(_r))
        worst["rk4"] = np.maximum(worst["rk4"], [np.abs(p4 - pr).max(), np.abs(F4 - Fr).max()])
    return {k: [float(v) for v in w] for k, w in worst.items()}


if __name__ == "__main__":      # pragma: no cover - the docstring's table
    for h in (2.0, 4.0):
        print(f"h = {h} mm:", defects(h))
