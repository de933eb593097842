"""The files a command writes: checked before any planning, written all or none.

:func:`check_outputs` refuses an output that is one of the command's inputs (the map,
its sidecar) or another output of the same command — compared as resolved paths, so
``./a.json``, ``dir/../a.json`` and a symlink to ``a.json`` are the same file — and one
whose folder does not exist or cannot be written.  :func:`write_outputs` writes every
file to a temporary name in its own folder first and renames them into place only when
all of them were written: a failure leaves none of the new files behind (and the old
ones untouched).
"""

from __future__ import annotations

import os
import uuid

from .errors import InputError

#: Prefix of the temporary files (hidden, in the output's own folder).
TEMP_PREFIX = ".stingnlp-"


def _key(file: str) -> str:
    """The resolved, case-normalised absolute path (symlinks and ``..`` followed)."""
    return os.path.normcase(os.path.realpath(os.path.abspath(os.fspath(file))))


def _same(a: str, b: str) -> bool:
    if _key(a) == _key(b):
        return True
    try:                         # hard links
        return os.path.samefile(a, b)
    except OSError:
        return False


def _check_place(file: str, flag: str) -> None:
    if not file or not os.path.basename(os.fspath(file)):
        raise InputError(f"{flag}: expected a file name, got {file!r}")
    if os.path.isdir(file):
        raise InputError(f"{flag}: expected a file name, got a directory {file!r}")
    d = os.path.dirname(os.path.abspath(file))
    if not os.path.isdir(d):
        raise InputError(f"{flag}: expected a file in an existing directory, got {file!r}")
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError(f"{flag}: expected a file in a writable directory, got {file!r}")


def check_outputs(outputs, inputs=()) -> None:
    """Raise :class:`InputError` unless every output may be written.

    Parameters
    ----------
    outputs : sequence of (flag, file)
        The command's outputs (``("--out", "p.json")``); ``None`` files are skipped.
    inputs : sequence of (what, file)
        Files the command reads (``("the map", "maps/coronal.png")``), which no output
        may replace; ``None`` files are skipped.
    """
    outs = [(flag, os.fspath(f)) for flag, f in outputs if f is not None]
    for flag, f in outs:
        _check_place(f, flag)
    for flag, f in outs:
        for what, g in inputs:
            if g is not None and _same(f, os.fspath(g)):
                raise InputError(f"{flag}: expected a file other than {what} {os.fspath(g)!r}, got {f!r} "
                                 "(it would be overwritten)")
    for i, (flag, f) in enumerate(outs):
        for flag2, g in outs[:i]:
            if _same(f, g):
                raise InputError(f"{flag}: expected a file other than {flag2}'s, got {f!r} for both")


def _temp_name(file: str) -> str:
    d = os.path.dirname(os.path.abspath(file))
    return os.path.join(d, f"{TEMP_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:8]}{os.path.splitext(file)[1]}")


def write_outputs(writers) -> None:
    """Write several files all or none.

    Parameters
    ----------
    writers : sequence of (file, write)
        ``write(name)`` writes the content to the file ``name`` (a temporary file in
        ``file``'s folder, with ``file``'s extension); ``None`` files are skipped.
        Files are renamed into place in the given order, so put the main output last.

    Any exception while writing removes every temporary file and propagates; no output
    has been replaced then.
    """
    todo = [(os.fspath(f), w) for f, w in writers if f is not None]
    temps = []
    try:
        for f, write in todo:
            tmp = _temp_name(f)
            temps.append(tmp)
            write(tmp)
        for (f, _), tmp in zip(todo, temps):
            os.replace(tmp, f)
    except BaseException:
        for tmp in temps:
            if os.path.lexists(tmp):
                os.unlink(tmp)
        raise


__all__ = ["check_outputs", "write_outputs"]
