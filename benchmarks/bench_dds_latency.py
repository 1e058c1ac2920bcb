"""One-way latency of the haptic loop's two DDS hops on this host, from ``publish()`` to the
subscriber's callback.

The simulated loop delays each hop over DDS by ``LoopDelays.dds_ms`` (:mod:`dafoes_ros.sim.delays`):
``/rig/state`` -> ``force_estimator`` and ``/haptic/force_feedback`` -> ``touch_x_bridge``. This
measures it: a publisher process sends a ``dafoes_msgs/RigState`` and a
``geometry_msgs/WrenchStamped`` every 5 ms (the 200 Hz of both topics) on an absolute deadline,
each stamped with the wall clock just before its ``publish()``; a subscriber process (an rclpy
node spinning one executor, as the nodes do) takes the wall clock in its callback. Both run on one
host, so they read one clock. The ROS environment of ``make ros-env``, ``config/fastdds.xml``
(shared memory + UDPv4), discovery on localhost, a private domain; QoS as the nodes': keep last
10, reliable. ``--hogs`` adds one CPU hog per core at normal priority, as the graph benchmark does.

    python benchmarks/bench_dds_latency.py [--seconds 20] [--hogs]

It prints a row per topic: messages received of those sent, latency p50 / p99 / p99.9 / max, and
the share over 1 ms (the modelled hop). Figures on a shared machine carry its load.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / 'tests')]

from tests.rosgraph import cpu_hogs, free_domain_id, missing_environment, ros_environment, stop_hogs  # noqa: E402

#: The two hops: topic -> message type.
HOPS = {'/rig/state': ('dafoes_msgs.msg', 'RigState'),
        '/haptic/force_feedback': ('geometry_msgs.msg', 'WrenchStamped')}
PERIOD_S = 0.005
#: The hop the simulated loop assumes (ms).
MODELLED_MS = 1.0


def _classes() -> dict[str, type]:
    import importlib

    return {topic: getattr(importlib.import_module(module), name) for topic, (module, name) in HOPS.items()}


def _stamp(msg: object, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)  # type: ignore[attr-defined]


def run_publisher(seconds: float, out: Path) -> None:
    """Publish both messages every PERIOD_S for ``seconds``, once the subscriber has matched."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node('bench_latency_publisher')
    pubs = {topic: (node.create_publisher(cls, topic, 10), cls()) for topic, cls in _classes().items()}
    while any(pub.get_subscription_count() < 1 for pub, _ in pubs.values()):
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)  # discovery settled on both sides
    deadline, sent = time.monotonic(), 0
    end = deadline + seconds
    while deadline < end:
        deadline += PERIOD_S
        time.sleep(max(0.0, deadline - time.monotonic()))
        for pub, msg in pubs.values():
            _stamp(msg, time.time_ns())
            pub.publish(msg)
        sent += 1
    time.sleep(0.5)  # the writer stays while the last samples are delivered
    out.write_text(json.dumps({'sent': sent}))
    node.destroy_node()
    rclpy.shutdown()


def run_subscriber(out: Path) -> None:
    """Take both topics until SIGTERM; write each message's latency (ms)."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node('bench_latency_subscriber')
    latency: dict[str, list[float]] = {topic: [] for topic in HOPS}

    def taker(topic: str):  # type: ignore[no-untyped-def]
        def take(msg: object) -> None:
            now = time.time_ns()
            stamp = msg.header.stamp  # type: ignore[attr-defined]
            latency[topic].append((now - stamp.sec * 1_000_000_000 - stamp.nanosec) * 1e-6)
        return take

    for topic, cls in _classes().items():
        node.create_subscription(cls, topic, taker(topic), 10)
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.1)
    for _ in range(20):  # what is still queued (spin_once runs one callback)
        rclpy.spin_once(node, timeout_sec=0.0)
    out.write_text(json.dumps(latency))


def measure(seconds: float, hogs: bool, work: Path) -> tuple[int, dict[str, list[float]]]:
    """One run: (messages sent per topic, latencies per topic)."""
    env = ros_environment(free_domain_id())
    command = [sys.executable, __file__, '--role']
    sub = subprocess.Popen([*command, 'subscriber', str(work / 'sub.json')], env=env, cwd=ROOT)
    started = [sub]
    hogged = cpu_hogs(os.cpu_count() or 1) if hogs else []
    try:
        time.sleep(1.0)
        pub = subprocess.Popen([*command, 'publisher', str(seconds), str(work / 'pub.json')],
                               env=env, cwd=ROOT)
        started.append(pub)
        if pub.wait(seconds + 60) != 0:
            sys.exit(f'bench_dds_latency: the publisher exited with {pub.returncode}')
        sub.send_signal(signal.SIGTERM)
        if sub.wait(30) != 0:
            sys.exit(f'bench_dds_latency: the subscriber exited with {sub.returncode}')
    finally:  # no process outlives a failed run
        stop_hogs(hogged)
        for process in started:
            if process.poll() is None:
                process.kill()
                process.wait()
    return json.loads((work / 'pub.json').read_text())['sent'], json.loads((work / 'sub.json').read_text())


def main() -> None:
    """Parse options (or run one role) and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='default 20')
    parser.add_argument('--hogs', action='store_true', help='one normal-priority CPU hog per core beside')
    parser.add_argument('--role', nargs='+', help=argparse.SUPPRESS)  # the two processes of a run
    args = parser.parse_args()
    if args.role and args.role[0] == 'subscriber':
        return run_subscriber(Path(args.role[1]))
    if args.role:
        return run_publisher(float(args.role[1]), Path(args.role[2]))
    if (why := missing_environment()) is not None:
        sys.exit(f'bench_dds_latency: {why}')
    print(f'load average at start: {os.getloadavg()[0]:.1f} (cores: {os.cpu_count()}); '
          f'{"one CPU hog per core" if args.hogs else "no hogs"}; {args.seconds:.0f} s at 200 Hz')
    with tempfile.TemporaryDirectory(prefix='bench_dds_latency_') as tmp:
        sent, latency = measure(args.seconds, args.hogs, Path(tmp))
    print('| topic | received / sent | p50 ms | p99 ms | p99.9 ms | max ms | over 1 ms |')
    print('|---|---|---|---|---|---|---|')
    for topic, values in latency.items():
        ms = np.asarray(values)
        if not len(ms):
            print(f'| {topic} | 0 / {sent} | - | - | - | - | - |')
            continue
        p50, p99, p999 = np.percentile(ms, [50, 99, 99.9])
        print(f'| {topic} | {len(ms)} / {sent} | {p50:.3f} | {p99:.3f} | {p999:.3f} | {ms.max():.2f} | '
              f'{100 * float((ms > MODELLED_MS).mean()):.1f} % |')
    print(f'load average at end: {os.getloadavg()[0]:.1f}')


if __name__ == '__main__':
    main()
