"""The ``stingnlp batch`` and ``stingnlp entries`` subcommands (see :mod:`stingnlp.cli`)::

    stingnlp batch QUERIES.json --out DIR [--workers N | --scheduler tcp://HOST:PORT] [--chunk-size N] [--no-resume]
    stingnlp entries MAP --target X,Y [probe options] [--region-box X0,Y0,X1,Y1 | --region-mask PNG]
                     [--max-angle RAD] [--top 20] [--method M] [--seed 0] [--ds 0.5] [--workers N]
                     --out entries.json [--plot PNG]
    stingnlp entries VOLUME.nii.gz --target=X,Y,Z [probe options]
                     [--region-box=X0,Y0,Z0,X1,Y1,Z1 | --region-mask MASK.nii.gz] [--max-angle RAD] [...]
"""

from __future__ import annotations

from typing import Any

import math
import os
import time

from .errors import InputError
from .outputs import check_outputs, write_outputs
from .probe import DEFAULT_KAPPA_RATE_MAX, Probe
from .sidecar import read_sidecar, sidecar_path


def add_batch_parsers(sub, methods) -> None:
    """Add ``batch`` and ``entries`` to the subcommands ``sub`` of the main parser."""
    from .cli import DEFAULT_DIAMETER, DEFAULT_RMIN, _seed   # (cli imports this module: import at call time)

    bt = sub.add_parser(
        "batch", help="plan many queries on a process pool or a Dask cluster",
        description="Plan every query of QUERIES.json (format stingnlp.batch/1, see the README) and write one "
                    "record per query (DIR/q00000.json, its path DIR/q00000.path.json) and DIR/index.jsonl as "
                    "they complete. Running it again resumes: queries with a record of the same query hash are "
                    "skipped.",
        epilog="A progress bar goes to stderr when it is a terminal. Exit status: 0 every query solved, "
               "2 bad input (a malformed QUERIES.json), 3 some query not solved (their number is printed).")
    bt.add_argument("queries", metavar="QUERIES.json", help="the queries (a list, or an object with 'queries')")
    bt.add_argument("--out", required=True, metavar="DIR", help="folder for the records (created if missing)")
    bt.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the number of cores)")
    bt.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask scheduler (stingnlp[dask])")
    bt.add_argument("--chunk-size", type=int, metavar="N", help="queries per task (default: automatic)")
    bt.add_argument("--no-resume", action="store_true", help="plan every query again")

    en = sub.add_parser(
        "entries", help="find the best entry poses on the brain surface for a target",
        description="Entry-point search (stingnlp.entries): screen every surface point of the brain (or those "
                    "in --region-box/--region-mask) with its inward normal (and headings up to --max-angle from "
                    "it) by a lower bound of W = α·length + γ·∫risk ds (the risk-weighted cost-to-go from the "
                    "target, and the shortest κmax-bounded length); plan the best --top with --method in "
                    "parallel, validate them, print the ranked table and the Pareto front (risk vs length) and "
                    "write them as JSON.",
        epilog="MAP may be a 3-D volume (.nii/.nii.gz): then --target=X,Y,Z (RAS mm), --region-box=X0,Y0,Z0,X1,Y1,Z1 "
               "or --region-mask MASK.nii.gz (non-zero voxels, the volume's grid), and every path is also written "
               "as a 3D Slicer markup. Paths go to OUT's folder OUT_STEM.paths/ as batch records. Exit status: 0 at "
               "least one valid entry, 2 bad input, 3 none of the planned entries has a valid path.")
    en.add_argument("map", metavar="MAP", help="8-bit grayscale risk map (PNG; a MAP.json sidecar is read if present) "
                                               "or a risk volume (.nii/.nii.gz)")
    en.add_argument("--target", metavar="X,Y[,Z]", required=True, help="target position in mm")
    en.add_argument("--target-heading", metavar="THETA", type=float, help="required arrival heading in rad")
    en.add_argument("--rmin", type=float, default=DEFAULT_RMIN, metavar="MM")
    en.add_argument("--probe-diameter", type=float, default=DEFAULT_DIAMETER, metavar="MM")
    en.add_argument("--kappa-rate-max", type=float, default=DEFAULT_KAPPA_RATE_MAX, metavar="K")
    en.add_argument("--resolution", type=float, metavar="MM_PER_PX")
    en.add_argument("--region-box", metavar="X0,Y0,X1,Y1", help="entries only in this box (mm; 3-D: X0,Y0,Z0,X1,Y1,Z1)")
    en.add_argument("--region-mask", metavar="PNG", help="entries only on non-zero pixels of this image (3-D: voxels "
                                                         "of a NIfTI mask)")
    en.add_argument("--max-angle", type=float, default=0.0, metavar="RAD",
                    help="largest angle between entry heading and surface normal (default 0: the normal)")
    en.add_argument("--top", type=int, default=20, metavar="K", help="candidates planned (default 20)")
    en.add_argument("--method", choices=methods, default=None, help="planner (default: nlp)")
    en.add_argument("--seed", type=_seed, default=0)
    en.add_argument("--ds", type=float, default=0.5, metavar="MM")
    en.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the number of cores)")
    en.add_argument("--out", required=True, metavar="entries.json", help="the ranked table, Pareto front, candidates")
    en.add_argument("--plot", metavar="PATH.png", help="a picture of the screened surface and the top paths")


