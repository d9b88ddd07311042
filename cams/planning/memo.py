"""The planner's answer caches: the latest few, by key, safe to share between threads.

The robots of a ``cams host`` are threads of one process, so they share these
caches; a key names what the answer depends on by content
(:attr:`cams.world.site.SiteMaps.fingerprint`), so robots that hold equal maps
share their answers.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class Recent(Generic[V]):
    """The ``size`` answers asked for last, each made once per key while it is kept."""

    def __init__(self, size: int):
        self.size = size
        self._kept: OrderedDict[Hashable, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, make: Callable[[], V]) -> V:
        """The kept answer for ``key``, else ``make()``'s, then kept."""
        with self._lock:
            if key in self._kept:
                self._kept.move_to_end(key)
                return self._kept[key]
        value = make()  # not under the lock: a thread that asks the same meanwhile makes it too
        with self._lock:
            self._kept[key] = value
            while len(self._kept) > self.size:
                self._kept.popitem(last=False)
        return value
