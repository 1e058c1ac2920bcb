"""Teleoperation cost per 5 ms cycle and deadline misses in real time (targets: IK median <= 0.2 ms,
fewer than 0.1 % missed 5 ms deadlines).

Figures:

- ik: :class:`DiffIK` ``step`` per cycle on the Elfin3 (a tip target moving on a 10 mm circle
  at 0.5 Hz), median and p99 over ``--cycles`` cycles; baseline in the same process: a full
  :func:`solve_ik` of the same targets from the home pose (a cold solve per cycle), and the ratio.
- cycle: the whole :meth:`TeleopController.step` (mapping, limits, IK, guard), median and p99.
- deadlines: on the in-process host in real-time mode for ``--seconds``, graph ``loop`` (the
  simulated teleoperation loop: Touch X at 1 kHz -> bridge -> teleop (its servo loop) ->
  simulated Elfin3, over loopback TCP) and graph ``teleop`` (the node alone, fed the stylus at
  1 kHz, its commands echoed back as joints). A servo command's lateness is its wall-clock
  arrival minus its scheduled time (against the most punctual one); later than one period
  (5 ms) is a missed deadline.

    python benchmarks/bench_teleop.py [--cycles 20000] [--seconds 60] [--graph loop teleop]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from typing import Any

import numpy as np
import pinocchio as pin

from dafoes_ros.core.kinematics import ELFIN3_HOME, DiffIK, elfin3_model, solve_ik
from dafoes_ros.core.teleop import TeleopController
from dafoes_ros.devices.touch_x.motion import HapticSample, Waypoint, WaypointMotion
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.teleop import Teleop
from dafoes_ros.nodes.teleop_graph import simulated_teleop

PERIOD_S = 0.005
IK_TARGET_MS = 0.2
MISS_TARGET = 0.001


def _targets(cycles: int) -> list[pin.SE3]:
    home = elfin3_model().fk(ELFIN3_HOME)
    out = []
    for k in range(cycles):
        a = 2 * math.pi * 0.5 * k * PERIOD_S
        offset = 0.01 * np.array([math.sin(a), 1 - math.cos(a), 0.0])
        out.append(pin.SE3(home.rotation, home.translation + offset))
    return out


def _stats_ms(samples: list[float]) -> tuple[float, float]:
    arr = np.array(samples) * 1e3
    return float(np.median(arr)), float(np.percentile(arr, 99))


def bench_ik(cycles: int) -> None:
    """DiffIK per cycle against a full solve_ik per cycle."""
    robot = elfin3_model()
    ik = DiffIK(robot, PERIOD_S)
    targets = _targets(cycles)
    q = ELFIN3_HOME.copy()
    times = []
    for target in targets:
        t0 = time.perf_counter()
        q = ik.step(q, target).joints
        times.append(time.perf_counter() - t0)
    baseline = []
    for target in targets[: max(1, cycles // 10)]:
        t0 = time.perf_counter()
        solve_ik(robot, target, ELFIN3_HOME)  # a cold solve per cycle, from the home pose
        baseline.append(time.perf_counter() - t0)
    med, p99 = _stats_ms(times)
    base_med, base_p99 = _stats_ms(baseline)
    verdict = 'meets' if med <= IK_TARGET_MS else 'MISSES'
    print(
        f'ik: DiffIK step median {med:.3f} ms, p99 {p99:.3f} ms over {cycles} cycles '
        f'({verdict} <= {IK_TARGET_MS})'
    )
    print(
        f'    baseline solve_ik median {base_med:.3f} ms, p99 {base_p99:.3f} ms; ratio {base_med / med:.1f}x'
    )


def bench_cycle(cycles: int) -> None:
    """The whole controller step per cycle, leader following the same circle."""
    ctrl = TeleopController()
    ctrl.on_joints(ELFIN3_HOME, 0)
    times = []
    for k in range(cycles):
        now = (k + 1) * round(PERIOD_S * 1e9)
        a = 2 * math.pi * 0.5 * k * PERIOD_S
        ctrl.on_leader(
            np.array([0.02 * math.sin(a), 0.02 * (1 - math.cos(a)), 0.0]),
            np.array([0, 0, 0, 1.0]),
            False,
            now,
        )
        t0 = time.perf_counter()
        ctrl.step(now)
        times.append(time.perf_counter() - t0)
    med, p99 = _stats_ms(times)
    over = sum(t > PERIOD_S for t in times)
    print(
        f'cycle: TeleopController.step median {med:.3f} ms, p99 {p99:.3f} ms, max {max(times) * 1e3:.3f} ms '
        f'over {cycles} cycles; {over} cycle(s) longer than the {PERIOD_S * 1e3:.0f} ms period'
    )


class _Lateness(Node):
    """Records each servo command's wall-clock arrival against its scheduled (simulated) time."""

    NAME = 'lateness_probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.offsets_s: list[float] = []
        ctx.create_subscription('sensor_msgs/msg/JointState', topics.ROBOT_SERVO_COMMAND, self._on_command, 1)

    def _on_command(self, msg: Any) -> None:
        self.offsets_s.append(time.perf_counter() - self.ctx.now_ns() * 1e-9)

    def lateness_s(self) -> np.ndarray:
        """Lateness of every command against the most punctual one (s)."""
        offsets = np.array(self.offsets_s)
        return offsets - offsets.min()


