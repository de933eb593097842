"""Replanning by projection: the previous optimum, bent the least to start at the tip.

A tip moved by a millimetre or turned by a few hundredths of a radian leaves the previous
optimum nearly optimal from there on; what it no longer is, is feasible: it does not start
at the tip.  :func:`projected_replan` restores feasibility and nothing else, as the
real-time iteration of NMPC does with one Newton-type step per control cycle:

* the unknowns are the previous solved curve's κ at the N + 1 nodes of a uniform mesh on
  its remaining part (from the point nearest the tip) and its length L (in 3-D the two
  components (κ1, κ2) in the tip's rotation-minimising frame); the start pose is the
  tip's, so the curve follows exactly from them: θ(s) and κ(s) in closed form and the
  positions by Gauss–Legendre quadrature in 2-D, the model's Magnus step in 3-D, each with
  the solved curve's own evaluator's quadrature;
* they move the least, Σ (Δκ/κmax)² + (ΔL/L)², such that the curve reaches the target
  with its arrival (a heading fixed or in a range in 2-D; free, fixed or a cone in 3-D, as
  the NLP bounds it), |κ| ≤ κmax at the nodes and |κ'| ≤ κ'max on every interval (in 2-D
  both linear in (κ, L); in 3-D the two discs, linearised at each step with their
  curvature in the step's Hessian, an SQP step);
* by Gauss–Newton steps on the exact end-point Jacobian (:func:`gauss_newton`), each a
  small dense QP (DAQP) of N + 2 (2-D) or 2N + 3 (3-D) unknowns, until the target is met
  to :data:`TOL_MM`; κ(0) stays pinned where the caller pins it (3-D: the probe's).

The curve is then validated exactly as a solve's (the dense check, no waiver).  Nothing
keeps it clear of the obstacles but the validator: where it fails, or the steps do not
settle on N nor on 2N, the replan runs IPOPT as before.  It is not re-optimised: its J is
the previous optimum's bent to the tip (reported in ``info["objective"]``), which the next
replan by IPOPT improves on: ``info["projected"]`` counts the projections since the last
solve, and after :data:`PROJECT_CHAIN` of them the replan re-optimises.
``NLPOptions(replan_project=False)`` always re-optimises.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from ..nlp.fastcall import NumpyCall
from ..nlp.models import DENSE_GAUSS_POINTS, PlanarCurve, gauss
from ..result import PlanResult, Status
from ._common import finish, result
from .nlp_paths import exact_curve

#: Gauss–Newton steps at most, and the end-point error (mm), the arrival's (rad) and the
#: 3-D discs' excess (κ²/κmax² and |κ'|²/κ'max² above 1) that end them.  On
#: coronal-default's replans the error falls 2.4 mm, 0.2, 8e-4, 2e-8, 5e-13; on 3-D
#: replans (five bundled-volume cases, four tips each) 0.5-1 mm, 5e-3-2e-2, 4e-7-3e-5,
#: then 1e-13, the discs' excess 1e-2, 1e-4, 1e-7, 1e-13 where they are active.  These
#: stop one step earlier than 1e-7 mm / 1e-10 did on each of those 20 tips (16 of them
#: after 2 steps instead of 3; a step is one shooting evaluation and one QP); they are far
#: below IPOPT's own constraint tolerance (1e-4) and the validator's (target 0.5 mm, κ
#: 1e-3 κmax), and the nodes are integrated exactly whatever the end's error.
MAX_STEPS = 8
TOL_MM = 1e-5
TOL_RAD = 1e-7
TOL_DISC = 1e-6
#: The length may change by at most this fraction of the remaining length.
LENGTH_CHANGE = 0.5
#: Consecutive projections at most: the next replan re-optimises (IPOPT).  Chains of 12
#: replans, each from a tip 2 mm on, ±0.3 mm and ±0.01 rad off the last path, on four
#: regression cases: J of each projection 1.0000-1.0078x IPOPT's replan from the same
#: result (the 5th: at most 1.0029x), drifting up by about 0.05 % a replan.  A single
#: projection from a solve costs more where the tip moves off a path that hugs an
#: obstacle: ``benchmarks/nlp.py``'s tips (1 mm, 0.05 rad), J 1.004x IPOPT's replan of the
#: whole remainder (median of 72), at most 1.063x (axial-csf, which passes 0.4 mm from
#: the margin).
PROJECT_CHAIN = 5
#: The QP solver of a step (CasADi's ``conic`` plugin) and its options.
QP_SOLVER = "daqp"
QP_OPTIONS: dict = {"error_on_fail": False}


class _Mesh:
    """The integration weights of an N-interval κ profile (κ at the nodes, linear between).

    ``quad[k, t, j]`` is ∫₀^{s_kt} φ_j / h, φ_j the hat function of node j and s_kt the
    t-th Gauss point of interval k; ``nodes[k, j]`` the same at node k; ``w`` the Gauss
    weights (on [0, 1])."""

    def __init__(self, n: int):
        tau, self.w = gauss(DENSE_GAUSS_POINTS)
        self.n = n
        self.nodes = np.zeros((n + 1, n + 1))
        for k in range(1, n + 1):          # trapezoid over k full intervals
            self.nodes[k, :k + 1] = 1.0
            self.nodes[k, [0, k]] = 0.5
        self.quad = np.repeat(self.nodes[:n, None, :], len(tau), axis=1)
        k = np.arange(n)
        self.quad[k, :, k] += tau - 0.5 * tau ** 2
        self.quad[k, :, k + 1] += 0.5 * tau ** 2


@functools.lru_cache(maxsize=64)
def _qp(nz: int, rows: int, dense: bool):
    """The QP of one step for ``nz`` unknowns and ``rows`` linearised constraints (built
    once per shape): min ½ δ·H δ + g·δ over the scaled step δ, H the identity or (with
    ``dense``) plus the constraints' curvature."""
    h = ca.Sparsity.dense(nz, nz) if dense else ca.Sparsity.diag(nz)
    return NumpyCall(ca.conic("project_replan", QP_SOLVER, {"h": h, "a": ca.Sparsity.dense(rows, nz)}, QP_OPTIONS))


