"""The 3-D branch of the ``stingnlp plan`` command line (CONVENTIONS, "3-D command line")::

    stingnlp plan VOLUME.nii.gz [--start=X,Y,Z,DX,DY,DZ --target=X,Y,Z] [--target-direction=DX,DY,DZ]
                  [--target-cone RAD] [--case NAME | --default-case]
                  [--rmin 35] [--probe-diameter 2] [--kappa-rate-max K]
                  [--method M] [--seed 0] [--ds 0.5] --out PATH.json [--csv PATH.csv] [--plot PATH.png]
                  [--slicer PATH.mrk.json]

The map's file decides 2-D or 3-D: a ``.nii``/``.nii.gz`` file comes here
(:func:`wants_3d`, called first by :func:`stingnlp.cli.main`).  Coordinates are the
volume's RAS+ millimetres; negative numbers need the ``=`` form.  Without
``--start``/``--target`` the query is the volume sidecar's ``default_case``
(``head.nii.gz`` → ``head.json``); ``--case NAME`` picks another of its ``cases``; a case
also supplies ``rmin``, the probe diameter and ``kappa_rate_max`` (flags win).

The planner's path is validated again (:func:`stingnlp.validate3d.validate3d`) before
anything is written; ``--out`` holds ``stingnlp.path3d/1`` and is written last.

Exit status as in 2-D: 0 a valid path was written; 2 bad input (one line on stderr);
3 no valid path (one line on stderr, nothing at ``--out``); 1 an internal error.  A volume
with no free space at all is bad input, as a 2-D map with none is.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

from .cli_args import PROG, _check_plot_format, _err, _joined, _numbers, _Parser, _pick, _seed, _UsageError, _warn
from .cli_args import add_time_limit, time_limit_kw
from .cli_args import resolve_case as _resolve_case
from .errors import InputError
from .outputs import check_outputs, write_outputs

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_NO_PATH = 0, 1, 2, 3
VOLUME_SUFFIXES = (".nii", ".nii.gz")
DEFAULT_RMIN = 35.0         #: mm, when neither a flag nor the case gives one
DEFAULT_DIAMETER = 2.0      #: mm

#: Preferred default methods, first available wins.
DEFAULT_METHODS = ("nlp", "smooth3d", "rgrrt3d")

#: Options of ``plan`` that take a value (used to find the positional MAP in argv).
_VALUED = {"--start", "--target", "--target-direction", "--target-cone", "--target-heading", "--case",
           "--rmin", "--probe-diameter", "--kappa-rate-max", "--resolution", "--method", "--seed", "--ds",
           "--out", "--csv", "--plot", "--slicer", "--runs", "--weights", "--time-limit"}


def is_volume_file(path) -> bool:
    """True when ``path`` names a NIfTI file (by its suffix)."""
    return str(path).lower().endswith(VOLUME_SUFFIXES)


def _map_argument(argv):
    """The positional MAP after the command in ``argv`` (or None)."""
    prev = None
    for tok in argv[1:]:
        if tok == "--":
            continue
        if not tok.startswith("-") and not (prev in _VALUED):
            return tok
        prev = tok if (tok.startswith("--") and "=" not in tok) else None
    return None


def wants_3d(argv) -> bool:
    """True when ``argv`` is ``plan``/``select`` on a NIfTI volume (the 3-D branch)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("plan", "select"):
        return False
    m = _map_argument(argv)
    return m is not None and is_volume_file(m)


# ---------------------------------------------------------------------------- methods
def methods() -> list[str]:
    """The 3-D method names (the registry's methods with ``dims`` 3), available or not."""
    from .planners import registry

    return registry.methods(3)


def waives(method: str) -> tuple:
    """Validator checks waived for ``method``'s paths."""
    from .planners import registry

    return tuple(registry.spec(method).waives)


def is_available(method: str) -> bool:
    """The method is a 3-D one and its module imports."""
    try:
        planner(method)
    except InputError:
        return False
    return True


def planner(method: str):
    """The planning function of a 3-D method, or :class:`InputError`."""
    from .planners import registry

    if method not in methods():
        raise InputError(f"--method: expected one of {', '.join(methods())} for a 3-D volume, got {method!r}")
    try:
        return registry.get(method)
    except InputError as exc:
        raise InputError(f"--method: {exc}") from None


