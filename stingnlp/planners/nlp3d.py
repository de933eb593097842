"""The NLP planner in 3-D: the same problem description with the spatial model.

:func:`~stingnlp.nlp.problem.standard_problem` (the same named cost terms, weights
:data:`~stingnlp.planners.nlp.NLP_WEIGHTS` meaning the same thing) with the non-twisting
spatial model of :mod:`stingnlp.nlp.models3d`, transcribed by the unchanged
:class:`~stingnlp.nlp.transcription.Transcription`.  The model adds its disc
constraints (κ1² + κ2² ≤ κmax² at the nodes, κ1'² + κ2'² ≤ κ'max² per interval); this
module adds the arrival direction (parameters d, e_a, e_b ⟂ d, bounds as settings, so one
solver serves free, fixed and cone targets)::

    free:  nothing;   cone: T_N · d ≥ cos(cone);   fixed: T_N · e_a = T_N · e_b = 0, T_N · d ≥ 0

Clearance ≥ margin from the volume's B-spline at nodes and midpoints past the entry;
the box is the volume's.  Warm starts are :func:`~.smooth3d.plan_smooth3d` paths (κ
continuous; up to ``options.n_guesses`` seeds, the target's direction left to the NLP),
preceded by the single clear arc through the target when there is one
(:mod:`~stingnlp.planners.nlp3d_quick`: no tree is grown when the NLP solves from it);
the best valid solution by J is kept.  The warm starts are validated as fallback answers
only when no solve succeeds.  After each solve :func:`~stingnlp.validate3d.validate3d`
checks the dense path with no waiver; on a failure the margin grows and the mesh is
refined as in 2-D.  Solvers are built once per (volume, probe, options, N), with start,
target, arrival and weights as parameters, and cached on the volume; their derivatives
come from the fields' exact Taylor data with the rest of the NLP in SX
(:mod:`stingnlp.nlp.taylor`, :data:`DERIVATIVES`), the data evaluated in numpy
(:data:`FIELD_DATA_NUMPY`).  A plan keeps :data:`KAPPA_RESERVE` of κmax in reserve (its
κ disc at 0.9 κmax; a warm start with no valid path within it is solved again at the full
κmax).  A replan first projects the previous optimum onto the tip
(:mod:`~stingnlp.planners.nlp_project`), else starts IPOPT from the previous solved curve
and its multipliers (:mod:`stingnlp.nlp.warm`), κ(0) kept, with the full κmax.

Tried for replanning and not kept (Dec 2026): steering back onto the previous curve
at a junction 30 mm on by the least change of κ' over 8 intervals, no field (the
2-D window's idea with a 17-variable problem).  The previous optima hold κ near κmax
over most of such a window (r35_02, r50_03: 0.9-1.0 κmax over 10-20 mm), so the
least-norm Gauss-Newton projection broke the κ disc on 5 of 5 replans; with the discs
as IPOPT constraints 3 of 5 converged in 10-15 iterations (17-31 ms: the Hessian of
8 chained Magnus steps costs 1.7 ms an iteration, no faster than the full warm
replan) and 2 reached 50 iterations; scipy's SLSQP converged on 1 of 4.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError
from ..fields import SplineTaylor
from ..geometry3d import DIRECTION_TOL, Target3D, as_pose3d, cross
from ..nlp.models3d import SpatialModel
from ..nlp.problem import Constraint, Parameter, Problem, Query, standard_problem
from ..nlp.refine import record_attempt, solve_or_retry_on_2n, solve_refined
from ..nlp.transcription import Attempt, Transcription
from ..nlp.warm import moved_duals, remaining_kappa, remaining_values
from ..result import PlanResult, Status
from ..validate import dense_step
from ..weights import check_weights
from ._common import Deadline, Stopwatch, TimeLimited, as_rng, check_ds, result, starts_with
from .arcs3d import perpendicular
from .nlp import _as_paths as _as_paths2d
from .nlp import MARGIN_STEP_MM, MESH_BUCKET, NLP_WEIGHTS, NLPOptions
from .nlp_project import projected_replan
from .rrt3d import check_inputs3d, make_path, validate_path

METHOD = "nlp"
#: Fraction of the validator's arrival tolerance a fixed direction is held to.
ARRIVAL_SLACK = 0.5
#: The 3-D planner's default options: a 4 mm mesh (at least 16 intervals) and IPOPT's
#: tolerance 1e-4 on the scaled NLP error with the constraints held to 1e-6
#: (:data:`IPOPT3D`; the validator's tolerances are 1e-3 and above).  Against 3 mm and
#: 1e-6 on six bundled-volume cases (the Taylor derivatives): 0.66x the IPOPT time in
#: total (iterations 42/27/20/58/18/16 -> 41/25/19/39/12/12), J within 7e-4 relative
#: (the Magnus step's defect at 4 mm is 2.6e-7 mm, see :mod:`stingnlp.nlp.models3d`).
#: Then 6 mm and at least 8 intervals (the mesh bucket): a path under 48 mm (e.g.
#: sidecar_straight, 44 mm) is solved on 8 intervals, 0.7x the IPOPT time there (33
#: iterations of about half the cost against 41), J 0.2 % and its risk 2 % higher;
#: 48-96 mm on 16 (r35_07_behind: 24 -> 16, J within 1e-4 relative); the step angle
#: h·κmax stays ≤ 0.2 rad (the Magnus step's series hold to 0.4).
DEFAULT_OPTIONS = NLPOptions(spacing=6.0, n_min=8, tol=1e-4)
#: Start the first solve from a warm start with the warm solver (barrier 1e-4) and zero
#: multipliers: the warm start is close to the optimum.  On six bundled-volume cases the
#: same J (to 1e-5), 0.8× the IPOPT time in total (iterations 32/62/18/88/18/22 cold,
#: 19/64/27/44/18/16 so).
WARM_PRIMAL = True
#: Grid step (mm) of the NLP's clearance B-spline (see :func:`nlp_fields`).
CLEARANCE_STEP_MM = 2.0
#: Options of the warm-start planner (smooth3d); ``time_limit`` (s) is the budget of
#: all the guesses of one query together.
WARM_OPTIONS = {"time_limit": 5.0, "max_tries": 4}
#: Fraction of the warm-start budget left that one guess may take (the last takes all):
#: on r50_07_behind, seed 2, the first tree took the whole 5 s under load, where a
#: second seed finds a path in tens of milliseconds.
WARM_FIRST_SHARE = 0.5
#: Options of the last warm start, RG-RRT's own arcs, tried only when smooth3d found none.
ARC_FALLBACK_OPTIONS = {"time_limit": 5.0, "max_tries": 3}
#: Replan from the previous solved curve and its multipliers moved along s
#: (:mod:`stingnlp.nlp.warm`) rather than from the dense path re-fitted.
REPLAN_EXACT = True
#: Pin the replan's κ(0) to the previous curve's at the tip: the probe's curvature
#: cannot jump (κ' is bounded), and the tail of the previous optimum is then optimal
#: for the same costs.
PIN_KAPPA = True
#: The curvature a plan keeps in reserve for the path follower, a fraction of κmax
#: (:attr:`NLPOptions.kappa_reserve`): its κ disc is (1 - r)·κmax, replans use the full
#: κmax.  A replan pins κ(0) to the probe's, so from a tip off a plan that rides κmax
#: on the side away from its turn the target may be out of reach.
#: ``benchmarks/replan3d_tips.py`` (six tips per case: 0.15-0.6 of the path, 0.3-1 mm
#: off, 0-0.5° turned, four directions; the 21 bundled-volume cases with a seed-0 plan):
#: replans valid 124 of 126 from plans with this reserve, 110 of 126 from plans at the
#: full κmax (a failure took 4-23 s over the last two runs; from 10 of those 16 tips a fresh query, κ(0) free,
#: solves).  One of the 21 plans (hard_r50_00) needs the full κmax: a warm start with no
#: valid path within the reserve is solved again without it.  Cost (compare3d.py): risk
#: 0.73x OMPL RRT's median, was 0.69x.
KAPPA_RESERVE = 0.1
#: How the transcription differentiates (:data:`stingnlp.nlp.transcription.DERIVATIVES`).
DERIVATIVES = "taylor"
#: IPOPT settings of the 3-D solves on top of the shared ones (both solvers).  The
#: shared adaptive barrier is kept: IPOPT's monotone one took 149 iterations against
#: 178 on eight bundled-volume cases (seed 0, the 6 mm mesh; r50_07_behind 42 -> 12)
#: but more on the straight case (33 -> 42) and stopped inside the cone of
#: test_nlp3d's cone arrival at a J 8e-4 above the adaptive one's; the probing and
#: LOQO oracles, a cold start from mu 1e-3 and a limited-memory Hessian were slower.
#: The constraints are held to 3e-7 (was 1e-6): the validator's chord-turning κ' on the
#: dense curve sees a continuity defect of 7e-7 at a node (a kink) as κ' 13 % over the
#: bound; with κ and κ' scaled (:meth:`~stingnlp.nlp.models3d.SpatialModel.scale`) IPOPT
#: stops nearer 1e-6 than before, and r35_02's warm replan failed so and fell back to a
#: fresh query (0.36 s against 0.05 s), a fresh query from sidecar_straight's replanning
#: tip refined its mesh (0.31 s against 0.06 s).  With 3e-7 neither happens; IPOPT
#: iterations 261 -> 265 on 19 bundled-volume cases (seed 0); 1e-7: 274 (r80_02 10 -> 16).
#: Tried for the replans (Dec 2026, the 19 valid replans of ``compare3d.py``, seed 0):
#: the monotone barrier from 1e-5 on the warm solver, 7 -> 4 iterations (median) but it
#: stops at IPOPT's floor mu = tol/11 (the cone case above again); with compl_inf_tol
#: 1e-8, 13; on a replan-only solver (monotone from 1e-9 with 1e-9 pushes, or adaptive
#: from 1e-9) 126 and 141 iterations in all against 130.  SPRAL (bundled) took 2x
#: MUMPS's time; MUMPS's AMD, AMF and QAMD orderings and no scaling were within noise.
IPOPT3D: dict = {"constr_viol_tol": 3e-7}
#: Evaluate the fields' Taylor data (values, gradients, Hessians at the iterate's field
#: points) in numpy (:class:`~stingnlp.fields.SplineTaylor`, one callback per iterate)
#: rather than by CasADi's mapped derivative B-splines five times per iterate.  Same
#: iterates (iterations and J unchanged on the bundled-volume cases); interleaved in one
#: process under load, IPOPT time 179 -> 117 ms on sidecar_straight_superior_left (33
#: iterations, N = 8), 131 -> 81 ms on r80_02, 339 -> 227 ms on r35_01 (N = 16).
FIELD_DATA_NUMPY = True
#: Try the single planar arc from the start pose through the target (:mod:`.nlp3d_quick`)
#: as the first warm start, before any tree is grown; also from a tip whose warm replan
#: failed (that fallback used to grow trees at once: 4.7 s on ``compare3d.py``'s
#: r80_04_behind, where a fresh query with κ(0) free took 0.06 s from its arc).
QUICK_ARC = True


def _arrival(target) -> np.ndarray:
    """The arrival parameters (d, e_a, e_b): 9 values (any frame for a free target)."""
    d = np.asarray(target.direction if target.direction is not None else (1.0, 0.0, 0.0), float)
    a = perpendicular(d)
    return np.concatenate([d, a, cross(d, a)])


def arrival_settings(target) -> dict:
    """Bounds of the arrival constraints for ``target`` (free, fixed or cone)."""
    inf = math.inf
    if target.direction is None:
        return {"arrival_cos": -inf, "arrival_perp": inf}
    if target.cone is None:
        return {"arrival_cos": 0.0, "arrival_perp": math.sin(ARRIVAL_SLACK * DIRECTION_TOL)}
    return {"arrival_cos": math.cos(target.cone), "arrival_perp": inf}


def problem3d(model, options: NLPOptions, probe) -> Problem:
    """The 3-D problem: the standard one, the model's discs, the arrival, the extras."""
    o = options
    base = standard_problem(model, clearance_cap=o.clearance_cap, clearance_from=o.clearance_from,
                            regulariser=o.regulariser, kappa_rate_max=probe.kappa_rate_max,
                            max_length=probe.max_length)

    def t_end(st):
        return [st.nodes[k][-1] for k in ("tx", "ty", "tz")]

    def dot(st, j):
        a = st.param["arrival"]
        return sum(c * a[3 * j + i] for i, c in enumerate(t_end(st)))

    arrival = (Constraint("arrival_cone", lambda st: dot(st, 0), "arrival_cos", math.inf),
               Constraint("arrival_fixed", lambda st: [dot(st, 1), dot(st, 2)], "arrival_lo", "arrival_perp"))
    p = Problem(base.variables, base.parameters + (Parameter("arrival", lambda q, s: _arrival(q.target), 9),),
                base.constraints, base.path_constraints, base.costs)
    return p.extended(o.extra_costs, tuple(model.constraints()) + arrival + tuple(o.extra_constraints))


