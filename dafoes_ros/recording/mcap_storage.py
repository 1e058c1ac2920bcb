"""One MCAP storage file of a rosbag2 bag, written with the maintained ``mcap`` writer.

The file is what rosbag2's MCAP plugin writes: profile ``ros2``, one schema per message type
(encoding ``ros2msg``), one channel per topic (message encoding ``cdr``, channel metadata
``offered_qos_profiles``), a ``rosbag2`` metadata record holding the serialized
``metadata.yaml`` at close, chunk and message indexes and a summary. Every chunk carries the
CRC-32 of its uncompressed records, the data section its own CRC in the data-end record, and
the summary its CRC in the footer, so a reader can tell a damaged file from a good one.

Chunks are closed here (not by the ``mcap`` writer) at about 1 MiB of records or when
:meth:`McapFileWriter.flush` is called, so the caller decides when data reaches the OS.

With ``pace_writeback`` each chunk handed to the OS is also put on disk at once
(:class:`WritebackPacer`), so the file never holds more than about two chunks of dirty pages:
left to the kernel, a recording of raw camera frames (37 MB/s) piles up dirty pages that
are then written in bursts that stall every process writing on the machine.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable, Mapping
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import cast

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinitionFormat

from dafoes_ros.errors import BagError

#: Chunk compressions a bag may use (``BagOptions.compression``).
COMPRESSIONS: dict[str, CompressionType] = {
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}
#: Uncompressed records per chunk before it is closed (rosbag2 and rosbags use 1 MiB too).
CHUNK_SIZE = 2**20
_MESSAGE_OVERHEAD = 9 + 22  # record head + channel, sequence, log and publish time


_M_TRIM_THRESHOLD = -1  # glibc mallopt parameters
_M_MMAP_THRESHOLD = -3
#: Heap the process keeps after freeing chunk buffers (glibc), see :func:`keep_chunk_memory`.
KEEP_HEAP_BYTES = 64 * 2**20


@cache
def keep_chunk_memory() -> bool:
    """Let glibc reuse freed chunk-sized buffers instead of unmapping and faulting them again.

    Each chunk passes through a few fresh 1 MiB buffers (the ``mcap`` writer's record
    builders); with glibc's defaults, freeing them hands the pages back to the kernel and the
    next chunk faults them in again, which halves the recorder's throughput next to camera
    frames of the same size. Raising the mmap and trim thresholds keeps up to
    :data:`KEEP_HEAP_BYTES` of freed heap in the process. Done once per process, on Linux
    with glibc only; returns whether it was done.
    """
    if not sys.platform.startswith('linux'):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    return bool(
        mallopt(_M_MMAP_THRESHOLD, KEEP_HEAP_BYTES // 4) and mallopt(_M_TRIM_THRESHOLD, KEEP_HEAP_BYTES)
    )


_SYNC_FILE_RANGE_WAIT_BEFORE = 1  # <linux/fs.h>
_SYNC_FILE_RANGE_WRITE = 2
_SYNC_FILE_RANGE_WAIT_AFTER = 4


@cache
def _sync_file_range() -> Callable[[int, int, int, int], int] | None:
    """glibc's ``sync_file_range`` (Python's ``os`` lacks it), or None off Linux/glibc."""
    if not sys.platform.startswith('linux'):
        return None
    try:
        function = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint]
    function.restype = ctypes.c_int
    return cast('Callable[[int, int, int, int], int]', function)


class WritebackPacer:
    """Puts each range of a file on disk as soon as it is written, and drops it from the cache.

    After each :meth:`written`, the new range starts writing to disk (``sync_file_range``
    ``WRITE``, which does not wait) and the range before it is waited for (``WAIT_BEFORE |
    WRITE | WAIT_AFTER``) and dropped from the page cache (``POSIX_FADV_DONTNEED``): at most
    the last two ranges are dirty or cached, and the wait falls on the writing thread only
    (ctypes releases the GIL). Without ``sync_file_range`` (not Linux) each range is
    ``fdatasync``-ed instead.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._started = 0  # end of the range whose writeback was started
        self._done = 0  # end of the range known to be on disk

    def written(self, end: int) -> None:
        """The file now ends at ``end``: start its new range, finish the previous one."""
        if end <= self._started:
            return
        sync = _sync_file_range()
        if sync is None:
            os.fdatasync(self._fd)
            self._drop(0, end)
            self._done = self._started = end
            return
        self._sync(sync, self._started, end - self._started, _SYNC_FILE_RANGE_WRITE)
        if self._started > self._done:
            wait = _SYNC_FILE_RANGE_WAIT_BEFORE | _SYNC_FILE_RANGE_WRITE | _SYNC_FILE_RANGE_WAIT_AFTER
            self._sync(sync, self._done, self._started - self._done, wait)
            self._drop(self._done, self._started - self._done)
        self._done, self._started = self._started, end

    def _sync(self, sync: Callable[[int, int, int, int], int], offset: int, size: int, flags: int) -> None:
        if sync(self._fd, offset, size, flags) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f'sync_file_range: {os.strerror(err)}')

    def _drop(self, offset: int, size: int) -> None:
        if hasattr(os, 'posix_fadvise'):
            os.posix_fadvise(self._fd, offset, size, os.POSIX_FADV_DONTNEED)


