"""One storage file of a bag, written through rosbags' rosbag2 storage plugins.

MCAP files are written by :class:`~dafoes_ros.recording.mcap_storage.McapFileWriter` (the
``mcap`` library's writer: chunk CRCs, optional zstd or lz4 chunk compression), sqlite3 files
by rosbags' plugin. Chunks of about 1 MiB are built in memory and each finished chunk is
appended to the file at once; the summary (and ``metadata.yaml``) is written only at close.
:class:`StorageFile` also closes the pending chunk every ``chunk_interval_s`` seconds of wall
time, so a process killed with SIGKILL leaves on disk every message up to its last chunk (at
most ``chunk_interval_s`` seconds, or 1 MiB, are lost). Such a bag is readable as it is
(:class:`~dafoes_ros.recording.bag_reader.BagReader` indexes it in memory) and
``dafoes bag repair`` writes a complete copy of it. For sqlite3 the same interval commits the
open transaction. With ``pace_writeback`` (MCAP) every chunk is put on disk as soon as it is
written instead of when the kernel gets to it (see :mod:`.mcap_storage`).

Each file also holds the session metadata (in MCAP, a metadata record ``dafoes_session``
ahead of the first chunk; in sqlite3, a table of that name), so a killed recording keeps it
even though its ``metadata.yaml`` is never written.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from dafoes_ros.errors import BagError
from dafoes_ros.recording.mcap_storage import COMPRESSIONS, McapFileWriter
from dafoes_ros.recording.metadata import STORAGE_SUFFIXES, VERSION, FileInfo

#: Name of the MCAP metadata record (and sqlite3 table) carrying the session metadata.
SESSION_RECORD = 'dafoes_session'


class _Target:
    """The bag folder as rosbags' storage plugins see it.

    The plugins open ``path / f'{path.name}{suffix}'``; this names the file ``stem`` inside
    ``folder`` instead, which gives rosbag2's split file names ``<bag>/<bag>_<n>.mcap``.
    """

    def __init__(self, folder: Path, stem: str) -> None:
        self.folder = folder
        self.name = stem

    def __truediv__(self, other: str) -> Path:
        return self.folder / other


def storage_path(folder: Path, stem: str, storage: str) -> Path:
    """Path of the storage file ``stem`` of ``storage`` kind in the bag ``folder``."""
    if storage not in STORAGE_SUFFIXES:
        raise BagError(f'unknown storage {storage!r}; expected one of {sorted(STORAGE_SUFFIXES)}')
    return folder / f'{stem}{STORAGE_SUFFIXES[storage]}'


class StorageFile:
    """One ``.mcap`` or ``.db3`` file of a bag, open for writing.

    Args:
        folder: The bag folder (exists).
        stem: File name without suffix, e.g. ``session_0``.
        storage: ``mcap`` or ``sqlite3``.
        chunk_interval_s: Close the MCAP chunk (commit, for sqlite3) at least this often;
            ``0`` leaves it to the 1 MiB chunk size.
        compression: MCAP chunk compression, ``none``, ``zstd`` or ``lz4`` (sqlite3: ``none``).
        pace_writeback: MCAP: put each chunk on disk once written; sqlite3 ignores it (its
            commits are synced by SQLite).
        clock: Monotonic wall clock in seconds (tests inject one).

    Raises:
        BagError: Unknown storage or compression, or the file exists already.

    """

    def __init__(
        self,
        folder: Path,
        stem: str,
        storage: str,
        *,
        chunk_interval_s: float = 1.0,
        compression: str = 'none',
        pace_writeback: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = storage_path(folder, stem, storage)
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}')
        if storage != 'mcap' and compression != 'none':
            raise BagError(f'compression {compression!r} needs mcap storage, not {storage}')
        if self.path.exists():
            raise BagError(f'{self.path} exists already, not overwriting')
        self.info = FileInfo(self.path.name)
        self.bytes_written = 0
        self._plugin: McapFileWriter | Sqlite3Writer
        if storage == 'mcap':
            self._plugin = McapFileWriter(self.path, compression, pace_writeback=pace_writeback)
        else:
            target: Any = _Target(folder, stem)  # stands in for the Path the plugin expects
            self._plugin = Sqlite3Writer(target, CompressionMode.NONE)
        self._types: set[str] = set()
        self._interval = chunk_interval_s
        self._clock = clock
        self._last_flush = clock()

    def write_session(self, custom_data: Mapping[str, str]) -> None:
        """Store ``custom_data`` in the file itself (an MCAP metadata record, a sqlite3 table)."""
        if isinstance(self._plugin, Sqlite3Writer):
            self._plugin.cursor.execute(
                f'CREATE TABLE {SESSION_RECORD}(key TEXT PRIMARY KEY, value TEXT NOT NULL)'
            )
            self._plugin.cursor.executemany(f'INSERT INTO {SESSION_RECORD} VALUES(?, ?)', custom_data.items())
            return
        self._plugin.add_metadata(SESSION_RECORD, custom_data)

    def add_connection(self, connection: Connection, qos_text: str) -> None:
        """Register ``connection`` (its schema once per message type)."""
        if isinstance(self._plugin, McapFileWriter):
            self._plugin.add_channel(connection, qos_text)
            return
        if connection.msgtype not in self._types:
            self._plugin.add_msgtype(connection)
            self._types.add(connection.msgtype)
        self._plugin.add_connection(connection, qos_text)

    def write(self, connection: Connection, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message."""
        chunk_written = self._plugin.write(connection, timestamp_ns, data)
        self.info.add((connection.topic, connection.msgtype), timestamp_ns)
        self.bytes_written += len(data)
        if chunk_written:
            self._last_flush = self._clock()  # a full chunk went to the OS
        elif self._interval > 0 and self._clock() - self._last_flush >= self._interval:
            self.flush()

    def flush(self) -> None:
        """Put every message written so far on disk (close the chunk, or commit)."""
        if isinstance(self._plugin, McapFileWriter):
            self._plugin.flush()
        else:
            self._plugin.conn.commit()
        self._last_flush = self._clock()

    def close(self, info_text: str) -> FileInfo:
        """Write the summary (MCAP) or commit (sqlite3) and close; ``info_text`` is stored inside."""
        if isinstance(self._plugin, McapFileWriter):
            self._plugin.close(info_text)
        else:
            self._plugin.close(VERSION, info_text)
        return self.info

    def abort(self) -> None:
        """Keep what was written, close without a summary (as a crash leaves the file)."""
        self.flush()
        self._plugin.abort()
