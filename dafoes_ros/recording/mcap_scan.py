"""Record-level reading of MCAP files that may end mid-record (a killed recording).

An MCAP file is a magic, then records ``opcode (1 byte) | length (uint64 LE) | body``.
A recording killed before closing has no summary and no footer, and its last record may be
cut short. :func:`iter_mcap` walks the data section record by record, descends into every
complete chunk (checking its CRC) and stops cleanly at the first record that is not whole on
disk, so what a killed recorder had handed to the OS is seen, and nothing after it is
guessed. The reader's index (:mod:`.mcap_index`) works the same way; this module is the
small, dependency-free view used by tests and tools.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from dafoes_ros.errors import BagError

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_METADATA = 0x0C
OP_DATA_END = 0x0F

_RECORD_HEAD = struct.Struct('<BQ')
_FOOTER_SIZE = _RECORD_HEAD.size + 20  # summary start, summary offset start, crc


@dataclass(frozen=True)
class Schema:
    """An MCAP schema record."""

    id: int
    name: str
    encoding: str
    data: str


@dataclass(frozen=True)
class Channel:
    """An MCAP channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Message:
    """An MCAP message record (log time in ns, payload bytes)."""

    channel_id: int
    log_time: int
    data: bytes


@dataclass(frozen=True)
class Metadata:
    """An MCAP metadata record: a name and a string map."""

    name: str
    values: dict[str, str]


Record = Schema | Channel | Message | Metadata


class _Cursor:
    """Little-endian field reader over one record body."""

    def __init__(self, body: bytes, where: str) -> None:
        self.body = body
        self.pos = 0
        self.where = where

    def take(self, size: int) -> bytes:
        if self.pos + size > len(self.body):
            raise BagError(f'{self.where}: record body ends early (needs {size} bytes at {self.pos})')
        out = self.body[self.pos : self.pos + size]
        self.pos += size
        return out

    def u16(self) -> int:
        return int.from_bytes(self.take(2), 'little')

    def u32(self) -> int:
        return int.from_bytes(self.take(4), 'little')

    def u64(self) -> int:
        return int.from_bytes(self.take(8), 'little')

    def string(self) -> str:
        return self.take(self.u32()).decode('utf-8')

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        out: dict[str, str] = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out

    def rest(self) -> bytes:
        return self.take(len(self.body) - self.pos)


def is_complete(path: Path) -> bool:
    """Return whether the MCAP file at ``path`` ends with a footer and the closing magic."""
    with path.open('rb') as bio:
        size = bio.seek(0, 2)
        if size < 2 * len(MAGIC) + _FOOTER_SIZE:
            return False
        bio.seek(size - len(MAGIC) - _FOOTER_SIZE)
        tail = bio.read()
    return tail[0] == OP_FOOTER and tail.endswith(MAGIC)


def _read_head(bio: BinaryIO) -> tuple[int, int] | None:
    head = bio.read(_RECORD_HEAD.size)
    if len(head) < _RECORD_HEAD.size:
        return None
    return _RECORD_HEAD.unpack(head)


def _decompress(data: bytes, compression: str, where: str) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        from backports import zstd  # rosbags' own dependency on Python < 3.14

        return zstd.decompress(data)
    if compression == 'lz4':
        import lz4.frame  # type: ignore[import-untyped]  # the mcap library's own dependency

        return bytes(lz4.frame.decompress(data))
    raise BagError(f'{where}: unsupported chunk compression {compression!r}')


def _parse(opcode: int, body: bytes, where: str) -> Record | None:
    cur = _Cursor(body, where)
    if opcode == OP_SCHEMA:
        return Schema(cur.u16(), cur.string(), cur.string(), cur.take(cur.u32()).decode('utf-8'))
    if opcode == OP_CHANNEL:
        return Channel(cur.u16(), cur.u16(), cur.string(), cur.string(), cur.string_map())
    if opcode == OP_MESSAGE:
        channel_id = cur.u16()
        cur.u32()  # sequence
        log_time = cur.u64()
        cur.u64()  # publish time
        return Message(channel_id, log_time, cur.rest())
    if opcode == OP_METADATA:
        return Metadata(cur.string(), cur.string_map())
    return None


def _chunk_records(body: bytes, where: str) -> Iterator[Record]:
    cur = _Cursor(body, where)
    cur.u64()  # message start time
    cur.u64()  # message end time
    size = cur.u64()
    crc = cur.u32()
    compression = cur.string()
    data = _decompress(cur.take(cur.u64()), compression, where)
    if len(data) != size or (crc and zlib.crc32(data) != crc):
        raise BagError(f'{where}: chunk is corrupt (size or CRC mismatch)')
    pos = 0
    while pos < len(data):
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        pos += _RECORD_HEAD.size
        record = _parse(opcode, data[pos : pos + length], where)
        pos += length
        if record is not None:
            yield record


def iter_mcap(path: Path) -> Iterator[Record]:
    """Yield the schema, channel, message and metadata records of an MCAP file, in file order.

    Records inside chunks are yielded as if they were top level. A file that ends in the
    middle of a record (no footer), or before its first record, ends the iteration there,
    without error.

    Raises:
        BagError: Not an MCAP file, or a complete chunk is corrupt (names the file and offset).

    """
    with path.open('rb') as bio:
        magic = bio.read(len(MAGIC))
        if magic != MAGIC:
            if MAGIC.startswith(magic):
                return  # killed before anything reached the disk
            raise BagError(f'{path}: not an MCAP file (bad magic)')
        while True:
            offset = bio.tell()
            head = _read_head(bio)
            if head is None:
                return
            opcode, length = head
            body = bio.read(length)
            if len(body) < length or opcode in (OP_FOOTER, OP_DATA_END):
                return
            where = f'{path} at byte {offset}'
            if opcode == OP_CHUNK:
                yield from _chunk_records(body, where)
                continue
            record = _parse(opcode, body, where)
            if record is not None:
                yield record
