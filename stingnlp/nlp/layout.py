"""One layout table for a flat CasADi vector: name → size, bounds, initial value.

The decision vector, the parameter vector and the constraint vector of an NLP are each a
:class:`Layout`: an ordered table of named blocks.  Slices, packing, unpacking and the
bound vectors all come from the table, so that adding a block is one entry, and a block
cannot get another block's bounds.

A bound is a number, an array of the block's size, or the *name of a setting* (a string)
resolved when the bounds are built, e.g. ``lower="margin"`` for the hard clearance margin
that grows between refinements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence, Union

import numpy as np

Bound = Union[float, str, np.ndarray]


@dataclass(frozen=True, eq=False)
class Block:
    """One named block of a flat vector.

    Attributes
    ----------
    name : str
    size : int
    lower, upper : float, str or array of shape (size,)
        Bounds (for a decision or constraint block); a string names a setting given to
        :meth:`Layout.bounds`.
    guess : float or array of shape (size,)
        The value :meth:`Layout.pack` uses when the block is not given.
    """

    name: str
    size: int
    lower: Bound = -math.inf
    upper: Bound = math.inf
    guess: Any = 0.0


class Layout:
    """An ordered table of :class:`Block` s laid out one after another."""

    def __init__(self, blocks: Sequence[Block]):
        self.blocks = tuple(blocks)
        self.slices: dict[str, slice] = {}
        o = 0
        for b in self.blocks:
            if b.name in self.slices:
                raise ValueError(f"layout: block {b.name!r} declared twice")
            if b.size < 0:
                raise ValueError(f"layout: block {b.name!r} has size {b.size}")
            self.slices[b.name] = slice(o, o + b.size)
            o += b.size
        self.size = o
        self._by_name = {b.name: b for b in self.blocks}

    def __contains__(self, name: str) -> bool:
        return name in self.slices

    def __getitem__(self, name: str) -> Block:
        return self._by_name[name]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.blocks)

    def split(self, vec) -> dict:
        """Name → sub-vector of ``vec`` (symbolic or numeric, a view for numpy)."""
        return {k: vec[s] for k, s in self.slices.items()}

    def unpack(self, vec) -> dict[str, np.ndarray]:
        """Name → numpy sub-vector of a numeric flat vector of this layout."""
        v = np.asarray(vec, dtype=float).ravel()
        if v.size != self.size:
            raise ValueError(f"layout: expected a vector of {self.size} values, got {v.size}")
        return {k: v[s] for k, s in self.slices.items()}

    def pack(self, values: Mapping[str, Any] | None = None) -> np.ndarray:
        """A flat vector from name → value (scalars broadcast); missing blocks take their
        ``guess``; unknown names are an error."""
        values = dict(values or {})
        unknown = set(values) - set(self.slices)
        if unknown:
            raise KeyError(f"layout: unknown blocks {sorted(unknown)}")
        out = np.empty(self.size)
        for b in self.blocks:
            out[self.slices[b.name]] = _sized(values.get(b.name, b.guess), b, "value")
        return out

    def bounds(self, settings: Mapping[str, float] | None = None,
               override: Mapping[str, tuple] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` vectors; string bounds are looked up in ``settings``;
        ``override`` maps a block to ``(lower, upper)`` replacing its declared bounds."""
        settings = dict(settings or {})
        override = dict(override or {})
        lo, hi = np.empty(self.size), np.empty(self.size)
        for b in self.blocks:
            bl, bu = override.get(b.name, (b.lower, b.upper))
            s = self.slices[b.name]
            lo[s] = _sized(_resolve(bl, settings, b), b, "lower bound")
            hi[s] = _sized(_resolve(bu, settings, b), b, "upper bound")
        return lo, hi


def _resolve(bound, settings, block):
    if isinstance(bound, str):
        if bound not in settings:
            raise KeyError(f"layout: block {block.name!r} needs the setting {bound!r}")
        return settings[bound]
    return bound


def _sized(v, block, what):
    a = np.asarray(v, dtype=float).ravel()
    if a.size == 1:
        return np.full(block.size, a[0])
    if a.size != block.size:
        raise ValueError(f"layout: {what} of block {block.name!r}: expected {block.size} values, got {a.size}")
    return a
