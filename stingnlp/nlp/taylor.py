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

With ``data=`` (a numpy evaluator of the same fields, e.g.
:class:`~stingnlp.fields.SplineTaylor`) the data come from one CasADi callback that
computes every order at once and keeps the last point's: IPOPT asks for f, g, ∇f, the
Jacobian and the Hessian at the same iterate, so one evaluation serves the five calls
where the mapped B-splines ran five times (orders 0, 0, 1, 1, 2).  On the 3-D NLP
(bundled volume, N = 8, 17 points) 0.3 ms per iterate against 2.9 ms.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class FieldTaylor:
    """The Taylor-model data of ``fields`` (``[position (dim)] -> [values (nf)]``) at
    ``m`` points, and the SX model built on it.

    Attributes
    ----------
    sym : casadi.SX
        The data symbol, (dim + nf (1 + dim + dim²)) × m: per point q0, F0, vec(G), vec(H_k).
    """

    def __init__(self, fields: ca.Function, dim: int, m: int, data=None, codegen: str = "cached"):
        self.dim, self.m = dim, m
        self.nf = nf = fields.numel_out(0)
        self.rows = dim + nf * (1 + dim + dim * dim)
        self.sym = ca.SX.sym("fields_taylor", self.rows, m)
        self._callback = None
        if data is not None:
            self._callback = _DataCallback(_filler(data, m, codegen), dim, m, self.rows)
            return
        x = ca.MX.sym("x", dim)
        F = fields(x)
        G = ca.jacobian(F, x)
        H = [ca.hessian(F[k], x)[0] for k in range(nf)]
        self._maps = (fields.map(m),
                      ca.Function("fields_d1", [x], [ca.vertcat(F, ca.vec(G))]).map(m),
                      ca.Function("fields_d2", [x], [ca.vertcat(F, ca.vec(G), *map(ca.vec, H))]).map(m))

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
        ``order`` (0, 1, 2); the missing ones are zero (all of them with ``data=``)."""
        if self._callback is not None:
            return self._callback(q0)
        vals = self._maps[order](q0)
        pad = self.rows - self.dim - vals.size1()
        parts = [q0, vals] + ([ca.MX.zeros(pad, self.m)] if pad else [])
        return ca.vertcat(*parts)


def _filler(data, m: int, codegen: str):
    """``fill(points (m, dim), out (m, rows))`` writing ``data``'s values into the rows
    after the positions: its ``filler(m, codegen)`` or ``fill`` where it has them."""
    if hasattr(data, "filler"):
        return data.filler(m, codegen)
    if hasattr(data, "fill"):
        return data.fill

    def fill(pts, out):
        out[:, pts.shape[1]:] = np.asarray(data(pts), float).T
    return fill


class _DataCallback(ca.Callback):
    """``q0 (dim × m) -> data (rows × m)``, q0 itself in the first ``dim`` rows, by a numpy
    ``fill(points (m, dim), out)`` (:func:`_filler`), the last point's result kept (see the module
    docstring).  Its Jacobian is zero: the data are constants of the Taylor model, and at
    q = q0 the model's derivatives are already exact (what CasADi differentiating through
    the graph would find here)."""

    def __init__(self, fill, dim: int, m: int, rows: int):
        ca.Callback.__init__(self)
        self._fill, self._shape_in, self._shape_out = fill, (dim, m), (rows, m)
        self._key: bytes | None = None
        self._out = np.zeros((m, rows))         # point by point: the buffer's column-major order
        self.construct("fields_taylor_data", {"enable_fd": False, "enable_forward": False,
                                              "enable_reverse": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(*self._shape_in)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(*self._shape_out)

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        x = ca.MX.sym(inames[0], *self._shape_in)
        out = ca.MX.sym(inames[1], ca.Sparsity(*self._shape_out))
        zero = ca.MX(self._shape_out[0] * self._shape_out[1], self._shape_in[0] * self._shape_in[1])
        return ca.Function(name, [x, out], [zero], inames, onames, opts)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        # CasADi's buffers are column-major: a (dim, m) matrix is m points of dim values
        q = np.frombuffer(arg[0], dtype=np.float64)
        key = q.tobytes()
        if key != self._key:
            pts = q.reshape(self._shape_in[1], self._shape_in[0])
            self._out[:, :pts.shape[1]] = pts
            self._fill(pts, self._out)
            self._key = key
        np.frombuffer(res[0], dtype=np.float64)[:] = self._out.ravel()
        return 0
