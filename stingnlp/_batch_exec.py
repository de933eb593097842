"""Where the queries of :func:`stingnlp.batch.plan_many` run: this process, a local pool
of spawned processes, or Dask distributed.

Each worker process keeps its maps (and, on them, the NLP solvers) in :data:`_STATE`,
keyed by the map file (path, size, mtime), resolution and probe diameter, so a map and
its solvers are built once per worker.  A lock serialises queries within a process
(IPOPT's linear solver is not thread-safe; a Dask worker may run several threads).

A worker process that dies breaks a local pool: every query then in flight is a suspect.
The suspects are planned again one at a time in a fresh one-process pool, so the query
that kills its worker is found exactly and its record says so; every other query is
planned normally.  On Dask, a chunk whose worker died is split into single queries, and
a single query whose worker died is recorded as failed.
"""

from __future__ import annotations

from typing import Any

import argparse
import multiprocessing
import os
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .errors import InputError

_STATE: dict[str, Any] = {"objects": [], "maps": {}}
_LOCK = threading.Lock()
#: Message of the record of a query whose worker process died.
DIED = "the worker process died while planning this query"


# ---------------------------------------------------------------------- worker side
def _setup(objects, specs) -> None:
    """Pool initializer: the in-process maps and the parent's registered methods."""
    _STATE["objects"] = list(objects)
    _register(specs)


def _register(specs) -> None:
    from .planners import registry

    for s in specs:
        try:
            known = registry.spec(s.name)
        except InputError:
            known = None
        if known != s:
            registry.register(s.name, s.modules, s.function, s.description, s.waives, s.dims)


def _cspace_for(map_ref, resolution, diameter):
    from .cspace import ConfigurationSpace

    if isinstance(map_ref, dict):                    # an in-process map object
        cs = _STATE["objects"][map_ref["object"]]
        key = ("object", map_ref["object"], id(cs), diameter)
        if key not in _STATE["maps"]:
            _STATE["maps"][key] = cs if cs.probe_diameter == diameter else cs.with_diameter(diameter)
        return _STATE["maps"][key]
    st = os.stat(map_ref)
    key = (os.path.abspath(map_ref), st.st_size, st.st_mtime_ns, resolution, diameter)
    if key not in _STATE["maps"]:
        if _is_volume(map_ref):
            from .volume import Volume

            _STATE["maps"][key] = Volume.from_nifti(map_ref, probe_diameter=diameter)
        else:
            _STATE["maps"][key] = ConfigurationSpace.from_image(map_ref, resolution=resolution,
                                                                probe_diameter=diameter)
    return _STATE["maps"][key]


def _is_volume(map_ref) -> bool:
    """Whether a query's map is a 3-D volume (a NIfTI file or a ``Volume`` object)."""
    from .cli3d import is_volume_file

    if isinstance(map_ref, dict):
        return len(getattr(_STATE["objects"][map_ref["object"]], "shape", ())) == 3
    return isinstance(map_ref, str) and is_volume_file(map_ref)


def _solve3d(q, rec):
    """:func:`_solve` on a volume: the 3-D command line's planning and validation."""
    from . import cli3d
    from .batch import QUERY3D
    from .geometry3d import Pose3D, Target3D
    from .probe import DEFAULT_KAPPA_RATE_MAX, Probe

    m = q["map"]
    QUERY3D.check({k: v for k, v in q.items() if not (k == "map" and isinstance(v, dict))}, "query")
    meta = {} if isinstance(m, dict) else cli3d.read_sidecar(m)
    ns = argparse.Namespace(map=m if isinstance(m, str) else f"<volume object {m['object']}>",
                            start=q.get("start"), target=q.get("target"), case=q.get("case"), default_case=False)
    case, case_name = cli3d.resolve_case(ns, meta)
    case = case or {}
    pick = (lambda k, default: q[k] if q.get(k) is not None else case.get(k, default))
    for k in ("start", "target"):
        if pick(k, None) is None:
            raise InputError(f"query.{k}: expected a value (or a case), got none")
    probe = Probe(rmin=pick("rmin", cli3d.DEFAULT_RMIN), diameter=pick("probe_diameter", cli3d.DEFAULT_DIAMETER),
                  kappa_rate_max=pick("kappa_rate_max", DEFAULT_KAPPA_RATE_MAX))
    tdir = pick("target_direction", None)
    start = Pose3D(*pick("start", None))
    target = Target3D(*pick("target", None), direction=tuple(tdir) if tdir else None, cone=pick("target_cone", None))
    ds, seed = q.get("ds", 0.5), q.get("seed", 0)
    method = q.get("method") or cli3d.default_method()
    vol = _cspace_for(m, None, probe.diameter)
    start, target = vol.check_query(start, target, probe)
    rec.update(method=method, seed=seed, case=case_name)
    result, report, waived, why = cli3d.plan_validated3d(vol, probe, start, target, method, seed, ds)
    rec["time"]["plan"] = result.time
    rec["planner_status"] = result.status.value
    if report is None:
        rec.update(status=result.status.value if not result.ok else "invalid", message=why)
        return None
    costs = result.path.costs(vol, probe)
    doc = result.path.to_json(volume=vol, valid=True, waived=waived, costs=costs,
                              extra={"status": result.status.value, "seed": seed, "measured": dict(report.measured)})
    rec.update(status="solved", ok=True, costs=doc["costs"], measured=doc["measured"], waived=waived)
    return doc


