"""Recorder writeback under load: dirty memory, a 5 ms loop's lateness, write throughput.

Each setting writes ``--duration`` seconds of the rig's stream (848 x 480 rgb8 rendered
frames and CameraInfo at 30 Hz, RigState and WrenchStamped at 200 Hz: ~28 MB/s) at its real
rate through the recorder's path (:class:`QueuedWriter`: a thread writing a ``BagWriter``)
while another thread runs a 5 ms loop sleeping to absolute deadlines. Settings: ``none``
(the baseline: the kernel writes the dirty pages when it decides), ``paced``
(``pace_writeback``) and ``lz4`` (chunk compression, not paced). Per setting:

- loop p99 / max: lateness of the 5 ms loop's wake-ups (GIL waits included: the switch
  interval is 0.5 ms, as the rclpy host sets it);
- dirty peak: the highest ``/proc/meminfo`` ``Dirty:`` during the run, less its value at the
  start (the figure is system-wide: other processes' writes count too);
- queue: the writer queue's high-water mark, in frames' worth of bytes;
- debt: how long an ``fdatasync`` of the bag takes once it is closed (what was left dirty);
- MB/s: ``--burst`` seconds of the stream written as fast as it goes, until closed and until
  on disk (``fdatasync`` returned).

An ``idle`` row gives the loop alone. Ratios are against ``none``, in the same run; each
bag is deleted once measured.

    python benchmarks/bench_recorder_writeback.py [--duration 15] [--burst 3] [--workdir DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.recorder import TOPIC_TYPES, RecorderConfig, queue_depths
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode
from dafoes_ros.recording.bag_writer import BagOptions, BagWriter, QueuedWriter

PERIOD_S = 0.005
IDLE_S = 3.0
SWITCH_INTERVAL_S = 0.0005  # as the rclpy host sets it
STREAMS = (  # topic, rate (Hz)
    (topics.CAMERA_IMAGE, 30.0),
    (topics.CAMERA_INFO, 30.0),
    (topics.RIG_STATE, 200.0),
    (topics.FORCE_COMPENSATED, 200.0),
)
SETTINGS = {
    'none': BagOptions(),
    'paced': BagOptions(pace_writeback=True),
    'lz4': BagOptions(compression='lz4'),
}


class Capture(Node):
    """Keeps the raw CDR bytes of every message of the rig topics."""

    NAME = 'capture'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.raw: dict[str, list[bytes]] = {topic: [] for topic, _ in STREAMS}
        for topic, _ in STREAMS:
            ctx.create_subscription(TOPIC_TYPES[topic], topic, self.raw[topic].append, 100, raw=True)


def rig_payloads() -> dict[str, list[bytes]]:
    """One second of the synthetic source's stream, full size (30 distinct rendered frames)."""
    with InProcessHost() as host:
        host.add_node(SyntheticSourceNode)
        capture = host.add_node(Capture)
        host.run_for(1.0)
    return capture.raw


def schedule(duration_s: float) -> list[tuple[float, str]]:
    """(time s, topic) of every message of ``duration_s`` seconds, in time order."""
    return sorted((k / rate, topic) for topic, rate in STREAMS for k in range(round(duration_s * rate)))


def meminfo_kb(field: str) -> int:
    """A ``/proc/meminfo`` field, kB."""
    with open('/proc/meminfo', encoding='ascii') as f:
        for line in f:
            if line.startswith(f'{field}:'):
                return int(line.split()[1])
    raise KeyError(field)


class Loop(threading.Thread):
    """A 5 ms loop on absolute deadlines, recording how late each wake-up is."""

    def __init__(self) -> None:
        super().__init__(name='loop-5ms', daemon=True)
        self.lateness_s: list[float] = []
        self.stop = threading.Event()

    def run(self) -> None:
        deadline = time.monotonic() + PERIOD_S
        while not self.stop.is_set():
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.lateness_s.append(time.monotonic() - deadline)
            deadline += PERIOD_S

    def figures(self) -> tuple[float, float]:
        """p99 and max lateness, ms."""
        late = np.asarray(self.lateness_s) * 1e3
        return float(np.percentile(late, 99)), float(late.max())


@dataclass
class Result:
    p99_ms: float
    max_ms: float
    dirty_mb: float = 0.0
    queue_frames: float = 0.0
    dropped: int = 0
    debt_s: float = 0.0
    size_mb: float = 0.0
    written_mb_s: float = 0.0
    on_disk_mb_s: float = 0.0


def _bag_files(bag: Path) -> list[Path]:
    return sorted(bag.glob('*.mcap'))


def _fdatasync(bag: Path) -> float:
    start = time.perf_counter()
    for file in _bag_files(bag):
        fd = os.open(file, os.O_RDONLY)
        try:
            os.fdatasync(fd)
        finally:
            os.close(fd)
    return time.perf_counter() - start


def run_idle() -> Result:
    """The loop alone for :data:`IDLE_S`."""
    loop = Loop()
    loop.start()
    time.sleep(IDLE_S)
    loop.stop.set()
    loop.join()
    return Result(*loop.figures())