def default_method() -> str:
    """The first available of :data:`DEFAULT_METHODS`."""
    for m in DEFAULT_METHODS:
        if is_available(m):
            return m
    raise InputError("--method: expected an available 3-D planner, got none installed")


# ---------------------------------------------------------------------------- parsing
def build_parser() -> argparse.ArgumentParser:
    """The parser of ``stingnlp plan VOLUME``."""
    p = _Parser(prog=PROG, description="Plan paths for a steerable neurosurgical probe in 3-D risk volumes.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    pl = sub.add_parser("plan", help="plan one path",
                        description="Plan one path in a risk volume (NIfTI) and write it as stingnlp.path3d/1 JSON.",
                        epilog="Coordinates in the volume's RAS+ mm; write negative numbers with '=': "
                               "--start=-24,-22,76,0.26,0.02,-0.97. Without --start/--target the sidecar's "
                               "default_case is used. Exit status: 0 path written, 2 bad input, 3 no valid path.")
    pl.add_argument("map", metavar="VOLUME", help="six-level risk volume (.nii or .nii.gz); VOLUME.json sidecar read if present")
    q = pl.add_argument_group("query")
    q.add_argument("--start", metavar="X,Y,Z,DX,DY,DZ", help="entry position (mm) and direction (normalised)")
    q.add_argument("--target", metavar="X,Y,Z", help="target position (mm)")
    q.add_argument("--target-direction", metavar="DX,DY,DZ", help="required arrival direction")
    q.add_argument("--target-cone", metavar="RAD", type=float, help="half-angle of the allowed arrival cone (rad)")
    q.add_argument("--case", metavar="NAME", help="query (and rmin, diameter, kappa_rate_max) from sidecar case NAME")
    q.add_argument("--default-case", action="store_true", help="same as --case default")
    pr = pl.add_argument_group("probe")
    pr.add_argument("--rmin", type=float, metavar="MM", help=f"minimum radius of curvature (default: case, else {DEFAULT_RMIN:g})")
    pr.add_argument("--probe-diameter", type=float, metavar="MM", help=f"probe diameter (default: case, else {DEFAULT_DIAMETER:g})")
    pr.add_argument("--kappa-rate-max", type=float, metavar="K", help="bound on the curvature rate (1/mm²)")
    pn = pl.add_argument_group("planner")
    pn.add_argument("--method", choices=methods(), default=None,
                    help=f"3-D planner (default: the first available of {', '.join(DEFAULT_METHODS)})")
    pn.add_argument("--seed", type=_seed, default=0, help="random seed >= 0 (default 0)")
    pn.add_argument("--ds", type=float, default=0.5, metavar="MM", help="upper bound on the sample spacing (default 0.5)")
    add_time_limit(pn)
    o = pl.add_argument_group("output")
    o.add_argument("--out", required=True, metavar="PATH.json", help="path file to write (stingnlp.path3d/1)")
    o.add_argument("--csv", metavar="PATH.csv", help="also write its s,x,y,z,tx,ty,tz,kx,ky,kz rows")
    o.add_argument("--plot", metavar="PATH.png", help="also write a figure (three slices, κ(s), κ'(s), 3-D view)")
    o.add_argument("--slicer", metavar="PATH.mrk.json", help="also write a 3D Slicer Markups file (LPS)")
    return p


def sidecar_path(volume_path: str) -> str:
    """``head.nii.gz`` → ``head.json``."""
    p = str(volume_path)
    stem = p[:-7] if p.lower().endswith(".nii.gz") else os.path.splitext(p)[0]
    return stem + ".json"


def read_sidecar(volume_path: str) -> dict:
    """The volume's JSON sidecar (``{}`` when there is none)."""
    side = sidecar_path(volume_path)
    if not os.path.isfile(side):
        return {}
    try:
        with open(side) as fh:
            d = json.load(fh)
    except (OSError, ValueError) as exc:
        raise InputError(f"volume sidecar: expected valid JSON in {side!r}, got {exc}") from None
    return d if isinstance(d, dict) else {}


