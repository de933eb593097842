"""The ``stingnlp`` command line (README, "Command line")::

    stingnlp plan MAP [--start X,Y,THETA --target X,Y] [--target-heading THETA]
                  [--case NAME | --default-case]
                  [--rmin 35] [--probe-diameter 2] [--kappa-rate-max K] [--resolution R]
                  [--method M] [--seed 0] [--ds 0.5] --out PATH.json [--csv PATH.csv] [--plot PATH.png]

    stingnlp select MAP [the query, probe and map options of plan]
                  [--method M] [--runs 5] [--seed 0] [--weights A,B,G] [--ds 0.5]
                  --out PATH.json [--csv PATH.csv] [--plot PATH.png]

    stingnlp batch QUERIES.json --out DIR [--workers N | --scheduler tcp://HOST:PORT] [--chunk-size N]
                  [--no-resume]

``stingnlp --version`` prints the version.  ``batch`` is :func:`stingnlp.batch.plan_many`
(exit 0 all solved, 2 a malformed QUERIES.json, 3 some query not solved).

``select`` is the thesis' path selection (3.5, eq. 3.12): it runs the planner with
seeds ``seed … seed + runs − 1`` (:func:`stingnlp.run_many`; a progress bar on stderr
when stderr is a terminal), validates every path found, ranks the valid ones by
``C_total = α·Cpath + β·(1 − Cobstacle) + γ·Crisk`` (relatively normalised,
:func:`stingnlp.select_paths`), prints every run with its costs and rank and writes
the best one as ``plan`` would.

Without ``--start``/``--target`` the query is the map sidecar's ``default_case``
(``MAP`` with ``.json`` for its extension); ``--case NAME`` picks another of its
``cases``.  A case also supplies ``rmin``, the probe diameter and ``kappa_rate_max``;
flags given explicitly win.

Outputs (``--out``, ``--csv``, ``--plot``) are checked before anything is planned: none
may be the map, its sidecar or another output of the same command (resolved paths), and
all are written together or not at all (:mod:`stingnlp.outputs`).

Exit status (both commands): 0 a valid path was written; 2 bad input (one line on
stderr); 3 no valid path was found (one line on stderr, nothing written at ``--out``);
1 an internal error (a bug: one line on stderr, the traceback with ``STINGNLP_DEBUG=1``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

from .cli_args import PROG, _check_plot_format, _err, _joined, _numbers, _Parser, _pick, _seed, _UsageError, _warn
from .cli_args import add_time_limit, resolve_case, time_limit_kw
from .cli_many import add_batch_parsers, cmd_batch, cmd_entries
from .cli_summary import runs_table as _runs_table
from .cli_summary import summary as _summary
from .cspace import ConfigurationSpace
from .errors import InputError
from .geometry import Pose, Target
from .outputs import check_outputs, write_outputs
from .planners import registry
from .planners._common import check_inputs
from .probe import DEFAULT_KAPPA_RATE_MAX, Probe
from .result import Status
from .select import SAME_PATH_TOL, TIE_TOL, check_weights, run_many, select_paths
from .sidecar import read_sidecar, sidecar_path
from .validate import validate

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_NO_PATH = 0, 1, 2, 3

#: Built-in defaults, used when neither a flag nor the chosen case gives a value.
DEFAULT_RMIN = 35.0
DEFAULT_DIAMETER = 2.0
#: ``select`` defaults: number of seeded runs and eq. 3.12's (α, β, γ) (that of select_paths: the shortest).
DEFAULT_RUNS = 5
DEFAULT_SELECT_WEIGHTS = (1.0, 0.0, 0.0)


EXIT_EPILOG = "Exit status: 0 path written, 2 bad input, 3 no valid path."
QUERY_EPILOG = ("Without --start/--target the map sidecar's default_case is used. Coordinates in mm (x right, "
                "y down, pixel (i, j) at x = j*res, y = i*res), angles in rad. A negative first number needs "
                "the = form: --start=-5,3,0. ")


def _add_query_arguments(pl, methods) -> argparse._ArgumentGroup:
    """MAP, the query, probe and map options, --method, --seed and --ds (plan and select)."""
    pl.add_argument("map", metavar="MAP", help="8-bit grayscale risk map (PNG); a MAP.json sidecar is read if present")
    q = pl.add_argument_group("query")
    q.add_argument("--start", metavar="X,Y,THETA", help="entry pose: position in mm, heading in rad")
    q.add_argument("--target", metavar="X,Y", help="target position in mm")
    q.add_argument("--target-heading", metavar="THETA", type=float, help="required arrival heading in rad")
    q.add_argument("--case", metavar="NAME",
                   help="take the query (and rmin, diameter, kappa_rate_max) from the sidecar case NAME "
                        "('default' = its default_case)")
    q.add_argument("--default-case", action="store_true", help="same as --case default")
    pr = pl.add_argument_group("probe and map")
    pr.add_argument("--rmin", type=float, metavar="MM", help=f"minimum radius of curvature (default: case, else {DEFAULT_RMIN:g})")
    pr.add_argument("--probe-diameter", type=float, metavar="MM",
                    help=f"probe diameter (default: case, else {DEFAULT_DIAMETER:g})")
    pr.add_argument("--kappa-rate-max", type=float, metavar="K",
                    help=f"bound on |dκ/ds| in 1/mm² (default: case, else {DEFAULT_KAPPA_RATE_MAX:g})")
    pr.add_argument("--resolution", type=float, metavar="MM_PER_PX", help="map resolution (default: sidecar's, else 1.0)")
    pn = pl.add_argument_group("planner")
    pn.add_argument("--method", choices=methods, default=None,
                    help="planner (default: nlp if available, else globally-smooth)")
    pn.add_argument("--ds", type=float, default=0.5, metavar="MM", help="upper bound on the sample spacing (default 0.5)")
    pn.add_argument("--waive", action="append", choices=registry.WAIVABLE, default=[],
                    help="accept that the method does not honour this bound (rgrrt with an explicit "
                         "--kappa-rate-max needs --waive kappa_rate); the file lists it under 'waived'")
    return pn


def _add_output_arguments(pl, what: str) -> None:
    o = pl.add_argument_group("output")
    o.add_argument("--out", required=True, metavar="PATH.json", help=f"path file to write (stingnlp.path/1): {what}")
    o.add_argument("--csv", metavar="PATH.csv", help="also write its s,x,y,theta,kappa rows")
    o.add_argument("--plot", metavar="PATH.png", help="also write a 3-panel figure (map, κ(s), κ'(s))")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = _Parser(prog=PROG, description="Plan paths for a steerable neurosurgical probe on 2-D risk maps.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    methods = registry.methods()
    pl = sub.add_parser(
        "plan", help="plan one path", description="Plan one path on a risk map and write it as stingnlp.path/1 JSON.",
        epilog=QUERY_EPILOG + EXIT_EPILOG)
    pn = _add_query_arguments(pl, methods)
    pn.add_argument("--seed", type=_seed, default=0, help="random seed >= 0 (default 0)")
    add_time_limit(pn)
    _add_output_arguments(pl, "the path")

    sl = sub.add_parser(
        "select", help="plan several seeded runs and keep the best (thesis 3.5)",
        description="Path selection (thesis 3.5, eq. 3.12): run the planner --runs times with seeds "
                    "--seed ... --seed+runs-1, validate every path, rank the valid ones by "
                    "C_total = α·Cpath + β·(1 − Cobstacle) + γ·Crisk (each cost divided by its largest value "
                    "over the runs), print every run with its costs and rank, and write the best one.",
        epilog=QUERY_EPILOG + "Weights: --weights 1,0,0 picks the shortest path, 0,1,0 the one furthest from "
               "'avoid', 0,0,1 the least risky. A progress bar goes to stderr when it is a terminal. " + EXIT_EPILOG)
    pn = _add_query_arguments(sl, methods)
    pn.add_argument("--runs", type=int, default=DEFAULT_RUNS, metavar="N",
                    help=f"number of seeded runs (default {DEFAULT_RUNS})")
    pn.add_argument("--seed", type=_seed, default=0, help="seed of the first run, >= 0 (default 0)")
    pn.add_argument("--weights", metavar="A,B,G", default=",".join(f"{w:g}" for w in DEFAULT_SELECT_WEIGHTS),
                    help="eq. 3.12's (alpha, beta, gamma) for length, clearance and risk: non-negative, "
                         "summing to 1 (default %(default)s, the shortest)")
    _add_output_arguments(sl, "the selected path")

    add_batch_parsers(sub, methods)
    return p


def _resolve_case(args, meta: dict):
    """The case dict the query comes from, and its name (``None`` if none is used)."""
    return resolve_case(args, meta, "map", lambda m: os.path.splitext(m)[0] + ".json",
                        " (or give --start and --target)")


def _query(args):
    """Read and check MAP and the query: ``(cs, probe, start, target, case_name, method, spec)``.
    Any :class:`InputError` here is exit 2."""
    if not os.path.isfile(args.map):
        raise InputError(f"map: expected an image file, got {args.map!r} (no such file)")
    # outputs first: a bad one must stop the command before it reads or plans anything
    check_outputs(_outputs(args), (("the map", args.map), ("the map's sidecar", str(sidecar_path(args.map)))))
    if args.plot is not None:
        _check_plot_format(args.plot)
    meta = read_sidecar(args.map)
    probe, start, target, case_name, resolution, method = query_parts(args, meta)
    cs = ConfigurationSpace.from_image(args.map, resolution=resolution, probe_diameter=probe.diameter)
    spec = registry.spec(method)
    start, target = check_inputs(cs, probe, start, target)
    return cs, probe, start, target, case_name, method, spec


def query_parts(args, meta: dict):
    """The query of ``args`` (the flags of ``plan``, or a batch query in that shape) and
    the map's checked sidecar ``meta``, without reading the map:
    ``(probe, start, target, case_name, resolution, method)``.  Raises :class:`InputError`."""
    case, case_name = _resolve_case(args, meta)
    if args.start is not None:
        sx, sy, st = _numbers(args.start, 3, "X,Y,THETA", "--start")
    else:
        sx, sy, st = _numbers(_joined(case.get("start")), 3, "X,Y,THETA", f"case {case_name!r} start")
    if args.target is not None:
        tx, ty = _numbers(args.target, 2, "X,Y", "--target")
    else:
        tx, ty = _numbers(_joined(case.get("target")), 2, "X,Y", f"case {case_name!r} target")
    heading = _pick(args.target_heading, case if args.target is None else None, "target_heading", None)
    probe = Probe(rmin=_pick(args.rmin, case, "rmin", DEFAULT_RMIN),
                  diameter=_pick(args.probe_diameter, case, "probe_diameter", DEFAULT_DIAMETER),
                  kappa_rate_max=_pick(args.kappa_rate_max, case, "kappa_rate_max", DEFAULT_KAPPA_RATE_MAX))
    start = Pose(sx, sy, st)
    target = Target(tx, ty, heading=heading)
    if not (math.isfinite(args.ds) and args.ds > 0):
        raise InputError(f"--ds: expected a finite spacing > 0 mm, got {args.ds!r}")
    if args.resolution is not None and not (math.isfinite(args.resolution) and args.resolution > 0):
        raise InputError(f"--resolution: expected a finite number > 0 mm/px, got {args.resolution!r}")
    resolution = args.resolution if args.resolution is not None else meta.get("resolution", 1.0)
    method = args.method or registry.default_method()
    registry.spec(method)
    return probe, start, target, case_name, resolution, method


def _outputs(args) -> list:
    """``(flag, file)`` of every output the command writes."""
    return [("--out", args.out), ("--csv", args.csv), ("--plot", args.plot)]


def _check_waivers(args, method) -> None:
    """A bound the user set explicitly (``--kappa-rate-max``) that the method cannot
    honour is bad input unless waived with ``--waive`` (otherwise it is waived with a
    warning, as the method's paths always are)."""
    unmet = registry.unmet_bounds(method, args.waive)
    if "kappa_rate" in unmet and args.kappa_rate_max is not None:
        raise InputError(f"--kappa-rate-max: method {method} cannot honour it (its curvature jumps at arc "
                         f"junctions), got {args.kappa_rate_max:g}; use --method globally-smooth or nlp, "
                         f"or pass --waive kappa_rate")


def _revalidate(result, spec, cs, probe, start, target, ds):
    """The validator's report on a planner's path (never trust the planner) and the
    checks waived for this method."""
    waived = sorted(set(spec.waives) | set(getattr(result.report, "waived", ()) or ()))
    report = validate(result.path, cs, probe, start, target, ds=ds, check_kappa_rate="kappa_rate" not in waived)
    return report, waived


def _measured_clearance(result, report):
    """``result`` with its path's ``costs["min_clearance"]`` set to the validator's
    ``measured["min_clearance"]``, so the summary, the ranking and the file show one
    number: the validator's, measured on a quarter-pixel densification of the path."""
    if result.path is None or "min_clearance" not in report.measured:
        return result
    costs = dict(result.path.costs, min_clearance=float(report.measured["min_clearance"]))
    return dataclasses.replace(result, path=result.path.with_costs(costs))


def _warn_waived(method, waived) -> None:
    if waived:
        _warn(f"method {method}: validator check(s) waived: {', '.join(waived)} "
              "(its paths' curvature jumps; use globally-smooth or nlp for a continuous-curvature path)")


def path_extra(result, cs, report, waived, seed, map_name, case_name=None, more=None) -> dict:
    """The fields a path file carries beside the path (``plan``, ``select`` and ``batch``)."""
    extra = {"status": result.status.value, "waived": waived, "map": map_name,
             "seed": seed, "resolution": cs.resolution, "measured": dict(report.measured),
             "timings": {k: float(v) for k, v in result.timings.items()}}
    if case_name:
        extra["case"] = case_name
    if more:
        extra.update(more)
    return extra


def _write_outputs(args, result, cs, probe, start, target, case_name, report, waived, seed, more=None) -> None:
    extra = path_extra(result, cs, report, waived, seed, args.map, case_name, more)
    def picture(f):
        from . import plot

        plot.save_figure(result, cs, probe, f)

    # all or none; --out is renamed into place last
    write_outputs([(args.plot, picture), (args.csv, result.path.save_csv),
                   (args.out, lambda f: result.path.save_json(f, start=start, target=target, probe=probe,
                                                              valid=True, extra=extra))])


def plan_validated(cs, probe, start, target, method, spec, seed, ds, time_limit=None):
    """Plan once and validate the path again, independently (never trust the planner).

    Returns ``(result, report, waived, why)``: ``report`` is ``None`` and ``why`` says why
    when there is no valid path; ``result`` has the validator's min clearance otherwise.
    ``time_limit`` (s, ``--time-limit``) is passed on when given.  Raises
    :class:`InputError` for a query the planner calls bad input."""
    result = registry.plan(cs, probe, start, target, method=method, rng=seed, ds=ds, waive=spec.waives,
                           **time_limit_kw(time_limit))
    if result.status is Status.BAD_INPUT:
        raise InputError(result.message or "bad input")
    if not result.ok or result.path is None:
        why = f"no valid path found by {method} ({result.status.value})"
        why += f": {result.message}" if result.message else ""
        if result.fallback and result.path is not None:
            why += f" (its valid fallback, a {result.path.method or 'warm start'} path, is not written)"
        return result, None, None, why
    report, waived = _revalidate(result, spec, cs, probe, start, target, ds)
    if not report.ok:
        first = str(report.violations[0]) if report.violations else "?"
        return result, None, None, f"{method} returned a path that fails the validator ({first})"
    return _measured_clearance(result, report), report, waived, ""


def _plan_checked(args, t0, cs, probe, start, target, case_name, method, spec):
    """Plan once and validate the path again, independently.  Returns
    ``(result, report, waived)``, or ``(None, exit_code, None)`` after saying why."""
    result, report, waived, why = plan_validated(cs, probe, start, target, method, spec, args.seed, args.ds,
                                                 args.time_limit)
    if report is None:
        _summary(result, method, case_name, time.perf_counter() - t0)
        _err(f"{why}; nothing written to {args.out}")
        return None, EXIT_NO_PATH, None
    return result, report, waived


def _cmd_plan(args) -> int:
    t0 = time.perf_counter()
    # -- parse and check the query and the outputs (exit 2 on bad input)
    cs, probe, start, target, case_name, method, spec = _query(args)
    _check_waivers(args, method)
    # -- plan and validate (exit 3 without a valid path)
    result, report, waived = _plan_checked(args, t0, cs, probe, start, target, case_name, method, spec)
    if result is None:
        return report
    # -- write every output, all or none
    _warn_waived(method, waived)
    if "ds_capped" in getattr(result.report, "measured", {}):
        _warn(f"--ds {args.ds:g} mm is longer than a tenth of the {result.path.length:.1f} mm path: "
              f"capped, the path is written with spacing {result.path.ds:.6g} mm")
    _write_outputs(args, result, cs, probe, start, target, case_name, report, waived, args.seed)
    _summary(result, method, case_name, time.perf_counter() - t0, report=report)
    print(f"wrote:         {', '.join(f for _, f in _outputs(args) if f)}")
    return EXIT_OK


def _cmd_select(args) -> int:
    t0 = time.perf_counter()
    try:
        weights = check_weights(_numbers(args.weights, 3, "A,B,G (alpha, beta, gamma)", "--weights"))
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith("--weights") else f"--{msg}") from None
    if args.runs < 1:
        raise InputError(f"--runs: expected at least 1 run, got {args.runs}")
    cs, probe, start, target, case_name, method, spec = _query(args)
    _check_waivers(args, method)
    planner = registry.get(method)

    # -- plan n times (seeds seed .. seed+n-1); progress bar only on a terminal
    results = run_many(planner, cs, probe, start, target, n=args.runs, seed=args.seed, progress=None, ds=args.ds)
    seeds = [args.seed + k for k in range(args.runs)]
    # -- validate every path again, independently; only valid ones take part in the ranking
    verdicts, reports, waived_all = [], {}, {}
    for k, res in enumerate(results):
        if not res.ok or res.path is None:
            verdicts.append(res.status.value)
            continue
        report, waived = _revalidate(res, spec, cs, probe, start, target, args.ds)
        verdicts.append("valid" if report.ok else "invalid")
        if report.ok:
            reports[k], waived_all[k] = report, waived
            results[k] = _measured_clearance(res, report)
    valid = [res if k in reports else None for k, res in enumerate(results)]
    selection = select_paths(valid, weights) if reports else None     # None entries are skipped
    header = (f"method:        {method}" + (f" (case {case_name})" if case_name else "")
              + f", {args.runs} run(s), seeds {seeds[0]}..{seeds[-1]}, weights (α, β, γ) = "
              + ", ".join(f"{w:g}" for w in weights))
    print(header)
    print(_runs_table(results, seeds, verdicts, selection, reports))
    if selection is None or selection.best is None:
        n_invalid = verdicts.count("invalid")
        why = f" ({n_invalid} returned a path that fails the validator)" if n_invalid else ""
        _err(f"no valid path found by {method} in {args.runs} run(s){why}; nothing written to {args.out}")
        return EXIT_NO_PATH
    k = selection.best.index
    best = results[k]
    _warn_waived(method, waived_all[k])
    same = selection.same_path()
    more = {"selection": {"weights": list(weights), "runs": args.runs, "seeds": seeds, "selected_run": k,
                          "selected_seed": seeds[k], "C_total": selection.best.total,
                          "ranking": [int(i) for i in selection.ranking],
                          "ranks": [int(r) for r in selection.ranks], "same_path": same}}
    _write_outputs(args, best, cs, probe, start, target, case_name, reports[k], waived_all[k], seeds[k], more)
    n_tied = sum(1 for r in selection.ranks if r == 1)
    if same:
        print(f"note:          all {len(selection.candidates)} valid runs found the same path "
              f"(within {SAME_PATH_TOL:g} mm); the first is selected")
    elif n_tied > 1:
        print(f"note:          {n_tied} runs tie for rank 1 (C_total within {TIE_TOL:g}); the first of them is selected")
    print(f"selected:      run {k} (seed {seeds[k]}), C_total {selection.best.total:.4f}")
    _summary(best, method, case_name, time.perf_counter() - t0, report=reports[k])
    print(f"wrote:         {', '.join(f for _, f in _outputs(args) if f)}")
    return EXIT_OK