def run_realtime(
    options: BagOptions, payloads: dict[str, list[bytes]], duration_s: float, folder: Path
) -> Result:
    """The stream at its real rate through a QueuedWriter, with the loop beside it."""
    bag = folder / 'realtime'
    types = {topic: TOPIC_TYPES[topic] for topic, _ in STREAMS}
    config = RecorderConfig(topics=tuple(types), types=tuple(types.values()))
    queue = QueuedWriter(BagWriter(bag, options=options), types, queue_depths('bench', config)).start()
    counters = dict.fromkeys(types, 0)
    dirty_start = dirty_peak = meminfo_kb('Dirty')
    loop = Loop()
    loop.start()
    start = time.monotonic()
    for t, topic in schedule(duration_s):
        delay = start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        data = payloads[topic][counters[topic] % len(payloads[topic])]
        counters[topic] += 1
        queue.put(topic, time.time_ns(), data)
        if topic == topics.CAMERA_IMAGE:
            dirty_peak = max(dirty_peak, meminfo_kb('Dirty'))
    queue.close()
    loop.stop.set()
    loop.join()
    frame = len(payloads[topics.CAMERA_IMAGE][0])
    result = Result(
        *loop.figures(),
        dirty_mb=(dirty_peak - dirty_start) / 1024,
        queue_frames=queue.high_water_bytes / frame,
        dropped=queue.losses(),
        debt_s=_fdatasync(bag),
        size_mb=sum(f.stat().st_size for f in _bag_files(bag)) / 1e6,
    )
    shutil.rmtree(bag)
    return result


def run_burst(
    options: BagOptions, payloads: dict[str, list[bytes]], burst_s: float, folder: Path
) -> tuple[float, float]:
    """MB/s of ``burst_s`` seconds of the stream written as fast as it goes: closed, on disk."""
    bag = folder / 'burst'
    events = schedule(burst_s)
    volume = sum(len(payloads[topic][0]) for _, topic in events) / 1e6
    start = time.perf_counter()
    with BagWriter(bag, options=options) as writer:
        conns = {topic: writer.add_connection(topic, TOPIC_TYPES[topic]) for topic, _ in STREAMS}
        for k, (t, topic) in enumerate(events):
            items = payloads[topic]
            writer.write(conns[topic], round(t * 1e9), items[k % len(items)])
    closed = time.perf_counter() - start
    on_disk = closed + _fdatasync(bag)
    shutil.rmtree(bag)
    return volume / closed, volume / on_disk


def _ratio(value: float, base: float) -> str:
    return f'{value / base:5.2f}' if base > 0 else '  n/a'


def main() -> None:
    """Command-line entry: print one row per setting, with ratios against ``none``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        '--duration', type=float, default=15.0, help='seconds of stream per setting (default 15)'
    )
    parser.add_argument('--burst', type=float, default=3.0, help='seconds of stream for MB/s (default 3)')
    parser.add_argument('--workdir', type=Path, help='where bags go (default: a temporary folder)')
    args = parser.parse_args()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    payloads = rig_payloads()
    rate = sum(len(payloads[topic][0]) * hz for topic, hz in STREAMS) / 1e6
    folder = Path(tempfile.mkdtemp(prefix='bench_writeback_', dir=args.workdir))
    load = ', '.join(f'{x:.2f}' for x in os.getloadavg())
    dirty = meminfo_kb('Dirty') / 1024
    print(f'stream {rate:.1f} MB/s, {args.duration:g} s per setting, into {folder}')
    print(f'machine: {os.cpu_count()} CPUs, load average {load}, Dirty {dirty:.0f} MB at start')
    try:
        idle = run_idle()
        print(f'{"idle":<6} loop p99 {idle.p99_ms:6.2f} ms  max {idle.max_ms:7.2f} ms')
        results = {}
        for name, options in SETTINGS.items():
            result = run_realtime(options, payloads, args.duration, folder)
            result.written_mb_s, result.on_disk_mb_s = run_burst(options, payloads, args.burst, folder)
            results[name] = result
        base = results['none']
        print(
            f'{"":<6} {"loop p99":>9} {"max":>8} {"dirty peak":>11} {"queue":>7} {"lost":>5} {"debt":>7} '
            f'{"size":>8} {"MB/s closed":>12} {"on disk":>8}   ratios to none: p99, max, dirty, MB/s on disk'
        )
        for name, r in results.items():
            print(
                f'{name:<6} {r.p99_ms:6.2f} ms {r.max_ms:5.1f} ms {r.dirty_mb:8.0f} MB '
                f'{r.queue_frames:4.1f} fr {r.dropped:5d} {r.debt_s:5.2f} s {r.size_mb:5.0f} MB '
                f'{r.written_mb_s:12.0f} {r.on_disk_mb_s:8.0f}'
                f'   {_ratio(r.p99_ms, base.p99_ms)} {_ratio(r.max_ms, base.max_ms)} '
                f'{_ratio(r.dirty_mb, base.dirty_mb)} {_ratio(r.on_disk_mb_s, base.on_disk_mb_s)}'
            )
    finally:
        shutil.rmtree(folder)


if __name__ == '__main__':
    main()
