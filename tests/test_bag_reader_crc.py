"""Chunk CRCs are checked on read: a corrupt chunk is an error naming bag, file and time range,
or with ``skip_corrupt`` it is skipped and counted; the bag itself is never changed."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from recorderdata import MS, T0, state_msg, write_session

from dafoes_ros.msgs import serialize, typestore
from dafoes_ros.recording.bag_reader import BagReader, CorruptBagError
from dafoes_ros.recording.bag_writer import BagOptions, message_definition


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _chunks(file: Path) -> list[tuple[int, int, int, int]]:
    """(offset, length, start ns, end ns) of every chunk, from the summary."""
    with file.open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [
        (c.chunk_start_offset, c.chunk_length, c.message_start_time, c.message_end_time)
        for c in summary.chunk_indexes
    ]


def _flip(file: Path, at: int, count: int = 100) -> None:
    data = bytearray(file.read_bytes())
    for k in range(at, at + count):
        data[k] ^= 0xFF
    file.write_bytes(bytes(data))


def _all(reader: BagReader) -> list[tuple[str, int, object]]:
    return [(c.topic, t, m) for c, t, m in reader.messages(reader.all_connections())]


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_flipped_bytes_in_a_chunk_raise_then_skip_the_chunk(tmp_path: Path, compression: str) -> None:
    bag = tmp_path / 'flip'
    write_session(bag, BagOptions(compression=compression), seconds=2.0, side=192)
    file = bag / 'flip_0.mcap'
    chunks = _chunks(file)
    assert len(chunks) >= 4
    with BagReader(bag) as reader:
        good = _all(reader)
    offset, length, start, end = chunks[2]
    _flip(file, offset + length // 2)  # 100 bytes in the middle of the third chunk's data
    before = _digest(file)

    with BagReader(bag) as reader, pytest.raises(CorruptBagError) as err:
        _all(reader)
    text = str(err.value)
    assert str(bag) in text and 'flip_0.mcap' in text and f'{start} to {end} ns' in text
    assert f'at byte {offset}' in text and '--skip-corrupt' in text
    assert err.value.chunk.file == file and err.value.chunk.start_ns == start

    with BagReader(bag, skip_corrupt=True) as reader:
        rest = _all(reader)
        (bad,) = reader.corrupt
        assert (bad.file, bad.offset, bad.start_ns, bad.end_ns) == (file, offset, start, end)
        lost = [g for g in good if start <= g[1] <= end]
        assert bad.messages == len(lost) > 0
        assert any(w.startswith('skipped ') and 'corrupt chunk in flip_0.mcap' in w for w in reader.warnings)
    assert [(t, s) for t, s, _ in rest] == [(t, s) for t, s, _ in good if not start <= s <= end]
    assert _digest(file) == before  # reading never writes


def test_corrupt_chunk_of_a_truncated_file_is_found_while_indexing(tmp_path: Path) -> None:
    bag = tmp_path / 'cut'
    write_session(bag, BagOptions(), seconds=2.0, side=192)
    file = bag / 'cut_0.mcap'
    offset, length, start, end = _chunks(file)[1]
    data = file.read_bytes()
    file.write_bytes(data[: len(data) * 3 // 4])
    _flip(file, offset + length // 2, 10)
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(CorruptBagError, match=f'{start} to {end} ns'), BagReader(bag):
        pass
    with BagReader(bag, skip_corrupt=True) as reader:
        assert [c.start_ns for c in reader.corrupt] == [start]
        assert all(not start <= t <= end for _, t, _ in _all(reader))
        assert any('truncated' in w for w in reader.warnings)


def test_damaged_summary_is_reported_and_the_chunks_are_still_read(tmp_path: Path) -> None:
    bag = tmp_path / 'summ'
    write_session(bag, BagOptions())
    file = bag / 'summ_0.mcap'
    with BagReader(bag) as reader:
        good = [(c.topic, t) for c, t, _ in reader.raw_messages()]
    _flip(file, file.stat().st_size - 200, 4)  # inside the summary
    with BagReader(bag) as reader:
        assert [(c.topic, t) for c, t, _ in reader.raw_messages()] == good
        assert any('summary fails its CRC' in w for w in reader.warnings)


def test_file_without_crcs_says_corruption_cannot_be_seen(tmp_path: Path) -> None:
    file = tmp_path / 'old.mcap'
    msgdef, _ = message_definition(typestore(), 'dafoes_msgs/msg/RigState')
    with file.open('wb') as f:
        writer = Writer(f, compression=CompressionType.NONE, enable_crcs=False)
        writer.start(profile='ros2')
        schema = writer.register_schema('dafoes_msgs/msg/RigState', 'ros2msg', msgdef.data.encode())
        channel = writer.register_channel('/rig/state', 'cdr', schema)
        for k in range(10):
            writer.add_message(channel, T0 + k * MS, serialize(state_msg(T0 + k * MS)), T0 + k * MS)
        writer.finish()
    with BagReader(file) as reader:
        assert len(_all(reader)) == 10
        assert any('carry no CRC' in w for w in reader.warnings)


def test_good_bag_reads_with_no_warnings(tmp_path: Path) -> None:
    bag = tmp_path / 'ok'
    writer = write_session(bag, BagOptions(compression='lz4'), side=96)
    with BagReader(bag) as reader:
        messages = _all(reader)
        assert reader.warnings == [] and reader.corrupt == [] and not reader.reindexed
        assert {t.name: t.count for t in reader.topics.values()} == writer.counts()
        assert reader.time_range == (T0, messages[-1][1])
    assert [t for _, t, _ in messages] == sorted(t for _, t, _ in messages)
    images = [m for topic, _, m in messages if topic == '/camera/color/image_raw']
    assert images[0].data[0] == (T0 // MS) % 251 and len(images[0].data) == 96 * 96 * 3
