"""An index of one MCAP file built in memory, and chunk reading that checks every CRC.

A complete file (footer and closing magic) is indexed from its summary, after the summary's
own CRC is checked. A file without a usable summary — a recording killed before closing,
a file cut short, a summary that fails its CRC — is indexed by walking its records: every
complete chunk is decompressed and checked once, and the walk stops at the first record
that is not whole on disk. Nothing is ever written to the file.

:meth:`McapIndex.load_chunk` reads one chunk and raises :class:`ChunkError` when it does not
match its CRC (or its size, or cannot be parsed); callers turn that into a
:class:`CorruptChunk` naming the file and the chunk's time range.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from isal.isal_zlib import crc32  # zlib's CRC-32, about 7x faster (ISA-L): every chunk is checked
from mcap.data_stream import ReadDataStream
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader, breakup_chunk

from dafoes_ros.errors import BagError
from dafoes_ros.recording.mcap_scan import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
)

_HEAD = struct.Struct('<BQ')
_FOOTER_RECORD = _HEAD.size + 20


class ChunkError(Exception):
    """A chunk does not match its CRC or size, or its records cannot be parsed."""


@dataclass(frozen=True)
class ChunkRef:
    """Where one chunk lies in its file, and what it holds.

    Attributes:
        offset: File offset of the chunk record.
        length: Length of the whole record (head included).
        start_ns: Log time of its first message.
        end_ns: Log time of its last message.
        messages: Messages in it, from its message index (``None`` when unknown).

    """

    offset: int
    length: int
    start_ns: int
    end_ns: int
    messages: int | None = None


@dataclass(frozen=True)
class CorruptChunk:
    """A chunk that failed its check; what was lost when it is skipped.

    Attributes:
        bag: The bag (folder or file) as given.
        file: The storage file holding the chunk.
        offset: File offset of the chunk record.
        start_ns: Log time of the chunk's first message.
        end_ns: Log time of the chunk's last message.
        messages: Messages in the chunk per its message index (``None`` when unknown).
        reason: What is wrong (CRC mismatch, size, parse error).

    """

    bag: Path
    file: Path
    offset: int
    start_ns: int
    end_ns: int
    messages: int | None
    reason: str

    def describe(self) -> str:
        """One line naming the bag, file, chunk offset, time range and message count."""
        count = 'unknown number of' if self.messages is None else str(self.messages)
        return (
            f'{self.bag}: corrupt chunk in {self.file.name} at byte {self.offset} '
            f'(messages received {self.start_ns} to {self.end_ns} ns, {count} messages): {self.reason}'
        )


@dataclass
class McapIndex:
    """What one MCAP file holds, from its summary or from a walk over its records.

    Attributes:
        path: The file.
        complete: The file ends with a footer and the closing magic.
        from_summary: Indexed from the summary (else by walking the records).
        schemas: Schema records by id.
        channels: Channel records by id.
        chunks: Every complete chunk, in file order.
        counts: Messages per channel id (in chunks not known to be corrupt).
        metadata: Metadata records by name.
        problems: Damage found while indexing (one sentence each).
        bad: Chunks found corrupt while indexing, by offset, with the reason.
        unchecked_chunks: Chunks written without a CRC (corruption there cannot be seen).

    """

    path: Path
    complete: bool = False
    from_summary: bool = False
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    bad: dict[int, str] = field(default_factory=dict)
    unchecked_chunks: int = 0

    @classmethod
    def build(cls, path: Path) -> McapIndex:
        """Index the MCAP file ``path`` (read only).

        Raises:
            BagError: Not an MCAP file, or it cannot be read.

        """
        index = cls(Path(path))
        try:
            with index.path.open('rb') as bio:
                magic = bio.read(len(MAGIC))
                if magic != MAGIC:
                    if MAGIC.startswith(magic):
                        index.problems.append(f'{index.path.name}: truncated before its first record (empty)')
                        return index
                    raise BagError(f'{index.path}: not an MCAP file (bad magic)')
                size = bio.seek(0, 2)
                footer = _footer(bio, size)
                index.complete = footer is not None
                if footer is not None and index._from_summary(bio, size, footer):
                    return index
                index._walk(bio)
        except OSError as exc:
            raise BagError(f'{path}: cannot read: {exc.strerror}') from None
        if not index.complete:
            index.problems.append(
                f'{index.path.name}: truncated MCAP file (no summary or footer); read up to its last '
                f'complete chunk ({len(index.chunks)} chunks, {sum(index.counts.values())} messages)'
            )
        return index

    # -- indexing ------------------------------------------------------------------------
    def _from_summary(self, bio: BinaryIO, size: int, footer: Footer) -> bool:
        """Index from the summary; ``False`` (and a problem noted) when it cannot be used."""
        name = self.path.name
        if footer.summary_start == 0:
            self.problems.append(f'{name}: complete but has no summary; indexed by reading every chunk')
            return False
        end = size - len(MAGIC) - _FOOTER_RECORD
        bio.seek(footer.summary_start)
        data = bio.read(end - footer.summary_start)
        if footer.summary_crc:
            prefix = struct.pack('<BQQQ', OP_FOOTER, 20, footer.summary_start, footer.summary_offset_start)
            if crc32(prefix, crc32(data)) != footer.summary_crc:
                self.problems.append(f'{name}: summary fails its CRC; indexed by reading every chunk')
                return False
        stats: Statistics | None = None
        chunk_indexes: list[ChunkIndex] = []
        meta: list[MetadataIndex] = []
        bio.seek(end)
        try:  # the stream reader ends at the footer and the closing magic
            for record in StreamReader(BytesIO(data + bio.read()), skip_magic=True).records:
                if isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, ChunkIndex):
                    chunk_indexes.append(record)
                elif isinstance(record, Statistics):
                    stats = record
                elif isinstance(record, MetadataIndex):
                    meta.append(record)
        except Exception as exc:  # the mcap parser raises plain errors on malformed records
            self.problems.append(f'{name}: summary cannot be parsed ({exc}); indexed by reading every chunk')
            self.schemas.clear()
            self.channels.clear()
            return False
        if stats is None or (stats.message_count and not (chunk_indexes and self.channels)):
            self.schemas.clear()
            self.channels.clear()
            return False  # no statistics or no chunk index: walk the file (not damage)
        for ci in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset):
            offsets = sorted(ci.message_index_offsets.values())
            self.chunks.append(
                ChunkRef(
                    ci.chunk_start_offset,
                    ci.chunk_length,
                    ci.message_start_time,
                    ci.message_end_time,
                    _indexed_count(bio, offsets[0], ci.message_index_length) if offsets else 0,
                )
            )
        self.counts = {cid: n for cid, n in stats.channel_message_counts.items() if n}
        for entry in meta:
            bio.seek(entry.offset + _HEAD.size)
            try:
                record = Metadata.read(ReadDataStream(BytesIO(bio.read(entry.length - _HEAD.size))))
            except Exception:  # a damaged metadata record is reported, not fatal
                self.problems.append(f'{name}: metadata record {entry.name!r} cannot be parsed')
                continue
            self.metadata[record.name] = dict(record.metadata)
        self.from_summary = True
        return True

    def _walk(self, bio: BinaryIO) -> None:
        """Index by reading every top-level record; stop at the first one cut short."""
        bio.seek(len(MAGIC))
        last: ChunkRef | None = None
        counted: dict[int, int] = {}
        while True:
            offset = bio.tell()
            head = bio.read(_HEAD.size)
            if len(head) < _HEAD.size:
                break
            opcode, length = _HEAD.unpack(head)
            if opcode in (OP_FOOTER, OP_DATA_END):
                break
            body = bio.read(length)
            if len(body) < length:
                break  # cut in the middle of this record
            if opcode == OP_MESSAGE_INDEX and last is not None:
                count = len(body) - 6
                counted[last.offset] = counted.get(last.offset, 0) + max(count, 0) // 16
                continue
            if opcode != OP_CHUNK:
                self._top_level(opcode, body)
                continue
            last = self._walk_chunk(offset, body)
        self.chunks = [
            ChunkRef(c.offset, c.length, c.start_ns, c.end_ns, counted.get(c.offset, c.messages))
            for c in self.chunks
        ]

    def _top_level(self, opcode: int, body: bytes) -> None:
        stream = ReadDataStream(BytesIO(body))
        try:
            if opcode == OP_SCHEMA:
                schema = Schema.read(stream)
                self.schemas[schema.id] = schema
            elif opcode == OP_CHANNEL:
                channel = Channel.read(stream)
                self.channels[channel.id] = channel
            elif opcode == OP_METADATA:
                record = Metadata.read(stream)
                self.metadata[record.name] = dict(record.metadata)
            elif opcode == OP_MESSAGE:
                self.problems.append(f'{self.path.name}: a message outside any chunk was ignored')
        except Exception:  # a damaged record outside the chunks is reported, not fatal
            self.problems.append(f'{self.path.name}: a damaged record (opcode {opcode:#04x}) was ignored')

    def _walk_chunk(self, offset: int, body: bytes) -> ChunkRef | None:
        length = _HEAD.size + len(body)
        try:
            chunk = Chunk.read(ReadDataStream(BytesIO(body)))
        except Exception as exc:  # a chunk head that cannot be parsed
            self.bad[offset] = f'chunk record cannot be parsed: {exc}'
            ref = ChunkRef(offset, length, 0, 0, None)
            self.chunks.append(ref)
            return ref
        ref = ChunkRef(offset, length, chunk.message_start_time, chunk.message_end_time, None)
        self.chunks.append(ref)
        try:
            records = _records(chunk)
        except ChunkError as exc:
            self.bad[offset] = str(exc)
            return ref
        self.unchecked_chunks += chunk.uncompressed_crc == 0
        messages = 0
        for record in records:
            if isinstance(record, Message):
                self.counts[record.channel_id] = self.counts.get(record.channel_id, 0) + 1
                messages += 1
            elif isinstance(record, Schema):
                self.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                self.channels.setdefault(record.id, record)
        ref = ChunkRef(offset, length, ref.start_ns, ref.end_ns, messages)
        self.chunks[-1] = ref
        return ref

    # -- reading ------------------------------------------------------------------------
    def load_chunk(self, bio: BinaryIO, ref: ChunkRef) -> list[tuple[int, int, memoryview]]:
        """``(channel id, log time, data)`` of the messages of chunk ``ref``, in record order.

        The chunk's CRC (when it has one), sizes and record lengths are checked first.

        Raises:
            ChunkError: The chunk is corrupt (the reason says how).

        """
        if ref.offset in self.bad:
            raise ChunkError(self.bad[ref.offset])
        bio.seek(ref.offset)
        raw = memoryview(bio.read(ref.length))
        if len(raw) < ref.length:
            raise ChunkError('the file ends inside the chunk')
        opcode, length = _HEAD.unpack_from(raw)
        if opcode != OP_CHUNK or length != ref.length - _HEAD.size:
            raise ChunkError(f'no chunk record at this offset (opcode {opcode:#04x}, length {length})')
        start, end, size, crc, name_len = _CHUNK_HEAD.unpack_from(raw, _HEAD.size)
        if (start, end) != (ref.start_ns, ref.end_ns):
            raise ChunkError('chunk time range differs from its index')
        pos = _HEAD.size + _CHUNK_HEAD.size
        compression = bytes(raw[pos : pos + name_len]).decode('utf-8', errors='replace')
        pos += name_len
        if pos + 8 > len(raw):
            raise ChunkError('chunk header runs past the record')
        (stored,) = _U64.unpack_from(raw, pos)
        pos += 8
        if pos + stored != len(raw):
            raise ChunkError(f'chunk says it holds {stored} bytes, its record holds {len(raw) - pos}')
        data = _decompress(raw[pos:], compression, size)
        if len(data) != size:
            raise ChunkError(f'chunk holds {len(data)} bytes, its header says {size}')
        if crc == 0:
            self.unchecked_chunks += 1
        elif crc32(data) != crc:
            raise ChunkError(f'CRC mismatch (stored {crc:#010x}, computed {crc32(data):#010x})')
        return _messages(data)

    def unchecked_note(self) -> str | None:
        """A sentence when chunks had no CRC (written before CRCs or by a writer without them)."""
        if not self.unchecked_chunks:
            return None
        return (
            f'{self.path.name}: {self.unchecked_chunks} chunk(s) carry no CRC (written without CRCs); '
            'corruption in them cannot be detected'
        )


_CHUNK_HEAD = struct.Struct('<QQQII')  # start, end, uncompressed size, crc, compression length
_U64 = struct.Struct('<Q')
_MESSAGE = struct.Struct('<HIQQ')  # channel, sequence, log time, publish time


def _decompress(data: memoryview, compression: str, size: int) -> memoryview:
    try:
        if compression == '':
            return data
        if compression == 'zstd':
            return memoryview(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
        if compression == 'lz4':
            return memoryview(lz4.frame.decompress(data))
    except Exception as exc:  # each codec raises its own error type
        raise ChunkError(f'{compression} data cannot be decompressed: {exc}') from None
    raise ChunkError(f'unsupported chunk compression {compression!r}')


def _messages(data: memoryview) -> list[tuple[int, int, memoryview]]:
    """The message records of decompressed chunk ``data`` (other records are skipped)."""
    out = []
    pos, total = 0, len(data)
    unpack_head, unpack_message = _HEAD.unpack_from, _MESSAGE.unpack_from
    while pos < total:
        if pos + _HEAD.size > total:
            raise ChunkError(f'record head cut short at byte {pos} of the chunk')
        opcode, length = unpack_head(data, pos)
        pos += _HEAD.size
        if pos + length > total:
            raise ChunkError(f'record at byte {pos - _HEAD.size} of the chunk runs past its end')
        if opcode == OP_MESSAGE:
            if length < _MESSAGE.size:
                raise ChunkError(f'message record at byte {pos - _HEAD.size} of the chunk is too short')
            channel, _, log_time, _ = unpack_message(data, pos)
            out.append((channel, log_time, data[pos + _MESSAGE.size : pos + length]))
        pos += length
    return out


def _records(chunk: Chunk) -> list[McapRecord]:
    """The records of ``chunk``, decompressed and checked (CRC when it has one, size always)."""
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as exc:  # CRCValidationError, decompression and parse errors alike
        raise ChunkError(str(exc) or type(exc).__name__) from None
    if chunk.compression == '' and len(chunk.data) != chunk.uncompressed_size:
        raise ChunkError(f'chunk holds {len(chunk.data)} bytes, its header says {chunk.uncompressed_size}')
    return records


def _footer(bio: BinaryIO, size: int) -> Footer | None:
    """The footer of a file that ends with footer and magic, else ``None``."""
    if size < 2 * len(MAGIC) + _FOOTER_RECORD:
        return None
    bio.seek(size - len(MAGIC) - _FOOTER_RECORD)
    tail = bio.read()
    if not tail.endswith(MAGIC) or tail[0] != OP_FOOTER:
        return None
    return Footer.read(ReadDataStream(BytesIO(tail[_HEAD.size : _FOOTER_RECORD])))


def _indexed_count(bio: BinaryIO, start: int, length: int) -> int | None:
    """Messages listed by the message index records at ``start`` (``None`` when unreadable)."""
    bio.seek(start)
    data = bio.read(length)
    total, pos = 0, 0
    try:
        while pos + _HEAD.size <= len(data):
            opcode, size = _HEAD.unpack_from(data, pos)
            pos += _HEAD.size
            if opcode == OP_MESSAGE_INDEX:
                entry = MessageIndex.read(ReadDataStream(BytesIO(data[pos : pos + size])))
                total += len(entry.records)
            pos += size
    except Exception:  # a damaged index only loses the count
        return None
    return total
