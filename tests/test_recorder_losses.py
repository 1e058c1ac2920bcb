"""What the recorder loses, it counts: writer-queue overflow, messages lost before delivery,
a failed disk; the writer thread writes everything by close; paced writeback stays readable."""

from __future__ import annotations

import itertools
import threading
from pathlib import Path
from typing import Any

import pytest
from bagcheck import bag_info, mcap_messages, rosbags_messages, topic_counts
from recorderdata import MS, T0, state_msg, write_session

from dafoes_ros.devices.common import Level
from dafoes_ros.errors import BagError
from dafoes_ros.formats import topics
from dafoes_ros.msgs import serialize
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.recorder import RecorderConfig, RecorderNode, queue_depths
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode
from dafoes_ros.recording import mcap_storage
from dafoes_ros.recording.bag_writer import BagOptions, BagWriter, QueuedWriter
from dafoes_ros.recording.mcap_scan import is_complete

SMALL = {'camera.width': 32, 'camera.height': 24}
STATE = 'dafoes_msgs/msg/RigState'


class Probe(Node):
    """Keeps every ``/diagnostics`` array."""

    NAME = 'probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.arrays: list[Any] = []
        ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.arrays.append)

    def recorder_values(self) -> tuple[int, dict[str, str]]:
        """Level and values of the recorder's last status."""
        [status] = [s for s in self.arrays[-1].status if s.name == 'recorder']
        return status.level, {kv.key: kv.value for kv in status.values}


class Burst(Node):
    """Publishes five states at once every 0.1 s: more than a depth-1 subscription keeps."""

    NAME = 'burst'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        pub = ctx.create_publisher(STATE, topics.RIG_STATE)
        ctx.create_timer(0.1, lambda: [pub.publish(state_msg(ctx.now_ns())) for _ in range(5)])


def test_queue_depths_cover_queue_seconds_at_each_rate() -> None:
    assert queue_depths('recorder', RecorderConfig()) == {
        topics.RIG_STATE: 1000,
        topics.FORCE_COMPENSATED: 1000,
        topics.CAMERA_IMAGE: 150,
        topics.CAMERA_INFO: 150,
        topics.TF_STATIC: 100,  # 5 at 1 Hz: the depth floor
    }
    config = RecorderConfig(topics=('/a', '/b'), types=('std_msgs/msg/String',) * 2, rates_hz=(1000.0, 0.0))
    assert queue_depths('recorder', config) == {'/a': 5000, '/b': 100}


def test_writer_queue_overflow_reaches_custom_data_and_diagnostics(tmp_path: Path) -> None:
    host = InProcessHost()
    host.add_node(SyntheticSourceNode, parameters=SMALL)
    probe = host.add_node(Probe)
    parameters = {
        'output_dir': str(tmp_path),
        'bag_name': 'full',
        'writer_thread': False,  # written every chunk_interval_s: not before close here
        'chunk_interval_s': 10.0,
        'queue_seconds': 0.05,  # 10 states, 2 frames
        'depth': 1,
        'diagnostics_period_s': 0.25,
    }
    host.add_node(RecorderNode, parameters=parameters)
    host.run_for(0.5)
    host.shutdown()
    bag = tmp_path / 'full'
    assert topic_counts(rosbags_messages(bag)) == {
        topics.RIG_STATE: 10,
        topics.FORCE_COMPENSATED: 10,
        topics.CAMERA_IMAGE: 2,
        topics.CAMERA_INFO: 2,
    }
    custom = bag_info(bag)['custom_data']
    assert custom['recorder.received./rig/state'] == '100' and custom['recorder.dropped./rig/state'] == '90'
    assert custom['recorder.received./camera/color/image_raw'] == '15'
    assert custom['recorder.dropped./camera/color/image_raw'] == '13'
    assert custom['recorder.written./rig/state'] == '10' and custom['recorder.lost./rig/state'] == '0'
    assert custom['recorder.dropped./tf_static'] == '0' and custom['recorder.queue_high_water'] == '24'
    assert len(probe.arrays) == 2
    level, values = probe.recorder_values()
    assert level == Level.WARN  # the status at 0.5 s comes before that instant's state (timer order)
    assert values['/rig/state.received'] == '99' and values['/rig/state.dropped'] == '89'
    assert values['/camera/color/image_raw.written'] == '0' and values['queue_high_water'] == '24'


def test_diagnostics_ok_while_nothing_is_lost(tmp_path: Path) -> None:
    with InProcessHost() as host:
        host.add_node(SyntheticSourceNode, parameters=SMALL)
        probe = host.add_node(Probe)
        host.add_node(RecorderNode, parameters={'output_dir': str(tmp_path), 'bag_name': 'ok'})
        host.run_for(1.0)
        level, values = probe.recorder_values()
    assert level == Level.OK and values['/rig/state.received'] == '199' and values['/rig/state.lost'] == '0'
    custom = bag_info(tmp_path / 'ok')['custom_data']
    assert custom['recorder.written./rig/state'] == '200' and custom['recorder.dropped./rig/state'] == '0'


