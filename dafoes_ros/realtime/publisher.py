"""What the real-time loop hands back to the ROS side, without ever waiting for it.

As realtime_tools' ``RealtimePublisher``, but with a bounded queue instead of a single slot:
the loop appends one item per cycle; the ROS side (a timer of its executor, at the loop's rate:
nothing crosses threads but the queue) takes every queued item and publishes them in order, so
a late executor publishes a burst instead of losing cycles. When the queue is full (the ROS side
stalled for ``capacity`` cycles) the item is dropped and counted: the loop never blocks.
``collections.deque`` appends and pops are atomic in CPython, so no lock is taken.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar('T')


class RealtimeOutbox(Generic[T]):
    """A bounded queue from the loop to a non-real-time consumer (see the module docstring).

    Args:
        capacity: Items kept before new ones are dropped.

    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f'outbox capacity must be >= 1, got {capacity}')
        self._items: deque[T] = deque()
        self._capacity = capacity
        #: Items dropped because the consumer fell ``capacity`` items behind.
        self.dropped = 0
        #: Items handed over so far.
        self.sent = 0
        #: Most items ever waiting at once.
        self.high_water = 0

    def try_put(self, item: T) -> bool:
        """Queue ``item`` from the loop; False (counted in :attr:`dropped`) when full."""
        waiting = len(self._items)
        if waiting >= self._capacity:
            self.dropped += 1
            return False
        self._items.append(item)
        self.high_water = max(self.high_water, waiting + 1)
        return True

    def take_all(self) -> list[T]:
        """Every queued item, oldest first (the consumer's side)."""
        items: list[T] = []
        while self._items:
            items.append(self._items.popleft())
        self.sent += len(items)
        return items