def nlp_fields(volume):
    """The NLP's fields ``xyz -> [clearance, risk]`` of a volume, built once and cached on it.

    The risk is the volume's (:meth:`~stingnlp.volume.Volume.casadi_fields`, 2 mm); the
    clearance B-spline is on a :data:`CLEARANCE_STEP_MM` grid rather than the volume's
    1 mm one: CasADi builds the derivative B-splines the NLP needs (gradient and
    Hessian) in time that grows faster than the coefficient count — on the bundled
    volume 0.7 + 2.1 s at 2 mm against 8.6 + 21.9 s at 1 mm — while the 2 mm spline
    is within 0.48 mm of the validator's trilinear clearance at 99 % of the points
    near obstacles (1 mm: 0.19 mm); the margin and the refinement absorb the rest.
    With :data:`FIELD_DATA_NUMPY` the derivative splines are not built at all (the
    transcriptions' Taylor data come from :func:`nlp_field_data`): 0.19 s in all on the
    bundled volume, against 4.4 s in the same session with them.
    """
    cache = volume.__dict__.setdefault("_nlp3d_fields", {})
    if "fields" not in cache:
        import time

        t0 = time.perf_counter()
        stride = np.maximum(volume._stride, np.rint(CLEARANCE_STEP_MM / volume.spacing).astype(int))
        cc = volume._bspline_coefficients(volume._clear_p, volume._origin, stride)
        rc = volume._bspline_coefficients(volume._risk_smooth_p, volume._origin, volume._risk_stride, at_nodes=True)
        clear, risk = volume._bspline_of("clearance", cc), volume._bspline_of("risk", rc)
        x = ca.MX.sym("xyz", 3)
        f = ca.Function("fields3d", [x], [ca.vertcat(clear(x), risk(x))])
        if not FIELD_DATA_NUMPY:
            # the derivatives every transcription asks for, once (cached inside the Function)
            f.jacobian().jacobian()
        cache["fields"] = f
        cache["data"] = _field_data(cc, rc)
        volume.timings["nlp_fields"] = time.perf_counter() - t0
    return cache["fields"]


