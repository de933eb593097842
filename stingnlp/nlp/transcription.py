"""Multiple shooting on a uniform mesh of the free length: a :class:`Problem` and a model
become one CasADi ``nlpsol``.

The mesh has N intervals of h = L/N with L a decision variable.  The transcription owns
the three layouts (:class:`~stingnlp.nlp.layout.Layout`): the decision vector (the
problem's variables, then the model's states at the N + 1 nodes and controls on the N
intervals), the parameter vector (the problem's parameters; per-point ones have 2N + 1
entries) and the constraint vector (the model's continuity defects, then every
constraint block with the bounds it declares).  It knows no particular cost or
constraint: those come from the problem.

The model's propagation is built in SX (fast derivatives) and called from the MX graph
that holds the map's B-spline fields, evaluated once per field point (nodes, then
interval midpoints).  Two solvers are built for each N: a cold one and one started from
primal and dual values (refinements, replanning), so that a replan builds nothing.
With ``derivatives="taylor"`` the whole NLP is one SX graph on the fields' exact
second-order Taylor data at each iterate (:mod:`stingnlp.nlp.taylor`): the same values
and derivatives to rounding, and on the 3-D NLP (N = 24) the Hessian of the Lagrangian
in 2.6 ms instead of 6.1 ms, the constraint Jacobian in 0.64 ms instead of 1.36 ms
(same iterates: iteration counts and objectives unchanged on six bundled-volume cases).

A model with a ``scale(block)`` method (the spatial one: κ in κmax, κ' in κ'max) has
IPOPT work on w / scale; the layouts, bounds, guesses, solutions and multipliers the
rest of the code sees stay in the model's units (:meth:`Transcription.solve` converts).

Why this transcription (``python benchmarks/nlp.py --transcription``): with h = 1, 2 or
3 mm and 2, 3 or 4 quadrature points the position defect against a 12-point integration
is at IPOPT's constraint tolerance (≤ 1e-6 mm), and lengths and risks agree to 0.02 mm
between meshes; solve time grows with N (default case: 0.023 s at h = 3 mm, 0.055 s at
h = 1 mm).  The planner keeps h ≈ 2 mm — the smoothing scale of the risk field — and 3
points.  Legendre/Radau collocation of the planar states was not implemented: θ and κ are
exact polynomials here, so it would only add variables.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .codegen import compiled
from .fastcall import NumpyCall
from .layout import Block, Layout
from .problem import Points, Problem, Query
from .taylor import FieldTaylor

#: How the NLP's derivatives are made: ``"mx"``, CasADi's AD of the MX graph (the model
#: in SX, the fields as MX B-splines); ``"taylor"``, the whole NLP in SX on the fields'
#: exact second-order Taylor data (:mod:`stingnlp.nlp.taylor`).
DERIVATIVES = ("mx", "taylor")

#: IPOPT settings of every solve (besides ``max_iter`` and ``tol`` from the options):
#: quiet, stop at an acceptable point after 10 iterations at tolerance 1e-4 (of the
#: scaled NLP error), adaptive barrier.
IPOPT_OPTIONS: dict[str, Any] = {"print_level": 0, "acceptable_tol": 1e-4, "acceptable_iter": 10,
                 "mu_strategy": "adaptive", "sb": "yes"}
#: Added for a solve started from primal and dual values: keep the start (push 1e-6 off
#: the bounds) and start the barrier small.
IPOPT_WARM_OPTIONS: dict[str, Any] = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                      "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-4}

#: The multipliers of an epigraph's rows are kept unless seating moves its variable by
#: more than this (the rows' units: mm of clearance) (:meth:`Transcription.seat_epigraphs`).
EPIGRAPH_MOVED = 0.05


@dataclass(frozen=True, eq=False)
class Attempt:
    """One IPOPT solve: its outcome, its primal and dual values, and its mesh.

    Attributes
    ----------
    n : int
        Mesh intervals.
    status : str
        IPOPT's return status; ``success`` its success flag.
    iterations : int
    solve_time : float
        Seconds in IPOPT.
    margin : float
        The hard clearance margin of this solve (mm).
    w, lam_x, lam_g, p : ndarray
        Primal solution, bound and constraint multipliers, parameters.
    objective : float
        The NLP's objective J at ``w`` (its named terms: :meth:`Transcription.terms`).
    values : dict
        ``w`` unpacked by block name.
    """

    n: int
    status: str
    success: bool
    iterations: int
    solve_time: float
    margin: float
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    p: np.ndarray
    objective: float
    values: dict = field(default_factory=dict)

    @property
    def duals(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lam_x, self.lam_g


class Stage:
    """The symbolic quantities of one transcription, for constraint and cost functions.

    Attributes: ``model``, ``n``, ``h`` (mm), ``var`` (every decision block by name),
    ``nodes`` and ``controls`` (the model's blocks), ``param`` (parameter blocks),
    ``points`` (:class:`Points` at the field points).
    """

    def __init__(self, model, n, var, param, point_values, lazy):
        self.model, self.n = model, n
        self.var, self.param = var, param
        self.nodes = {k: var[k] for k in model.states}
        self.controls = {k: var[k] for k in model.controls}
        self.h = var["L"] / n
        self.points = Points(point_values, var, param, lazy)

    def integral(self, integrand) -> ca.MX:
        """∫ integrand ds over the path: Simpson's rule on every interval (nodes and
        midpoint), exact for the quadratic and piecewise-constant quantities here."""
        n = self.n
        rates = self.model.rates(self.controls)

        def at(sl):
            return _vec(integrand(self.points.sliced(sl, rates)), n)

        left, right, mid = at(slice(0, n)), at(slice(1, n + 1)), at(slice(n + 1, 2 * n + 1))
        return ca.sum1(self.h / 6.0 * (left + 4 * mid + right))


def _vec(e, size):
    e = ca.DM(e) if not isinstance(e, (ca.MX, ca.SX, ca.DM)) else e
    return e * ca.DM.ones(size) if e.numel() == 1 else e


def _taylor_nlp(ft: FieldTaylor, kin, w, P, J, g, terms, codegen: str = "cached"):
    """The MX NLP and its ``grad_f`` / ``jac_g`` / ``hess_lag`` from the SX expressions
    ``J``, ``g`` (and the named ``terms``) of ``w``, ``P`` and the field data
    ``ft.sym`` (:mod:`stingnlp.nlp.taylor`): exact at the data of the iterate.  The SX
    functions the solvers call run compiled where ``codegen`` has them
    (:mod:`stingnlp.nlp.codegen`)."""
    D = ca.vec(ft.sym)
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    fg = ca.Function("nlp_fg_sx", [w, P, D], [J, g])
    grad = ca.Function("grad_f_sx", [w, P, D], [J, ca.gradient(J, w)])
    jac = ca.Function("jac_g_sx", [w, P, D], [g, ca.jacobian(g, w)])
    hess = ca.Function("nlp_hess_sx", [w, P, lam_f, lam_g, D],
                       [ca.triu(ca.hessian(lam_f * J + ca.dot(lam_g, g), w)[0])])
    kin, fg, grad, jac, hess = compiled([kin, fg, grad, jac, hess], codegen)
    cost = ca.Function("costs_sx", [w, P, D], [J, terms])
    wm, Pm = ca.MX.sym("w", w.numel()), ca.MX.sym("P", P.numel())
    lfm, lgm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    q0 = kin(wm)[1]

    def data(order):
        return ca.vec(ft.data(q0, order))

    Jm, gm = fg(wm, Pm, data(0))
    d1 = data(1)
    derivs = {"grad_f": ca.Function("grad_f", [wm, Pm], list(grad(wm, Pm, d1))),
              "jac_g": ca.Function("jac_g", [wm, Pm], list(jac(wm, Pm, d1))),
              "hess_lag": ca.Function("hess_lag", [wm, Pm, lfm, lgm], [hess(wm, Pm, lfm, lgm, data(2))])}
    costs = ca.Function("costs", [wm, Pm], list(cost(wm, Pm, data(0))))
    return {"x": wm, "p": Pm, "f": Jm, "g": gm}, derivs, costs


class _StopCallback(ca.Callback):
    """IPOPT's iteration callback: ``stop()`` after each iteration, True ends the solve
    (CasADi: a nonzero result stops).  Its inputs (the iterate) are not read."""

    def __init__(self, stop, nx: int, ng: int, npar: int):
        ca.Callback.__init__(self)
        self._ask = stop
        self._sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": npar}
        self.construct("stingnlp_stop", {"enable_fd": False})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)])

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        np.frombuffer(res[0], dtype=np.float64)[0] = 1.0 if self._ask() else 0.0
        return 0


class Transcription:
    """One NLP, its solvers and its layouts for a fixed mesh size N.

    Parameters
    ----------
    problem : Problem
    model : a kinematic model (:mod:`stingnlp.nlp.models`)
    fields : casadi.Function
        ``[position] -> [clearance, risk]`` of the map.
    n : int
        Mesh intervals.
    max_iter : int
    tol : float
        IPOPT's iteration limit and tolerance.
    derivatives : str
        One of :data:`DERIVATIVES`.
    ipopt : dict, optional
        IPOPT settings over :data:`IPOPT_OPTIONS` (both solvers).
    field_data : callable, optional
        With ``derivatives="taylor"``: a numpy evaluator of the same fields' values,
        gradients and Hessians (:class:`~stingnlp.nlp.taylor.FieldTaylor`'s ``data``).
    stop : callable ``() -> bool``, optional
        Asked after every IPOPT iteration (both solvers); True stops the solve
        (``User_Requested_Stop``): a time-limited replan's deadline.
    codegen : str
        With ``derivatives="taylor"``: whether the solvers' SX functions and the fields'
        Taylor kernel run compiled (:data:`stingnlp.nlp.codegen.MODES`; the SX functions
        give the same numbers bit for bit, the kernel numpy's to rounding).
    """

    def __init__(self, problem: Problem, model, fields, n: int, *, max_iter: int, tol: float,
                 derivatives: str = "mx", ipopt: dict | None = None, field_data=None, stop=None,
                 codegen: str = "cached"):
        if derivatives not in DERIVATIVES:
            raise ValueError(f"derivatives: expected one of {DERIVATIVES}, got {derivatives!r}")
        self.problem, self.model, self.n = problem, model, n
        m = self.n_points = 2 * n + 1
        blocks = [Block(v.name, v.size, v.lower, v.upper) for v in problem.variables]
        blocks += [Block(k, n + 1, *model.bounds(k)) for k in model.states]
        blocks += [Block(k, n, *model.bounds(k)) for k in model.controls]
        self.x = Layout(blocks)
        self.p = Layout([Block(q.name, m if q.size == "points" else q.size) for q in problem.parameters])

        # the model's propagation in SX: the continuity defects and the field positions
        # (what every NLP needs), and the states at the field points (made when used)
        ws = ca.SX.sym("w", self.x.size)
        vs = self.x.split(ws)
        nodes = {k: vs[k] for k in model.states}
        controls = {k: vs[k] for k in model.controls}
        h = vs["L"] / n
        end = model.propagate(nodes, controls, h, 1.0)
        mid = model.propagate(nodes, controls, h, 0.5)
        defects = ca.vertcat(*(nodes[k][1:] - end[k] for k in model.states))
        at_points = {k: ca.vertcat(nodes[k], mid[k]) for k in model.states}
        kin = ca.Function("kinematics", [ws], [defects, ca.horzcat(*model.position(at_points)).T])
        states = ca.Function("states_at_points", [ws], [ca.horzcat(*at_points.values()).T])

        taylor = derivatives == "taylor"
        sym: Any = ca.SX if taylor else ca.MX
        # IPOPT works on w / scale (:meth:`_scales`); everything else sees w in the model's units
        self.scale = self._scales(model)
        kin_in = kin
        if self.scale is not None:
            ws_in = ca.SX.sym("w_scaled", self.x.size)
            kin_out: Any = kin(ca.DM(self.scale) * ws_in)      # (defects, positions)
            kin_in = ca.Function("kinematics_scaled", [ws_in], list(kin_out))
        w_in: Any = sym.sym("w_scaled" if self.scale is not None else "w", self.x.size)
        w: Any = w_in if self.scale is None else ca.DM(self.scale) * w_in
        P: Any = sym.sym("P", self.p.size)
        var, param = self.x.split(w), self.p.split(P)
        g_dyn, pos = kin(w)
        f: Any
        if taylor:
            # kept: the solvers call back into its numpy evaluator
            ft = self._taylor = FieldTaylor(fields, pos.size1(), m, field_data, codegen)
            f = ft.model(pos)
        else:
            f = fields.map(m)(pos)
        values = {"clearance": f[0, :].T, "risk": f[1, :].T,
                  "s": ca.DM(np.concatenate([np.arange(n + 1), np.arange(n) + 0.5])) * var["L"] / n}
        values.update({q.name: param[q.name] for q in problem.parameters if q.size == "points"})
        lazy_states: list = []

        def state(j):
            if not lazy_states:
                lazy_states.append(states(w))
            return lazy_states[0][j, :].T

        lazy = {k: (lambda j=j: state(j)) for j, k in enumerate(model.states)}
        stage = self.stage = Stage(model, n, var, param, values, lazy)

        g_blocks: list[Block] = [Block("dynamics", g_dyn.numel(), 0.0, 0.0)]
        g_exprs: list[Any] = [g_dyn]
        for c in problem.constraints:
            e = c.fn(stage)
            e = ca.vertcat(*e) if isinstance(e, (list, tuple)) else e
            g_blocks.append(Block(c.name, e.numel(), c.lower, c.upper))
            g_exprs.append(e)
        for c in problem.path_constraints:
            e = _vec(c.fn(stage.points), m)
            g_blocks.append(Block(c.name, m, c.lower, c.upper))
            g_exprs.append(e)
        self.g = Layout(g_blocks)

        terms = [(param[t.weight] if isinstance(t.weight, str) else t.weight) * t.fn(stage)
                 for t in problem.costs]
        J = terms[0]
        for t in terms[1:]:
            J = J + t
        self.term_names = tuple(t.name for t in problem.costs)
        g = ca.vertcat(*g_exprs)
        # (no multipliers of the parameters, nor the Lagrangian's gradient they come from:
        # nothing reads them, and compiled functions (:mod:`~stingnlp.nlp.codegen`) have
        # no derivatives to build it through)
        opts: dict[str, Any] = {"print_time": False, "calc_lam_p": False, "no_nlp_grad": True}
        if stop is not None:
            # kept: the solvers call back into it
            self._stop = _StopCallback(stop, self.x.size, g.numel(), self.p.size)
            opts["iteration_callback"] = self._stop
        t0 = time.perf_counter()
        if taylor:
            nlp, derivs, cost = _taylor_nlp(ft, kin_in, w_in, P, J, g, ca.vertcat(*terms), codegen)
            opts.update(derivs)
        else:
            cost = ca.Function("costs", [w_in, P], [J, ca.vertcat(*terms)])
            nlp = {"x": w_in, "p": P, "f": J, "g": g}
        if self.scale is None:
            self.cost = cost
        else:                                   # the costs of w in the model's units
            wo, po = ca.MX.sym("w", self.x.size), ca.MX.sym("P", self.p.size)
            self.cost = ca.Function("costs", [wo, po], cost(wo / ca.DM(self.scale), po))
        cold: dict[str, Any] = {**IPOPT_OPTIONS, "max_iter": max_iter, "tol": tol, **(ipopt or {})}
        warm = {**cold, **IPOPT_WARM_OPTIONS}
        self.solver = ca.nlpsol("stingnlp_nlp", "ipopt", nlp, dict(opts, ipopt=cold))
        self.solver_warm = ca.nlpsol("stingnlp_nlp_warm", "ipopt", nlp, dict(opts, ipopt=warm))
        # the numpy calls of the solvers, the costs and the oracles that seat the epigraphs
        # (:mod:`~stingnlp.nlp.fastcall`; their buffers are part of the build)
        self._calls = {name: NumpyCall(getattr(self, name)) for name in ("solver", "solver_warm", "cost")}
        self._oracles = tuple(NumpyCall(self.solver.get_function(f)) for f in ("nlp_g", "nlp_grad_f"))
        self.build_time = time.perf_counter() - t0

    def _scales(self, model) -> np.ndarray | None:
        """Per-entry scale of the decision vector from ``model.scale(block)`` (1 for the
        problem's own variables and for models without it), or None when all are 1."""
        fn = getattr(model, "scale", None)
        if fn is None:
            return None
        names = set(model.states) | set(model.controls)
        sc = np.concatenate([np.full(self.x[k].size, float(fn(k)) if k in names else 1.0) for k in self.x.names])
        return None if np.all(sc == 1.0) else sc

    # ------------------------------------------------------------------ packing
    def point_s(self, length: float) -> np.ndarray:
        """Arc length (mm) of every field point on a path of ``length`` mm."""
        n = self.n
        return np.concatenate([np.arange(n + 1), np.arange(n) + 0.5]) * length / n

    def params(self, query: Query) -> np.ndarray:
        """The parameter vector of a query (masks laid out on the guess's length)."""
        s = self.point_s(query.length)
        return self.p.pack({q.name: q.value(query, s) for q in self.problem.parameters})

    def pack(self, values: dict) -> np.ndarray:
        return self.x.pack(values)

    def bounds(self, settings: dict, pinned=()) -> tuple:
        """``(lbx, ubx, lbg, ubg)``: the declared bounds with ``settings`` resolved and
        the model's ``pinned`` single values ``(block, index, lower, upper)`` applied."""
        lbx, ubx = self.x.bounds(settings)
        for name, i, lo, hi in pinned:
            j = range(self.x.slices[name].start, self.x.slices[name].stop)[i]
            lbx[j], ubx[j] = lo, hi
        lbg, ubg = self.g.bounds(settings)
        for name, b in settings.get("backoff", {}).items():   # tightened after a dense violation
            sl = self.g.slices[name]
            lbg[sl] += b
            ubg[sl] -= b
        return lbx, ubx, lbg, ubg

    def seat_epigraphs(self, values: dict, p, lam=None) -> tuple:
        """``(values, lam)``: the block values with every epigraph variable of the
        problem (a path constraint's ``epigraph``) at the smallest of its rows' f,
        within the variable's bounds, and the multipliers ``lam = (lam_x, lam_g)`` (or
        None).  Where seating moves the variable by more than :data:`EPIGRAPH_MOVED`,
        the multipliers were on another row: then that smallest row, or the bound,
        carries what stationarity in the variable asks for (∂J/∂v − Σ λ_rows + λ_v = 0)
        and the block's other rows none.

        A replan's guess that keeps the previous c_min and its multipliers is off by the
        clearance gained since the point where it was smallest, when that point is
        already passed (3-D: 1–4 mm, which IPOPT spends its first, line-searched steps on)."""
        blocks = [c for c in self.problem.path_constraints if c.epigraph]
        if not blocks:
            return values, lam
        w = self.pack(values)
        sc = np.ones(w.size) if self.scale is None else self.scale
        g = next(iter(self._oracles[0](w / sc, p).values()))
        grad: np.ndarray | None = None        # ∂J/∂w, only where a multiplier is re-placed
        out = dict(values)
        lam_x, lam_g = (None, None) if lam is None else (np.array(lam[0], float), np.array(lam[1], float))
        for c in blocks:
            j, rows = self.x.slices[c.epigraph].start, self.g.slices[c.name]
            b = self.x[c.epigraph]
            lo = b.lower if isinstance(b.lower, (int, float)) else -np.inf
            hi = b.upper if isinstance(b.upper, (int, float)) else np.inf
            f = g[rows] + w[j]
            k = int(np.argmin(f))
            v = out[c.epigraph] = float(np.clip(f[k], lo, hi))
            if lam_g is not None and lam_x is not None and abs(v - w[j]) > EPIGRAPH_MOVED:
                # the smallest row is another than the one the multipliers were on
                if grad is None:
                    grad = list(self._oracles[1](w / sc, p).values())[1] / sc       # (f, ∇f)
                lam_g[rows] = 0.0
                if v == f[k]:
                    lam_g[rows.start + k], lam_x[j] = grad[j], 0.0
                else:
                    lam_x[j] = -grad[j]
        return out, (None if lam is None else (lam_x, lam_g))

    def terms(self, w, p) -> tuple[float, dict]:
        """The objective and its named weighted terms at ``w`` for parameters ``p``."""
        J, t = self._calls["cost"](w, p).values()
        return float(J[0]), dict(zip(self.term_names, np.ravel(t).tolist()))

    # ------------------------------------------------------------------ solving
    def solve(self, w0, p, bounds, settings: dict, lam=None) -> Attempt:
        """Solve from ``w0`` (clipped into the box); from multipliers ``lam = (lam_x,
        lam_g)`` with the warm solver when given."""
        lbx, ubx, lbg, ubg = bounds
        sc = 1.0 if self.scale is None else self.scale      # IPOPT's variables are w / sc
        args = dict(x0=np.clip(w0, lbx, ubx) / sc, p=p, lbx=lbx / sc, ubx=ubx / sc, lbg=lbg, ubg=ubg)
        warm = lam is not None
        if warm:
            args.update(lam_x0=np.asarray(lam[0]) * sc, lam_g0=lam[1])
        solver = self._calls["solver_warm" if warm else "solver"]
        t0 = time.perf_counter()
        out = solver(**args)
        dt = time.perf_counter() - t0
        st = solver.stats()
        w = out["x"] * sc
        return Attempt(self.n, st.get("return_status", "?"), bool(st.get("success", False)),
                       int(st.get("iter_count", -1)), dt, float(settings.get("margin", np.nan)), w,
                       out["lam_x"] / sc, out["lam_g"], np.asarray(p), float(out["f"][0]), self.x.unpack(w))

    def dense_violations(self, attempt: Attempt, query: Query, states: dict, fields) -> dict[str, float]:
        """The ``dense`` path constraints that a solution breaks between the field points:
        name → largest violation, on dense ``states`` (name → samples, ``s`` included)
        by more than the constraint's ``tol``."""
        checks = [c for c in self.problem.path_constraints if c.dense]
        if not checks:
            return {}
        s = np.asarray(states["s"], float)
        pos = np.vstack([np.ravel(c) for c in self.model.position(states)])
        f = np.asarray(fields.map(pos.shape[1])(pos))
        values = {k: ca.DM(np.asarray(states[k], float)) for k in (*self.model.states, "s")}
        values.update(clearance=ca.DM(f[0]), risk=ca.DM(f[1]))
        values.update({q.name: ca.DM(np.broadcast_to(q.value(query, s), s.shape).astype(float))
                       for q in self.problem.parameters if q.size == "points"})
        var = {k: ca.DM(v) for k, v in attempt.values.items()}
        param = {k: ca.DM(v) for k, v in self.p.unpack(attempt.p).items()}
        settings = {"margin": attempt.margin}       # the string bounds a solve resolves
        bad = {}
        for c in checks:
            e = np.asarray(_vec(ca.DM(c.fn(Points(values, var, param))), len(s))).ravel()
            lo, hi = (settings[b] if isinstance(b, str) else b for b in (c.lower, c.upper))
            worst = float(max(np.max(lo - e), np.max(e - hi)))
            if worst > c.tol:
                bad[c.name] = worst
        return bad