def main(argv=None) -> int:
    """Run the command line; return the exit status (0, 2, 3; 1 for an internal error)."""
    from . import cli3d  # a .nii/.nii.gz MAP is a 3-D volume: the 3-D branch

    if cli3d.wants_3d(argv):
        return cli3d.main(argv)
    try:
        args = build_parser().parse_args(argv)
    except _UsageError as exc:
        cmd = next((a for a in (argv if argv is not None else sys.argv[1:]) if a in ("plan", "select", "batch", "entries")), "plan")
        _err(f"{exc} (see '{PROG} {cmd} --help')")
        return EXIT_BAD_INPUT
    try:
        if args.command == "plan":
            return _cmd_plan(args)
        if args.command == "select":
            return _cmd_select(args)
        if args.command == "batch":
            return cmd_batch(args)
        if args.command == "entries":
            return cmd_entries(args)
        raise _UsageError(f"unknown command {args.command!r}")
    except (InputError, _UsageError) as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except OSError as exc:
        _err(f"cannot read or write a file: {exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug, not bad input: say so on one line (traceback on request)
        if os.environ.get("STINGNLP_DEBUG"):
            raise
        _err(f"internal error: {type(exc).__name__}: {exc} (set STINGNLP_DEBUG=1 for the traceback)")
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
