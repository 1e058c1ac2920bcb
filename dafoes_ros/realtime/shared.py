"""Lock-free channels between a real-time process and its ROS process, in shared memory.

A real-time loop in a process of its own shares no GIL with the executor, so it needs its
inputs and outputs in shared memory (``multiprocessing.shared_memory``), without a lock that
a lower-priority process could hold while preempted (no priority inheritance across processes
on a POSIX semaphore):

* :class:`SharedSlot` — the newest value, single writer: a sequence lock. The writer makes the
  sequence odd, writes, makes it even; a reader retries while it is odd or changed.
* :class:`SharedRing` — a single-producer single-consumer queue of byte records: the producer
  writes a record, then advances ``head``; the consumer reads, then advances ``tail``. When the
  ring is full the producer drops and counts (it never waits).

Values are pickled (small tuples and dataclasses: microseconds). Counters are 8-byte aligned
words written with single stores; the ordering the two protocols rely on (data before the
counter that publishes it) is the store order of x86-64, the rig PC's architecture. The
creating side owns the block (:meth:`close` with ``unlink``); the other side attaches by name.
"""

from __future__ import annotations

import pickle
from multiprocessing import shared_memory
from typing import Any

import numpy as np

#: Reads of a :class:`SharedSlot` retried while the writer is mid-write.
READ_RETRIES = 100

_HEADER = 16  # two uint64 words


class _Block:
    def __init__(self, name: str | None, size: int) -> None:
        if name is None:
            self.shm = shared_memory.SharedMemory(create=True, size=size)
            self.owner = True
        else:
            self.shm = shared_memory.SharedMemory(name=name)
            self.owner = False
        self.name = self.shm.name

    def close(self) -> None:
        """Detach; the creating side also removes the block."""
        self.shm.close()
        if self.owner:
            self.shm.unlink()


class SharedSlot(_Block):
    """The newest pickled value, one writer, any readers (see the module docstring).

    Args:
        capacity: Largest pickled value (bytes).
        name: Attach to this block (None: create one).

    """

    def __init__(self, capacity: int, name: str | None = None) -> None:
        super().__init__(name, _HEADER + capacity)
        self.capacity = capacity
        self._words = np.ndarray((2,), dtype=np.uint64, buffer=self.shm.buf)  # sequence, length
        self._data = self.shm.buf[_HEADER : _HEADER + capacity]
        self._seen = 0

    def write(self, value: Any) -> None:
        """Replace the value (the single writer).

        Raises:
            ValueError: The pickled value does not fit the slot.

        """
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) > self.capacity:
            raise ValueError(f'shared slot {self.name}: {len(data)} bytes do not fit in {self.capacity}')
        words = self._words
        words[0] += 1  # odd: writing
        self._data[: len(data)] = data
        words[1] = len(data)
        words[0] += 1  # even: done

    def read(self) -> Any:
        """The newest value, or None before the first write or while a writer is stuck mid-write."""
        words = self._words
        for _ in range(READ_RETRIES):
            seq = int(words[0])
            if seq == 0:
                return None
            if seq % 2:
                continue
            data = bytes(self._data[: int(words[1])])
            if int(words[0]) == seq:
                return pickle.loads(data)
        return None

    @property
    def version(self) -> int:
        """Writes so far (changes with every write)."""
        return int(self._words[0]) // 2

    def close(self) -> None:
        """Release the views, then detach (and remove, on the creating side)."""
        del self._words
        self._data.release()
        super().close()


class SharedRing(_Block):
    """A single-producer single-consumer queue of pickled records (see the module docstring).

    Args:
        capacity: Records the ring holds.
        record_size: Largest pickled record (bytes).
        name: Attach to this block (None: create one).

    """

    def __init__(self, capacity: int, record_size: int, name: str | None = None) -> None:
        record_size = -(-record_size // 8) * 8  # every length word stays 8-byte aligned
        self.slot_size = 8 + record_size
        super().__init__(name, 3 * 8 + capacity * self.slot_size)
        self.capacity = capacity
        self.record_size = record_size
        self._words = np.ndarray((3,), dtype=np.uint64, buffer=self.shm.buf)  # head, tail, dropped
        self._lengths = np.ndarray(
            (capacity,), dtype=np.uint64, buffer=self.shm.buf, offset=24, strides=(self.slot_size,)
        )

    def put(self, value: Any) -> bool:
        """Queue ``value`` (the producer); False, counted in :attr:`dropped`, when full or too large."""
        words = self._words
        head = int(words[0])
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        if head - int(words[1]) >= self.capacity or len(data) > self.record_size:
            words[2] += 1
            return False
        index = head % self.capacity
        start = 24 + index * self.slot_size + 8
        self.shm.buf[start : start + len(data)] = data
        self._lengths[index] = len(data)
        words[0] = head + 1  # publishes the record
        return True

    def take_all(self) -> list[Any]:
        """Every queued record, oldest first (the consumer)."""
        words = self._words
        tail, head = int(words[1]), int(words[0])
        out = []
        for position in range(tail, head):
            index = position % self.capacity
            start = 24 + index * self.slot_size + 8
            out.append(pickle.loads(bytes(self.shm.buf[start : start + int(self._lengths[index])])))
        words[1] = head  # frees the records
        return out

    @property
    def dropped(self) -> int:
        """Records dropped because the ring was full (or a record too large)."""
        return int(self._words[2])

    @property
    def waiting(self) -> int:
        """Records queued and not taken yet."""
        return int(self._words[0]) - int(self._words[1])

    def close(self) -> None:
        """Release the views, then detach (and remove, on the creating side)."""
        del self._words, self._lengths
        super().close()
