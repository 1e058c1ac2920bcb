"""Bags across tools: an independent writer's bag converts; ours decode with an independent reader;
a killed recording converts after reindexing."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bagfactory import FORCE, IMAGE, STATE, T0, frame_pixels, periodic, seconds, session, write_bag
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from dafoes_ros.msgs import typestore
from dafoes_ros.recording.bag_reader import BagOpenError, BagReader, UnknownTypeError
from dafoes_ros.recording.bag_writer import BagWriter
from dafoes_ros.recording.converter import ConvertConfig, convert_bag

CFG = ConvertConfig(progress=False, workers=2)


def _stamp(t: int) -> dict[str, Any]:
    return {'stamp': {'sec': t // 10**9, 'nanosec': t % 10**9}, 'frame_id': 'f'}


def _pose(x: float) -> dict[str, Any]:
    return {'position': {'x': x, 'y': 0.0, 'z': 0.0}, 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}


def independent_bag(path: Path, duration_s: float = 0.5, *, grip: bool = False) -> Path:
    """An MCAP written by mcap-ros2-support from ros2msg text, without this project's writer.

    With ``grip`` its RigState has one more field than ``dafoes_msgs`` (a newer definition).
    """
    store = typestore()
    schemas = {}
    with path.open('wb') as f:
        writer = Ros2Writer(f)
        for topic, msgtype in (STATE, FORCE, IMAGE, ('/notes', 'acme_msgs/msg/Note')):
            text = 'string text\n' if msgtype.startswith('acme') else store.generate_msgdef(msgtype, 2)[0]
            if grip and topic == STATE[0]:
                text = text.replace('haptic_joints\n', 'haptic_joints\nfloat64 grip\n', 1)
            schemas[topic] = writer.register_msgdef(msgtype, text)
        events = [(t, STATE[0]) for t in periodic(200, duration_s)]
        events += [(t, FORCE[0]) for t in periodic(200, duration_s, start_ns=T0 + 2_000_000)]
        events += [(t, IMAGE[0]) for t in periodic(30, duration_s)]
        events.append((T0, '/notes'))
        seq = 0
        for t, topic in sorted(events):
            s = seconds(t)
            if topic == STATE[0]:
                msg = {
                    'header': _stamp(t),
                    'robot_pose': _pose(s),
                    'robot_joints': [s] * 6,
                    'haptic_pose': _pose(0.0),
                    'haptic_joints': [0.0] * 6,
                    'grip': 0.5,
                }
            elif topic == FORCE[0]:
                msg = {
                    'header': _stamp(t),
                    'wrench': {
                        'force': {'x': s, 'y': 2 * s, 'z': -s},
                        'torque': {'x': 0.0, 'y': 0.0, 'z': 0.0},
                    },
                }
            elif topic == IMAGE[0]:
                pixels = frame_pixels(seq, 8, 6, 3)
                msg = {
                    'header': _stamp(t),
                    'height': 6,
                    'width': 8,
                    'encoding': 'rgb8',
                    'is_bigendian': 0,
                    'step': 24,
                    'data': pixels.tobytes(),
                }
                seq += 1
            else:
                msg = {'text': 'hello'}
            writer.write_message(topic, schemas[topic], msg, log_time=t + 500_000)
        writer.finish()
    return path


def read_labels(scene: Path) -> list[dict[str, str]]:
    with (scene / 'labels.csv').open(newline='') as f:
        return list(csv.DictReader(f))


def test_independent_mcap_file_converts(tmp_path: Path) -> None:
    bag = independent_bag(tmp_path / 'other.mcap')
    result = convert_bag(bag, tmp_path / 'out', CFG)
    assert result.scene_dir.name == 'other'
    rows = read_labels(result.scene_dir)
    assert len(rows) > 90
    for row in rows:
        t = seconds(int(row['timestamp_ns']))
        assert float(row['robot_px']) == pytest.approx(t) and float(row['fy']) == pytest.approx(2 * t)
    # force starts 2 ms after the state, so the first row has no label; the frame at T0 takes
    # the next row (5 ms after it)
    assert result.report['states']['without_force']['leading'] == 1
    assert result.report['frames']['without_state'] == {'leading': 0, 'trailing': 0, 'interior': 0}
    assert result.report['frames']['written'] == 15


def test_differing_embedded_definition_decodes_with_a_warning(tmp_path: Path) -> None:
    result = convert_bag(independent_bag(tmp_path / 'newer.mcap', grip=True), tmp_path / 'out', CFG)
    assert any('RigState: the definition embedded in the bag differs' in w for w in result.warnings)
    rows = read_labels(result.scene_dir)
    assert float(rows[10]['robot_px']) == pytest.approx(seconds(int(rows[10]['timestamp_ns'])))


def test_independent_bag_folder_without_metadata_is_reindexed(tmp_path: Path) -> None:
    folder = tmp_path / 'other'
    folder.mkdir()
    independent_bag(folder / 'other_0.mcap')
    result = convert_bag(folder, tmp_path / 'out', CFG)
    assert result.report['reindexed'] is True
    assert any('reindexed' in w for w in result.warnings)
    assert len(read_labels(result.scene_dir)) > 90


def test_unknown_type_without_definition_names_topic_and_type(tmp_path: Path) -> None:
    bag = tmp_path / 'blob.mcap'
    with bag.open('wb') as f:
        writer = McapWriter(f)
        writer.start(profile='ros2')
        schema = writer.register_schema('acme_msgs/msg/Blob', '', b'')
        channel = writer.register_channel(STATE[0], 'cdr', schema)
        writer.add_message(channel, T0, b'\x00\x01\x00\x00', T0)
        writer.finish()
    with pytest.raises(UnknownTypeError, match=f"'{STATE[0]}' has type acme_msgs/msg/Blob"):
        convert_bag(bag, tmp_path / 'out', CFG)


def test_our_bag_decodes_with_mcap_ros2(tmp_path: Path) -> None:
    records = session(0.3)
    bag = write_bag(tmp_path / 'ours', records)
    (mcap_file,) = sorted(bag.glob('*.mcap'))
    counts: dict[str, int] = {}
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
            if channel.topic == STATE[0]:
                assert decoded.robot_pose.position.x == pytest.approx(seconds(stamp))
                assert list(decoded.robot_joints) == pytest.approx(list(np.arange(6) * 0.1 + seconds(stamp)))
            elif channel.topic == IMAGE[0]:
                assert decoded.encoding == 'rgb8' and len(decoded.data) == decoded.step * decoded.height
            elif channel.topic == FORCE[0]:
                assert decoded.wrench.force.z == pytest.approx(-seconds(stamp))
    expected: dict[str, int] = {}
    for r in records:
        expected[r.topic] = expected.get(r.topic, 0) + 1
    assert counts == expected


def _killed_recording(path: Path) -> int:
    """Write a session and stop without closing, as a killed recorder does; return frames written."""
    writer = BagWriter(path)
    writer.open()
    conns: dict[str, Any] = {}
    frames = 0
    for rec in session(1.0):
        if rec.topic not in conns:
            conns[rec.topic] = writer.add_connection(rec.topic, rec.msgtype)
        writer.write(conns[rec.topic], rec.recv_ns, typestore().serialize_cdr(rec.msg, rec.msgtype))
        frames += rec.topic == IMAGE[0]
    writer.abort()
    return frames


def test_killed_recording_converts_after_reindexing(tmp_path: Path) -> None:
    bag = tmp_path / 'killed'
    _killed_recording(bag)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagOpenError, match='reindex'), BagReader(bag, reindex=False):
        pass
    result = convert_bag(bag, tmp_path / 'out', CFG)
    assert result.report['reindexed'] is True
    assert 0 < result.report['frames']['written'] <= 30
    assert len(read_labels(result.scene_dir)) > 0


def test_cut_mcap_file_is_reindexed(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'cut', session(1.0, width=320, height=240))  # several 1 MiB chunks
    (mcap_file,) = sorted(bag.glob('*.mcap'))
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) * 2 // 3])
    result = convert_bag(bag, tmp_path / 'out', CFG)
    assert result.report['reindexed'] is True
    assert any('truncated' in w for w in result.warnings)
    assert result.report['frames']['written'] < 30
