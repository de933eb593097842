"""Replanning by projection: the previous optimum, bent the least to start at the tip.

A tip moved by a millimetre or turned by a few hundredths of a radian leaves the previous
optimum nearly optimal from there on; what it no longer is, is feasible: it does not start
at the tip.  :func:`projected_replan` restores feasibility and nothing else, as the
real-time iteration of NMPC does with one Newton-type step per control cycle:

* the unknowns are the previous solved curve's κ at the N + 1 nodes of a uniform mesh on
  its remaining part (from the point nearest the tip) and its length L; the start pose is
  the tip's, so θ(s) and κ(s) follow exactly (κ linear per interval) and the positions by
  Gauss–Legendre quadrature (:data:`~stingnlp.nlp.models.DENSE_GAUSS_POINTS` points an
  interval, as the solved curve's own evaluator);
* they move the least, Σ (Δκ/κmax)² + (ΔL/L)², such that the curve reaches the target
  (and its heading, where fixed or bounded) with |κ| ≤ κmax at the nodes and
  |κ'| ≤ κ'max on every interval (both linear in (κ, L): they hold everywhere);
* by Gauss–Newton steps on the exact end-point Jacobian, each a QP of N + 2 variables
  (qpOASES), until the target is met to :data:`TOL_MM`.

The curve is then validated exactly as a solve's (the dense check, no waiver).  Nothing
keeps it clear of the obstacles but the validator: where it fails, or the steps do not
converge, :meth:`~stingnlp.planners.nlp.NLPPlanner.replan` runs the IPOPT replan as
before.  It is not re-optimised: its J is the previous optimum's bent to the tip, which the
next full solve (or replan by IPOPT) improves on; the measured cost of that is in
:data:`PROJECT_REPLANS`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..nlp.models import DENSE_GAUSS_POINTS, PlanarCurve, gauss
from ..result import PlanResult, Status
from ._common import finish, result
from .nlp_paths import exact_curve

#: Gauss–Newton steps at most, and the end-point error (mm) that ends them.
MAX_STEPS = 8
TOL_MM = 1e-9
#: The length may change by at most this fraction of the remaining length.
LENGTH_CHANGE = 0.5
#: Consecutive projections at most: the next replan re-optimises (IPOPT).  Chains of 12
#: replans, each from a tip 2 mm on, ±0.3 mm and ±0.01 rad off the last path, on four
#: regression cases: J of each projection 1.0000-1.0078x IPOPT's replan from the same
#: result (the 10th: at most 1.0053x), drifting up by about 0.05 % a replan.
PROJECT_CHAIN = 10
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
        self.qp = None


def _qp(mesh: _Mesh):
    """The QP of one step (built once per N): min ½‖δ‖² − δ·d over the scaled unknowns
    δ = (Δκ/κmax, ΔL/L0), rows: the end position (2), the end heading (1), κ'
    (2 per interval)."""
    if mesh.qp is None:
        n = mesh.n
        mesh.qp = ca.conic("project_replan", QP_SOLVER, {"h": ca.Sparsity.diag(n + 2),
                                                          "a": ca.Sparsity.dense(3 + 2 * n, n + 2)},
                           QP_OPTIONS)
    return mesh.qp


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
    kappa, L = kref.copy(), L0
    if kappa0 is not None:
        kappa[0] = kappa0
    scale = np.append(np.full(n + 1, kmax), L0)
    lbx = np.append(np.full(n + 1, -1.0), 1.0 - LENGTH_CHANGE)
    ubx = np.append(np.full(n + 1, 1.0), 1.0 + LENGTH_CHANGE)
    if kappa0 is not None:
        lbx[0] = ubx[0] = kappa0 / kmax
    # κ' rows: κ_{k+1} − κ_k ∓ (κ'max/N)·L within 0 (linear in (κ, L))
    D = np.zeros((2 * n, n + 2))
    k = np.arange(n)
    for sign, rows in ((-1.0, k), (1.0, n + k)):
        D[rows, k], D[rows, k + 1], D[rows, -1] = -1.0, 1.0, sign * rmax / n
    heading = _heading_rows(target)
    qp = _qp(mesh)
    for _ in range(MAX_STEPS):
        th, end, J = _end(mesh, pose, kappa, L)
        miss = np.array([target.x - end[0], target.y - end[1]])
        z = np.append(kappa, L)
        lo_h, hi_h = heading(end[2])
        if math.hypot(*miss) <= TOL_MM and lo_h <= 1e-12 and hi_h >= -1e-12:
            return _values(mesh, pose, kappa, L, th)
        zs = z / scale
        A = np.vstack([J * scale, D * scale])
        rate = D @ z
        lba = np.concatenate([miss, [lo_h], np.where(np.arange(2 * n) < n, -np.inf, -rate)])
        uba = np.concatenate([miss, [hi_h], np.where(np.arange(2 * n) < n, -rate, np.inf)])
        sol = qp(h=ca.DM.eye(n + 2), g=zs - np.append(kref, L0) / scale, a=A, lba=lba, uba=uba,
                 lbx=lbx - zs, ubx=ubx - zs)
        if not qp.stats().get("success", False):
            return None
        step = np.asarray(sol["x"]).ravel() * scale
        kappa, L = kappa + step[:-1], L + step[-1]
        if kappa0 is not None:
            kappa[0] = kappa0                   # exactly (the QP holds it to rounding)
    return None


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


def projected_replan(planner, previous: PlanResult, start, target, ds: float, kappa0, sw) -> PlanResult | None:
    """The previous solved curve projected onto the tip (module doc), validated; None when
    there is no solved curve, the projection fails or its path is not valid."""
    curve, att = previous.info.get("curve"), previous.info.get("attempt")
    depth = int(previous.info.get("projected", 0)) + 1
    if curve is None or previous.path is None or depth > PROJECT_CHAIN:
        return None
    p = previous.path
    i = int(np.argmin(np.hypot(p.x - start.x, p.y - start.y)))
    s0 = float(p.s[i])
    n = planner._n_for(float(curve.length) - s0)
    with sw("solve"):
        values = project(planner, curve, s0, (start.x, start.y, start.theta), target, n, kappa0)
    if values is None:
        return None
    solved = PlanarCurve(values)
    with sw("validate"):
        path, report = finish(exact_curve(solved), planner.cspace, planner.probe, start, target, ds=ds,
                              method="nlp")
    if not report.ok:
        return None
    info = {k: v for k, v in previous.info.items() if k in ("weights", "corridors", "initial")}
    # J and its terms, as a solve reports them (c_min seated at its smallest row)
    tr = planner.transcription(n)
    weights = previous.info.get("weights", planner.weights)
    par = tr.params(planner._query(start, target, weights, values["L"]))
    seated, _ = tr.seat_epigraphs(dict(values, cmin=0.0), par)
    objective, terms = tr.terms(tr.pack(seated), par)
    # a later IPOPT replan moves the multipliers of the last solve along the path it solved
    info.update(attempt=att, dual_path=previous.info.get("dual_path", p), curve=solved, projected=depth,
                n_intervals=n, objective=objective, terms=terms, attempts=["projected from the previous optimum"])
    return result(Status.SOLVED, path, report, "nlp", start, target, sw, info,
                  "the previous optimum projected onto the tip (not re-optimised)")
