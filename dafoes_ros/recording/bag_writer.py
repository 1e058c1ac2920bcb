"""Session bags: rosbag2 layout, ``metadata.yaml`` v9, MCAP by default, split like rosbag2.

A bag is a folder ``<name>/`` holding ``metadata.yaml`` and numbered storage files
``<name>_0.mcap``, ``<name>_1.mcap``, ... — the layout ``ros2 bag record --max-bag-size``
and ``--max-bag-duration`` produce, which ``ros2 bag play``, rosbags' ``AnyReader`` and
this project's converter read as one bag. A new file starts when the current one holds
``max_bag_size`` payload bytes or spans ``max_bag_duration_s`` seconds of message time.
``metadata.yaml`` is rewritten each time a file is finished, so a crash loses at most the
file being written, and that one only after its last chunk (see :mod:`.storage`).

Session metadata (:data:`~dafoes_ros.formats.scene.SESSION_KEYS`) goes into
``custom_data`` together with the recorder's version and the start time.

A live recorder writes through :class:`QueuedWriter`: a bounded queue per topic that a
thread of its own writes to the bag, so the subscriptions never wait for the disk, and
whatever does not fit is counted (``custom_data`` ``recorder.dropped.<topic>``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType

import yaml
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
    Qos,
)
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore

from dafoes_ros.errors import BagError
from dafoes_ros.formats.scene import SESSION_KEYS
from dafoes_ros.msgs import typestore as project_typestore
from dafoes_ros.recording.mcap_storage import COMPRESSIONS
from dafoes_ros.recording.metadata import STORAGE_SUFFIXES, FileInfo, bag_info, dump_info, write_metadata
from dafoes_ros.recording.storage import StorageFile

#: ``custom_data`` keys the writer adds to the session metadata.
RECORDER_VERSION_KEY = 'dafoes.recorder_version'
START_TIME_KEY = 'dafoes.start_time'
#: Prefix of the ``custom_data`` keys of :meth:`QueuedWriter.custom_data` (``recorder.lost./rig/state``).
COUNTERS_PREFIX = 'recorder.'


@dataclass(frozen=True)
class BagOptions:
    """How a bag is stored and split.

    Attributes:
        storage: ``mcap`` (default) or ``sqlite3``.
        max_bag_size: Payload bytes per storage file before a new one starts; 0: no limit.
        max_bag_duration_s: Message-time span per storage file; 0: no limit.
        chunk_interval_s: Longest wall time a message waits in memory before reaching disk.
        compression: MCAP chunk compression: ``none`` (default), ``zstd`` or ``lz4``; chunks
            carry CRCs either way. sqlite3 storage takes ``none`` only.
        pace_writeback: MCAP: put each chunk on disk as soon as it is written, so dirty pages
            never pile up (:class:`~dafoes_ros.recording.mcap_storage.WritebackPacer`).

    """

    storage: str = 'mcap'
    max_bag_size: int = 0
    max_bag_duration_s: float = 0.0
    chunk_interval_s: float = 1.0
    compression: str = 'none'
    pace_writeback: bool = False

    def __post_init__(self) -> None:
        if self.storage not in STORAGE_SUFFIXES:
            raise BagError(f'storage must be one of {sorted(STORAGE_SUFFIXES)}, got {self.storage!r}')
        if self.compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {sorted(COMPRESSIONS)}, got {self.compression!r}')
        if self.storage != 'mcap' and self.compression != 'none':
            raise BagError(f'compression {self.compression!r} needs mcap storage, not {self.storage}')
        for name in ('max_bag_size', 'max_bag_duration_s', 'chunk_interval_s'):
            if getattr(self, name) < 0:
                raise BagError(f'{name} must be >= 0, got {getattr(self, name)!r}')


def recorder_version() -> str:
    """Version of the installed ``dafoes_ros`` distribution (``unknown`` from a bare checkout)."""
    try:
        return version('dafoes_ros')
    except PackageNotFoundError:
        return 'unknown'


def session_custom_data(session: Mapping[str, str], start_ns: int) -> dict[str, str]:
    """``custom_data`` of a session: the session fields, recorder version and start time.

    Raises:
        BagError: A key is not one of ``SESSION_KEYS`` or a value is not a string.

    """
    unknown = sorted(set(session) - set(SESSION_KEYS))
    if unknown:
        raise BagError(f'unknown session metadata key(s) {unknown}; expected {list(SESSION_KEYS)}')
    for key, value in session.items():
        if not isinstance(value, str):
            raise BagError(f'session metadata {key!r} must be a string, got {value!r}')
    start = datetime.fromtimestamp(start_ns / 1e9, tz=UTC).isoformat()
    return {
        **{key: session.get(key, '') for key in SESSION_KEYS},
        RECORDER_VERSION_KEY: recorder_version(),
        START_TIME_KEY: start,
    }


def message_definition(store: Typestore, msgtype: str) -> tuple[MessageDefinition, str]:
    """The ros2msg definition and RIHS01 hash of ``msgtype`` in ``store``.

    Raises:
        BagError: ``msgtype`` is not in the typestore.

    """
    if msgtype not in store.fielddefs:
        raise BagError(f'message type {msgtype!r} is not in the typestore')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return MessageDefinition(MessageDefinitionFormat.MSG, text), store.hash_rihs01(msgtype)


class BagWriter:
    """Writes one session bag; use as a context manager or call :meth:`open` and :meth:`close`.

    Args:
        path: The bag folder to create (must not exist).
        options: Storage and split settings.
        custom_data: String map for ``metadata.yaml`` ``custom_data`` (see
            :func:`session_custom_data`).
        typestore: Where message definitions come from (default: the project's).
        clock: Monotonic wall clock for the chunk interval (tests inject one).

    """

    def __init__(
        self,
        path: Path | str,
        *,
        options: BagOptions | None = None,
        custom_data: Mapping[str, str] | None = None,
        typestore: Typestore | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.options = options or BagOptions()
        self.custom_data = dict(custom_data or {})
        self.connections: list[Connection] = []
        self.files: list[FileInfo] = []
        self._store = typestore or project_typestore()
        self._clock = clock
        self._qos: dict[int, str] = {}
        self._current: StorageFile | None = None
        self._closed = False

    # -- lifecycle ---------------------------------------------------------------------
    def open(self) -> BagWriter:
        """Create the bag folder and its first storage file.

        Raises:
            BagError: The folder exists already or cannot be created.

        """
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagError(f'{self.path} exists already, not overwriting') from None
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create bag folder: {exc.strerror}') from None
        self._start_file()
        return self

    def close(self) -> Path:
        """Finish the current file and write ``metadata.yaml``; return the bag folder."""
        if self._closed:
            return self.path
        self._closed = True
        if self._current is not None:
            self._finish_file()
        write_metadata(self.path, self.info())
        return self.path

    def abort(self) -> None:
        """Put what was written on disk and stop, as a crash would (no summary, no metadata)."""
        self._closed = True
        if self._current is not None:
            self._current.abort()
            self._current = None

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- content -----------------------------------------------------------------------
    def add_connection(
        self,
        topic: str,
        msgtype: str,
        *,
        msgdef: MessageDefinition | None = None,
        digest: str | None = None,
        qos: Sequence[Qos] = (),
    ) -> Connection:
        """Register ``topic`` of ``msgtype``; definition and hash from the typestore unless given.

        Raises:
            BagError: Bag not open, topic registered twice, or type unknown.

        """
        current = self._require_open()
        if any(c.topic == topic for c in self.connections):
            raise BagError(f'{self.path}: topic {topic!r} registered twice')
        if msgdef is None or digest is None:
            msgdef, digest = message_definition(self._store, msgtype)
        conn = Connection(
            id=len(self.connections) + 1,
            topic=topic,
            msgtype=msgtype,
            msgdef=msgdef,
            digest=digest,
            msgcount=0,
            ext=ConnectionExtRosbag2(serialization_format='cdr', offered_qos_profiles=list(qos)),
            owner=self,
        )
        self.connections.append(conn)
        self._qos[conn.id] = _qos_text(qos)
        current.add_connection(conn, self._qos[conn.id])
        return conn

    def write(self, connection: Connection, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one CDR-serialized message received at ``timestamp_ns``; split when due.

        Raises:
            BagError: Bag not open, or ``connection`` is not one of this bag's.

        """
        current = self._require_open()
        if connection.owner is not self:
            raise BagError(f'{self.path}: connection for {connection.topic!r} belongs to another bag')
        if self._split_due(current, timestamp_ns, len(data)):
            self._finish_file()
            write_metadata(self.path, self.info())
            current = self._start_file()
        current.write(connection, timestamp_ns, data)

    def flush(self) -> None:
        """Put every message written so far on disk."""
        if self._current is not None:
            self._current.flush()

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        out = {c.topic: 0 for c in self.connections}
        for info in self._all_files():
            for (topic, _), count in info.counts.items():
                out[topic] += count
        return out

    def info(self) -> dict[str, object]:
        """The ``metadata.yaml`` content for what was written so far."""
        return bag_info(self.options.storage, self.connections, self._all_files(), self.custom_data)

    # -- internals ---------------------------------------------------------------------
    def _require_open(self) -> StorageFile:
        if self._closed or self._current is None:
            raise BagError(f'{self.path}: bag is not open for writing')
        return self._current

    def _all_files(self) -> list[FileInfo]:
        return [*self.files, *([self._current.info] if self._current else [])]

    def _split_due(self, current: StorageFile, timestamp_ns: int, size: int) -> bool:
        info = current.info
        if not info.counts:
            return False
        opts = self.options
        too_big = opts.max_bag_size > 0 and current.bytes_written + size > opts.max_bag_size
        too_long = (
            opts.max_bag_duration_s > 0 and timestamp_ns - info.start_ns >= opts.max_bag_duration_s * 1e9
        )
        return too_big or too_long

    def _start_file(self) -> StorageFile:
        stem = f'{self.path.name}_{len(self.files)}'
        current = StorageFile(
            self.path,
            stem,
            self.options.storage,
            chunk_interval_s=self.options.chunk_interval_s,
            compression=self.options.compression,
            pace_writeback=self.options.pace_writeback,
            clock=self._clock,
        )
        current.write_session(self.custom_data)
        for conn in self.connections:
            current.add_connection(conn, self._qos[conn.id])
        current.flush()
        self._current = current
        return current

    def _finish_file(self) -> None:
        current = self._current
        if current is None:
            return
        self._current = None
        info = bag_info(self.options.storage, self.connections, [current.info], self.custom_data)
        self.files.append(current.close(dump_info(info)))


@dataclass
class TopicCounters:
    """What became of one topic's messages on their way to the bag.

    Attributes:
        received: Messages offered to the queue (:meth:`QueuedWriter.put`).
        written: Messages written to the bag.
        dropped: Messages refused: the topic's queue was full, or writing had stopped.
        lost: Messages the transport lost before they were received (:meth:`QueuedWriter.count_lost`).

    """

    received: int = 0
    written: int = 0
    dropped: int = 0
    lost: int = 0


class QueuedWriter:
    """Feeds a :class:`BagWriter` through a bounded queue that a thread of its own writes.

    :meth:`put` never waits for the disk: it appends the message to one FIFO holding at
    most ``capacity[topic]`` messages of each topic, and counts what does not fit as
    dropped. The writer thread (not a daemon: :meth:`close` joins it) opens the bag, writes
    the queue in arrival order, puts the pending chunk on disk after ``chunk_interval_s``
    without messages, and closes the bag: the storage is used by one thread only (sqlite3
    requires it). With ``thread=False`` the caller's thread does all of it, and nothing is
    written until :meth:`write_queued` (deterministic, for a simulated clock). At close,
    everything queued is written and the counters go to the bag's ``custom_data``.

    Args:
        writer: The bag, not open yet.
        types: Message type of each topic (one connection each).
        capacity: Most messages of each topic queued at once.
        thread: Write on a thread of its own.
        logger: Where a failure of the writer thread is reported.

    Raises:
        BagError: ``types`` and ``capacity`` name different topics.

    """

    def __init__(
        self,
        writer: BagWriter,
        types: Mapping[str, str],
        capacity: Mapping[str, int],
        *,
        thread: bool = True,
        logger: logging.Logger | None = None,
    ) -> None:
        if set(types) != set(capacity):
            raise BagError(
                f'{writer.path}: topics {sorted(types)} typed, {sorted(capacity)} given a capacity'
            )
        self.writer = writer
        self.counters = {topic: TopicCounters() for topic in types}
        #: Most messages, and bytes, queued at once so far.
        self.high_water = 0
        self.high_water_bytes = 0
        #: What stopped the writing (every later message is dropped).
        self.failure: Exception | None = None
        self._types = dict(types)
        self._capacity = dict(capacity)
        self._queued = dict.fromkeys(types, 0)
        self._items: deque[tuple[str, int, bytes]] = deque()
        self._bytes = 0
        self._closing = False
        self._ready = threading.Condition()
        self._opened = threading.Event()
        self._open_error: Exception | None = None
        self._connections: dict[str, Connection] = {}
        self._logger = logger or logging.getLogger(__name__)
        self._thread = (
            threading.Thread(target=self._run, name=f'bag-writer {writer.path.name}', daemon=False)
            if thread
            else None
        )

    def start(self) -> QueuedWriter:
        """Open the bag with its connections (on the writer thread, if any) and start writing.

        Raises:
            BagError: The bag cannot be opened (see :meth:`BagWriter.open`).

        """
        if self._thread is None:
            self._open()
            self._opened.set()
            return self
        self._thread.start()
        self._opened.wait()
        if self._open_error is not None:
            self._thread.join()
            raise self._open_error
        return self

    def put(self, topic: str, timestamp_ns: int, data: bytes) -> bool:
        """Queue one message received at ``timestamp_ns``; False when it was dropped instead."""
        counters = self.counters[topic]
        counters.received += 1
        with self._ready:
            if self._closing or self.failure is not None or self._queued[topic] >= self._capacity[topic]:
                counters.dropped += 1
                return False
            self._items.append((topic, timestamp_ns, data))
            self._queued[topic] += 1
            self._bytes += len(data)
            self.high_water = max(self.high_water, len(self._items))
            self.high_water_bytes = max(self.high_water_bytes, self._bytes)
            self._ready.notify()
        return True

    def count_lost(self, topic: str, count: int) -> None:
        """Count ``count`` messages of ``topic`` lost before they were received."""
        self.counters[topic].lost += count

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {topic: c.written for topic, c in self.counters.items()}

    def losses(self) -> int:
        """Messages dropped or lost so far, all topics."""
        return sum(c.dropped + c.lost for c in self.counters.values())

    def custom_data(self) -> dict[str, str]:
        """The counters as ``custom_data``: ``recorder.<counter>.<topic>`` and the high-water marks."""
        out = {
            f'{COUNTERS_PREFIX}{name}.{topic}': str(value)
            for topic, counters in self.counters.items()
            for name, value in asdict(counters).items()
        }
        out[f'{COUNTERS_PREFIX}queue_high_water'] = str(self.high_water)
        out[f'{COUNTERS_PREFIX}queue_high_water_bytes'] = str(self.high_water_bytes)
        return out

    def write_queued(self) -> int:
        """Write every queued message now; return how many (``thread=False`` only).

        Raises:
            BagError: The queue has a writer thread (it alone writes).

        """
        if self._thread is not None:
            raise BagError(f'{self.writer.path}: the queue is written by its own thread')
        return self._write_batch()

    def close(self) -> Path:
        """Write everything queued, close the bag with the counters, stop the thread; return the bag.

        Raises:
            BagError: Writing failed (the bag is closed as far as it could be).

        """
        with self._ready:
            self._closing = True
            self._ready.notify()
        if self._thread is None:
            if self._opened.is_set():  # started
                self._finish()
        elif self._thread.is_alive():
            self._thread.join()
        if self.failure is not None:
            raise BagError(f'{self.writer.path}: writing stopped: {self.failure}') from self.failure
        return self.writer.path

    def _open(self) -> None:
        self.writer.open()
        for topic, msgtype in self._types.items():
            self._connections[topic] = self.writer.add_connection(topic, msgtype)

    def _write_batch(self) -> int:
        with self._ready:
            batch, self._items = self._items, deque()
            self._queued = dict.fromkeys(self._queued, 0)
            self._bytes = 0
        count = len(batch)
        try:
            while batch:
                topic, timestamp_ns, data = batch[0]
                self.writer.write(self._connections[topic], timestamp_ns, data)
                batch.popleft()
                self.counters[topic].written += 1
        finally:
            with self._ready:
                for topic, _, _ in batch:  # not written: writing failed
                    self.counters[topic].dropped += 1
        return count

    def _finish(self) -> None:
        """Write what is left (unless writing failed) and close the bag with the counters."""
        if self.failure is None:
            try:
                self._write_batch()
            except Exception as exc:
                self.failure = exc
        with self._ready:
            for topic, _, _ in self._items:  # left by a failure
                self.counters[topic].dropped += 1
            self._items.clear()
        self.writer.custom_data.update(self.custom_data())
        try:
            self.writer.close()
        except Exception as exc:
            self.failure = self.failure or exc

    def _run(self) -> None:
        try:
            self._open()
        except Exception as exc:
            self._open_error = exc
            return
        finally:
            self._opened.set()
        interval = self.writer.options.chunk_interval_s or None
        try:
            while True:
                with self._ready:
                    if not self._items and not self._closing:
                        self._ready.wait(interval)
                    closing = self._closing
                if closing:
                    break
                if not self._write_batch() and interval:
                    self.writer.flush()  # idle a whole interval: the pending chunk goes to disk
        except Exception as exc:  # disk full, I/O error: stop writing, keep counting
            self.failure = exc
            self._logger.error('%s: writing stopped, dropping what follows: %s', self.writer.path, exc)
            with self._ready:
                self._ready.wait_for(lambda: self._closing)
        self._finish()


def _qos_text(qos: Sequence[Qos]) -> str:
    """QoS profiles as rosbag2 stores them in a storage file (YAML text)."""
    return yaml.safe_dump(dump_qos_v9(list(qos)), default_flow_style=False).strip()
