"""Does a participant joining or dying stall a publisher? An A/B of Fast DDS transports and modes.

A publisher process sends a small message (``sensor_msgs/JointState``, 6 joints, as the rig's
state) every 5 ms on an absolute deadline and times each ``publish()`` call. A reliable
subscriber in another process takes them. Meanwhile, every ``--interval`` seconds, a new process
joins the graph (a participant with a subscription to the same topic), receives, and leaves:
cleanly (``rclpy.shutdown``) or killed (SIGKILL, leaving its shared-memory port behind, as a
crashed node does). Fast DDS checks a shared-memory port's listeners with a timeout
(``healthy_check_timeout_ms``) when it cannot push to it, which a synchronous publish waits on.

Variants (each with no joiners, clean joiners and killed joiners, in one run; the discovery range
``SUBNET`` by default: under ``LOCALHOST`` rmw_fastrtps adds a shared-memory transport of its own
to whatever the profile says, as the segments in ``/dev/shm`` show):

* ``shm``: the project's ``config/fastdds.xml`` (shared memory with a 16 MiB segment and a 50 ms
  port health check, + UDPv4), synchronous publication (rmw_fastrtps' default);
* ``shm-check1000``: the same with Fast DDS's default port health check, 1000 ms;
* ``udp``: UDPv4 only (a profile written here);
* ``shm-async``: ``shm-check1000`` with ``RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS`` (the
  publish hands the sample to Fast DDS's own thread).

Run (the ROS environment of ``make ros-env``)::

    python benchmarks/bench_dds_join.py [--seconds 15] [--interval 1.0] [--variants shm udp ...]
        [--joiners none clean killed] [--repeat 1]

It prints one row per variant and joiner mode: publish() p50 / p99 / max, the calls over 5 ms and
over 100 ms, the longest gap between two messages at the subscriber, and the messages it lost
(between its first and last, and after its last).
Figures on a shared machine carry its load; compare rows of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / 'tests')]

from tests.rosgraph import CONFIG, free_domain_id, missing_environment, ros_environment  # noqa: E402

TOPIC = '/bench/state'
VARIANTS = ('shm', 'shm-check1000', 'udp', 'shm-async')
PERIOD_S = 0.005
UDP_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type></transport_descriptor>
    </transport_descriptors>
    <participant profile_name="udp_only" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def _reliable_qos():  # type: ignore[no-untyped-def]
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def run_publisher(seconds: float, out: Path) -> None:
    """Publish every PERIOD_S on an absolute deadline for ``seconds``; write the publish() times."""
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pub = node.create_publisher(JointState, TOPIC, _reliable_qos())
    msg = JointState(name=[f'joint{i}' for i in range(1, 7)], position=[0.0] * 6)
    while pub.get_subscription_count() < 1:  # the subscriber has matched
        rclpy.spin_once(node, timeout_sec=0.05)
    calls_ms, starts = [], []
    deadline = time.monotonic()
    end = deadline + seconds
    seq = 0
    while deadline < end:
        deadline += PERIOD_S
        pause = deadline - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        seq += 1
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(seq, 1_000_000_000)
        t0 = time.perf_counter()
        pub.publish(msg)
        calls_ms.append((time.perf_counter() - t0) * 1e3)
        starts.append(t0)
    out.write_text(json.dumps({'publish_ms': calls_ms, 'sent': seq}))
    node.destroy_node()
    rclpy.shutdown()


def run_subscriber(out: Path) -> None:
    """Receive until SIGTERM; write the arrival gaps and the sequence numbers missed."""
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('bench_subscriber')
    arrivals: list[float] = []
    seqs: list[int] = []

    def take(msg: JointState) -> None:
        arrivals.append(time.perf_counter())
        seqs.append(msg.header.stamp.nanosec + msg.header.stamp.sec * 1_000_000_000)

    node.create_subscription(JointState, TOPIC, take, _reliable_qos())
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.1)
    gaps = np.diff(arrivals) * 1e3 if len(arrivals) > 1 else np.zeros(1)
    out.write_text(json.dumps({'received': len(seqs), 'max_gap_ms': float(gaps.max()),
                               'first_seq': min(seqs, default=0), 'last_seq': max(seqs, default=0),
                               'unique': len(set(seqs))}))


def run_joiner() -> None:
    """Join the graph with a subscription to the topic and wait for one message (or 2 s)."""
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(f'bench_joiner_{os.getpid()}')
    got: list[object] = []
    node.create_subscription(JointState, TOPIC, got.append, _reliable_qos())
    end = time.monotonic() + 2.0
    while not got and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print('joined', flush=True)
    while rclpy.ok():  # until the parent ends it (SIGINT: rclpy shuts the context down)
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()


def _role(env: dict[str, str], *args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, __file__, '--role', *args], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)


def measure(env: dict[str, str], seconds: float, interval: float, joiners: str,
            work: Path) -> dict[str, float]:
    """One publisher/subscriber run with joiners ``none``, ``clean`` or ``killed``."""
    pub_out, sub_out = work / 'pub.json', work / 'sub.json'
    started: list[subprocess.Popen[bytes]] = []
    try:
        sub = _role(env, 'subscriber', str(sub_out))
        started.append(sub)
        time.sleep(1.0)
        pub = _role(env, 'publisher', str(seconds), str(pub_out))
        started.append(pub)
        end = time.monotonic() + seconds + 1.0
        time.sleep(1.5)
        joined = 0
        while joiners != 'none' and time.monotonic() < end - interval:
            joiner = _role(env, 'joiner')
            started.append(joiner)
            assert joiner.stdout is not None
            joiner.stdout.readline()  # 'joined': it matched and received
            joined += 1
            time.sleep(interval / 2)
            joiner.send_signal(signal.SIGKILL if joiners == 'killed' else signal.SIGINT)
            joiner.wait(10)
            time.sleep(interval / 2)
        pub.wait(seconds + 30)
        sub.send_signal(signal.SIGTERM)
        sub.wait(30)
    finally:  # no process outlives a failed run
        for process in started:
            if process.poll() is None:
                process.kill()
                process.wait()
    calls = np.asarray(json.loads(pub_out.read_text())['publish_ms'])
    received = json.loads(sub_out.read_text())
    sent = int(json.loads(pub_out.read_text())['sent'])
    return {
        'joiners': joined, 'publishes': len(calls),
        'p50_ms': float(np.percentile(calls, 50)), 'p99_ms': float(np.percentile(calls, 99)),
        'max_ms': float(calls.max()),
        'over_5ms': int((calls > 5).sum()), 'over_100ms': int((calls > 100).sum()),
        'sub_max_gap_ms': received['max_gap_ms'],
        'lost': received['last_seq'] - received['first_seq'] + 1 - received['unique'],
        'unseen': sent - received['last_seq'],
    }


def main() -> None:
    """Parse options (or run one role) and print the A/B table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=15.0, help='per row (default 15)')
    parser.add_argument('--interval', type=float, default=1.0, help='seconds between joiners (default 1)')
    parser.add_argument('--variants', nargs='+', default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument('--joiners', nargs='+', default=['none', 'clean', 'killed'],
                        choices=['none', 'clean', 'killed'])
    parser.add_argument('--discovery-range', default='SUBNET', choices=['SUBNET', 'LOCALHOST'],
                        help='ROS_AUTOMATIC_DISCOVERY_RANGE (default SUBNET, a rig PC\'s default; under '
                             'LOCALHOST rmw_fastrtps adds shared memory of its own: "udp" is not UDP only)')
    parser.add_argument('--repeat', type=int, default=1, help='rows per variant and joiner mode (default 1)')
    parser.add_argument('--role', nargs='+', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        role, *rest = args.role
        if role == 'publisher':
            run_publisher(float(rest[0]), Path(rest[1]))
        elif role == 'subscriber':
            run_subscriber(Path(rest[0]))
        else:
            run_joiner()
        return
    if (why := missing_environment()) is not None:
        sys.exit(f'bench_dds_join: {why}')
    with tempfile.TemporaryDirectory(prefix='bench_dds_join_') as tmp:
        work = Path(tmp)
        (work / 'udp.xml').write_text(UDP_PROFILE)
        shipped, check = (CONFIG / 'fastdds.xml').read_text(), re.compile(r'<healthy_check_timeout_ms>\d+<')
        if not check.search(shipped):
            sys.exit('bench_dds_join: config/fastdds.xml sets no healthy_check_timeout_ms')
        (work / 'check1000.xml').write_text(check.sub('<healthy_check_timeout_ms>1000<', shipped))
        profiles = {'udp': work / 'udp.xml', 'shm-check1000': work / 'check1000.xml',
                    'shm-async': work / 'check1000.xml'}
        print(f'load average at start: {os.getloadavg()[0]:.1f} (cores: {os.cpu_count()}); '
              f'discovery range {args.discovery_range}')
        print('| variant | joiners | joined | publishes | publish() p50 / p99 / max (ms) | > 5 ms | > 100 ms '
              '| subscriber longest gap (ms) | lost in between / after the last received |')
        print('|---|---|---|---|---|---|---|---|---|')
        for variant in args.variants:
            for joiners in [mode for mode in args.joiners for _ in range(args.repeat)]:
                env = ros_environment(free_domain_id())
                env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = args.discovery_range
                env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profiles.get(variant, CONFIG / 'fastdds.xml'))
                if variant == 'shm-async':
                    env['RMW_FASTRTPS_PUBLICATION_MODE'] = 'ASYNCHRONOUS'
                r = measure(env, args.seconds, args.interval, joiners, work)
                print(f"| {variant} | {joiners} | {r['joiners']} | {r['publishes']} | {r['p50_ms']:.3f} / "
                      f"{r['p99_ms']:.3f} / {r['max_ms']:.1f} | {r['over_5ms']} | {r['over_100ms']} | "
                      f"{r['sub_max_gap_ms']:.1f} | {r['lost']} / {r['unseen']} |", flush=True)
        print(f'load average at end: {os.getloadavg()[0]:.1f}')


if __name__ == '__main__':
    main()
