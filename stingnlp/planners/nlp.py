"""The risk-optimising NLP planner.

Transcription
-------------
Arc length s ∈ [0, L] with L a decision variable, on a uniform mesh of N intervals
(h = L/N).  The curvature rate κ' = u_i is piecewise constant, so on each interval

    κ(σ) = κ_i + u_i σ,    θ(σ) = θ_i + κ_i σ + u_i σ²/2      (exact),

κ is continuous and piecewise linear, and the bounds |κ_i| ≤ κmax, |u_i| ≤ κ'max hold
*everywhere* between mesh points, not only at them.  Positions are collocated by
multiple shooting with an exact quadrature: x_{i+1} = x_i + ∫₀ʰ cos θ(σ) dσ with
``options.quadrature``-point Gauss–Legendre on the exact quadratic θ(σ).

Why this transcription (``python benchmarks/nlp.py --transcription``): with h = 1, 2
or 3 mm and 2, 3 or 4 quadrature points the position defect against a 12-point
integration is at IPOPT's constraint tolerance (≤ 1e-6 mm), and lengths and risks
agree to 0.02 mm between meshes; solve time grows with N (default case: 0.023 s at
h = 3 mm, 0.055 s at h = 1 mm).  We keep h ≈ 2 mm — the smoothing scale of the risk
field — and 3 points.  Legendre/Radau collocation of (x, y, θ, κ) was not
implemented: θ and κ are exact polynomials here, so it would only add variables.

Constraints: start pose fixed (entry curvature κ(0) = ``entry_curvature``; the default
``None`` leaves it free within ±κmax, like every other planner here and the validator —
pass 0.0 for a probe that leaves a straight introducer at the burr hole); target
position fixed; target heading free, fixed or in a range; x, y inside the map box;
clearance(x, y) ≥ margin from the smooth signed-distance B-spline at every mesh node
and interval midpoint past the entry length (the first ``diameter`` mm, CONVENTIONS),
and c_min ≤ clearance(x, y) at those past ``clearance_from`` (the epigraph of the
clearance reward).  After the solve the validator checks the densely sampled path; where
it fails the margin grows and the mesh is refined, and the NLP is solved again,
warm-started from the previous primal and dual solution.

Cost (weights ``(α, β, γ)``, each term made dimensionless by the straight-line
distance D = |target − start| or the clearance cap C so that the defaults behave the
same on maps of any size or resolution)::

    J = α · L / D                       (length)
      − β · c_min / C                   (clearance: the thesis' Cobstacle, capped at C,
                                         over s ≥ clearance_from)
      + γ · ∫ risk(x, y) ds / D         (mean risk along the path, smoothed map)
      + ε · ∫ (κ' / κ'max)² ds / D      (small regulariser)

Solvers are built once per (map, probe, N) with start, target, weights and the entry
mask as NLP parameters and cached, so a second query or :meth:`NLPPlanner.replan`
does not rebuild anything.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, replace

import casadi as ca
import cv2
import numpy as np

from ..errors import InputError
from ..geometry import Target, wrap_angle
from ..path import Path
from ..result import PlanResult, Status
from ..select import check_weights
from ..validate import validate
from ._common import Stopwatch, as_rng, check_ds, check_inputs, finish, result

GAUSS_POINTS = 3
#: Default weights (α length, β clearance, γ risk); they sum to 1 as in the thesis.
#: Risk first, then length; the hard margin already keeps the probe off `avoid`, so
#: clearance beyond it gets a small weight (with β = 0.1 the ventricle regression case
#: took half as much risk again, 4.3 → 6.6, for about 1 mm more clearance).
DEFAULT_WEIGHTS = (0.25, 0.02, 0.73)


@dataclass(frozen=True)
class NLPOptions:
    """Settings of the NLP planner."""

    #: target mesh spacing (mm); N = clip(ceil(L_guess / spacing), n_min, n_max), rounded up to a bucket
    spacing: float = 2.0
    #: smallest and largest N
    n_min: int = 24
    n_max: int = 192
    #: hard clearance margin (mm) from the smooth signed distance at mesh points
    margin: float = 0.3
    #: clearance above which the β term stops rewarding more (mm)
    clearance_cap: float = 8.0
    #: the β term rewards the smallest clearance over s ≥ clearance_from (mm): the
    #: entry region is fixed by the start pose (and the end by the target) and would
    #: otherwise pin c_min whatever the path does in between
    clearance_from: float = 10.0
    #: weight of the ∫(κ'/κ'max)² ds regulariser
    regulariser: float = 1e-3
    #: how many refinements (margin × 2 and N × 2) after a dense-check failure
    refinements: int = 2
    #: IPOPT iteration limit and tolerance
    max_iter: int = 400
    tol: float = 1e-6
    #: which planner makes the warm starts when none is given: "rgrrt",
    #: "globally-smooth", or "both" (alternating, RG-RRT first)
    warm_start: str = "rgrrt"
    #: warm-start guesses (seeds) tried at most: guesses are drawn one at a time and a
    #: further one is only drawn while fewer than ``n_solutions`` valid solutions exist
    n_guesses: int = 3
    #: valid solutions to collect before keeping the best.  1 (the default) returns the
    #: first valid optimum, which is what every extra guess in the same homotopy class
    #: converges to anyway (measured on the regression cases); raise it for a
    #: best-of-k over guesses that find other classes (other sides of an obstacle)
    n_solutions: int = 1
    #: warm-start :meth:`NLPPlanner.replan` with the previous solution's multipliers too
    replan_duals: bool = True
    #: when the warm replan fails, plan again from new warm-start trees
    replan_fresh: bool = True
    #: Gauss–Legendre points per interval for the position quadrature
    quadrature: int = GAUSS_POINTS

    def __post_init__(self):
        if self.warm_start not in ("rgrrt", "globally-smooth", "both"):
            raise InputError(f"warm_start: expected 'rgrrt', 'globally-smooth' or 'both', got {self.warm_start!r}")
        for name, lo in (("spacing", 0.0), ("clearance_cap", 0.0), ("tol", 0.0)):
            _real(name, getattr(self, name), lo, strict=True)
        for name in ("margin", "clearance_from", "regulariser"):
            _real(name, getattr(self, name), 0.0)
        for name, lo in (("n_min", 1), ("n_max", 1), ("max_iter", 1), ("n_guesses", 1), ("n_solutions", 1),
                         ("quadrature", 1), ("refinements", 0)):
            v = getattr(self, name)
            if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < lo:
                raise InputError(f"{name}: expected an integer >= {lo}, got {v!r}")
        if self.n_min > self.n_max:
            raise InputError(f"n_min, n_max: expected n_min <= n_max, got {self.n_min}, {self.n_max}")


def _real(name, v, lo, strict=False):
    ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and (v > lo if strict else v >= lo)
    if not ok:
        raise InputError(f"{name}: expected a finite number {'>' if strict else '>='} {lo:g}, got {v!r}")


def _gauss(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


class _Transcription:
    """One CasADi NLP and IPOPT solver for a fixed N."""

    def __init__(self, cspace, probe, n: int, opts: NLPOptions):
        self.n = n
        N = n
        kmax, rmax = probe.kappa_max, probe.kappa_rate_max
        # kinematics in SX (fast derivatives), called from the MX graph that holds
        # the B-spline fields
        ws = ca.SX.sym("w", 5 * N + 6)
        Ls, Xs, Ys, Ts, Ks, Us = (ws[0], ws[2 : N + 3], ws[N + 3 : 2 * N + 4], ws[2 * N + 4 : 3 * N + 5],
                                  ws[3 * N + 5 : 4 * N + 6], ws[4 * N + 6 :])
        hs = Ls / N
        tau, wq = _gauss(opts.quadrature)
        Ti, Ki, Ui = Ts[:-1], Ks[:-1], Us

        # positions at interval ends and midpoints by Gauss–Legendre on the exact θ(σ)
        def advance(frac):
            sx = 0
            sy = 0
            for tj, wj in zip(tau, wq):
                sig = frac * hs * tj
                th = Ti + Ki * sig + 0.5 * Ui * sig * sig
                sx = sx + wj * ca.cos(th)
                sy = sy + wj * ca.sin(th)
            return Xs[:-1] + frac * hs * sx, Ys[:-1] + frac * hs * sy

        xe, ye = advance(1.0)
        xm, ym = advance(0.5)
        g_dyn_s = ca.vertcat(Xs[1:] - xe, Ys[1:] - ye, Ts[1:] - (Ti + Ki * hs + 0.5 * Ui * hs * hs),
                             Ks[1:] - (Ki + Ui * hs))
        # field evaluation points: nodes 0..N, then midpoints 0..N-1 (waive mask order)
        pts_s = ca.horzcat(ca.vertcat(Xs, xm), ca.vertcat(Ys, ym)).T
        kin = ca.Function("kinematics", [ws], [g_dyn_s, pts_s])

        w = ca.MX.sym("w", 5 * N + 6)
        self.sizes = dict(L=1, cmin=1, X=N + 1, Y=N + 1, T=N + 1, K=N + 1, U=N)
        L, cmin = w[0], w[1]
        X, Y = w[2 : N + 3], w[N + 3 : 2 * N + 4]
        U = w[4 * N + 6 :]
        h = L / N

        # parameters: start (3), target (2), weights (3), D, then per field point
        # (2N+1 each) the entry waiver of the hard margin and the mask of the points
        # that the clearance reward c_min looks at
        m = 2 * N + 1
        P = ca.MX.sym("P", 9 + 2 * m)
        x0, y0, t0, xT, yT, a, b, c, D = (P[i] for i in range(9))
        waive = P[9 : 9 + m]
        unrewarded = P[9 + m :]
        T = w[2 * N + 4 : 3 * N + 5]
        g_dyn, pts = kin(w)
        g_bnd = [X[0] - x0, Y[0] - y0, T[0] - t0, X[N] - xT, Y[N] - yT]
        fields = cspace.fields_function.map(m)(pts)
        clear = fields[0, :].T
        risk = fields[1, :].T
        g_margin = clear + 1e3 * waive            # >= margin (hard, lbg set per solve)
        g_reward = clear + 1e3 * unrewarded - cmin  # >= 0: c_min is the smallest rewarded clearance

        rn, rm = risk[: N + 1], risk[N + 1 :]
        risk_int = ca.sum1(h / 6.0 * (rn[:-1] + 4 * rm + rn[1:]))
        reg = ca.sumsqr(U / rmax) * h
        J = a * L / D - b * cmin / opts.clearance_cap + c * risk_int / D + opts.regulariser * reg / D

        g = ca.vertcat(g_dyn, *g_bnd, g_margin, g_reward)
        self.ng_eq = 4 * N + 5
        self.ng = self.ng_eq + 2 * m
        self.nlp = {"x": w, "p": P, "f": J, "g": g}
        ipopt = {
            "print_level": 0,
            "max_iter": opts.max_iter,
            "tol": opts.tol,
            "acceptable_tol": 1e-4,
            "acceptable_iter": 10,
            "mu_strategy": "adaptive",
            "sb": "yes",
        }
        t0_ = time.perf_counter()
        self.solver = ca.nlpsol("stingnlp_nlp", "ipopt", self.nlp, {"ipopt": ipopt, "print_time": False})
        # the same NLP started from primal and dual values (refinements, replanning);
        # built now so that a replanning call never builds anything
        warm = dict(ipopt, warm_start_init_point="yes", warm_start_bound_push=1e-6,
                    warm_start_mult_bound_push=1e-6, mu_init=1e-4)
        self.solver_warm = ca.nlpsol("stingnlp_nlp_warm", "ipopt", self.nlp, {"ipopt": warm, "print_time": False})
        self.build_time = time.perf_counter() - t0_

        # box bounds
        xmin, xmax, ymin, ymax = cspace.extent
        Lmax = probe.max_length if probe.max_length is not None else 1e4
        self.lbx = np.concatenate([[1e-3], [-opts.clearance_cap], np.full(N + 1, xmin), np.full(N + 1, ymin),
                                   np.full(N + 1, -np.inf), np.full(N + 1, -kmax), np.full(N, -rmax)])
        self.ubx = np.concatenate([[Lmax], [opts.clearance_cap], np.full(N + 1, xmax), np.full(N + 1, ymax),
                                   np.full(N + 1, np.inf), np.full(N + 1, kmax), np.full(N, rmax)])
        self.idx = {}
        o = 0
        for k, v in self.sizes.items():
            self.idx[k] = slice(o, o + v)
            o += v

    def unpack(self, wv):
        wv = np.asarray(wv).ravel()
        return {k: wv[s] for k, s in self.idx.items()}


def _path_samples(sol: dict, n: int, per_interval: int = 8):
    """Dense (s, x, y, θ, κ) samples of a solution, integrating the exact θ(σ)."""
    L = float(sol["L"][0])
    h = L / n
    X, Y, T, K, U = sol["X"], sol["Y"], sol["T"], sol["K"], sol["U"]
    frac = np.arange(per_interval) / per_interval
    tau, wq = _gauss(6)
    ss, xs, ys, ts, ks = [], [], [], [], []
    for i in range(n):
        sig = frac * h
        th = T[i] + K[i] * sig + 0.5 * U[i] * sig ** 2
        # positions from the node by quadrature over [0, σ]
        q = sig[:, None] * tau[None, :]
        thq = T[i] + K[i] * q + 0.5 * U[i] * q ** 2
        xs.append(X[i] + sig * (np.cos(thq) @ wq))
        ys.append(Y[i] + sig * (np.sin(thq) @ wq))
        ss.append(i * h + sig)
        ts.append(th)
        ks.append(K[i] + U[i] * sig)
    ss.append([L]); xs.append([X[n]]); ys.append([Y[n]]); ts.append([T[n]]); ks.append([K[n]])
    return tuple(np.concatenate(a) for a in (ss, xs, ys, ts, ks))


def guess_from_path(path: Path, n: int, probe) -> np.ndarray:
    """Resample a path onto an N-interval mesh as a consistent initial point.

    κ is smoothed over the length a rate-limited probe needs to change curvature
    (so that the piecewise-constant u = Δκ/h respects κ'max where possible), then
    clipped; θ and (x, y) are taken from the path.
    """
    L = path.length
    s = np.linspace(0.0, L, n + 1)
    x = np.interp(s, path.s, path.x)
    y = np.interp(s, path.s, path.y)
    th = np.interp(s, path.s, np.unwrap(path.theta))
    # smooth κ with a moving average of the ramp length 2κmax/κ'max
    sd = np.linspace(0.0, L, max(2, int(L / 0.25)) + 1)
    kd = np.interp(sd, path.s, path.kappa)
    win = max(1, int(round(min(2 * probe.kappa_max / probe.kappa_rate_max, 0.5 * L) / (sd[1] - sd[0]))))
    kd = np.convolve(np.pad(kd, win, mode="edge"), np.ones(2 * win + 1) / (2 * win + 1), mode="same")[win:-win]
    k = np.clip(np.interp(s, sd, kd), -probe.kappa_max, probe.kappa_max)
    h = L / n
    u = np.clip(np.diff(k) / h, -probe.kappa_rate_max, probe.kappa_rate_max)
    return np.concatenate([[L], [0.0], x, y, th, k, u])


class NLPPlanner:
    """The NLP planner for one map and one probe, with its solvers cached by N.

    Parameters
    ----------
    cspace : ConfigurationSpace
    probe : Probe
    weights : (α, β, γ)
        Length, clearance and risk weights (non-negative, summing to 1).
    options : NLPOptions
    """

    def __init__(self, cspace, probe, *, weights=DEFAULT_WEIGHTS, options: NLPOptions | None = None):
        if abs(probe.diameter - cspace.probe_diameter) > 1e-9:
            raise InputError(
                f"probe: expected the configuration space's diameter {cspace.probe_diameter:g} mm, "
                f"got {probe.diameter:g} mm"
            )
        self.cspace = cspace
        self.probe = probe
        self.weights = check_weights(weights)
        self.options = options or NLPOptions()
        self._solvers: dict[int, _Transcription] = {}

    # ------------------------------------------------------------------ internals
    def _n_for(self, length: float) -> int:
        o = self.options
        n = int(math.ceil(length / o.spacing))
        n = int(np.clip(n, o.n_min, o.n_max))
        return int(8 * math.ceil(n / 8))  # buckets of 8 so that nearby queries share a solver

    def transcription(self, n: int) -> _Transcription:
        if n not in self._solvers:
            self._solvers[n] = _Transcription(self.cspace, self.probe, n, self.options)
        return self._solvers[n]

    def _params(self, tr, start, target, weights, waive_len, L):
        n = tr.n
        D = max(math.hypot(target.x - start.x, target.y - start.y), 1.0)
        s = np.concatenate([np.arange(n + 1), np.arange(n) + 0.5]) * L / n
        waive = (s < waive_len).astype(float)
        # the first clearance_from mm are fixed by the entry pose and would pin c_min;
        # the last point is the target, whose clearance no path can change
        unrewarded = ((s < max(waive_len, self.options.clearance_from)) | (s >= L - 1e-9)).astype(float)
        return np.concatenate([[start.x, start.y, start.theta, target.x, target.y], weights, [D], waive,
                               unrewarded])

    def _bounds(self, tr, target, kappa0, theta_end_guess, margin):
        lbx, ubx = tr.lbx.copy(), tr.ubx.copy()
        iK = tr.idx["K"].start
        iT = tr.idx["T"].start + tr.n
        if kappa0 is not None:
            lbx[iK] = ubx[iK] = kappa0
        if target.heading is not None:
            th = theta_end_guess + float(wrap_angle(target.heading - theta_end_guess))
            lbx[iT] = ubx[iT] = th
        elif target.heading_range is not None:
            lo, hi = target.heading_range
            mid = 0.5 * (lo + hi)
            shift = theta_end_guess + float(wrap_angle(mid - theta_end_guess)) - mid
            lbx[iT], ubx[iT] = lo + shift, hi + shift
        lbg = np.zeros(tr.ng)
        ubg = np.zeros(tr.ng)
        ubg[tr.ng_eq :] = np.inf
        lbg[tr.ng_eq : tr.ng_eq + (tr.ng - tr.ng_eq) // 2] = margin
        return lbx, ubx, lbg, ubg

    def _solve(self, tr, w0, p, bounds, lam=None):
        lbx, ubx, lbg, ubg = bounds
        w0 = np.clip(w0, lbx, ubx)
        args = dict(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        solver = tr.solver
        if lam is not None:
            args.update(lam_x0=lam[0], lam_g0=lam[1])
            solver = tr.solver_warm
        t0 = time.perf_counter()
        out = solver(**args)
        dt = time.perf_counter() - t0
        st = solver.stats()
        return (np.asarray(out["x"]).ravel(), np.asarray(out["lam_x"]).ravel(), np.asarray(out["lam_g"]).ravel(),
                st.get("return_status", "?"), int(st.get("iter_count", -1)), dt, bool(st.get("success", False)))

    def _resize(self, w, n_old, n_new):
        """Interpolate a solution vector onto another mesh size."""
        sol = self.transcription(n_old).unpack(w)
        so = np.linspace(0, 1, n_old + 1)
        sn = np.linspace(0, 1, n_new + 1)
        L = sol["L"][0]
        out = [sol["L"], sol["cmin"]]
        for k in ("X", "Y", "T", "K"):
            out.append(np.interp(sn, so, sol[k]))
        k = out[-1]
        out.append(np.clip(np.diff(k) / (L / n_new), -self.probe.kappa_rate_max, self.probe.kappa_rate_max))
        return np.concatenate(out)

    def _optimise(self, start, target, w0, n, weights, kappa0, waive_len, ds, sw, lam=None):
        """Solve from w0, then refine until the dense path passes the validator."""
        margin_extra = 0.0
        opts = self.options
        last = None
        for attempt in range(opts.refinements + 1):
            with sw("build"):
                tr = self.transcription(n)
            L0 = float(w0[0])
            p = self._params(tr, start, target, weights, waive_len, L0)
            bounds = self._bounds(tr, target, kappa0, float(w0[tr.idx["T"]][-1]), opts.margin + margin_extra)
            with sw("solve"):
                w, lx, lg, status, iters, dt, ok = self._solve(tr, w0, p, bounds, lam)
            sol = tr.unpack(w)
            info = {"ipopt_status": status, "iterations": iters, "n_intervals": n,
                    "margin": opts.margin + margin_extra, "solve_time": dt}
            if not ok:
                return None, None, info, (w, lx, lg)
            with sw("validate"):
                path, report = finish(_path_samples(sol, n), self.cspace, self.probe, start, target,
                                      ds=ds, method="nlp")
            last = (path, report, info, (w, lx, lg))
            if report.ok:
                return path, report, info, (w, lx, lg)
            # refine: larger margin where collision, finer mesh otherwise
            kinds = report.kinds()
            if "collision" in kinds:
                margin_extra = 2 * margin_extra + 0.3
            if kinds - {"collision"} or attempt >= 1:
                n_new = max(n, min(2 * n, self.options.n_max))
                w = self._resize(w, n, n_new)
                n = n_new
                lam = None
            else:
                lam = (lx, lg)
            w0 = w
        return last

    # ------------------------------------------------------------------ public
    def plan(self, start, target, *, initial=None, rng=None, ds: float = 0.5, weights=None,
             entry_curvature: float | None = None) -> PlanResult:
        """Plan from ``start`` to ``target``.

        Parameters
        ----------
        initial : PlanResult, Path or list of them, optional
            Warm starts.  Without one, the planner named by ``options.warm_start``
            (RG-RRT by default; seeds from ``rng``) provides up to ``options.n_guesses``.
        weights : (α, β, γ), optional
            Overrides the planner's weights for this query.
        entry_curvature : float or None
            κ(0); ``None`` leaves it free within ±κmax.
        """
        sw = Stopwatch()
        start, target = check_inputs(self.cspace, self.probe, start, target)
        weights = self.weights if weights is None else check_weights(weights)
        check_ds(ds)
        if entry_curvature is not None and not (math.isfinite(entry_curvature)
                                                and abs(entry_curvature) <= self.probe.kappa_max):
            raise InputError(f"entry_curvature: expected |κ0| <= {self.probe.kappa_max:g}, got {entry_curvature!r}")
        rng = as_rng(rng)
        guesses = _as_paths(initial)
        provided = bool(guesses)
        return self._run(start, target, guesses, provided, rng, ds, weights, entry_curvature,
                         waive_len=self.probe.diameter, sw=sw)

    def replan(self, previous: PlanResult, new_start, *, ds: float | None = None,
               entry_curvature: float | None = None) -> PlanResult:
        """Replan from a new tip pose during insertion, warm-started from ``previous``.

        The previous solution's remaining part (from the point nearest the new tip)
        is the initial guess, with its duals; the solver is reused.  The tip is
        already inside the tissue, so its heading is not checked as an entry; the
        first ``diameter`` mm keep the entry rule (a perturbed tip may sit in the
        dilated margin), and κ(0) is free unless ``entry_curvature`` is given (e.g.
        the tip's measured curvature).
        """
        sw = Stopwatch()
        if previous.path is None:
            raise InputError("previous: expected a result with a path to replan from, got none")
        start, target = check_inputs(self.cspace, self.probe, new_start, previous.target, entry=False)
        ds = previous.path.ds if ds is None else check_ds(ds)
        sol_prev = previous.info.get("_solution")
        p = previous.path
        i = int(np.argmin(np.hypot(p.x - start.x, p.y - start.y)))
        s0 = p.s[i]
        rest = p.s >= s0
        dx, dy, dth = start.x - p.x[i], start.y - p.y[i], start.theta - p.theta[i]
        # shift the remainder so it starts at the tip, blending the offset out along s
        sr = p.s[rest] - s0
        fade = np.clip(1 - sr / max(sr[-1], 1e-9), 0, 1)
        guess_path = Path(sr, np.column_stack([p.x[rest] + dx * fade, p.y[rest] + dy * fade,
                                               p.theta[rest] + dth * fade, p.kappa[rest]]), "replan-guess")
        lam = n = None
        if sol_prev is not None and self.options.replan_duals:
            n = sol_prev["n"]
            lam = (sol_prev["lam_x"], sol_prev["lam_g"])
        weights = previous.info.get("weights", self.weights)
        res = self._run(start, target, [guess_path], True, None, ds, weights, entry_curvature,
                        waive_len=self.probe.diameter, sw=sw, n_fixed=n, lam=lam)
        if res.ok or not self.options.replan_fresh:
            return res
        # the previous solution led nowhere from this tip: start over from new trees
        fresh = self._run(start, target, [], False, as_rng(0), ds, weights, entry_curvature,
                          waive_len=self.probe.diameter, sw=sw)
        if fresh.status is Status.NO_PATH and res.status is not Status.NO_PATH:
            fresh = res
        info = dict(fresh.info, attempts=res.info["attempts"] + fresh.info["attempts"])
        return replace(fresh, info=info, timings=dict(sw.timings))

    def _run(self, start, target, guesses, provided, rng, ds, weights, kappa0, waive_len, sw, n_fixed=None,
             lam=None):
        """Optimise from each guess in turn; keep the best valid solution.

        A generated guess in the same homotopy class as a solution already found (no
        obstacle pixel between the two curves) is skipped: IPOPT would only find the
        same local optimum again.
        """
        opts = self.options
        attempts = []
        solutions = []          # (objective, path, report, info, (w, lam_x, lam_g))
        fallback = None
        failures = set()

        for g in self._candidates(guesses, provided, rng, start, target, ds, sw, attempts):
            gpath = g.path if isinstance(g, PlanResult) else g
            if isinstance(g, PlanResult) and g.ok and not g.report.waived:
                # a warm start is a fallback only if it is valid for *this* query
                rep = validate(g.path, self.cspace, self.probe, start, target, ds=ds)
                score = self._objective(g.path, weights, start, target)
                if rep.ok and (fallback is None or score < fallback[0]):
                    fallback = (score, replace(g, report=rep))
            if not provided and any(same_homotopy(self.cspace, gpath, s[1]) for s in solutions):
                attempts.append("skipped: same homotopy class as a solution")
                continue
            n = n_fixed or self._n_for(gpath.length)
            w0 = guess_from_path(gpath, n, self.probe)
            path, report, info, wl = self._optimise(start, target, w0, n, weights, kappa0, waive_len, ds, sw, lam)
            attempts.append(info["ipopt_status"] if path is None or report.ok
                            else f"{info['ipopt_status']} but invalid ({', '.join(sorted(report.kinds()))})")
            if path is None or not report.ok:
                failures.add("infeasible" if "Infeasible" in info["ipopt_status"] else "failed")
                continue
            solutions.append((self._objective(path, weights, start, target), path, report,
                              dict(info, initial=g), wl))
            if len(solutions) >= opts.n_solutions:
                break
        base_info = {"attempts": attempts, "weights": tuple(weights)}
        if solutions:
            _, path, report, info, wl = min(solutions, key=lambda s: s[0])
            info = dict(base_info, **info, solutions=len(solutions),
                        _solution={"w": wl[0], "lam_x": wl[1], "lam_g": wl[2], "n": info["n_intervals"]})
            return result(Status.SOLVED, path, report, "nlp", start, target, sw, info,
                          f"IPOPT {info['ipopt_status']} in {info['iterations']} iterations")
        if fallback is not None:
            g = fallback[1]
            return result(Status.SOLVER_FAILURE, g.path, g.report, "nlp", start, target, sw, base_info,
                          f"IPOPT found no valid solution ({'; '.join(attempts)}); returning the valid "
                          f"{g.method} warm start as a fallback", fallback=True)
        if failures == {"failed"}:
            return result(Status.SOLVER_FAILURE, None, None, "nlp", start, target, sw, base_info,
                          f"IPOPT failed from every warm start ({'; '.join(attempts)}) and no valid fallback exists")
        what = "no warm start was found" if not failures else "IPOPT found the problem locally infeasible"
        return result(Status.NO_PATH, None, None, "nlp", start, target, sw, base_info,
                      f"no valid path: {what} ({'; '.join(attempts) or 'no attempts'})")

    def _candidates(self, guesses, provided, rng, start, target, ds, sw, attempts):
        yield from guesses
        if provided:
            return
        from .bezier import plan_globally_smooth
        from .rgrrt import plan_rgrrt

        order = {"rgrrt": [plan_rgrrt], "globally-smooth": [plan_globally_smooth],
                 "both": [plan_rgrrt, plan_globally_smooth]}[self.options.warm_start]
        # the guesses need not meet a target heading: the NLP imposes it
        free = Target(target.x, target.y, tolerance=target.tolerance)
        for k in range(self.options.n_guesses):
            seed = int(rng.integers(2**31))
            try:
                with sw("warm_start"):
                    g = order[k % len(order)](self.cspace, self.probe, start, free, rng=seed, ds=ds)
            except InputError as exc:  # a replanning tip that the tree planners reject as an entry
                attempts.append(f"no warm start: {exc}")
                return
            attempts.append(f"{g.method}:{g.status.value}")
            if g.path is not None:
                yield g

    def _objective(self, path, weights, start, target):
        """The NLP's cost terms evaluated on a path's reported costs (for ranking)."""
        a, b, c = weights
        D = max(math.hypot(target.x - start.x, target.y - start.y), 1.0)
        cap = self.options.clearance_cap
        k = path.costs
        return a * k["length"] / D - b * min(k["min_clearance"], cap) / cap + c * k["risk"] / D


def same_homotopy(cspace, a: Path, b: Path) -> bool:
    """Whether two paths with the same end points enclose no obstacle between them.

    The closed curve a + reversed(b) is filled (even–odd) on the pixel grid; if no pixel
    of the dilated obstacle lies inside, the paths can be deformed into each other in
    free space (for the simple loops that arise here).
    """
    poly = np.concatenate([np.column_stack([a.x, a.y]), np.column_stack([b.x, b.y])[::-1]])
    row, col = cspace.world_to_pixel(poly[:, 0], poly[:, 1])
    mask = np.zeros(cspace.shape, np.uint8)
    pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)

    cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
    inner = cv2.erode(mask, np.ones((3, 3), np.uint8))  # ignore the curves' own pixels
    return not bool(np.any(inner.astype(bool) & cspace.obstacle))


def _as_paths(initial):
    if initial is None:
        return []
    items = initial if isinstance(initial, (list, tuple)) else [initial]
    out = []
    for g in items:
        if isinstance(g, PlanResult):
            if g.path is not None:
                out.append(g)
        elif isinstance(g, Path):
            out.append(g)
        else:
            raise InputError(f"initial: expected a PlanResult or Path (or a list of them), got {type(g).__name__}")
    return out


def planner_for(cspace, probe, options: NLPOptions | None = None) -> NLPPlanner:
    """The cached :class:`NLPPlanner` of a map and probe (solvers built once)."""
    # cached on the map itself, so that the solvers go when the map goes
    per_map = cspace.__dict__.setdefault("_nlp_planners", {})
    key = (probe, options)
    if key not in per_map:
        per_map[key] = NLPPlanner(cspace, probe, options=options)
    return per_map[key]


def plan_nlp(cspace, probe, start, target, *, initial=None, rng=None, ds: float = 0.5,
             weights=DEFAULT_WEIGHTS, entry_curvature: float | None = None,
             options: NLPOptions | None = None) -> PlanResult:
    """Plan a risk-optimised, curvature- and curvature-rate-bounded path (see module doc).

    The solvers are cached per (cspace, probe, options), so repeated calls on one map
    reuse them.  Returns SOLVED with a validated path, SOLVER_FAILURE with a valid
    warm start as ``fallback`` when IPOPT found nothing valid, or NO_PATH.
    """
    check_inputs(cspace, probe, start, target)
    return planner_for(cspace, probe, options).plan(start, target, initial=initial, rng=rng, ds=ds,
                                                    weights=weights, entry_curvature=entry_curvature)
