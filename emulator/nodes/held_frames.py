"""Frames held back by a `frame_delay` rule until their release tick, in the order they were held.

One queue for the injector's gateway on a bus and for the offline runner, so both release a delayed
frame at the same tick and in the same order. Not thread-safe: the gateway holds its own lock.
"""

from __future__ import annotations

import heapq
import itertools
from typing import Generic, TypeVar

Item = TypeVar("Item")


class HeldFrames(Generic[Item]):
    """A min-heap on (release tick, arrival order)."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, Item]] = []
        self._order = itertools.count()

    def __len__(self) -> int:
        return len(self._heap)

    def hold(self, release_tick: int, item: Item) -> None:
        heapq.heappush(self._heap, (release_tick, next(self._order), item))

    def due(self, tick: int) -> list[Item]:
        """Remove and return every item whose release tick is <= `tick`, oldest release first."""
        out = []
        while self._heap and self._heap[0][0] <= tick:
            out.append(heapq.heappop(self._heap)[2])
        return out