def gauss_newton(rows, z, zref, scale, lbx, ubx, curvature=None):
    """The point nearest ``zref`` (in units of ``scale``) where the constraints hold, by
    Gauss–Newton steps from ``z``: ``rows(z) -> (A, lba, uba, done)`` linearises them at
    z (lba ≤ A δ ≤ uba for the step δ) and says whether they hold at z already; the box
    lbx ≤ z ≤ ubx is kept.  ``curvature(z, lam)`` (scaled units), given the last step's
    row multipliers, adds the curved inequalities' second derivatives to the step's
    Hessian (an SQP step: without it a step along an active disc leaves it by its square,
    and the steps do not settle).  None when a QP fails or :data:`MAX_STEPS` do not
    settle it (shared by the 2-D and 3-D projections)."""
    lam = None
    for _ in range(MAX_STEPS + 1):
        A, lba, uba, done = rows(z)
        if done:
            return z
        zs = z / scale
        qp = _qp(z.size, A.shape[0], curvature is not None)
        H = np.eye(z.size)
        if curvature is not None and lam is not None:
            H = H + curvature(z, lam)
        sol = qp(h=H, g=zs - zref / scale, a=A * scale, lba=lba, uba=uba, lbx=lbx / scale - zs, ubx=ubx / scale - zs)
        if not qp.stats().get("success", False):
            return None
        lam = sol["lam_a"]
        z = np.clip(z + sol["x"] * scale, lbx, ubx)
    return None


