"""Parsing and message helpers shared by the 2-D and 3-D command lines
(:mod:`stingnlp.cli`, :mod:`stingnlp.cli3d`).

Nothing here knows whether the map is an image or a volume: the caller names it
(``noun`` "map" or "volume") and its sidecar file.
"""

from __future__ import annotations

import argparse
import os
import sys

from .errors import InputError

PROG = "stingnlp"
#: ``--time-limit`` of ``stingnlp plan`` (2-D and 3-D).
TIME_LIMIT_HELP = ("seconds for the query: nlp makes and solves warm starts only while time is left and "
                   "writes the best valid path found by then (exit 3 if none); the tree planners take it as "
                   "their budget (default: no limit for nlp, the planner's own budget otherwise)")


def add_time_limit(group) -> None:
    """``--time-limit S`` of ``stingnlp plan`` (2-D and 3-D): :data:`TIME_LIMIT_HELP`."""
    group.add_argument("--time-limit", type=float, default=None, metavar="S", help=TIME_LIMIT_HELP)


def time_limit_kw(time_limit) -> dict:
    """The planner keyword of a ``--time-limit`` (none when it was not given: the
    planner's own budget)."""
    return {} if time_limit is None else {"time_limit": time_limit}


class _UsageError(Exception):
    """An argparse error, turned into one line on stderr and exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block, no SystemExit
        raise _UsageError(message)


def _seed(text: str) -> int:
    """An argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def _numbers(text, n: int, what: str, flag: str, hint: str = "") -> list[float]:
    """``n`` comma-separated numbers of ``text``, or :class:`InputError` naming ``flag``."""
    parts = str(text).split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = None
    if vals is None or len(vals) != n:
        raise InputError(f"{flag}: expected {what} ({n} numbers separated by commas{hint}), got {text!r}")
    return vals


def _joined(values) -> str:
    """A sidecar list as the flag's comma-separated text (its repr if not a list)."""
    try:
        return ",".join(map(str, values))
    except TypeError:
        return repr(values)


def _pick(flag_value, case, key, default):
    """The flag's value, else the case's ``key``, else ``default``."""
    if flag_value is not None:
        return flag_value
    if case is not None and case.get(key) is not None:
        return case[key]
    return default


def _check_plot_format(file: str) -> None:
    from .plot import supported_formats          # plotting modules are the only matplotlib imports

    ext = os.path.splitext(file)[1].lower().lstrip(".")
    ok = supported_formats()
    if ext not in ok:
        raise InputError(f"--plot: expected a file ending in one of .{', .'.join(sorted(ok))}, got {file!r}")


def resolve_case(args, meta: dict, noun: str, sidecar_of, default_hint: str = ""):
    """The case dict the query comes from and its name (``(None, None)`` for an explicit query).

    Parameters
    ----------
    args : argparse.Namespace
        With ``map``, ``start``, ``target``, ``case`` and ``default_case``.
    meta : dict
        The map's sidecar (``{}`` when there is none).
    noun : str
        "map" or "volume", the first word of the messages.
    sidecar_of : callable
        ``sidecar_of(args.map)`` is the sidecar's file name, for the message when there
        is none (called only then: a batch query's map may be an object).
    default_hint : str
        Appended to the message when the sidecar has no ``default_case``.
    """
    name = "default" if args.default_case else args.case
    if args.default_case and args.case not in (None, "default"):
        raise InputError(f"--case: expected either --case or --default-case, got both ({args.case!r})")
    if name is None:
        if args.start is not None and args.target is not None:
            return None, None
        if args.start is not None or args.target is not None:
            raise InputError(f"--start/--target: expected both (or neither, to use the {noun}'s default_case), got one")
        name = "default"
    if not meta:
        raise InputError(f"{noun}: expected a sidecar {sidecar_of(args.map)!r} with a default_case "
                         "(or give --start and --target), got none")
    if name == "default":
        case = meta.get("default_case")
        if not isinstance(case, dict):
            raise InputError(f"{noun}: expected a sidecar with a default_case next to {args.map!r}{default_hint}, got none")
        return case, "default"
    for c in meta.get("cases") or ():
        if isinstance(c, dict) and c.get("name") == name:
            return c, name
    names = [str(c.get("name")) for c in meta.get("cases") or () if isinstance(c, dict) and "name" in c]
    known = ["default"] + [n for n in names if n != "default"]
    raise InputError(f"--case: expected one of {', '.join(known)}, got {name!r}")


def _err(msg) -> None:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)


def _warn(msg) -> None:
    print(f"{PROG}: warning: {' '.join(str(msg).split())}", file=sys.stderr)