class _Leader(Node):
    """The teleop node's surroundings without devices: the stylus at 1 kHz, joints echoed back."""

    NAME = 'leader_feeder'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.motion = _circle_motion()
        self.haptic = ctx.create_publisher('dafoes_msgs/msg/HapticState', topics.HAPTIC_STATE)
        self.joints = ctx.create_publisher('sensor_msgs/msg/JointState', topics.ROBOT_JOINT_STATES)
        ctx.create_subscription(
            'sensor_msgs/msg/JointState', topics.ROBOT_SERVO_COMMAND, self.joints.publish, 1
        )
        ctx.create_timer(0.001, self._tick)
        self.joints.publish(ctx.msg('sensor_msgs/msg/JointState', position=ELFIN3_HOME.copy()))

    def _tick(self) -> None:
        sample = self.motion.sample(self.ctx.now_ns() * 1e-9)
        msg = self.ctx.msg('dafoes_msgs/msg/HapticState')
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = sample.position
        msg.pose.orientation.w = 1.0
        self.haptic.publish(msg)


def _circle_motion() -> WaypointMotion:
    return WaypointMotion(
        [
            Waypoint(2.0 * k / 40, HapticSample(position=(0.02 * math.sin(a), 0.02 * (1 - math.cos(a)), 0.0)))
            for k, a in ((k, 2 * math.pi * k / 40) for k in range(41))
        ],
        loop=True,
        smooth=False,
    )


def _report(graph: str, seconds: float, probe: _Lateness, wall: float, load_before: float) -> None:
    late = probe.lateness_s()
    misses = int(np.sum(late > PERIOD_S))
    ratio = misses / max(1, late.size)
    verdict = 'meets' if ratio < MISS_TARGET else 'MISSES'
    print(
        f'deadlines, {graph}: {late.size} servo commands in {seconds:.0f} s simulated / {wall:.1f} s wall; '
        f'missed {misses} ({ratio:.3%}, {verdict} < {MISS_TARGET:.1%}); lateness median '
        f'{np.median(late) * 1e3:.2f} ms, p99 {np.percentile(late, 99) * 1e3:.2f} ms, '
        f'max {late.max() * 1e3:.2f} ms'
    )
    print(
        f'    machine load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after, '
        f'on {os.cpu_count()} CPU(s): a loaded machine stalls the single-threaded host'
    )


def bench_deadlines(seconds: float, graph: str) -> None:
    """``graph`` in real time: ``loop`` (simulated devices) or ``teleop`` (the node and a feeder)."""
    load_before = os.getloadavg()[0]
    host = InProcessHost(realtime=True)
    loop = simulated_teleop(host, _circle_motion()) if graph == 'loop' else None
    if loop is None:
        host.add_node(Teleop)
        host.add_node(_Leader)
    probe = host.add_node(_Lateness)
    try:
        t0 = time.perf_counter()
        host.run_for(seconds)
        wall = time.perf_counter() - t0
    finally:
        if loop is not None:
            loop.close()
        host.shutdown()
    _report(graph, seconds, probe, wall, load_before)


def main() -> None:
    """Run the three figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cycles', type=int, default=20000)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--graph', nargs='+', choices=('loop', 'teleop'), default=['loop', 'teleop'])
    args = parser.parse_args()
    bench_ik(args.cycles)
    bench_cycle(args.cycles)
    for graph in args.graph:
        bench_deadlines(args.seconds, graph)


if __name__ == '__main__':
    main()