def _end(mesh: _Mesh, pose, kappa, L):
    """θ at the Gauss points, the end (x, y, θ) and their Jacobian in (κ, L)."""
    n, h = mesh.n, L / mesh.n
    x0, y0, th0 = pose
    ak = mesh.quad @ kappa                                 # (n, t): ∫κ/h at the Gauss points
    th = th0 + h * ak
    wc, ws = mesh.w * np.cos(th), mesh.w * np.sin(th)
    end = np.array([x0 + h * wc.sum(), y0 + h * ws.sum(), th0 + h * float(mesh.nodes[-1] @ kappa)])
    J = np.empty((3, n + 2))
    J[0, :-1] = -h * h * np.einsum("kt,ktj->j", ws, mesh.quad)
    J[1, :-1] = h * h * np.einsum("kt,ktj->j", wc, mesh.quad)
    J[2, :-1] = h * mesh.nodes[-1]
    J[0, -1] = (wc.sum() - h * float((ws * ak).sum())) / n
    J[1, -1] = (ws.sum() + h * float((wc * ak).sum())) / n
    J[2, -1] = float(mesh.nodes[-1] @ kappa) / n
    return th, end, J


def project(planner, curve, s0: float, pose, target, n: int, kappa0=None):
    """The previous ``curve`` from arc length ``s0`` bent the least to start at ``pose``
    (x, y, θ) and reach ``target`` (module doc), as solution values on ``n`` intervals,
    or None (the steps failed or did not converge)."""
    probe = planner.probe
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max
    mesh = planner.cspace.cache(("nlp_project_mesh", n), lambda: _Mesh(n))
    L0 = float(curve.length) - s0
    if not L0 > 0:
        return None
    kref = np.clip(np.asarray(curve(s0 + np.linspace(0.0, L0, n + 1))[3], float), -kmax, kmax)
    zref = np.append(kref, L0)
    lbx = np.append(np.full(n + 1, -kmax), (1.0 - LENGTH_CHANGE) * L0)
    ubx = np.append(np.full(n + 1, kmax), (1.0 + LENGTH_CHANGE) * L0)
    if kappa0 is not None:
        lbx[0] = ubx[0] = zref[0] = kappa0
    # κ' rows: κ_{k+1} − κ_k ∓ (κ'max/N)·L within 0 (linear in (κ, L))
    D = np.zeros((2 * n, n + 2))
    k = np.arange(n)
    for sign, r in ((-1.0, k), (1.0, n + k)):
        D[r, k], D[r, k + 1], D[r, -1] = -1.0, 1.0, sign * rmax / n
    upper = np.arange(2 * n) < n
    heading = _heading_rows(target)

    last = {}       # the last point's θ at the Gauss points: the converged one's, returned

    def rows(z):
        last["th"], end, J = _end(mesh, pose, z[:-1], z[-1])
        miss = np.array([target.x - end[0], target.y - end[1]])
        lo_h, hi_h = heading(end[2])
        rate = D @ z
        done = (math.hypot(*miss) <= TOL_MM and lo_h <= TOL_RAD and hi_h >= -TOL_RAD
                and bool(np.all(np.where(upper, rate, -rate) <= 1e-9 * rmax * z[-1] / n)))
        return (np.vstack([J, D]), np.concatenate([miss, [lo_h], np.where(upper, -np.inf, -rate)]),
                np.concatenate([miss, [hi_h], np.where(upper, -rate, np.inf)]), done)

    z = gauss_newton(rows, zref.copy(), zref, np.append(np.full(n + 1, kmax), L0), lbx, ubx)
    if z is None:
        return None
    return _values(mesh, pose, z[:-1], z[-1], last["th"])


def _heading_rows(target):
    """``θ_end -> (lower, upper)`` of the end heading's change in a step (±inf: free)."""
    if target.heading is not None:
        def fixed(th):
            d = float(math.remainder(target.heading - th, 2 * math.pi))
            return d, d
        return fixed
    if target.heading_range is not None:
        lo, hi = target.heading_range

        def within(th):
            shift = th + math.remainder(0.5 * (lo + hi) - th, 2 * math.pi) - 0.5 * (lo + hi)
            return lo + shift - th, hi + shift - th
        return within
    return lambda th: (-math.inf, math.inf)


def _values(mesh: _Mesh, pose, kappa, L, th) -> dict:
    """Solution values (the NLP's blocks) of the profile: the nodes integrated from the pose."""
    h = L / mesh.n
    x0, y0, th0 = pose
    dx = h * (mesh.w * np.cos(th)).sum(axis=1)
    dy = h * (mesh.w * np.sin(th)).sum(axis=1)
    return {"L": L, "x": x0 + np.concatenate([[0.0], np.cumsum(dx)]), "y": y0 + np.concatenate([[0.0], np.cumsum(dy)]),
            "theta": th0 + h * (mesh.nodes @ kappa), "kappa": kappa, "u": np.diff(kappa) / h}