def _library() -> str:
    try:
        ours = version('dafoes_ros')
    except PackageNotFoundError:
        ours = 'unknown'
    return f'dafoes_ros-{ours}; {LIBRARY_IDENTIFIER}'


class McapFileWriter:
    """Writes one ``.mcap`` storage file (the file must not exist).

    Args:
        path: The file to create.
        compression: ``none``, ``zstd`` or ``lz4`` chunk compression.
        pace_writeback: Put each chunk on disk once written (:class:`WritebackPacer`).

    Raises:
        BagError: Unknown compression, or the file exists already.

    """

    def __init__(self, path: Path, compression: str = 'none', *, pace_writeback: bool = False) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}')
        self.path = path
        keep_chunk_memory()
        try:
            self.bio = path.open('xb')
        except FileExistsError:
            raise BagError(f'{path} exists already, not overwriting') from None
        self._writer = Writer(
            self.bio,
            chunk_size=2**62,  # chunks are closed by this class
            compression=COMPRESSIONS[compression],
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._pacer = WritebackPacer(self.bio.fileno()) if pace_writeback else None
        self._writer.start(profile='ros2', library=_library())
        self._schemas: dict[str, int] = {}
        self._channels: dict[int, int] = {}
        self._pending = 0
        #: Chunks written so far.
        self.chunks = 0

    def add_schema(self, connection: Connection) -> None:
        """Register the message type of ``connection`` (once per type)."""
        if connection.msgtype in self._schemas:
            return
        msgdef = connection.msgdef
        encoding = {MessageDefinitionFormat.MSG: 'ros2msg', MessageDefinitionFormat.IDL: 'ros2idl'}.get(
            msgdef.format, ''
        )
        self._schemas[connection.msgtype] = self._writer.register_schema(
            connection.msgtype, encoding, msgdef.data.encode()
        )

    def add_channel(self, connection: Connection, qos_text: str) -> None:
        """Register the topic of ``connection`` (its schema first, if new)."""
        self.add_schema(connection)
        ext = cast('ConnectionExtRosbag2', connection.ext)
        self._channels[connection.id] = self._writer.register_channel(
            connection.topic,
            ext.serialization_format,
            self._schemas[connection.msgtype],
            {'offered_qos_profiles': qos_text},
        )

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write a metadata record (after the chunk in progress, if any)."""
        self._writer.add_metadata(name, dict(values))

    def write(self, connection: Connection, timestamp_ns: int, data: bytes | memoryview) -> bool:
        """Append one message to the chunk in progress; return whether a full chunk was written."""
        channel = self._channels[connection.id]
        self._writer.add_message(channel, timestamp_ns, data, timestamp_ns)  # type: ignore[arg-type]  # any buffer
        self._pending += _MESSAGE_OVERHEAD + len(data)
        if self._pending > CHUNK_SIZE:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Write the chunk in progress (if it holds messages) and hand the file to the OS."""
        if self._pending:
            self.chunks += 1
        self._writer.flush()
        self._pending = 0
        if self._pacer is not None:
            self._pacer.written(self.bio.tell())

    def close(self, info_text: str) -> None:
        """Write the last chunk, the ``rosbag2`` metadata record, the summary; close the file."""
        self.flush()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': info_text})
        self._writer.finish()
        self.bio.close()

    def abort(self) -> None:
        """Write the chunk in progress and close without a summary, as a crash leaves the file."""
        self.flush()
        self.bio.close()
