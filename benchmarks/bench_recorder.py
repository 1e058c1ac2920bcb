"""Recorder throughput on one core, as a multiple of the rig's real-time data rate (target: 5x).

The rig's stream: 848 x 480 rgb8 images and CameraInfo at 30 Hz, RigState and WrenchStamped
at 200 Hz. Four figures, all on one CPU core, each as fast as it goes (best of 3 runs):

- rosbags: rosbags' own rosbag2 ``Writer`` with the same payloads, for comparison;
- writer: :class:`BagWriter` alone, appending pre-serialized messages (the storage path);
- recorder: the ``recorder`` node in the in-process host, fed pre-built messages by a replay
  node at the rig's rates (adds the host's CDR serialization and delivery);
- pipeline: ``synthetic_source`` + ``recorder`` (adds rendering each frame), as ``dafoes record``.

The baseline, measured in the same process, is a plain ``write()`` of the same bytes to a
file in the same folder: what the disk takes without any bag format.

``--compression`` sets the MCAP chunk compression of the writer row (the recorder and pipeline
rows use the recorder's default); each row also prints the size of the bag it wrote.

    python benchmarks/bench_recorder.py [--duration 10] [--storage mcap] [--compression none]
        [--workdir DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from dafoes_ros.cli.record import record_synthetic
from dafoes_ros.formats import topics
from dafoes_ros.msgs import new_message, serialize, typestore
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.recorder import TOPIC_TYPES, RecorderNode
from dafoes_ros.recording.bag_writer import BagOptions, BagWriter

TARGET = 5.0
WIDTH, HEIGHT = 848, 480
STREAMS = (  # topic, rate (Hz)
    (topics.CAMERA_IMAGE, 30.0),
    (topics.CAMERA_INFO, 30.0),
    (topics.RIG_STATE, 200.0),
    (topics.FORCE_COMPENSATED, 200.0),
)


def rig_messages() -> dict[str, Any]:
    """One plausible message per rig topic (a noisy full-size image)."""
    rng = np.random.default_rng(0)
    return {
        topics.CAMERA_IMAGE: new_message(
            'sensor_msgs/msg/Image',
            height=HEIGHT,
            width=WIDTH,
            encoding='rgb8',
            step=3 * WIDTH,
            data=rng.integers(0, 256, WIDTH * HEIGHT * 3, dtype=np.uint8),
        ),
        topics.CAMERA_INFO: new_message('sensor_msgs/msg/CameraInfo', height=HEIGHT, width=WIDTH),
        topics.RIG_STATE: new_message('dafoes_msgs/msg/RigState'),
        topics.FORCE_COMPENSATED: new_message('geometry_msgs/msg/WrenchStamped'),
    }


def realtime_rate() -> float:
    """Bytes per second the rig produces (CDR payloads)."""
    msgs = rig_messages()
    return sum(len(serialize(msgs[topic])) * rate for topic, rate in STREAMS)


def schedule(duration_s: float) -> list[tuple[int, str]]:
    """(receive time ns, topic) of every message of ``duration_s`` seconds, in time order."""
    events = [
        (round(k * 1e9 / rate), topic) for topic, rate in STREAMS for k in range(round(duration_s * rate))
    ]
    return sorted(events)


class Replay(Node):
    """Publishes pre-built rig messages at the rig's rates (stamps updated)."""

    NAME = 'replay'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.msgs = rig_messages()
        for topic, rate in STREAMS:
            pub = ctx.create_publisher(TOPIC_TYPES[topic], topic)
            ctx.create_timer(1.0 / rate, partial(self._send, pub, self.msgs[topic]))

    def _send(self, pub: Any, msg: Any) -> None:
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.ctx.now_ns(), 1_000_000_000)
        pub.publish(msg)


REPEATS = 3


def _timed(work: Callable[[], None]) -> float:
    """Best wall time of ``REPEATS`` runs (the machine may be shared)."""
    best = float('inf')
    for _ in range(REPEATS):
        start = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - start)
    return best


def _fresh(folder: Path, name: str) -> Path:
    """A new bag path in ``folder`` (the previous run's bag is deleted to keep the disk free)."""
    for old in folder.glob(f'{name}*'):
        shutil.rmtree(old)
    return folder / f'{name}_{time.monotonic_ns()}'


def bench_baseline(duration_s: float, folder: Path) -> float:
    """Seconds to write the session's payload bytes to one plain file."""
    payloads = {t: serialize(m) for t, m in rig_messages().items()}
    events = schedule(duration_s)

    def work() -> None:
        with (folder / 'plain.bin').open('wb') as f:
            for _, topic in events:
                f.write(payloads[topic])

    return _timed(work)


