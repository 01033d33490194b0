"""A tiny least-recently-used map: every memo of the pipeline is one."""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Hashable


class LRU:
    """A tiny least-recently-used map; ``get_or_make`` is the only way in."""

    def __init__(self, size: int):
        self.size = size
        self.items: OrderedDict[Hashable, object] = OrderedDict()
        self.hits = self.misses = 0

    def get_or_make(self, key: Hashable, make: Callable[[], object]):
        if key in self.items:
            self.items.move_to_end(key)
            self.hits += 1
            return self.items[key]
        self.misses += 1
        value = self.items[key] = make()
        if len(self.items) > self.size:
            self.items.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self.items)