def _meshes(planner, length: float) -> list[int]:
    """The planner's N for ``length`` mm and, where the projection fails on it, 2N (as a
    solve is retried, :data:`~stingnlp.nlp.refine.RETRY_FAILED_ON_2N`)."""
    from ..nlp.refine import RETRY_FAILED_ON_2N

    n = planner._n_for(length)
    return [n, 2 * n] if RETRY_FAILED_ON_2N and 2 * n <= planner.options.n_max else [n]


# ---------------------------------------------------------------------- 3-D
def _shooting3d(model, n: int) -> tuple[ca.Function, ca.Function]:
    """``(z, p0, R0) -> (end position, end tangent, their Jacobian in z, node positions,
    node frames)`` of the spatial model's κ profile z = (κ1 at the N + 1 nodes, κ2 at
    them, L) from the start position p0 and frame R0 (row-major), by the model's own
    Magnus step with the dense evaluator's quadrature (so that the nodes are where
    :class:`~stingnlp.nlp.models3d.SpatialCurve` puts them); and the same without the
    Jacobian (a sixth of the work at N = 24: the check whether a step has converged)."""
    from ..nlp.models3d import DENSE_GAUSS_POINTS as DENSE3D
    from ..nlp.models3d import step

    z = ca.SX.sym("z", 2 * n + 3)
    p0, R0 = ca.SX.sym("p0", 3), ca.SX.sym("R0", 9)
    k1, k2, L = z[:n + 1], z[n + 1:2 * n + 2], z[-1]
    h = L / n
    p, R = [p0[i] for i in range(3)], [R0[i] for i in range(9)]
    P, F = [ca.vertcat(*p)], [ca.vertcat(*R)]
    for k in range(n):
        p, R, _, _ = step(p, R, k1[k], k2[k], (k1[k + 1] - k1[k]) / h, (k2[k + 1] - k2[k]) / h, h, DENSE3D)
        P.append(ca.vertcat(*p))
        F.append(ca.vertcat(*R))
    end = ca.vertcat(P[-1], R[0], R[3], R[6])           # position and tangent (first column)
    nodes = [ca.horzcat(*P), ca.horzcat(*F)]
    return (ca.Function("project_shoot3d", [z, p0, R0], [end, ca.jacobian(end, z), *nodes],
                        ["z", "p0", "R0"], ["end", "J", "P", "F"]),
            ca.Function("project_end3d", [z, p0, R0], [end, *nodes], ["z", "p0", "R0"], ["end", "P", "F"]))


def _shooting(planner, n: int) -> tuple[NumpyCall, NumpyCall]:
    """The 3-D planner's :func:`_shooting3d` for N = ``n`` (with and without the
    Jacobian), built once."""
    if n not in planner._projectors:
        planner._projectors[n] = tuple(NumpyCall(f) for f in _shooting3d(planner.model, n))
    return planner._projectors[n]