def test_diagnostics_say_how_many_publishers_each_topic_is_matched_with(tmp_path: Path) -> None:
    with InProcessHost() as host:
        probe = host.add_node(Probe)
        recorder = host.add_node(RecorderNode, parameters={'output_dir': str(tmp_path), 'bag_name': 'm'})
        assert set(recorder.publishers.values()) == {0}  # nothing publishes yet
        host.add_node(SyntheticSourceNode, parameters=SMALL)  # publishers created after the recorder
        host.run_for(1.0)
        _, values = probe.recorder_values()
    assert values['/rig/state.publishers'] == '1' and values['/camera/color/image_raw.publishers'] == '1'


def test_host_queue_drops_are_reported_through_on_lost(tmp_path: Path) -> None:
    host = InProcessHost()
    host.add_node(Burst)
    lost: list[int] = []
    ctx = host.add_node(Probe).ctx
    ctx.create_subscription(STATE, topics.RIG_STATE, lambda msg: None, 2, on_lost=lost.append)
    parameters = {
        'output_dir': str(tmp_path),
        'bag_name': 'burst',
        'topics': [topics.RIG_STATE],
        'types': [STATE],
        'rates_hz': [0.0],
        'depth': 2,
        'writer_thread': False,  # nothing written before close: the second burst finds the queue full
    }
    host.add_node(RecorderNode, parameters=parameters)
    host.run_for(0.25)
    host.shutdown()
    assert lost == [1] * 6  # 2 bursts of 5 into a queue of 2
    assert host.stats()[topics.RIG_STATE]['probe.dropped'] == 6
    custom = bag_info(tmp_path / 'burst')['custom_data']
    assert custom['recorder.lost./rig/state'] == '6' and custom['recorder.received./rig/state'] == '4'
    assert custom['recorder.dropped./rig/state'] == '2' and custom['recorder.written./rig/state'] == '2'
    assert topic_counts(rosbags_messages(tmp_path / 'burst')) == {topics.RIG_STATE: 2}


def test_writer_thread_writes_everything_queued_by_close(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'thread')
    queue = QueuedWriter(writer, {topics.RIG_STATE: STATE}, {topics.RIG_STATE: 5000}).start()
    stamps = [T0 + k * MS for k in range(3000)]
    for t in stamps:
        assert queue.put(topics.RIG_STATE, t, serialize(state_msg(t)))
    queue.close()
    assert not [t for t in threading.enumerate() if t.name.startswith('bag-writer')]
    assert [t for _, t, _ in mcap_messages(tmp_path / 'thread')] == stamps
    assert queue.counts() == {topics.RIG_STATE: 3000} and queue.losses() == 0
    assert not queue.put(topics.RIG_STATE, T0, b'')  # closed: dropped, and counted
    assert queue.counters[topics.RIG_STATE].dropped == 1


def test_a_failing_disk_stops_writing_counts_the_rest_and_still_closes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    writer = BagWriter(tmp_path / 'failing')
    queue = QueuedWriter(writer, {topics.RIG_STATE: STATE}, {topics.RIG_STATE: 100}).start()
    write = writer.write
    written: list[int] = []

    def fail_after_four(connection: Any, timestamp_ns: int, data: bytes) -> None:
        if len(written) == 4:
            raise OSError(28, 'No space left on device')
        write(connection, timestamp_ns, data)
        written.append(timestamp_ns)

    monkeypatch.setattr(writer, 'write', fail_after_four)
    for k in range(20):
        queue.put(topics.RIG_STATE, T0 + k, serialize(state_msg(T0 + k)))
    with pytest.raises(BagError, match=r'failing: writing stopped: .*No space left on device'):
        queue.close()
    counters = queue.counters[topics.RIG_STATE]
    assert (counters.received, counters.written, counters.dropped) == (20, 4, 16)
    custom = bag_info(tmp_path / 'failing')['custom_data']  # metadata.yaml written all the same
    assert custom['recorder.dropped./rig/state'] == '16'


def test_paced_writeback_ranges_are_contiguous_and_the_bag_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[int, int, int]] = []

    def sync_file_range(fd: int, offset: int, size: int, flags: int) -> int:
        calls.append((offset, size, flags))
        return 0

    monkeypatch.setattr(mcap_storage, '_sync_file_range', lambda: sync_file_range)
    bag = tmp_path / 'paced'
    write_session(bag, BagOptions(pace_writeback=True), side=192)  # 110 kB frames: several chunks
    started = [(o, n) for o, n, f in calls if f == 2]
    waited = [(o, n) for o, n, f in calls if f == 7]
    assert len(started) >= 3 and started[0][0] == 0
    assert all(a + n == b for (a, n), (b, _) in itertools.pairwise(started))  # no gap
    assert waited == started[:-1]  # each range waited for once the next one is started
    assert all(n > 0 for _, n in started)  # a size of 0 would mean "to the end of the file"
    file = bag / 'paced_0.mcap'
    assert sum(started[-1]) <= file.stat().st_size and is_complete(file)


def test_paced_bag_reads_back_with_both_readers(tmp_path: Path) -> None:
    bag = tmp_path / 'paced'
    writer = write_session(bag, BagOptions(pace_writeback=True, compression='lz4'), side=192)
    assert is_complete(bag / 'paced_0.mcap')
    assert topic_counts(mcap_messages(bag)) == topic_counts(rosbags_messages(bag)) == writer.counts()
