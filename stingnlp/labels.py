"""Label volumes: tables label → risk level, and applying them.

Clinicians have segmentations (ventricles, vessels, nuclei, cortex …), not six-level
maps.  A table maps each label to one of the six levels of CONVENTIONS; a label present
in the volume but missing from the table is bad input (no silent default).
``data/labels/aseg.json`` is one for FreeSurfer's ``aseg`` labelling, each entry with
the reason for its level.
"""

from __future__ import annotations

import json
import os
from pathlib import Path as _FsPath

import numpy as np

from .errors import InputError

AVOID = 5
#: Format tag of label tables.
LABELS_FORMAT = "stingnlp.labels/1"
#: The shipped table for FreeSurfer's ``aseg`` labelling (``labels="aseg"`` selects it).
ASEG_TABLE = _FsPath(__file__).resolve().parent.parent / "data" / "labels" / "aseg.json"


def load_label_table(table) -> dict[int, int]:
    """A label → level table, from a dict or a JSON file.

    Accepted forms: ``"aseg"`` (the shipped :data:`ASEG_TABLE`), ``{label: level}`` (keys may be strings), or a
    ``stingnlp.labels/1`` document ``{"format": ..., "labels": [{"label": 4,
    "name": "...", "level": 5, "why": "..."}, ...]}`` (see ``data/labels/aseg.json``).

    Returns
    -------
    dict of int → int (levels 0..5)
    """
    if isinstance(table, str) and table == "aseg":
        table = ASEG_TABLE
    src = table
    if isinstance(table, (str, os.PathLike)):
        try:
            with open(table) as fh:
                table = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"label table: expected a readable JSON file, got {os.fspath(src)!r}: {exc}") from None
    if isinstance(table, dict) and "labels" in table:
        entries = table["labels"]
        if not isinstance(entries, list):
            raise InputError(f"label table: expected a list under 'labels', got {type(entries).__name__}")
        try:
            table = {e["label"]: e["level"] for e in entries}
        except (TypeError, KeyError):
            raise InputError("label table: expected entries {'label': int, 'level': 0..5, ...}") from None
    if not isinstance(table, dict) or not table:
        raise InputError(f"label table: expected a non-empty mapping label -> level, got {type(table).__name__}")
    out: dict[int, int] = {}
    for k, v in table.items():
        try:
            lab, lev = int(k), int(v)
            exact = float(v) == lev
        except (TypeError, ValueError):
            raise InputError(f"label table: expected integer label and level, got {k!r}: {v!r}") from None
        if not (exact and 0 <= lev <= AVOID):
            raise InputError(f"label table: expected a level in 0..5 for label {lab}, got {v!r}")
        out[lab] = lev
    return out


def apply_labels(labels, table) -> np.ndarray:
    """Map a 3-D integer label volume to levels; a label missing from the table is bad input."""
    a = np.asarray(labels)
    if a.ndim != 3:
        raise InputError(f"label volume: expected a 3-D array, got shape {a.shape}")
    if np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)) or np.any(a != np.rint(a)):
            raise InputError("label volume: expected integer labels, got non-integer values")
        a = a.astype(np.int64)
    elif not np.issubdtype(a.dtype, np.integer):
        raise InputError(f"label volume: expected integer labels, got dtype {a.dtype}")
    tab = load_label_table(table)
    present, inv = np.unique(a, return_inverse=True)
    missing = [int(v) for v in present if int(v) not in tab]
    if missing:
        raise InputError(f"label table: expected a level for every label in the volume, got no entry for "
                         f"label(s) {missing[:10]}{' …' if len(missing) > 10 else ''}")
    lut = np.array([tab[int(v)] for v in present], np.uint8)
    return lut[inv].reshape(a.shape)