def cmd_batch(args) -> int:
    """``stingnlp batch``: exit 0 all solved, 3 some not (2 for bad input, raised)."""
    from .batch import plan_many, read_queries, summary
    from .cli import EXIT_NO_PATH, EXIT_OK, _err

    queries = read_queries(args.queries)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError(f"--out: expected a folder, got a file {args.out!r}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.scheduler is not None and args.workers is not None:
        raise InputError("--workers: expected either --workers or --scheduler, got both")
    t0 = time.perf_counter()
    records = plan_many(queries, workers=args.workers, scheduler=args.scheduler, chunk_size=args.chunk_size,
                        out_dir=args.out, resume=not args.no_resume)
    print(f"{'#':>5} {'name':<20} {'status':<14} {'length':>8} {'risk':>8} {'time_s':>7}  message")
    for r in records:
        c = r.get("costs") or {}
        num = (lambda key, spec: format(c[key], spec) if key in c else "-")
        t = "resumed" if r.get("resumed") else f"{(r.get('time') or {}).get('total', 0.0):.2f}"
        print(f"{r['index']:>5} {str(r['name'])[:20]:<20} {r['status']:<14} {num('length', '8.2f'):>8} "
              f"{num('risk', '8.3f'):>8} {t:>7}  {' '.join(str(r.get('message') or '').split())[:100]}")
    s = summary(records)
    print(f"solved:        {s['solved']} of {s['queries']} "
          f"({', '.join(f'{k} {v}' for k, v in sorted(s['by_status'].items()))}) "
          f"in {time.perf_counter() - t0:.2f} s; records in {args.out}")
    if s["not_solved"]:
        _err(f"{s['not_solved']} of {s['queries']} queries not solved (see {os.path.join(args.out, 'index.jsonl')})")
        return EXIT_NO_PATH
    return EXIT_OK


def cmd_entries(args) -> int:
    """``stingnlp entries``: exit 0 with a valid entry, 3 none (2 for bad input, raised)."""
    import cv2

    from .cli import _check_plot_format, _numbers
    from .cspace import ConfigurationSpace
    from .entries import search_entries
    from .geometry import Target

    from .cli3d import is_volume_file

    t0 = time.perf_counter()
    if is_volume_file(args.map):
        return _cmd_entries3d(args, t0)
    if not os.path.isfile(args.map):
        raise InputError(f"map: expected an image file, got {args.map!r} (no such file)")
    paths_dir = os.path.splitext(args.out)[0] + ".paths"
    check_outputs([("--out", args.out), ("--plot", args.plot)],
                  (("the map", args.map), ("the map's sidecar", str(sidecar_path(args.map)))))
    if args.plot is not None:
        _check_plot_format(args.plot)
    meta = read_sidecar(args.map)
    tx, ty = _numbers(args.target, 2, "X,Y", "--target")
    probe = Probe(rmin=args.rmin, diameter=args.probe_diameter, kappa_rate_max=args.kappa_rate_max)
    resolution = args.resolution if args.resolution is not None else meta.get("resolution", 1.0)
    cs = ConfigurationSpace.from_image(args.map, resolution=resolution, probe_diameter=probe.diameter)
    region: Any = None
    if args.region_box is not None and args.region_mask is not None:
        raise InputError("--region-box: expected either --region-box or --region-mask, got both")
    if args.region_box is not None:
        region = _numbers(args.region_box, 4, "X0,Y0,X1,Y1", "--region-box")
    if args.region_mask is not None:
        img = cv2.imread(args.region_mask, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"--region-mask: expected a readable image, got {args.region_mask!r}")
        region = img > 0
    _check_common(args)
    search = search_entries(cs, probe, Target(tx, ty, heading=args.target_heading), region=region,
                            max_angle=args.max_angle, top=args.top, method=args.method,
                            seed=args.seed, ds=args.ds, workers=args.workers, out_dir=paths_dir, progress=None)

    def picture(f):
        from . import plot

        plot.entries(search, cs, f)

    return _report(args, t0, search, probe, paths_dir, picture, [])


def _check_common(args) -> None:
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: expected an integer >= 1, got {args.workers}")
    if not (math.isfinite(args.ds) and args.ds > 0):
        raise InputError(f"--ds: expected a finite spacing > 0 mm, got {args.ds!r}")


def _cmd_entries3d(args, t0) -> int:
    """``stingnlp entries VOLUME.nii.gz --target=X,Y,Z …``: the 3-D search; every path also
    as a 3D Slicer markup next to its record (``qNNNNN.mrk.json``)."""
    import numpy as np

    from .cli import _check_plot_format, _numbers
    from .cli3d import is_volume_file
    from .cli3d import sidecar_path as sidecar3d
    from .entries import search_entries
    from .geometry3d import Target3D
    from .path3d import Path3D
    from .volume import Volume

    if not os.path.isfile(args.map):
        raise InputError(f"volume: expected a NIfTI file, got {args.map!r} (no such file)")
    paths_dir = os.path.splitext(args.out)[0] + ".paths"
    check_outputs([("--out", args.out), ("--plot", args.plot)],
                  (("the volume", args.map), ("its sidecar", sidecar3d(args.map))))
    if args.plot is not None:
        _check_plot_format(args.plot)
    if args.target_heading is not None or args.resolution is not None:
        raise InputError("--target-heading/--resolution: expected neither for a 3-D volume (2-D map options), got one")
    tx, ty, tz = _numbers(args.target, 3, "X,Y,Z", "--target", " for a 3-D volume")
    target = Target3D(tx, ty, tz)
    probe = Probe(rmin=args.rmin, diameter=args.probe_diameter, kappa_rate_max=args.kappa_rate_max)
    _check_common(args)
    if args.region_box is not None and args.region_mask is not None:
        raise InputError("--region-box: expected either --region-box or --region-mask, got both")
    vol = Volume.from_nifti(args.map, probe_diameter=probe.diameter)
    region = None
    if args.region_box is not None:
        region = _numbers(args.region_box, 6, "X0,Y0,Z0,X1,Y1,Z1", "--region-box", " for a 3-D volume")
    if args.region_mask is not None:
        if not is_volume_file(args.region_mask) or not os.path.isfile(args.region_mask):
            raise InputError(f"--region-mask: expected a NIfTI file on the volume's grid, got {args.region_mask!r}")
        import nibabel as nib

        mask: Any = nib.load(args.region_mask)
        region = np.asarray(mask.dataobj) != 0
        if region.shape != vol.shape:
            raise InputError(f"--region-mask: expected the volume's shape {vol.shape}, got {region.shape}")
    search = search_entries(vol, probe, target, region=region, max_angle=args.max_angle, top=args.top,
                            method=args.method, seed=args.seed, ds=args.ds, workers=args.workers,
                            out_dir=paths_dir, progress=None)

    def picture(f):
        from . import plot3d

        plot3d.entries3d(search, vol, f)

    slicer = []
    for r in search.ranked:
        if r["record"].get("path") and r["record"].get("path_file"):
            path = Path3D.from_json(r["record"]["path"])
            name = os.path.join(paths_dir, r["record"]["path_file"].replace(".path.json", ".mrk.json"))
            slicer.append((name, lambda f, p=path: p.save_slicer(f, volume=vol)))
    return _report(args, t0, search, probe, paths_dir, picture, slicer)


def _report(args, t0, search, probe, paths_dir, picture, extra_outputs) -> int:
    """Write the table (and the picture, and ``extra_outputs``), print it; the exit status."""
    import json

    from .cli import EXIT_NO_PATH, EXIT_OK, _err

    doc = search.to_json_dict()
    doc.update(map=args.map, paths=paths_dir, probe=probe.to_dict())

    def table(f):
        with open(f, "w") as fh:
            json.dump(doc, fh, indent=1)
            fh.write("\n")

    write_outputs(extra_outputs + [(args.plot, picture), (args.out, table)])
    c = search.candidates
    print(f"candidates:    {len(c['x'])} screened, {int(c['reachable'].sum())} reachable, "
          f"{int(c['kept'].sum())} not dominated, {int(c['planned'].sum())} planned "
          f"({len(search.ranked)} valid, {len(search.failed)} without a valid path)")
    print(search.table())
    print(f"pareto:        ranks {', '.join(map(str, search.pareto)) or '-'} (risk vs length)")
    print(f"certified:     {'yes' if search.certified else 'no'} (best W <= the bound of every candidate neither planned nor dominated)")
    print(f"time:          {time.perf_counter() - t0:.2f} s total "
          f"({', '.join(f'{k} {v:.2f} s' for k, v in search.timings.items())})")
    print(f"wrote:         {', '.join(f for f in (args.out, args.plot, paths_dir) if f)}")
    if not search.ranked:
        _err(f"none of the {int(c['planned'].sum())} planned entries has a valid path")
        return EXIT_NO_PATH
    return EXIT_OK
