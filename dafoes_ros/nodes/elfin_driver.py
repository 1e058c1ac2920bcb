"""``elfin_driver``: servo commands in, ``PushServoJ`` to the Elfin3 out, measured joints back.

Every servo period (``elfin.servo_period_s``, 5 ms by default) the node pushes the latest
target of ``command_topic`` (``sensor_msgs/JointState``, rad; by joint name, or in order
when names are empty) and publishes the measured joints on ``joint_states_topic``.
Targets that are not finite or outside the Elfin3 joint limits are refused (counted,
logged) and the previous target stays.

No stale command goes out silently: a period without a new command re-sends the last
target and counts it in ``held_cycles``; after ``hold_timeout_s`` without a command the
node stops pushing (``stale_stops``, diagnostics WARN) and the controller leaves online
control, holding the arm where it is; the next command starts servo again. A servo
period the controller refuses is fatal to servoing (diagnostics ERROR naming the
parameter, no reconnect); a lost link is reconnected with backoff, publishing nothing
meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.elfin.client import (
    JOINT_NAMES,
    ElfinClient,
    ElfinCommandError,
    ElfinConfig,
    ElfinTargetError,
    ServoPeriodError,
)
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext


@dataclass
class ElfinDriverConfig(DeviceNodeConfig):
    """Parameters of ``elfin_driver`` (the controller settings under ``elfin.``)."""

    elfin: ElfinConfig = field(default_factory=ElfinConfig)
    command_topic: str = topics.ROBOT_SERVO_COMMAND
    joint_states_topic: str = topics.ROBOT_JOINT_STATES
    #: Without a new command for this long, servoing stops.
    hold_timeout_s: float = 0.1


class ElfinDriver(Node):
    """The Elfin3 driver node (see the module docstring)."""

    NAME = 'elfin_driver'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(ElfinDriverConfig)
        require_positive(
            ctx, **{'elfin.servo_period_s': cfg.elfin.servo_period_s, 'hold_timeout_s': cfg.hold_timeout_s}
        )
        # The reconnect backoff runs on the host clock (deterministic on the in-process host).
        self.client = ElfinClient(cfg.elfin, clock=lambda: ctx.now_ns() * 1e-9)
        self._target: tuple[float, ...] | None = None
        self._target_ns = 0
        self._fresh = False
        self._stale = False
        self._refusing = False
        self._joints_pub = ctx.create_publisher('sensor_msgs/msg/JointState', cfg.joint_states_topic)
        ctx.create_subscription('sensor_msgs/msg/JointState', cfg.command_topic, self._on_command, depth=1)
        self.device = DeviceRunner(
            ctx,
            self.client,
            cfg,
            period_s=cfg.elfin.servo_period_s,
            step=self._tick,
            refine_health=self._health,
            counters=('commands', 'held_cycles', 'stale_stops', 'servo_starts', 'servo_restarts'),
        )
        self.counters = self.device.counters

    # -- commands ----------------------------------------------------------------------
    def _on_command(self, msg: Any) -> None:
        self.counters.inc('commands')
        try:
            target = self.client.check_target(self._positions(msg))
        except ElfinTargetError as exc:
            if not self._refusing:
                self.ctx.logger.error('%s: %s; keeping the previous target', self.config.command_topic, exc)
            self._refusing = True
            return
        self._refusing = False
        self._target = target
        self._target_ns = self.ctx.now_ns()
        self._fresh = True

    def _positions(self, msg: Any) -> list[float]:
        positions = [float(p) for p in msg.position]
        if not len(msg.name):
            return positions
        index = {name: i for i, name in enumerate(msg.name)}
        missing = [n for n in JOINT_NAMES if n not in index]
        if missing or len(positions) != len(msg.name):
            self.client.counters.inc('refused_targets')
            raise ElfinTargetError(
                f'elfin3 target refused: names {list(msg.name)} need all of {list(JOINT_NAMES)} '
                f'with one position each (got {len(positions)} positions)'
            )
        return [positions[index[n]] for n in JOINT_NAMES]

    # -- servo loop --------------------------------------------------------------------
    def _tick(self) -> None:
        try:
            self._servo()
            self._publish_joints()
        except ServoPeriodError as exc:
            self.client.mark_failed(str(exc))
        except ElfinCommandError as exc:  # logged and counted by the client
            if exc.command != 'PushServoJ':
                raise
            self.counters.inc('servo_restarts')
            self.ctx.logger.warning('controller left online control; servo restarts next cycle')

    def _servo(self) -> None:
        if self._target is None:
            return
        client = self.client
        age_s = (self.ctx.now_ns() - self._target_ns) * 1e-9
        if age_s > self.config.hold_timeout_s:
            if not self._stale:
                self._stale = True
                self.counters.inc('stale_stops')
                client.abandon_servo()
                self.ctx.logger.warning(
                    'no command on %s for %.3f s: servo stopped, arm holds position',
                    self.config.command_topic,
                    age_s,
                )
            return
        self._stale = False
        if not client.servo_active:
            client.start_servo()
            self.counters.inc('servo_starts')
        if not self._fresh:
            self.counters.inc('held_cycles')
        client.push_servo_j(self._target)
        self._fresh = False

    def _publish_joints(self) -> None:
        joints = self.client.read_joints_rad()
        msg = self.ctx.msg('sensor_msgs/msg/JointState')
        msg.header.stamp = ns_to_stamp(self.ctx.now_ns())
        msg.name = list(JOINT_NAMES)
        msg.position = np.asarray(joints, dtype=np.float64)
        self.device.publish(self._joints_pub, msg)

    # -- diagnostics -------------------------------------------------------------------
    def _health(self, level: Level, text: str) -> tuple[Level, str]:
        """WARN while servoing is stopped for lack of commands (the client's health otherwise)."""
        if level is Level.OK and self._stale:
            return Level.WARN, f'no command on {self.config.command_topic}: servo stopped'
        return level, text


main = ros_main(ElfinDriver)
