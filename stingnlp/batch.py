"""Batch planning: many queries on a local process pool or a Dask cluster.

:func:`plan_many` plans a list of queries and returns one record per query, in query
order.  A query is a dict in the shape of a map sidecar's case (:data:`QUERY`): the map
(an image file, or an already-built :class:`~stingnlp.cspace.ConfigurationSpace` for
in-process use), ``start``/``target`` (and ``target_heading``) or a sidecar ``case``, the
probe, ``method``, ``seed`` and ``ds``.  Each query is parsed by the command line's own
code (:func:`stingnlp.cli.query_parts`), planned and validated again
(:func:`stingnlp.cli.plan_validated`), so a batch record and ``stingnlp plan`` agree.

Execution (:mod:`stingnlp._batch_exec`): ``workers=1`` plans in this process;
``workers=N`` on a pool of N spawned processes, each building a map and its solvers
once (CasADi/IPOPT objects cannot be pickled) and taking queries in chunks;
``scheduler="tcp://…"`` (or a ``distributed.Client``/``LocalCluster``) on Dask.  A query
that raises, or a worker process that dies, fails only that query's record.

With ``out_dir``, every record is written as it completes (``q00012.json``, and its path
``q00012.path.json`` when solved), atomically; ``index.jsonl`` lists them all.  Running the
same batch again skips the queries whose record exists with the same query hash.
"""

from __future__ import annotations

from typing import Any

import hashlib
import json
import os
import sys
import time

from .errors import InputError
from .outputs import write_outputs
from .sidecar import CASE, ListOf, Number, Numbers, Object, String

#: Record and index formats.
FORMAT = "stingnlp.batch/1"
RECORD_FORMAT = "stingnlp.batch-record/1"
INDEX_NAME = "index.jsonl"
#: Seconds between rewrites of the index while a batch runs (records are written at once).
INDEX_EVERY_S = 1.0
#: Default queries per chunk: about this many chunks per worker, at most MAX_CHUNK queries.
CHUNKS_PER_WORKER = 4
MAX_CHUNK = 8

#: Statuses of a record.  ``solved``: a valid path; ``no_path``/``solver_failure``: the
#: planner found none; ``invalid``: the validator refused its path; ``bad_input``: the
#: query is malformed; ``failed``: the query raised or killed its worker.
SOLVED = "solved"
FAILED = "failed"
BAD_INPUT = "bad_input"


class Integer:
    """A JSON integer ``>= minimum`` (not a boolean)."""

    def __init__(self, minimum=0):
        self.minimum = minimum

    def describe(self):
        return f"an integer >= {self.minimum}"

    def check(self, v, where):
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= self.minimum):
            from .sidecar import _fail

            _fail(where, self.describe(), v)


#: One query (the sidecar's case fields, plus the map, the case name and the planner).
QUERY_FIELDS = dict(CASE.fields, **{
    "map": String(), "case": String(), "resolution": Number(0.0), "method": String(),
    "seed": Integer(0), "ds": Number(0.0)})
QUERY = Object(fields=QUERY_FIELDS)
#: One query on a 3-D volume (a ``.nii``/``.nii.gz`` file or a ``Volume``): the start
#: ``[x, y, z, dx, dy, dz]``, the target ``[x, y, z]`` and its optional arrival.
QUERY3D = Object(fields=dict(QUERY_FIELDS, start=Numbers(6), target=Numbers(3), target_direction=Numbers(3),
                             target_cone=Number(0.0)))
#: A QUERIES.json file: a list of queries, or an object with ``queries`` and ``defaults``.
QUERIES = Object(fields={"format": String(), "defaults": QUERY, "queries": ListOf(QUERY)},
                 required=("queries",))
#: Keys of a query that go to the planner; others (``name``, ``note``, ``feasible``) are labels.
PLAN_KEYS = ("map", "case", "start", "target", "target_heading", "rmin", "probe_diameter",
             "kappa_rate_max", "resolution", "method", "seed", "ds", "target_direction", "target_cone")


