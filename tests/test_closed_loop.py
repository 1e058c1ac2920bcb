"""Closed loop, in process: simulated Touch X -> bridge -> teleop (its servo loop) -> simulated Elfin3."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from dafoes_ros.core.kinematics import ELFIN3_HOME, elfin3_model
from dafoes_ros.devices.touch_x.motion import HapticSample, Waypoint, WaypointMotion
from dafoes_ros.formats import topics
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.teleop_graph import simulated_teleop

SERVO_S = 0.005
RADIUS_M = 0.02  # stylus circle; the tip draws half of it (scale 0.5)


def _circle(period_s: float = 2.0, points: int = 41) -> WaypointMotion:
    waypoints = [Waypoint(0.0, HapticSample())]
    for k in range(points):
        a = 2 * math.pi * k / (points - 1)
        position = (RADIUS_M * math.sin(a), RADIUS_M * (1 - math.cos(a)), 0.0)
        waypoints.append(Waypoint(0.5 + period_s * k / (points - 1), HapticSample(position=position)))
    return WaypointMotion(waypoints, smooth=False)


class Probe(Node):
    """Records what the loop publishes, with the host time it arrived."""

    NAME = 'probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.commands: list[tuple[int, np.ndarray]] = []
        self.measured: list[tuple[int, np.ndarray]] = []
        self.haptic: list[int] = []
        self.rig = 0
        ctx.create_subscription(
            'sensor_msgs/msg/JointState', topics.ROBOT_SERVO_COMMAND, self._cmd, depth=100
        )
        ctx.create_subscription(
            'sensor_msgs/msg/JointState', topics.ROBOT_JOINT_STATES, self._meas, depth=100
        )
        ctx.create_subscription('dafoes_msgs/msg/HapticState', topics.HAPTIC_STATE, self._hap, depth=100)
        ctx.create_subscription('dafoes_msgs/msg/RigState', topics.RIG_STATE, self._rig, depth=100)

    def _cmd(self, msg: Any) -> None:
        self.commands.append((stamp_to_ns(msg.header.stamp), np.array(msg.position)))

    def _meas(self, msg: Any) -> None:
        self.measured.append((self.ctx.now_ns(), np.array(msg.position)))

    def _hap(self, msg: Any) -> None:
        self.haptic.append(stamp_to_ns(msg.header.stamp))

    def _rig(self, msg: Any) -> None:
        self.rig += 1


@pytest.fixture
def rig() -> Any:
    loop = simulated_teleop(InProcessHost(), _circle())
    probe = loop.host.add_node(Probe)
    yield loop.host, loop.leader, loop.teleop, probe, loop.robot, loop.bridge
    loop.close()


def test_tracks_the_leader_and_holds_when_the_link_is_cut(rig: Any) -> None:
    host, device, teleop, probe, sim, bridge = rig
    host.run_for(3.0)
    robot = elfin3_model()
    start = robot.fk(ELFIN3_HOME).translation
    assert len(probe.commands) > 0.9 * 3.0 / SERVO_S
    assert probe.rig > 0.9 * 3.0 / SERVO_S
    stamps = np.array([t for t, _ in probe.commands])
    assert np.median(np.diff(stamps)) == round(SERVO_S * 1e9)

    # The tip drew the circle: 10 mm radius about a centre 10 mm off the start.
    tips = np.array([robot.fk(q).translation for _, q in probe.commands])
    reach = np.linalg.norm(tips - start, axis=1).max()
    assert reach == pytest.approx(2 * RADIUS_M * 0.5, rel=0.05)

    # Tracking: measured tip against the command of the cycle before (one servo period of lag).
    measured = dict(probe.measured)
    errors = [
        np.linalg.norm(robot.fk(measured[t]).translation - robot.fk(q).translation)
        for t, q in probe.commands
        if t in measured
    ]
    assert len(errors) > 100
    assert np.percentile(errors, 99) < 1e-3
    latency_ms = np.array(teleop.latency_ns) * 1e-6
    assert latency_ms.size > 100
    assert np.median(latency_ms) <= SERVO_S * 1e3
    print(
        f'\nclosed loop: tracking error median {np.median(errors) * 1e3:.3f} mm, '
        f'p99 {np.percentile(errors, 99) * 1e3:.3f} mm; '
        f'command latency median {np.median(latency_ms):.2f} ms, max {latency_ms.max():.2f} ms'
    )

    # Cut the link mid-motion (the circle still runs): the command must hold within
    # leader_timeout_s plus one cycle, having moved at most max_speed x leader_timeout_s.
    safety, mapping = teleop.config.safety, teleop.config.mapping
    device.set_motion(_circle(period_s=1.0))
    host.run_for(0.7)
    cut_ns = host.now_ns
    device.pause()
    host.run_for(0.2)
    after = [(t, q) for t, q in probe.commands if t >= cut_ns]
    moving = [
        t for (t, q), (_, q_prev) in zip(after[1:], after[:-1], strict=True) if not np.array_equal(q, q_prev)
    ]
    last_move = max(moving, default=cut_ns)
    assert last_move - cut_ns <= (safety.leader_timeout_s + SERVO_S) * 1e9
    drift = np.linalg.norm(robot.fk(after[-1][1]).translation - robot.fk(after[0][1]).translation)
    assert drift <= mapping.max_speed * (safety.leader_timeout_s + SERVO_S)
    poll_ns = round(1e9 / bridge.config.poll_rate_hz)  # the bridge publishes the newest STATE per poll
    assert probe.haptic[-1] <= cut_ns + max(poll_ns, 1_000_000)  # at most the sample in flight
    assert teleop.controller.mode.value == 'stale'
    assert teleop.controller.counts['leader_lost'] == 1
    held = after[-1][1]
    assert np.allclose(sim.controller.joints_rad(), held, atol=1e-6)  # the arm stands on the held command