def resolve_case(args, meta: dict):
    """The case dict the query comes from and its name (``(None, None)`` for an explicit query)."""
    return _resolve_case(args, meta, "volume", sidecar_path)


def query(args):
    """Read and check the volume and the query.

    Returns
    -------
    (volume, probe, start, target, case_name, method)
    """
    from .geometry3d import Pose3D, Target3D
    from .probe import DEFAULT_KAPPA_RATE_MAX, Probe

    if not os.path.isfile(args.map):
        raise InputError(f"volume: expected a NIfTI file, got {args.map!r} (no such file)")
    meta = read_sidecar(args.map)
    case, case_name = resolve_case(args, meta)
    hint2d = " for a 3-D volume; X,Y,THETA is a 2-D map's start"
    if args.start is not None:
        start = _numbers(args.start, 6, "X,Y,Z,DX,DY,DZ", "--start", hint2d)
    else:
        start = _numbers(_joined(case.get("start")), 6, "X,Y,Z,DX,DY,DZ", f"case {case_name!r} start", hint2d)
    if args.target is not None:
        tgt = _numbers(args.target, 3, "X,Y,Z", "--target", " for a 3-D volume")
    else:
        tgt = _numbers(_joined(case.get("target")), 3, "X,Y,Z", f"case {case_name!r} target")
    from_case = case if args.target is None else None
    tdir = _pick(args.target_direction, from_case, "target_direction", None)
    if tdir is not None:
        tdir = _numbers(_joined(tdir) if not isinstance(tdir, str) else tdir, 3, "DX,DY,DZ", "--target-direction")
    cone = _pick(args.target_cone, from_case, "target_cone", None)
    if cone is not None and tdir is None:
        raise InputError(f"--target-cone: expected --target-direction with it, got a cone of {cone!r} rad alone")
    probe = Probe(rmin=_pick(args.rmin, case, "rmin", DEFAULT_RMIN),
                  diameter=_pick(args.probe_diameter, case, "probe_diameter", DEFAULT_DIAMETER),
                  kappa_rate_max=_pick(args.kappa_rate_max, case, "kappa_rate_max", DEFAULT_KAPPA_RATE_MAX))
    pose = Pose3D(*start)
    target = Target3D(*tgt, direction=tuple(tdir) if tdir is not None else None, cone=cone)
    if not (math.isfinite(args.ds) and args.ds > 0):
        raise InputError(f"--ds: expected a finite spacing > 0 mm, got {args.ds!r}")
    check_outputs([("--out", args.out), ("--csv", args.csv), ("--plot", args.plot), ("--slicer", args.slicer)],
                  [("the volume", args.map), ("its sidecar", sidecar_path(args.map))])
    if args.plot is not None:
        _check_plot_format(args.plot)
    method = args.method or default_method()
    planner(method)                            # an unavailable planner is bad input, before the set-up
    from .volume import Volume

    vol = Volume.from_nifti(args.map, probe_diameter=probe.diameter)
    if bool(vol.obstacle.all()):
        raise InputError(f"volume: expected free space for a probe of diameter {probe.diameter:g} mm, got none "
                         f"after dilation (every voxel of {args.map!r} is 'avoid' or within the probe radius of it)")
    pose, target = vol.check_query(pose, target, probe)
    return vol, probe, pose, target, case_name, method


def _fmt(v, spec="{:.4g}"):
    return "n/a" if v is None else spec.format(v)


def _summary(result, method, case_name, costs, total, out=None):
    lines = [f"method:        {method}" + (f" (case {case_name})" if case_name else ""),
             f"status:        {result.status.value}" + (f"  {result.message}" if result.message and not result.ok else "")]
    if costs:
        lines += [f"length:        {_fmt(costs.get('length'), '{:.2f}')} mm",
                  f"min clearance: {_fmt(costs.get('min_clearance'), '{:.3f}')} mm",
                  f"risk:          {_fmt(costs.get('risk'), '{:.3f}')} mm (∫ risk ds)",
                  f"max |κ|:       {_fmt(costs.get('max_kappa'), '{:.5f}')} 1/mm",
                  f"max |κ'|:      {_fmt(costs.get('max_kappa_rate'), '{:.3g}')} 1/mm²"]
    lines.append(f"time:          {result.time:.2f} s planning, {total:.2f} s total")
    print("\n".join(lines), file=out or sys.stdout)