def _text(v):
    """A JSON list of numbers as the command line's X,Y[,THETA] text (exact: repr)."""
    if v is None:
        return None
    return ",".join(repr(float(x)) for x in v)


def _solve(q, rec):
    from . import cli
    from .batch import QUERY
    from .planners import registry
    from .planners._common import check_inputs
    from .sidecar import read_sidecar

    m = q.get("map")
    if m is not None and _is_volume(m):
        if isinstance(m, str) and not os.path.isfile(m):
            raise InputError(f"query.map: expected a NIfTI file, got {m!r} (no such file)")
        return _solve3d(q, rec)
    QUERY.check({k: v for k, v in q.items() if not (k == "map" and isinstance(v, dict))}, "query")
    if m is None:
        raise InputError("query.map: expected a map image file (or a map object), got none")
    args = argparse.Namespace(
        map=m, start=_text(q.get("start")), target=_text(q.get("target")), target_heading=q.get("target_heading"),
        case=q.get("case"), default_case=False, rmin=q.get("rmin"), probe_diameter=q.get("probe_diameter"),
        kappa_rate_max=q.get("kappa_rate_max"), resolution=q.get("resolution"), method=q.get("method"),
        ds=q.get("ds", 0.5), seed=q.get("seed", 0))
    if isinstance(m, dict):
        meta, map_name = {}, f"<map object {m['object']}>"
    else:
        if not os.path.isfile(m):
            raise InputError(f"query.map: expected an image file, got {m!r} (no such file)")
        meta, map_name = read_sidecar(m), m
    probe, start, target, case_name, resolution, method = cli.query_parts(args, meta)
    cs = _cspace_for(m, resolution, probe.diameter)
    spec = registry.spec(method)
    start, target = check_inputs(cs, probe, start, target)
    rec.update(method=method, seed=args.seed, case=case_name)
    result, report, waived, why = cli.plan_validated(cs, probe, start, target, method, spec, args.seed, args.ds)
    rec["time"]["plan"] = result.time
    rec["planner_status"] = result.status.value
    if report is None:
        rec.update(status=result.status.value if not result.ok else "invalid", message=why)
        return None
    doc = result.path.to_json_dict(start=start, target=target, probe=probe, valid=True,
                                   extra=cli.path_extra(result, cs, report, waived, args.seed, map_name, case_name))
    rec.update(status="solved", ok=True, costs=doc["costs"], measured=doc["measured"], waived=waived)
    return doc


def solve(index, q):
    """Plan one query: ``(record, path document or None)``; never raises."""
    from .batch import BAD_INPUT, FAILED, RECORD_FORMAT, record_name

    t0 = time.perf_counter()
    rec = {"format": RECORD_FORMAT, "index": index, "name": q.get("name") or record_name(index),
           "query": {k: v for k, v in q.items() if not (k == "map" and isinstance(v, dict))},
           "status": FAILED, "ok": False, "message": "", "method": q.get("method"), "seed": q.get("seed", 0),
           "costs": {}, "measured": {}, "waived": [], "path_file": None, "time": {}, "worker": os.getpid()}
    doc = None
    try:
        with _LOCK:
            doc = _solve(q, rec)
    except InputError as exc:
        rec.update(status=BAD_INPUT, ok=False, message=str(exc))
    except Exception as exc:            # a crash in the planner: this query's record only
        rec.update(status=FAILED, ok=False, message=f"{type(exc).__name__}: {exc}")
    rec["time"]["total"] = time.perf_counter() - t0
    return rec, doc


def run_chunk(chunk):
    """Plan the ``(index, query)`` pairs of one chunk, in order."""
    return [solve(i, q) for i, q in chunk]


def run_chunk_remote(chunk, objects, specs):
    """:func:`run_chunk` on a Dask worker (maps and methods come with the task)."""
    if _STATE["objects"] is not objects:
        _STATE["objects"] = objects
    _register(specs)
    return run_chunk(chunk)


# ---------------------------------------------------------------------- parent side
def _chunks(jobs, size):
    return [jobs[k:k + size] for k in range(0, len(jobs), size)]


