"""The session bag writer: rosbag2 v9 metadata, custom_data, both storages, splitting, flushing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from bagcheck import bag_info, mcap_messages, rosbags_messages, stamp_ns, topic_counts
from mcap.reader import make_reader
from recorderdata import MS, SESSION, T0, image_msg, state_msg, write_session

from dafoes_ros.errors import BagError
from dafoes_ros.formats.scene import SESSION_KEYS
from dafoes_ros.msgs import serialize
from dafoes_ros.recording.bag_writer import (
    RECORDER_VERSION_KEY,
    START_TIME_KEY,
    BagOptions,
    BagWriter,
    session_custom_data,
)
from dafoes_ros.recording.mcap_scan import Message, is_complete, iter_mcap


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_metadata_v9_with_session_custom_data_and_rosbags_reads_back(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / 'session'
    writer = write_session(bag, BagOptions(storage=storage))
    info = bag_info(bag)
    assert info['version'] == 9 and info['storage_identifier'] == storage
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    assert info['relative_file_paths'] == [f'session_0{suffix}']
    custom = info['custom_data']
    assert {k: custom[k] for k in SESSION} == SESSION
    assert set(SESSION_KEYS) <= set(custom) and custom['operator'] == ''
    assert custom[START_TIME_KEY].startswith('2023-11-14T22:13:20') and custom[RECORDER_VERSION_KEY]
    messages = rosbags_messages(bag)
    assert topic_counts(messages) == writer.counts() == {'/rig/state': 200, '/camera/color/image_raw': 29}
    states = [(t, m) for topic, t, m in messages if topic == '/rig/state']
    assert [t for t, _ in states] == [T0 + k * 5 * MS for k in range(200)]
    assert all(m.robot_pose.position.x == pytest.approx((stamp_ns(m) - T0) * 1e-9) for _, m in states)
    assert info['message_count'] == 229
    assert info['duration']['nanoseconds'] == 995 * MS


def test_mcap_decodes_with_independent_reader(tmp_path: Path) -> None:
    bag = tmp_path / 'b'
    write_session(bag, BagOptions())
    messages = mcap_messages(bag)
    assert topic_counts(messages) == {'/rig/state': 200, '/camera/color/image_raw': 29}
    for topic, _, msg in messages:
        if topic == '/camera/color/image_raw':
            assert msg.encoding == 'rgb8' and len(msg.data) == 64 * 64 * 3
            assert msg.data[0] == (stamp_ns(msg) // MS) % 251
        else:
            assert list(msg.robot_joints) == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0, 1.25])


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize(
    'options', [{'max_bag_size': 100_000}, {'max_bag_duration_s': 0.3}], ids=['by_size', 'by_duration']
)
def test_split_gives_several_files_all_readable(
    tmp_path: Path, storage: str, options: dict[str, Any]
) -> None:
    bag = tmp_path / 'split'
    writer = write_session(bag, BagOptions(storage=storage, **options))
    info = bag_info(bag)
    names = info['relative_file_paths']
    assert len(names) >= 3 and sorted(p.name for p in bag.iterdir() if p.name != 'metadata.yaml') == sorted(
        names
    )
    assert names == [f'split_{i}{Path(names[0]).suffix}' for i in range(len(names))]
    assert sum(f['message_count'] for f in info['files']) == info['message_count'] == 229
    for entry in info['files']:
        if 'max_bag_duration_s' in options:
            assert entry['duration']['nanoseconds'] < 0.3e9
    messages = rosbags_messages(bag)
    assert topic_counts(messages) == writer.counts()
    assert [t for topic, t, _ in messages if topic == '/rig/state'] == [T0 + k * 5 * MS for k in range(200)]
    if storage == 'mcap':
        assert all(is_complete(bag / n) for n in names)
        assert topic_counts(mcap_messages(bag)) == writer.counts()


def test_split_file_size_stays_near_the_limit(tmp_path: Path) -> None:
    bag = tmp_path / 'sized'
    write_session(bag, BagOptions(max_bag_size=200_000), side=96)
    sizes = [(bag / n).stat().st_size for n in bag_info(bag)['relative_file_paths']]
    assert all(size < 200_000 + 30_000 for size in sizes[:-1])  # payload limit + one image + overhead


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _messages_on_disk(file: Path) -> int:
    return sum(isinstance(r, Message) for r in iter_mcap(file))


def test_chunk_interval_puts_messages_on_disk_before_close(tmp_path: Path) -> None:
    clock = FakeClock()
    writer = BagWriter(tmp_path / 'live', options=BagOptions(chunk_interval_s=0.5), clock=clock).open()
    conn = writer.add_connection('/rig/state', 'dafoes_msgs/msg/RigState')
    file = tmp_path / 'live' / 'live_0.mcap'
    for k in range(10):
        writer.write(conn, T0 + k, serialize(state_msg(T0 + k)))
    assert _messages_on_disk(file) == 0  # a small chunk still in memory
    clock.now = 0.6
    writer.write(conn, T0 + 10, serialize(state_msg(T0 + 10)))
    assert _messages_on_disk(file) == 11 and not is_complete(file)
    writer.write(conn, T0 + 11, serialize(state_msg(T0 + 11)))
    writer.flush()
    assert _messages_on_disk(file) == 12
    writer.close()
    assert is_complete(file) and _messages_on_disk(file) == 12


def test_full_chunks_reach_disk_without_waiting(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'big', options=BagOptions(chunk_interval_s=0.0), clock=FakeClock()).open()
    conn = writer.add_connection('/camera/color/image_raw', 'sensor_msgs/msg/Image')
    for k in range(12):  # 12 x 110 kB: one 1 MiB chunk closes
        writer.write(conn, T0 + k, serialize(image_msg(T0 + k, side=192)))
    assert 0 < _messages_on_disk(tmp_path / 'big' / 'big_0.mcap') < 12
    writer.close()


def test_refuses_existing_folder_unknown_type_and_bad_session(tmp_path: Path) -> None:
    (tmp_path / 'taken').mkdir()
    with pytest.raises(BagError, match='taken exists already'):
        BagWriter(tmp_path / 'taken').open()
    with pytest.raises(BagError, match="unknown session metadata key\\(s\\) \\['colour'\\]"):
        session_custom_data({'colour': 'red'}, T0)
    with pytest.raises(BagError, match='storage must be one of'):
        BagOptions(storage='rosbag1')
    with pytest.raises(BagError, match='max_bag_size must be >= 0'):
        BagOptions(max_bag_size=-1)
    with BagWriter(tmp_path / 'ok') as writer:
        with pytest.raises(BagError, match="'acme_msgs/msg/Blob' is not in the typestore"):
            writer.add_connection('/blob', 'acme_msgs/msg/Blob')
        writer.add_connection('/a', 'std_msgs/msg/String')
        with pytest.raises(BagError, match="topic '/a' registered twice"):
            writer.add_connection('/a', 'std_msgs/msg/String')
    with pytest.raises(BagError, match='not open for writing'):
        writer.add_connection('/b', 'std_msgs/msg/String')


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_chunks_carry_crcs_and_every_reader_agrees(tmp_path: Path, compression: str) -> None:
    bag = tmp_path / compression
    writer = write_session(bag, BagOptions(compression=compression), side=128)
    file = bag / f'{compression}_0.mcap'
    with file.open('rb') as f:
        reader = make_reader(f, validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
        assert summary is not None
        assert header.profile == 'ros2' and header.library.startswith('dafoes_ros-')
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
        chunks = summary.chunk_indexes
        assert len(chunks) >= 2 and {c.compression for c in chunks} == {
            '' if compression == 'none' else compression
        }
        assert sum(1 for _ in reader.iter_messages()) == 229  # validate_crcs: every chunk checked
        names = [m.name for m in reader.iter_metadata()]
        assert names == ['dafoes_session', 'rosbag2']
    for chunk in chunks:
        f = file.open('rb')
        f.seek(chunk.chunk_start_offset + 9 + 24)
        assert int.from_bytes(f.read(4), 'little') != 0  # the chunk CRC is set
        f.close()
    assert topic_counts(rosbags_messages(bag)) == topic_counts(mcap_messages(bag)) == writer.counts()
    assert bag_info(bag)['compression_format'] == '' and bag_info(bag)['compression_mode'] == ''


def test_compression_options_are_checked() -> None:
    with pytest.raises(BagError, match="compression must be one of \\['lz4', 'none', 'zstd'\\], got 'gzip'"):
        BagOptions(compression='gzip')
    with pytest.raises(BagError, match="compression 'zstd' needs mcap storage, not sqlite3"):
        BagOptions(storage='sqlite3', compression='zstd')