def plan_validated3d(vol, probe, start, target, method, seed, ds, time_limit=None):
    """Plan once with ``method`` and validate the path again, independently.

    Returns ``(result, report, waived, why)``: ``report`` is ``None`` and ``why`` says
    why when there is no valid path.  ``time_limit`` (s) is passed on when given.
    Raises :class:`InputError` for a query the planner calls bad input."""
    from .result import Status
    from .validate3d import validate3d

    result = planner(method)(vol, probe, start, target, rng=seed, ds=ds, **time_limit_kw(time_limit))
    if result.status is Status.BAD_INPUT:
        raise InputError(result.message or "bad input")
    if not result.ok or result.path is None:
        why = f": {result.message}" if result.message else ""
        return result, None, None, f"no valid path found by {method} ({result.status.value}){why}"
    # never write an invalid path as a success: validate again, independently
    waived = sorted(set(waives(method)) | set(getattr(result.report, "waived", ()) or ()))
    report = validate3d(result.path, vol, probe, start, target, waive=waived, ds=ds)
    if not report.ok:
        first = str(report.violations[0]) if report.violations else "?"
        return result, None, None, f"{method} returned a path that fails the validator ({first})"
    return result, report, waived, ""


def cmd_plan(args) -> int:
    """``stingnlp plan VOLUME …``; returns the exit status."""
    t0 = time.perf_counter()
    vol, probe, start, target, case_name, method = query(args)
    result, report, waived, why = plan_validated3d(vol, probe, start, target, method, args.seed, args.ds,
                                                   args.time_limit)
    if report is None:
        _summary(result, method, case_name, {}, time.perf_counter() - t0)
        _err(f"{why}; nothing written to {args.out}")
        return EXIT_NO_PATH
    if waived:
        _warn(f"method {method}: validator check(s) waived: {', '.join(waived)} (its curvature jumps at arc "
              "joints; use smooth3d for a continuous-curvature path)")
    path = result.path
    costs = path.costs(vol, probe)
    extra = {"status": result.status.value, "seed": args.seed, "measured": dict(report.measured),
             "timings": {k: float(v) for k, v in result.timings.items()},
             "volume_timings": {k: float(v) for k, v in getattr(vol, "timings", {}).items()}}
    if case_name:
        extra["case"] = case_name
    def save_plot(f):
        from . import plot3d

        plot3d.save_figure3d(result, vol, probe, f)

    # every output written all or none, the path file last (stingnlp.outputs)
    write_outputs([(args.plot, save_plot),
                   (args.csv, path.save_csv),
                   (args.slicer, lambda f: path.save_slicer(f, volume=vol)),
                   (args.out, lambda f: path.save(f, volume=vol, valid=True, waived=waived, costs=costs,
                                                  extra=extra))])
    _summary(result, method, case_name, costs, time.perf_counter() - t0)
    print(f"wrote:         {', '.join(f for f in (args.out, args.csv, args.plot, args.slicer) if f)}")
    return EXIT_OK


def main(argv=None) -> int:
    """Run the 3-D command line; return the exit status (0, 2, 3; 1 for an internal error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "select":
            raise InputError("select: expected a 2-D map (path selection on volumes is not implemented), "
                             f"got the volume {_map_argument(argv)!r}")
        args = build_parser().parse_args(argv)
        return cmd_plan(args)
    except (InputError, _UsageError) as exc:
        _err(exc if not isinstance(exc, _UsageError) else f"{exc} (see '{PROG} plan --help')")
        return EXIT_BAD_INPUT
    except OSError as exc:
        _err(f"cannot read or write a file: {exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug, not bad input
        if os.environ.get("STINGNLP_DEBUG"):
            raise
        _err(f"internal error: {type(exc).__name__}: {exc} (set STINGNLP_DEBUG=1 for the traceback)")
        return EXIT_INTERNAL