def _chunk_size(n_jobs, n_workers, chunk_size):
    from .batch import CHUNKS_PER_WORKER, MAX_CHUNK

    if chunk_size is not None:
        if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
            raise InputError(f"chunk_size: expected an integer >= 1, got {chunk_size!r}")
        return chunk_size
    return max(1, min(MAX_CHUNK, -(-n_jobs // (n_workers * CHUNKS_PER_WORKER))))


def _specs():
    from .planners import registry

    return [registry.spec(m) for m in registry.methods()]


def _portable(cs):
    """A copy of a map object without its cached solvers (CasADi objects do not pickle)."""
    import copy
    import pickle

    c = copy.copy(cs)
    for k, v in list(c.__dict__.items()):
        try:
            pickle.dumps(v)
        except Exception:
            del c.__dict__[k]
    return c


def _failed(job, message):
    from .batch import FAILED, RECORD_FORMAT, record_name

    i, q = job
    return ({"format": RECORD_FORMAT, "index": i, "name": q.get("name") or record_name(i),
             "query": {k: v for k, v in q.items() if not (k == "map" and isinstance(v, dict))},
             "status": FAILED, "ok": False, "message": message, "method": q.get("method"),
             "seed": q.get("seed", 0), "costs": {}, "measured": {}, "waived": [], "path_file": None,
             "time": {}, "worker": None}, None)


def _drain(chunks: deque, n_workers, objects, specs, done) -> list:
    """Run ``chunks`` on a fresh pool, at most ``n_workers`` in flight.  Returns the jobs
    that were in flight when the pool broke (``[]`` when all ran); chunks never sent stay
    in ``chunks``."""
    ctx = multiprocessing.get_context("spawn")
    ex = ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_setup, initargs=(objects, specs))
    inflight: dict[Any, Any] = {}
    try:
        while chunks or inflight:
            while chunks and len(inflight) < n_workers:
                ch = chunks.popleft()
                try:
                    inflight[ex.submit(run_chunk, ch)] = ch
                except BrokenProcessPool:     # a worker died since the last wait
                    chunks.appendleft(ch)
                    return [job for c in inflight.values() for job in c]
            finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken = False
            for f in finished:
                ch = inflight.pop(f)
                try:
                    out = f.result()
                except BrokenProcessPool:
                    inflight[f] = ch
                    broken = True
                    continue
                except Exception as exc:     # the chunk could not be sent or returned
                    out = [_failed(job, f"{type(exc).__name__}: {exc}") for job in ch]
                for rec, doc in out:
                    done(rec, doc)
            if broken:
                return [job for ch in inflight.values() for job in ch]
        return []
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def run_local(jobs, objects, n_workers, chunk_size, done) -> None:
    """Plan ``jobs`` (``(index, query)``) here (``n_workers == 1``) or on a process pool."""
    if n_workers == 1:
        _STATE["objects"] = list(objects)
        for i, q in jobs:
            done(*solve(i, q))
        return
    objects = [_portable(o) for o in objects]
    specs = _specs()
    chunks = deque(_chunks(jobs, _chunk_size(len(jobs), n_workers, chunk_size)))
    while chunks:
        suspects = _drain(chunks, n_workers, objects, specs, done)
        # find the query that kills its worker: one at a time, a fresh pool after each death
        single = deque([job] for job in suspects)
        while single:
            lost = _drain(single, 1, objects, specs, done)
            for job in lost:
                done(*_failed(job, DIED + " (it exited or was killed; see the worker's stderr)"))


def _client(scheduler):
    try:
        import distributed
    except ImportError:
        raise InputError("scheduler: expected dask distributed to be installed (pip install 'stingnlp[dask]'), "
                         "got none") from None
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    if isinstance(scheduler, str):
        if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://", "ucx://")):
            raise InputError(f"scheduler: expected an address such as tcp://host:8786, got {scheduler!r}")
        try:
            return distributed.Client(scheduler, timeout="10s"), True
        except (OSError, TimeoutError) as exc:
            raise InputError(f"scheduler: expected a reachable Dask scheduler at {scheduler}, got {exc}") from None
    if hasattr(scheduler, "scheduler_address"):            # a LocalCluster or another cluster object
        return distributed.Client(scheduler), True
    raise InputError(f"scheduler: expected an address, a distributed.Client or a cluster, "
                     f"got {type(scheduler).__name__}")


def run_dask(jobs, objects, scheduler, chunk_size, done) -> None:
    """Plan ``jobs`` on Dask distributed; a chunk whose worker died is retried query by
    query, and a single query whose worker died is recorded as failed."""
    import distributed

    client, own = _client(scheduler)
    try:
        n_threads = max(1, sum(client.nthreads().values()))
        objects = [_portable(o) for o in objects]
        remote_objects = client.scatter(objects, broadcast=True) if objects else []
        specs = _specs()
        size = _chunk_size(len(jobs), n_threads, chunk_size)

        def submit(ch):
            return client.submit(run_chunk_remote, ch, remote_objects, specs, pure=False)

        futures = {}
        for ch in _chunks(jobs, size):
            futures[submit(ch)] = ch
        pending = distributed.as_completed(list(futures))
        for f in pending:
            ch = futures.pop(f)
            try:
                out = f.result()
            except distributed.KilledWorker:
                if len(ch) > 1:
                    for job in ch:
                        g = submit([job])
                        futures[g] = [job]
                        pending.add(g)
                    continue
                out = [_failed(ch[0], DIED + " (Dask: KilledWorker)")]
            except Exception as exc:
                out = [_failed(job, f"{type(exc).__name__}: {exc}") for job in ch]
            for rec, doc in out:
                done(rec, doc)
    finally:
        if own:
            client.close()
