"""The newest value of an input, handed from any thread to the real-time loop.

As realtime_tools' ``RealtimeBuffer``: a writer (a subscription callback on the executor)
replaces the value, the loop reads the newest one and never waits. In CPython, rebinding one
attribute to a new tuple is atomic, so a read sees a whole (value, stamp, writes) sample and no
lock is taken on either side.
"""

from __future__ import annotations

from typing import Generic, NamedTuple, TypeVar

T = TypeVar('T')


class Sample(NamedTuple, Generic[T]):
    """One written value: the value, when it was written (host clock, ns) and how many writes so far."""

    value: T
    stamp_ns: int
    writes: int


class RealtimeBuffer(Generic[T]):
    """A single slot: the last value written wins (see the module docstring)."""

    def __init__(self) -> None:
        self._sample: Sample[T] | None = None

    def write_from_non_rt(self, value: T, stamp_ns: int) -> None:
        """Replace the value (any thread); ``stamp_ns`` is when it was received."""
        writes = 1 if self._sample is None else self._sample.writes + 1
        self._sample = Sample(value, stamp_ns, writes)

    def read_from_rt(self) -> Sample[T] | None:
        """The newest sample, or None before the first write (never blocks)."""
        return self._sample