def read_queries(file) -> list[dict]:
    """The queries of a QUERIES.json file, checked against :data:`QUERIES`, with
    ``defaults`` merged in and relative map paths resolved against the file's folder.

    Raises
    ------
    InputError
        Unreadable, not JSON, or not in the format (the message names the field).
    """
    file = os.fspath(file)
    try:
        with open(file, "rb") as fh:
            data = json.loads(fh.read().decode("utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{file}: expected a readable UTF-8 JSON file, got {exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{file}: expected valid JSON, got {exc}") from None
    if isinstance(data, list):
        data = {"queries": data}
    try:
        QUERIES.check(data, "")
    except InputError as exc:
        raise InputError(f"{file}: {exc}") from None
    if data.get("format", FORMAT) != FORMAT:
        raise InputError(f"{file}: format: expected {FORMAT!r}, got {data['format']!r}")
    base = os.path.dirname(os.path.abspath(file))
    out = []
    for i, q in enumerate(data["queries"]):
        q = {**data.get("defaults", {}), **q}
        if "map" not in q:
            raise InputError(f"{file}: queries[{i}].map: expected a value (or defaults.map), got none")
        q["map"] = os.path.normpath(os.path.join(base, q["map"]))
        out.append(q)
    return out


# ---------------------------------------------------------------------- hashing
def _file_digest(file) -> str:
    h = hashlib.sha256()
    try:
        with open(file, "rb") as fh:
            h.update(fh.read())
    except OSError:
        return "missing"
    return h.hexdigest()[:16]


def query_hash(query: dict, map_digest: str = "") -> str:
    """A digest of what determines a query's outcome: its planner keys, the map's
    content (and its sidecar's) and the stingnlp version."""
    from . import __version__

    key = {k: query[k] for k in PLAN_KEYS if k in query and not _is_object(query[k])}
    text = json.dumps([key, map_digest, __version__], sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _is_object(v) -> bool:
    return not isinstance(v, (str, int, float, list, dict, type(None)))


def _map_digest(query, objects) -> str:
    m = query.get("map")
    if _is_object(m):                       # a map object: its levels, resolution and diameter
        levels = getattr(m, "levels", None)
        h = hashlib.sha256(repr(m).encode() if levels is None else levels.tobytes())
        h.update(repr((getattr(m, "resolution", None), getattr(m, "probe_diameter", None))).encode())
        return "object:" + h.hexdigest()[:16]
    if not isinstance(m, str):
        return ""
    from .sidecar import sidecar_path

    return _file_digest(m) + ":" + _file_digest(sidecar_path(m))


# ---------------------------------------------------------------------- records on disk
def record_name(index: int) -> str:
    return f"q{index:05d}"


def _load_record(out_dir, index, qhash):
    f = os.path.join(out_dir, record_name(index) + ".json")
    try:
        with open(f) as fh:
            rec = json.load(fh)
    except (OSError, ValueError):
        return None
    if rec.get("query_hash") != qhash or rec.get("status") == FAILED:
        return None                 # another query, or a crash: plan it again
    rec["path"] = None
    if rec.get("path_file"):
        try:
            with open(os.path.join(out_dir, rec["path_file"])) as fh:
                rec["path"] = json.load(fh)
        except (OSError, ValueError):
            return None             # the record's path is gone: plan it again
    return rec


def _write_record(out_dir, rec, path_doc) -> None:
    base = os.path.join(out_dir, record_name(rec["index"]))
    writers = []
    if path_doc is not None:
        rec["path_file"] = os.path.basename(base) + ".path.json"
        writers.append((base + ".path.json", lambda f: _dump(f, path_doc)))
    writers.append((base + ".json", lambda f: _dump(f, rec)))
    write_outputs(writers)


def _dump(file, doc) -> None:
    with open(file, "w") as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def _write_index(out_dir, records) -> None:
    def write(f):
        with open(f, "w") as fh:
            for r in records:
                if r is not None:
                    fh.write(json.dumps({k: v for k, v in r.items() if k != "query"}) + "\n")

    write_outputs([(os.path.join(out_dir, INDEX_NAME), write)])


# ---------------------------------------------------------------------- progress
def _progress(done, n, ok, stream=None):
    from .select import _bar

    _bar(done, n, ok, stream or sys.stderr, unit="queries")


# ---------------------------------------------------------------------- the front door
def plan_many(queries, *, workers=None, scheduler=None, chunk_size=None, out_dir=None, progress=None,
              resume=True) -> list[dict]:
    """Plan many queries; one record per query, in query order.

    Parameters
    ----------
    queries : sequence of dict
        Queries in the :data:`QUERY` format.  ``map`` is an image file or a
        ``ConfigurationSpace`` (then ``start`` and ``target`` are required).
    workers : int, optional
        Worker processes (default: ``os.cpu_count()``); ``1`` plans in this process.
    scheduler : str or distributed.Client or distributed.LocalCluster, optional
        Run on Dask distributed instead (``"tcp://host:8786"``); needs ``stingnlp[dask]``.
    chunk_size : int, optional
        Queries sent to a worker at a time (default: about 4 chunks per worker, at most 8).
    out_dir : str, optional
        Folder for the records, paths and ``index.jsonl`` (created if missing).
    progress : bool, optional
        A progress bar on stderr; ``None`` (default): only when stderr is a terminal.
    resume : bool
        Skip queries whose record in ``out_dir`` has the same query hash (default true).

    Returns
    -------
    list of dict
        Records: ``index``, ``name``, ``query`` (its JSON part), ``query_hash``,
        ``status`` (see :data:`SOLVED` …), ``ok``, ``message``, ``method``, ``seed``,
        ``costs``, ``measured``, ``waived``, ``path_file`` (with ``out_dir``), ``path``
        (the ``stingnlp.path/1`` document, in memory only), ``time`` (seconds: ``plan``,
        ``total``), ``worker`` (process id), ``resumed``.
    """
    from . import _batch_exec

    queries = list(queries)
    if not queries:
        return []
    for i, q in enumerate(queries):
        if not isinstance(q, dict):
            raise InputError(f"queries[{i}]: expected an object (dict), got {type(q).__name__}")
    objects: list[Any] = []
    for q in queries:
        if _is_object(q.get("map")) and not any(q["map"] is o for o in objects):
            objects.append(q["map"])
    digests = {}
    hashes = []
    for q in queries:
        m = q.get("map")
        k = id(m) if _is_object(m) else m
        if k not in digests:
            digests[k] = _map_digest(q, objects)
        hashes.append(query_hash(q, digests[k]))
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
    records: list[Any] = [None] * len(queries)
    if out_dir is not None and resume:
        for i, h in enumerate(hashes):
            rec = _load_record(out_dir, i, h)
            if rec is not None:
                records[i] = dict(rec, resumed=True)
    todo = [i for i in range(len(queries)) if records[i] is None]
    stream = sys.stderr
    if progress is None:
        progress = bool(getattr(stream, "isatty", lambda: False)())
    n_done = len(queries) - len(todo)
    last_index = [0.0]

    def done(rec, path_doc):
        nonlocal n_done
        rec["query_hash"] = hashes[rec["index"]]
        if out_dir is not None:
            _write_record(out_dir, rec, path_doc)
            if time.monotonic() - last_index[0] > INDEX_EVERY_S:
                _write_index(out_dir, records)
                last_index[0] = time.monotonic()
        rec["path"] = path_doc
        records[rec["index"]] = rec
        n_done += 1
        if progress:
            _progress(n_done, len(queries), sum(1 for r in records if r is not None and r["ok"]))

    if progress and n_done:
        _progress(n_done, len(queries), sum(1 for r in records if r is not None and r["ok"]))
    jobs = [(i, _portable_query(queries[i], objects)) for i in todo]
    if jobs:
        if scheduler is not None:
            _batch_exec.run_dask(jobs, objects, scheduler, chunk_size, done)
        else:
            n_workers = workers if workers is not None else (os.cpu_count() or 1)
            if not isinstance(n_workers, int) or isinstance(n_workers, bool) or n_workers < 1:
                raise InputError(f"workers: expected an integer >= 1, got {workers!r}")
            _batch_exec.run_local(jobs, objects, n_workers, chunk_size, done)
    if out_dir is not None:
        _write_index(out_dir, records)
    return records


def _portable_query(q, objects):
    """The query with a map object replaced by its key in ``objects`` (sent once per worker)."""
    m = q.get("map")
    if _is_object(m):
        return dict(q, map={"object": next(k for k, o in enumerate(objects) if o is m)})
    return dict(q)


def summary(records) -> dict:
    """Counts per status, and how many are not solved."""
    counts: dict[str, int] = {}
    for r in records:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return {"queries": len(records), "solved": counts.get(SOLVED, 0),
            "not_solved": len(records) - counts.get(SOLVED, 0), "by_status": counts}


__all__ = ["plan_many", "read_queries", "query_hash", "summary", "QUERY", "QUERIES", "FORMAT"]