def bench_writer(duration_s: float, folder: Path, storage: str, compression: str = 'none') -> float:
    """Seconds for BagWriter to store the session from pre-serialized payloads."""
    payloads = {t: serialize(m) for t, m in rig_messages().items()}
    events = schedule(duration_s)
    options = BagOptions(storage=storage, compression=compression)

    def work() -> None:
        with BagWriter(_fresh(folder, 'writer'), options=options) as writer:
            conns = {topic: writer.add_connection(topic, TOPIC_TYPES[topic]) for topic, _ in STREAMS}
            for t, topic in events:
                writer.write(conns[topic], t, payloads[topic])

    return _timed(work)


def bench_rosbags(duration_s: float, folder: Path, storage: str) -> float:
    """Seconds for rosbags' own rosbag2 ``Writer`` to store the same payloads (for comparison)."""
    payloads = {t: serialize(m) for t, m in rig_messages().items()}
    events = schedule(duration_s)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3

    def work() -> None:
        with Writer(_fresh(folder, 'rosbags'), version=9, storage_plugin=plugin) as writer:
            conns = {t: writer.add_connection(t, TOPIC_TYPES[t], typestore=typestore()) for t, _ in STREAMS}
            for t, topic in events:
                writer.write(conns[topic], t, payloads[topic])

    return _timed(work)


def bench_recorder(duration_s: float, folder: Path, storage: str) -> float:
    """Seconds for the recorder node in the in-process host, fed by :class:`Replay`."""

    def work() -> None:
        with InProcessHost() as host:
            host.add_node(Replay)
            params = {
                'output_dir': str(folder),
                'bag_name': _fresh(folder, 'recorder').name,
                'storage': storage,
            }
            host.add_node(RecorderNode, parameters=params)
            host.run_for(duration_s)

    return _timed(work)


def bench_pipeline(duration_s: float, folder: Path, storage: str) -> float:
    """Seconds for ``synthetic_source`` + ``recorder`` (rendering included)."""

    def work() -> None:
        params = {'output_dir': str(folder), 'bag_name': _fresh(folder, 'pipeline').name, 'storage': storage}
        record_synthetic(duration_s, recorder_parameters=params)

    return _timed(work)


def pin_one_core() -> str:
    """Restrict this process to one CPU core where the OS allows; say which."""
    if not hasattr(os, 'sched_setaffinity'):
        return 'not pinned (no sched_setaffinity)'
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return f'pinned to core {core}'


def main() -> None:
    """Command-line entry: print MB/s and the headroom over real time of each figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=10.0, help='seconds of session (default 10)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument(
        '--compression', choices=('none', 'zstd', 'lz4'), default='none', help='writer row (default none)'
    )
    parser.add_argument('--workdir', type=Path, help='where bags go (default: a temporary folder)')
    args = parser.parse_args()
    print(pin_one_core())
    rate = realtime_rate()
    print(
        f'rig real-time rate: {rate / 1e6:.2f} MB/s ({WIDTH}x{HEIGHT} rgb8 @ 30 Hz + state/wrench @ 200 Hz)'
    )
    folder = Path(tempfile.mkdtemp(prefix='bench_recorder_', dir=args.workdir))
    volume = rate * args.duration
    try:
        baseline = bench_baseline(args.duration, folder)
        print(f'baseline plain write {volume / baseline / 1e6:8.1f} MB/s  into {folder}')
        for name, bench in (
            ('rosbags', bench_rosbags),
            ('writer', partial(bench_writer, compression=args.compression)),
            ('recorder', bench_recorder),
            ('pipeline', bench_pipeline),
        ):
            seconds = bench(args.duration, folder, args.storage)
            size = sum(p.stat().st_size for p in folder.glob(f'{name}*/*') if p.is_file())
            headroom = args.duration / seconds
            verdict = 'ok' if headroom >= TARGET else f'BELOW the {TARGET:.0f}x target'
            speed = volume / seconds / 1e6
            print(
                f'{name:<9} {args.storage:<7}     {speed:8.1f} MB/s  {headroom:6.1f}x real time  '
                f'{baseline / seconds:5.2f} of baseline speed  {size / 1e6:7.1f} MB  ({verdict})'
            )
    finally:
        shutil.rmtree(folder)


if __name__ == '__main__':
    main()