def _field_data(cc, rc) -> SplineTaylor:
    """The numpy Taylor data of the NLP's two fields (one grid of two channels when the
    clearance and risk grids coincide, as on the bundled volume)."""
    (c1, M1, b1), (c2, M2, b2) = cc, rc
    if c1.shape == c2.shape and np.array_equal(M1, M2) and np.array_equal(b1, b2):
        return SplineTaylor([(np.stack([c1, c2], axis=-1), M1, b1)])
    return SplineTaylor([cc, rc])


def nlp_field_data(volume) -> SplineTaylor | None:
    """The numpy evaluator of :func:`nlp_fields` (values, gradients, Hessians) for the
    transcription's Taylor data, or None when :data:`FIELD_DATA_NUMPY` is off."""
    nlp_fields(volume)
    return volume.__dict__["_nlp3d_fields"]["data"] if FIELD_DATA_NUMPY else None


class NLP3DPlanner(TimeLimited):
    """The 3-D NLP planner for one volume and one probe, its solvers cached by N."""

    def __init__(self, volume, probe, *, weights=NLP_WEIGHTS, options: NLPOptions | None = None):
        volume.check_probe(probe)
        self.volume, self.probe = volume, probe
        self.weights = check_weights(weights)
        self.options = o = options or DEFAULT_OPTIONS
        self.model = SpatialModel(probe, volume.bounds, o.quadrature)
        try:
            self.problem = problem3d(self.model, o, probe)
        except ValueError as exc:
            raise InputError(f"options: expected extra terms with new names, got {exc}") from None
        self.fields = nlp_fields(volume)
        self.kappa_reserve = KAPPA_RESERVE if o.kappa_reserve is None else float(o.kappa_reserve)
        self._solvers: dict[int, Transcription] = {}
        self._projectors: dict[int, Any] = {}        # the replan's projection, per N (nlp_project)

    def _n_for(self, length: float) -> int:
        o = self.options
        n = int(np.clip(int(math.ceil(length / o.spacing)), o.n_min, o.n_max))
        # the Magnus step's series hold for h·κmax ≤ MAX_STEP_ANGLE (models3d)
        n = max(n, int(math.ceil(length * self.probe.kappa_max / 0.4)))
        return int(MESH_BUCKET * math.ceil(n / MESH_BUCKET))

    def transcription(self, n: int) -> Transcription:
        if n not in self._solvers:
            data = nlp_field_data(self.volume) if DERIVATIVES == "taylor" else None
            self._solvers[n] = Transcription(self.problem, self.model, self.fields, n,
                                             max_iter=self.options.max_iter, tol=self.options.tol,
                                             derivatives=DERIVATIVES, ipopt=IPOPT3D, field_data=data,
                                             stop=self.deadline_over, codegen=self.options.codegen)
        return self._solvers[n]

    def _query(self, start, target, weights, length):
        return Query(start, target, tuple(weights), self.probe.diameter, float(length), self.model)

    def _settings(self, target, margin, backoff, reserve=0.0):
        """The solve's bound settings; ``reserve``: the κ disc at (1 - reserve)·κmax."""
        st = {"margin": margin, "backoff": dict(backoff), "kappa_disc_max": (1.0 - reserve) ** 2}
        st.update(arrival_settings(target))
        st["arrival_lo"] = -st["arrival_perp"]
        return st

    def _path(self, att, start, target, ds):
        """The solved curve as a Path3D at spacing ≤ ``ds``, and its validation, with the
        curve itself handed to the validator at ``dense_step`` (what happens between the
        path's samples is checked too)."""
        return self._validated(self.model.curve(att.values, start), start, target, ds)

    def _validated(self, curve, start, target, ds):
        """``curve`` sampled at spacing ≤ ``ds`` and validated, itself at ``dense_step``
        or finer: on a grid that holds the path's samples (every k-th), so that one
        evaluation serves both."""
        m = max(1, int(math.ceil(curve.length / ds - 1e-9)))
        k = max(1, int(math.ceil(curve.length / m / dense_step(self.probe, curve.length) - 1e-9)))
        dense = _samples(curve, curve.length / (m * k))
        path = make_path(*(a[::k] for a in dense), METHOD, start, target, self.probe, volume=self.volume)
        report = validate_path(path, self.volume, self.probe, start, target, ds=ds, dense=lambda step: dense)
        return path, report, curve

    def _optimise(self, start, target, guess, n, weights, ds, sw, lam=None, kappa0=None, reserve=0.0):
        """Solve from ``guess``, then refine until the dense path passes validate3d
        (:func:`~stingnlp.nlp.refine.solve_refined`, as in 2-D); ``reserve``: the
        curvature kept in reserve (:data:`KAPPA_RESERVE`)."""
        # the dense extra constraints, if any (the standard problem's are checked by validate3d)
        dense = any(c.dense for c in self.problem.path_constraints)

        def check(att, tr, query):
            path, report, curve = self._path(att, start, target, ds)
            broken = tr.dense_violations(att, query, curve.states(path.s), self.fields) if dense else {}
            return path, report, broken

        return solve_refined(
            self, guess, n, lambda g: self._query(start, target, weights, float(np.ravel(g["L"])[0])),
            lambda margin, backoff: self._settings(target, margin, backoff, reserve),
            lambda g: self.model.pinned(target, kappa0, g), check, sw, margin_step=MARGIN_STEP_MM, lam=lam,
            retry_finer=False)

    # ------------------------------------------------------------------ public
    def plan(self, start, target, *, initial=None, rng=None, ds: float = 0.5, weights=None,
             time_limit: float | None = None) -> PlanResult:
        """Plan from ``start`` (Pose3D) to ``target`` (Target3D); ``initial``: warm starts
        (PlanResult or Path3D, or a list), else smooth3d paths from seeds drawn from ``rng``.
        ``time_limit`` (s) bounds the query as in the 2-D
        :meth:`~stingnlp.planners.nlp.NLPPlanner.plan`."""
        sw = Stopwatch()
        ds = check_ds(ds)
        start, target = check_inputs3d(self.volume, self.probe, start, target)
        weights = self.weights if weights is None else check_weights(weights)
        guesses = _as_paths(initial)
        with self.time_limited(time_limit, "plan") as deadline:
            return deadline.note(self._run(start, target, guesses, bool(guesses), as_rng(rng), ds, weights, sw,
                                           reserve=self.kappa_reserve, deadline=deadline))

    def _tip_kappa(self, tip_curvature, direction):
        """The tip's measured curvature vector (world, 1/mm) as (κ1, κ2) in the start
        frame of ``direction``; its part along the direction is dropped."""
        try:
            k = np.asarray(tip_curvature, float)
        except (TypeError, ValueError):
            k = np.full(1, np.nan)
        kmax = self.probe.kappa_max
        if k.shape != (3,) or not np.all(np.isfinite(k)):
            raise InputError(f"tip_curvature: expected a finite curvature vector (kx, ky, kz) in 1/mm, "
                             f"got {tip_curvature!r}")
        F = self.model.start_frame(direction)
        k1, k2 = float(k @ F[:, 1]), float(k @ F[:, 2])
        if math.hypot(k1, k2) > kmax * (1 + 1e-9):
            raise InputError(f"tip_curvature: expected |κ| <= κmax = {kmax:g} 1/mm normal to the tip direction, "
                             f"got {math.hypot(k1, k2):g}")
        return k1, k2

    def replan(self, previous: PlanResult, tip_pose, *, rng=None, ds: float | None = None,
               tip_curvature=None, time_limit: float | None = None) -> PlanResult:
        """Replan from a new tip pose during insertion, warm-started from ``previous``.

        First the previous optimum is projected onto the tip (``options.replan_project``,
        :mod:`~stingnlp.planners.nlp_project`: (κ1, κ2) and L bent the least to start
        there with κ(0) pinned, not re-optimised, ``info["projected"]``) and returned if
        valid.  Else IPOPT, with :data:`REPLAN_EXACT`: the previous solved curve past the point nearest the
        tip (the tip's offset blended out along s, the frame turned about T to the tip's
        start frame), on the mesh of the remaining length, with the previous multipliers
        moved along s (:mod:`stingnlp.nlp.warm`), κ(0) pinned to the curve's
        (:data:`PIN_KAPPA`), by the warm solver.
        Otherwise the dense path re-fitted as a warm start.  ``tip_curvature``, the
        probe's measured curvature vector at the tip (world frame, 1/mm, as
        :attr:`~stingnlp.path3d.Path3D.curvature`; its part along the tip direction is
        dropped), pins κ(0) instead of the previous curve's.  The tip is inside the
        tissue, so it is not checked as an entry.  When the warm replan fails and
        ``options.replan_fresh``, the tip is planned from as a fresh query (κ(0) pinned
        all the same): the quick arc first (:data:`QUICK_ARC`), then new trees.
        ``time_limit`` (s) bounds the replan as in 2-D
        (:meth:`stingnlp.planners.nlp.NLPPlanner.replan`)."""
        with self.time_limited(time_limit) as deadline:
            return deadline.note(self._replan(previous, tip_pose, rng, ds, tip_curvature, deadline))

    def _replan(self, previous, tip_pose, rng, ds, tip_curvature, deadline) -> PlanResult:
        sw = Stopwatch()
        if not isinstance(previous, PlanResult) or previous.path is None:
            raise InputError("previous: expected a result with a path to replan from, got none")
        tip = as_pose3d(tip_pose)
        start, target = self.volume.check_query(tip, previous.target, self.probe, entry=False)
        measured = None if tip_curvature is None else self._tip_kappa(tip_curvature, start.direction)
        ds = previous.path.ds if ds is None else check_ds(ds)
        p: Any = previous.path          # a Path3D
        i = int(np.argmin(np.linalg.norm(p.points - start.position, axis=1)))
        i = min(i, len(p.s) - 3)
        sr = p.s[i:] - p.s[i]
        fade = np.clip(1 - sr / max(sr[-1], 1e-9), 0, 1)[:, None]
        pts = p.points[i:] + (start.position - p.points[i]) * fade
        tan = p.tangents[i:].copy()
        tan[0] = start.direction
        guess_path = SimpleNamespace(length=float(sr[-1]), s=sr, points=pts, tangents=tan,
                                     curvature=p.curvature[i:])
        att, curve = previous.info.get("attempt"), previous.info.get("curve")
        lam, kappa0 = None, None
        exact = isinstance(att, Attempt) and curve is not None
        k_tip = None            # the previous curve's κ at the tip, in the tip's start frame
        s0 = float(p.s[i])
        if exact:
            # the previous curve's κ past the tip on this planner's N: κ at the tip and
            # the projection's reference (IPOPT's guess, all the states, only if needed)
            n = self._n_for(curve.length - s0)
            ref = remaining_kappa(self.model, curve, s0, n, start)
            k_tip = (float(ref["k1"][0]), float(ref["k2"][0]))
        plain = not (self.options.extra_costs or self.options.extra_constraints)
        if self.options.replan_project and plain and exact:
            k0 = measured if measured is not None else (k_tip if PIN_KAPPA else None)
            projected = projected_replan(self, previous, start, target, ds, k0, sw, remaining={n: ref})
            if projected is not None:
                return projected
        if REPLAN_EXACT and exact:
            values, twist = remaining_values(self.model, curve, s0, n, start)
            # the previous solved curve itself on the remaining part, its multipliers moved along s
            cmin = float(np.ravel(att.values["cmin"])[0])

            def values_at(m, first=dict(values, cmin=cmin)):
                # the previous curve on m intervals (m = 2n: the retry of a failed solve)
                return dict(first) if m == n else dict(remaining_values(self.model, curve, s0, m, start)[0], cmin=cmin)

            guess_path.values_at = values_at
            if PIN_KAPPA:       # the probe's curvature at the tip cannot jump (κ' is bounded)
                kappa0 = k_tip
            if self.options.replan_duals and not previous.info.get("projected"):
                # (a projected result's attempt is the last solve's, on another curve: no duals)
                with sw("build"):
                    tr_old, tr = self.transcription(att.n), self.transcription(n)
                d_old = float(tr_old.p.unpack(att.p)["D"][0])
                d_new = self._query(start, target, self.weights, 1.0).distance
                # J's terms are per mm of D = |target - start|, which the tip shortens
                lam = moved_duals(att, tr_old, tr, s0, curve.length - s0, twist, d_old / d_new)
        else:
            n = self._n_for(guess_path.length)
            if isinstance(att, Attempt) and self.options.replan_duals and att.n == n:
                tr = self.transcription(n)
                if (att.lam_x.size, att.lam_g.size) == (tr.x.size, tr.g.size):
                    lam = att.duals
        if measured is not None:
            kappa0 = measured
        weights = previous.info.get("weights", self.weights)
        res = self._run(start, target, [guess_path], True, None, ds, weights, sw, n_fixed=n, lam=lam, kappa0=kappa0)
        if res.ok or not self.options.replan_fresh or deadline.over():
            return res
        # from the tip as a fresh query, κ(0) still the probe's (pinned as in the warm replan)
        fresh = self._run(start, target, [], False, as_rng(rng), ds, weights, sw, kappa0=kappa0, deadline=deadline)
        attempts = res.info["attempts"] + fresh.info["attempts"]
        if fresh.status is Status.NO_PATH and res.status is not Status.NO_PATH:
            fresh = res
        info = dict(fresh.info, attempts=attempts)
        return replace(fresh, info=info, timings=dict(sw.timings))

    def _run(self, start, target, guesses, provided, rng, ds, weights, sw, n_fixed=None, lam=None, kappa0=None,
             reserve=0.0, deadline=None):
        """Solve from each warm start in turn (``guesses``, then the planner's own
        unless ``provided``) until ``options.n_solutions`` are valid; with a curvature
        ``reserve``, a warm start that gives no valid path within it is solved again at
        the full κmax.  With a :class:`Deadline` (a replan's fallback), a warm start is
        made and solved only while time is left."""
        deadline = deadline or Deadline(None)
        attempts, solutions, fallbacks, failures, last = [], [], [], set(), None
        # κ(0) pinned (a replan): a fallback warm start must start with it too
        k0_world = None
        if kappa0 is not None:
            F0 = self.model.start_frame(start.direction)
            k0_world = kappa0[0] * F0[:, 1] + kappa0[1] * F0[:, 2]
        for g in self._candidates(guesses, provided, rng, start, target, ds, sw, attempts, deadline):
            if deadline.over():
                attempts.append("time limit reached")
                break
            gpath = g.path if isinstance(g, PlanResult) else g
            if isinstance(g, PlanResult) and g.ok and starts_with(g.path.curvature[0], k0_world, self.probe, g.path.ds):
                fallbacks.append(g)         # validated (no waiver) only if no solve succeeds
            n = n_fixed or self._n_for(gpath.length)
            for r in dict.fromkeys((reserve, 0.0)):
                if r != reserve:
                    attempts.append(f"at the full κmax (no valid path within {1 - reserve:g} κmax)")
                path, report, att, broken = solve_or_retry_on_2n(
                    lambda guess, m, lam0, r=r: self._optimise(start, target, guess, m, weights, ds, sw,
                                                               self._warm(m, lam0, sw), kappa0, r),
                    # within the reserve on N only: a failure there is followed by the full κmax
                    lambda m, gpath=gpath: self._guess(gpath, m), n, n if r > 0 else self.options.n_max,
                    attempts, lam)
                last = att
                if record_attempt(path, report, att, broken, attempts, failures):
                    solutions.append((path, report, att, g, r))
                    break
            if len(solutions) >= self.options.n_solutions:
                break
        base = {"attempts": attempts, "weights": tuple(weights)}
        if solutions:
            # a plan that keeps the reserve first, then the lowest J
            path, report, att, g, used = min(solutions, key=lambda s: (s[4] != reserve, s[2].objective))
            info = dict(base, kappa_reserve=used, ipopt_status=att.status, iterations=att.iterations, n_intervals=att.n,
                        margin=att.margin, solve_time=att.solve_time, objective=att.objective,
                        terms=self.transcription(att.n).terms(att.w, att.p)[1], initial=g,
                        solutions=len(solutions), attempt=att, curve=self.model.curve(att.values, start))
            return result(Status.SOLVED, path, report, METHOD, start, target, sw, info,
                          f"IPOPT {att.status} in {att.iterations} iterations")
        if last is not None:
            base["last_attempt"] = last
        reports = ((g, validate_path(g.path, self.volume, self.probe, start, target, ds=ds)) for g in fallbacks)
        g = next((replace(g, report=rep) for g, rep in reports if rep.ok), None)
        if g is not None:
            return result(Status.SOLVER_FAILURE, g.path, g.report, METHOD, start, target, sw, base,
                          f"IPOPT found no valid solution ({'; '.join(attempts)}); returning the valid "
                          f"{g.method} warm start as a fallback", fallback=True)
        if failures == {"failed"}:
            return result(Status.SOLVER_FAILURE, None, None, METHOD, start, target, sw, base,
                          f"IPOPT failed from every warm start ({'; '.join(attempts)}) and no valid fallback exists")
        what = ("IPOPT found the problem locally infeasible" if failures else
                "the time limit was reached first" if deadline.reached else "no warm start was found")
        return result(Status.NO_PATH, None, None, METHOD, start, target, sw, base,
                      f"no valid path: {what} ({'; '.join(attempts) or 'no attempts'})")

    def _guess(self, gpath, n: int) -> dict:
        """Block values of a warm start on ``n`` intervals: a replan's previous curve
        (``gpath.values_at``, exact) or a path's mesh guess, c_min its smallest clearance."""
        at = getattr(gpath, "values_at", None)
        guess = at(n) if at is not None else self.model.guess(gpath, n)
        if "cmin" not in guess:
            cap = self.options.clearance_cap
            guess["cmin"] = float(np.clip(np.min(self.volume.clearance(gpath.points)), -cap, cap))
        return guess

    def _warm(self, n: int, lam, sw):
        """``lam``, or with :data:`WARM_PRIMAL` zero multipliers (the warm solver)."""
        if lam is None and WARM_PRIMAL:
            with sw("build"):
                tr = self.transcription(n)
            return np.zeros(tr.x.size), np.zeros(tr.g.size)
        return lam

    def _candidates(self, guesses, provided, rng, start, target, ds, sw, attempts, deadline):
        yield from guesses
        if provided:
            return
        if QUICK_ARC:
            from .nlp3d_quick import quick_arc

            with sw("warm_start"):
                q = quick_arc(self.volume, self.probe, start, target, ds)
            attempts.append(f"quick arc:{'clear' if q is not None else 'blocked'}")
            if q is not None:
                yield q
        from .smooth3d import plan_smooth3d

        free = Target3D(target.x, target.y, target.z, tolerance=target.tolerance)
        t0 = time.perf_counter()
        found = False
        for k in range(self.options.n_guesses):
            left = WARM_OPTIONS["time_limit"] - (time.perf_counter() - t0)
            if deadline.over():
                return
            if left <= 0:
                attempts.append("warm-start budget spent")
                break
            left = deadline.budget(left)        # (the whole of it without a limit)
            seed = int(rng.integers(2**31))
            # the last guess keeps the target's direction, in case the free ones arrive far off it
            tgt = target if (k == self.options.n_guesses - 1 and k > 0 and target.direction is not None) else free
            try:
                with sw("warm_start"):
                    # one unlucky tree may not spend the whole budget of the later seeds
                    share = left if k == self.options.n_guesses - 1 else WARM_FIRST_SHARE * left
                    g = plan_smooth3d(self.volume, self.probe, start, tgt, rng=seed, ds=ds,
                                      options=dict(WARM_OPTIONS, time_limit=share))
            except InputError as exc:          # a replanning tip the tree rejects as an entry
                attempts.append(f"no warm start: {exc}")
                return
            attempts.append(f"{g.method}:{g.status.value}")
            if g.path is not None:
                found = True
                yield g
        if not found and not deadline.over():
            # smooth3d averages the arcs of an RG-RRT branch and can lose a branch that
            # threads a narrow gap; the branch itself (κ jumps at its joints, so never a
            # fallback answer) is still a warm start for the NLP, which makes κ continuous
            from .rrt3d import plan_rgrrt3d

            try:
                with sw("warm_start"):
                    g = plan_rgrrt3d(self.volume, self.probe, start, free, rng=int(rng.integers(2**31)), ds=ds,
                                     options=dict(ARC_FALLBACK_OPTIONS,
                                                  time_limit=deadline.budget(ARC_FALLBACK_OPTIONS["time_limit"])))
            except InputError as exc:
                attempts.append(f"no warm start: {exc}")
                return
            attempts.append(f"{g.method}:{g.status.value}")
            if g.path is not None:
                yield g


