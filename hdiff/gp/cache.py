"""A byte-bounded LRU cache of conditioned precision factors.

K depends on the timings C, K_y, Qc, K0 and dt but never on the values Y, so the factor
of a conditioned precision is reused across every batch with the same timing
configuration: the paper's "precomputed gains" (Remark 1), e.g. the 45 KUKA bin pairs.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable

import numpy as np


class FactorCache:
    """LRU mapping ``key -> tuple of arrays``, evicting until ``max_bytes`` holds."""

    def __init__(self, max_bytes: int = 256 * 2**20):
        if max_bytes <= 0:
            raise ValueError(f"max_bytes must be > 0, got {max_bytes}; use e.g. 256 * 2**20.")
        self.max_bytes = int(max_bytes)
        self.nbytes = 0
        self.hits = 0
        self.misses = 0
        self._items: OrderedDict[Hashable, tuple[np.ndarray, ...]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._items)

    def get(self, key: Hashable) -> tuple[np.ndarray, ...] | None:
        item = self._items.get(key)
        if item is None:
            self.misses += 1
            return None
        self._items.move_to_end(key)
        self.hits += 1
        return item

    def put(self, key: Hashable, value: tuple[np.ndarray, ...]) -> None:
        size = sum(a.nbytes for a in value)
        if size > self.max_bytes or key in self._items:
            return
        self._items[key] = value
        self.nbytes += size
        while self.nbytes > self.max_bytes:
            _, old = self._items.popitem(last=False)
            self.nbytes -= sum(a.nbytes for a in old)

    def clear(self) -> None:
        self._items.clear()
        self.nbytes = 0


#: the process-wide cache used by :meth:`hdiff.gp.GPPrior.condition`
DEFAULT_CACHE = FactorCache()
