"""The one cache of everything built once per map (fields, interpolants, solvers).

A :class:`~stingnlp.ConfigurationSpace` owns a :class:`MapCache`: values built from the
map live on the map object, so they go when the map goes, and a copy sent to a worker
process (pickled) arrives without them and builds its own there::

    interp = cspace.cache(("leff_window", dc, sigma), lambda: build(cspace, dc, sigma))
    planner = cspace.cache(("nlp_planner", probe, options), lambda: NLPPlanner(cspace, probe, options))

Keys are any hashable; use a tuple that starts with a name of your own.  Derived
attributes of the map itself use :func:`cached`, a read-only property stored in the
same cache under the attribute's name.
"""

from __future__ import annotations

from typing import Any, Callable, Generic, Hashable, TypeVar

T = TypeVar("T")


class MapCache:
    """Mixin: :meth:`cache` and pickling without the cached values."""

    def _cache_dict(self) -> dict[Hashable, Any]:
        try:
            return self.__dict__["_map_cache"]
        except KeyError:
            d: dict[Hashable, Any] = {}
            self.__dict__["_map_cache"] = d
            return d

    def cache(self, key: Hashable, build: Callable[[], T]) -> T:
        """The value stored for ``key``, made by ``build()`` on first use.

        Parameters
        ----------
        key : hashable
            E.g. ``("quartic", dc, lam, sigma, field, bounded)``.
        build : callable ``() -> value``
            Called at most once per key and map (unless it raises: nothing is stored).
        """
        d = self._cache_dict()
        if key not in d:
            d[key] = build()
        return d[key]

    def cached_keys(self) -> list[Hashable]:
        """Keys built so far (for tests and diagnostics)."""
        return list(self._cache_dict())

    def clear_cache(self) -> None:
        """Drop every cached value (they are rebuilt on next use)."""
        self._cache_dict().clear()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_map_cache", None)     # a worker process builds its own
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)


class cached(Generic[T]):
    """A read-only attribute computed on first use and kept in the owner's
    :meth:`MapCache.cache` under the attribute's name."""

    def __init__(self, fn: Callable[[Any], T]):
        self.fn = fn
        self.name = fn.__name__
        self.__doc__ = fn.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return obj.cache(self.name, lambda: self.fn(obj))