def project3d(planner, curve, s0: float, start, target, n: int, kappa0=None, ref=None):
    """The 3-D counterpart of :func:`project`: the previous spatial ``curve`` from ``s0``
    bent the least to start at the tip pose ``start`` (Pose3D, its start frame) and reach
    ``target`` (its arrival as the NLP bounds it: free, fixed or a cone), with the κ disc
    at the nodes and the κ' disc on every interval (linearised at each step: they hold
    at the end to second order in the last step), as solution values, or None.  ``ref``:
    :func:`~stingnlp.nlp.warm.remaining_kappa` of the curve from ``s0`` on ``n``
    intervals (κ1, κ2 at the nodes), if the caller has them."""
    from ..nlp.models3d import FRAME, transposed
    from ..nlp.warm import remaining_kappa
    from .nlp3d import _arrival, arrival_settings

    model, probe = planner.model, planner.probe
    kmax, rmax = probe.kappa_max, probe.kappa_rate_max
    L0 = float(curve.length) - s0
    if not L0 > 0:
        return None
    shoot, shoot_end = _shooting(planner, n)
    if ref is None:
        ref = remaining_kappa(model, curve, s0, n, start)
    zref = np.concatenate([ref["k1"], ref["k2"], [L0]])
    box = 1.3 * kmax            # the disc rows hold |κ|; the box only keeps the steps sane
    lbx = np.concatenate([np.full(2 * n + 2, -box), [(1.0 - LENGTH_CHANGE) * L0]])
    ubx = np.concatenate([np.full(2 * n + 2, box), [(1.0 + LENGTH_CHANGE) * L0]])
    if kappa0 is not None:
        lbx[[0, n + 1]] = ubx[[0, n + 1]] = zref[[0, n + 1]] = kappa0
    sv = model.start_values(start)
    p0, R0 = sv[:3], np.asarray(transposed(list(sv[3:12])), float)
    arrival = _arrival(target).reshape(3, 3)            # rows d, e_a, e_b
    st = arrival_settings(target)
    a_lo = np.array([st["arrival_cos"], -st["arrival_perp"], -st["arrival_perp"]])
    a_hi = np.array([math.inf, st["arrival_perp"], st["arrival_perp"]])
    c = rmax / n
    nz = 2 * n + 3

    last = {}       # the last point's node positions and frames: the converged one's, returned
    node, i = np.arange(n + 1), np.arange(n)

    def rows(z):
        # after a step, whether it has converged without the Jacobian first
        out = shoot_end(z=z, p0=p0, R0=R0) if last else shoot(z=z, p0=p0, R0=R0)
        end, last["P"], last["F"] = out["end"], out["P"], out["F"]
        miss = target.position - end[:3]
        a = arrival @ end[3:]
        k1, k2 = z[:n + 1], z[n + 1:2 * n + 2]
        disc = (k1 * k1 + k2 * k2) / kmax ** 2                      # ≤ 1 at the nodes
        d1, d2 = k1[1:] - k1[:-1], k2[1:] - k2[:-1]
        den = (z[-1] * c) ** 2
        rate = (d1 * d1 + d2 * d2) / den                            # ≤ 1 on the intervals
        done = (float(np.linalg.norm(miss)) <= TOL_MM and np.all(a >= a_lo - TOL_RAD) and np.all(a <= a_hi + TOL_RAD)
                and disc.max() <= 1 + TOL_DISC and rate.max() <= 1 + TOL_DISC)
        if done:
            return None, None, None, True
        J = out["J"] if "J" in out else shoot(z=z, p0=p0, R0=R0)["J"]
        # rows: end position (3), arrival (3), the κ discs at the nodes, the κ' discs
        A = np.zeros((6 + 2 * n + 1, nz))
        A[:3] = J[:3]
        A[3:6] = arrival @ J[3:]
        Ad, Ar = A[6:7 + n], A[7 + n:]
        Ad[node, node] = 2 * k1 / kmax ** 2
        Ad[node, n + 1 + node] = 2 * k2 / kmax ** 2
        w1, w2 = 2 * d1 / den, 2 * d2 / den
        Ar[i, i], Ar[i, i + 1] = -w1, w1
        Ar[i, n + 1 + i], Ar[i, n + 2 + i] = -w2, w2
        Ar[:, -1] = -2 * rate / z[-1]
        lba = np.concatenate([miss, a_lo - a, np.full(2 * n + 1, -math.inf)])
        uba = np.concatenate([miss, a_hi - a, 1.0 - disc, 1.0 - rate])
        return A, lba, uba, False

    scale = np.concatenate([np.full(2 * n + 2, kmax), [L0]])

    def curvature(z, lam):
        # Σ λ ∇² of the disc rows (κ scaled by κmax; the length's second derivatives left out)
        mu = np.maximum(lam[6:], 0.0)
        w = 2.0 * mu[n + 1:] * kmax ** 2 / (z[-1] * c) ** 2
        diag = 2.0 * mu[:n + 1]
        diag[:-1] += w
        diag[1:] += w
        H = np.zeros((nz, nz))
        for off in (0, n + 1):
            H[off + node, off + node] = diag
            H[off + i, off + i + 1] = H[off + i + 1, off + i] = -w
        return H

    z = gauss_newton(rows, zref.copy(), zref, scale, lbx, ubx, curvature)
    if z is None:
        return None
    P, F = np.asarray(last["P"]), np.asarray(last["F"])
    L = float(z[-1])
    k1, k2 = z[:n + 1], z[n + 1:2 * n + 2]
    values = {"L": L, "k1": k1, "k2": k2, "u1": np.diff(k1) / (L / n), "u2": np.diff(k2) / (L / n)}
    values.update(zip("xyz", P))
    cols = np.array([transposed(list(F[:, j])) for j in range(n + 1)])     # column-major per node
    values.update(zip(FRAME, cols.T))
    return values