def _samples(curve, step):
    """``(s, points, tangents, curvature vectors)`` of a solved curve, uniform in s at
    spacing ≤ ``step`` (mm)."""
    m = max(1, int(math.ceil(curve.length / step - 1e-9)))
    s = np.linspace(0.0, curve.length, m + 1)
    return (s, *curve.samples(s))


def _as_paths(initial):
    from ..path3d import Path3D

    return _as_paths2d(initial, Path3D)


def planner_for3d(volume, probe, options: NLPOptions | None = None) -> NLP3DPlanner:
    """The cached :class:`NLP3DPlanner` of a volume and probe (solvers built once)."""
    per = volume.__dict__.setdefault("_nlp3d_planners", {})
    key = (probe, options or DEFAULT_OPTIONS)
    if key not in per:
        per[key] = NLP3DPlanner(volume, probe, options=key[1])
    return per[key]


def plan_nlp3d(volume, probe, start, target, *, initial=None, rng=None, ds: float = 0.5,
               weights=NLP_WEIGHTS, options: NLPOptions | None = None, time_limit: float | None = None) -> PlanResult:
    """Plan a risk-optimised, κ- and κ'-bounded 3-D path (see the module docstring).

    Returns SOLVED with a Path3D valid under validate3d (no waiver), SOLVER_FAILURE with
    the valid warm start as ``fallback``, or NO_PATH.  ``result.info``: ``attempt``
    (for :meth:`NLP3DPlanner.replan`), ``objective``, ``terms``, ``curve``;
    ``time_limit`` (s) bounds the query (:meth:`NLP3DPlanner.plan`).
    """
    from ..probe import Probe

    if not isinstance(probe, Probe):
        raise InputError(f"probe: expected a stingnlp.Probe, got {type(probe).__name__}")
    if options is not None and not isinstance(options, NLPOptions):
        raise InputError(f"options: expected NLPOptions, got {type(options).__name__}")
    check_inputs3d(volume, probe, start, target)
    return planner_for3d(volume, probe, options).plan(start, target, initial=initial, rng=rng, ds=ds,
                                                      weights=weights, time_limit=time_limit)


def replan3d(previous: PlanResult, volume, probe, tip_pose, *, rng=None, ds=None,
             options: NLPOptions | None = None, tip_curvature=None, time_limit: float | None = None) -> PlanResult:
    """:meth:`NLP3DPlanner.replan` with the cached planner of ``volume`` and ``probe``."""
    return planner_for3d(volume, probe, options).replan(previous, tip_pose, rng=rng, ds=ds,
                                                        tip_curvature=tip_curvature, time_limit=time_limit)
