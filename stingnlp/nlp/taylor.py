"""Exact NLP derivatives through B-spline fields with the rest of the graph in SX.

CasADi's B-splines exist only as MX nodes, so an NLP that reads a map's fields at
positions made by a kinematic model is an MX graph, and its Hessian of the Lagrangian is
built by forward-over-reverse sweeps of the whole graph, one per colour of the Hessian's
sparsity.  On the 3-D NLP that is 5–10 ms per evaluation (N = 24), most of the solve.

Here every field value F(q) at a field point is replaced, inside an SX graph, by its
second-order Taylor model around a point q0 given as *data*::

    F~(q) = F0 + G (q - q0) + 1/2 (q - q0)^T H (q - q0)

with (q0, F0, G, H) = (q(w), F(q(w)), ∇F(q(w)), ∇²F(q(w))) evaluated at the iterate w by
one mapped call of the B-spline and its derivative splines.  At q = q0 the model's value,
gradient and Hessian are those of F, so f, g, ∇f, the constraint Jacobian and the
Hessian of the Lagrangian — all differentiated with the data held constant — are exact,
not approximations; the SX parts get CasADi's fast scalar AD.  The functions handed to
``nlpsol`` (``grad_f``, ``jac_g``, ``hess_lag``) evaluate the data and then the SX
function.
"""

from __future__ import annotations

import casadi as ca


class FieldTaylor:
    """The Taylor-model data of ``fields`` (``[position (dim)] -> [values (nf)]``) at
    ``m`` points, and the SX model built on it.

    Attributes
    ----------
    sym : casadi.SX
        The data symbol, (dim + nf (1 + dim + dim²)) × m: per point q0, F0, vec(G), vec(H_k).
    """

    def __init__(self, fields: ca.Function, dim: int, m: int):
        self.dim, self.m = dim, m
        self.nf = nf = fields.numel_out(0)
        x = ca.MX.sym("x", dim)
        F = fields(x)
        G = ca.jacobian(F, x)
        H = [ca.hessian(F[k], x)[0] for k in range(nf)]
        self._maps = (fields.map(m),
                      ca.Function("fields_d1", [x], [ca.vertcat(F, ca.vec(G))]).map(m),
                      ca.Function("fields_d2", [x], [ca.vertcat(F, ca.vec(G), *map(ca.vec, H))]).map(m))
        self.rows = dim + nf * (1 + dim + dim * dim)
        self.sym = ca.SX.sym("fields_taylor", self.rows, m)

    def model(self, pos: ca.SX) -> ca.SX:
        """The Taylor models (nf × m, SX) at positions ``pos`` (dim × m, SX)."""
        d, nf, D = self.dim, self.nf, self.sym
        delta = pos - D[:d, :]
        out = D[d:d + nf, :]
        g0, h0 = d + nf, d + nf + nf * d
        for i in range(d):
            out = out + D[g0 + i * nf:g0 + (i + 1) * nf, :] * ca.repmat(delta[i, :], nf, 1)
        rows = []
        for k in range(nf):
            acc: ca.SX = ca.SX(1, self.m)
            for i in range(d):
                for j in range(d):
                    acc = acc + D[h0 + k * d * d + j * d + i, :] * delta[i, :] * delta[j, :]
            rows.append(acc)
        return out + 0.5 * ca.vertcat(*rows)

    def data(self, q0, order: int):
        """The data (MX, ``rows`` × m) at positions ``q0`` (dim × m) with derivatives up to
        ``order`` (0, 1, 2); the missing ones are zero."""
        vals = self._maps[order](q0)
        pad = self.rows - self.dim - vals.size1()
        parts = [q0, vals] + ([ca.MX.zeros(pad, self.m)] if pad else [])
        return ca.vertcat(*parts)
