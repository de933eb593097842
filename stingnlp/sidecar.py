"""A map's JSON sidecar (``coronal.png`` → ``coronal.json``), read and checked.

The sidecar is checked against :data:`SCHEMA`, a small declarative description of the
fields stingnlp reads (others are kept as they are).  A mistake is one
:class:`InputError` that names the file and the field::

    maps/x.json: cases[2].name: expected a string, got list
    maps/x.json: resolution: expected a number > 0, got string 'abc'

Booleans are not numbers here (JSON ``true`` is not 1.0).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath

from .errors import InputError


# ---------------------------------------------------------------------- schema types
@dataclass(frozen=True)
class Number:
    """A finite JSON number (not a boolean), ``> minimum`` (or ``>=`` if ``inclusive``)."""

    minimum: float | None = None
    inclusive: bool = False
    nullable: bool = False

    def describe(self) -> str:
        if self.minimum is None:
            what = "a finite number"
        else:
            what = f"a number {'>=' if self.inclusive else '>'} {self.minimum:g}"
        return what + (" or null" if self.nullable else "")

    def check(self, v, where):
        if v is None and self.nullable:
            return
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and self.minimum is not None:
            ok = v >= self.minimum if self.inclusive else v > self.minimum
        if not ok:
            _fail(where, self.describe(), v)


@dataclass(frozen=True)
class String:
    def describe(self) -> str:
        return "a string"

    def check(self, v, where):
        if not isinstance(v, str):
            _fail(where, self.describe(), v)


@dataclass(frozen=True)
class Boolean:
    def describe(self) -> str:
        return "true or false"

    def check(self, v, where):
        if not isinstance(v, bool):
            _fail(where, self.describe(), v)


@dataclass(frozen=True)
class Numbers:
    """A list of exactly ``n`` items of ``item``."""

    n: int
    item: Number = Number()

    def describe(self) -> str:
        return f"a list of {self.n} numbers"

    def check(self, v, where):
        if not isinstance(v, list) or len(v) != self.n:
            _fail(where, self.describe(), v)
        for i, x in enumerate(v):
            self.item.check(x, f"{where}[{i}]")


@dataclass(frozen=True)
class ListOf:
    item: object

    def describe(self) -> str:
        return "a list"

    def check(self, v, where):
        if not isinstance(v, list):
            _fail(where, self.describe(), v)
        for i, x in enumerate(v):
            self.item.check(x, f"{where}[{i}]")


@dataclass(frozen=True)
class Object:
    """A JSON object; ``fields`` are checked when present, ``required`` must be."""

    fields: dict = field(default_factory=dict)
    required: tuple = ()
    values: object = None           # schema of every value (for free-form maps)

    def describe(self) -> str:
        return "an object"

    def check(self, v, where):
        if not isinstance(v, dict):
            _fail(where, self.describe(), v)
        for k in self.required:
            if k not in v:
                raise InputError(f"{_at(where, k)}: expected a value, got none (a required field)")
        for k, x in v.items():
            sub = self.fields.get(k, self.values)
            if sub is not None:
                sub.check(x, _at(where, k))


def _at(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


_JSON_NAMES = {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null",
               int: "number", float: "number"}


def _got(v) -> str:
    name = _JSON_NAMES.get(type(v), type(v).__name__)
    if isinstance(v, list):
        return f"list of {len(v)} item{'' if len(v) == 1 else 's'}"
    if isinstance(v, dict) or v is None:
        return name
    text = repr(v) if not isinstance(v, bool) else ("true" if v else "false")
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{name} {text}"


def _fail(where, expected, got):
    raise InputError(f"{where or 'top level'}: expected {expected}, got {_got(got)}")


# ---------------------------------------------------------------------- the sidecar
#: One query of a sidecar: ``default_case`` or an entry of ``cases``.
CASE = Object(
    fields={
        "name": String(),
        "start": Numbers(3),
        "target": Numbers(2),
        "target_heading": Number(nullable=True),
        "rmin": Number(0.0),
        "probe_diameter": Number(0.0, inclusive=True),
        "kappa_rate_max": Number(0.0),
        "feasible": Boolean(),
        "note": String(),
    },
    required=("start", "target"),
)
NAMED_CASE = Object(fields=CASE.fields, required=("name",) + CASE.required)

#: The fields of a ``stingnlp.map/1`` sidecar that stingnlp reads (others pass unchecked).
SCHEMA = Object(fields={
    "format": String(),
    "image": String(),
    "resolution": Number(0.0),
    "units": String(),
    "plane": String(),
    "orientation": Object(values=String()),
    "levels": Object(values=Number(0.0, inclusive=True)),
    "default_case": CASE,
    "cases": ListOf(NAMED_CASE),
})


def check_sidecar(meta, where: str = "sidecar") -> dict:
    """``meta`` checked against :data:`SCHEMA`; raise :class:`InputError` naming
    ``where`` (the file) and the field."""
    try:
        SCHEMA.check(meta, "")
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    return meta


def sidecar_path(image_path) -> FsPath:
    """The sidecar's file name: the image's with ``.json`` for its extension."""
    return FsPath(image_path).with_suffix(".json")


def read_sidecar(image_path) -> dict:
    """The checked sidecar of a map image, or ``{}`` when there is none.

    Raises
    ------
    InputError
        The file is not UTF-8, not JSON, or does not match :data:`SCHEMA`.
    """
    side = sidecar_path(image_path)
    if not side.is_file():
        return {}
    try:
        text = side.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{side}: expected a UTF-8 JSON file, got a byte 0x{exc.object[exc.start]:02x} "
                         f"at offset {exc.start} that is not UTF-8") from None
    except OSError as exc:
        raise InputError(f"{side}: expected a readable file, got {exc.strerror or exc}") from None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{side}: expected valid JSON, got {exc}") from None
    return check_sidecar(meta, str(side))


__all__ = ["SCHEMA", "CASE", "check_sidecar", "read_sidecar", "sidecar_path"]