def projected_replan(planner, previous: PlanResult, start, target, ds: float, kappa0, sw,
                     remaining=None) -> PlanResult | None:
    """The previous solved curve projected onto the tip (module doc) by the 2-D
    :class:`~stingnlp.planners.nlp.NLPPlanner` or the 3-D
    :class:`~stingnlp.planners.nlp3d.NLP3DPlanner`, validated; None when there is no
    solved curve, the chain is :data:`PROJECT_CHAIN` long, the projection fails or its
    path is not valid.  ``kappa0``: κ(0) pinned (a number in 2-D, (κ1, κ2) in the tip's
    start frame in 3-D) or None; ``remaining`` (3-D): N → the curve's κ past the
    tip on N intervals, where the caller has them."""
    curve, att = previous.info.get("curve"), previous.info.get("attempt")
    depth = int(previous.info.get("projected", 0)) + 1
    if curve is None or previous.path is None or depth > PROJECT_CHAIN:
        return None
    p = previous.path
    spatial = hasattr(planner, "volume")
    if spatial:
        i = min(int(np.argmin(np.linalg.norm(p.points - start.position, axis=1))), len(p.s) - 3)
    else:
        i = int(np.argmin(np.hypot(p.x - start.x, p.y - start.y)))
    s0 = float(p.s[i])
    values = None
    for n in _meshes(planner, float(curve.length) - s0):
        if spatial:
            with sw("build"):
                _shooting(planner, n)
        with sw("solve"):
            if spatial:
                values = project3d(planner, curve, s0, start, target, n, kappa0, (remaining or {}).get(n))
            else:
                values = project(planner, curve, s0, (start.x, start.y, start.theta), target, n, kappa0)
        if values is not None:
            break
    if values is None:
        return None
    with sw("validate"):
        if spatial:
            path, report, solved = planner._validated(planner.model.curve(values, start), start, target, ds)
        else:
            solved = PlanarCurve(values)
            path, report = finish(exact_curve(solved), planner.cspace, planner.probe, start, target, ds=ds,
                                  method="nlp")
    if not report.ok:
        return None
    # J and its terms, as a solve reports them (c_min seated at its smallest row)
    with sw("build"):
        tr = planner.transcription(n)
    weights = previous.info.get("weights", planner.weights)
    par = tr.params(planner._query(start, target, weights, values["L"]))
    seated, _ = tr.seat_epigraphs(dict(values, cmin=0.0), par)
    objective, terms = tr.terms(tr.pack(seated), par)
    info = {k: v for k, v in previous.info.items() if k in ("weights", "corridors", "initial")}
    info.update(attempt=att, curve=solved, projected=depth, n_intervals=n, objective=objective, terms=terms,
                attempts=["projected from the previous optimum"])
    if spatial:         # a replan corrects with the full κmax (nlp3d.KAPPA_RESERVE)
        info["kappa_reserve"] = 0.0
    else:               # a later IPOPT replan moves the multipliers of the last solve along the path it solved
        info["dual_path"] = previous.info.get("dual_path", p)
    return result(Status.SOLVED, path, report, "nlp", start, target, sw, info,
                  "the previous optimum projected onto the tip (not re-optimised)")
