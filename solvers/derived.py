"""Values derived from one robot object and kept with it.

A kinematic or collision model is immutable once built, so what is computed from it alone -- an
arm's pose grid, compiled per-frame functions, a clearance engine per joint order -- can be
computed once and kept on the object itself (:meth:`Derived.derived`). Nothing is kept in a
module: two models never share an entry, and an entry goes when its model goes.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from typing import TypeVar

T = TypeVar("T")


class Derived:
    """Mixin: :meth:`derived` keeps values computed from ``self`` under a key."""

    def derived(self, key: Hashable, build: Callable[[], T]) -> T:
        """The value kept under ``key`` (everything besides ``self`` it depends on), built by
        ``build()`` the first time. Thread-safe: one build per key, even from several threads."""
        store = self.__dict__.get("_derived")
        if store is None:
            store = self.__dict__.setdefault("_derived", ({}, threading.RLock()))
        values, lock = store
        try:
            return values[key]
        except KeyError:
            pass
        with lock:
            if key not in values:
                values[key] = build()
            return values[key]

    def forget_derived(self) -> None:
        """Drop every derived value (a copy with other properties must not inherit them)."""
        self.__dict__.pop("_derived", None)


__all__ = ["Derived"]
