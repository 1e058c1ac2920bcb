"""``elfin_driver``: servo commands in, ``PushServoJ`` to the Elfin3 out, measured joints back.

A managed (lifecycle) node, as ``teleop`` is, for a controller of your own on
``command_topic``:

* ``configure`` connects to the controller and self-checks: the handshake
  (``ReadRobotState``), ``StartServo`` with ``elfin.servo_period_s`` and ``elfin.lookahead_s``
  (the controller accepts the servo period; no ``PushServoJ`` follows, so it leaves online
  control again after its 2-cycle timeout, the arm where it is) and ``ReadActPos``. A failure
  (unreachable, not an Elfin3, the period refused) fails the transition: error processing
  closes the link and the node is ``unconfigured``, the error logged and on ``/diagnostics``.
  From then on the measured joints are published every servo period.
* ``activate`` starts servo: only now are commands pushed. The arm never servos before;
  commands received while the node is not active are dropped and counted
  (``inactive_commands``), never pushed later.
* ``deactivate`` holds the arm: pushing stops, the controller leaves online control after its
  2-cycle timeout and holds the last position; the joints are still published.
* ``cleanup`` closes the link. With ``autostart`` (the simulated controller,
  config/sim.yaml) the node configures and activates itself
  (``ros2 run dafoes_ros lifecycle elfin_driver configure activate`` otherwise).

The connect of ``configure`` runs on the executor, as a transition waits for its answer
(``teleop``'s does too); the reconnects that follow run on the device's I/O thread under rclpy
(:class:`~dafoes_ros.nodes.device_node.DeviceRunner`). While active, every servo period
(5 ms by default) the node pushes the latest target of ``command_topic``
(``sensor_msgs/JointState``, rad; by joint name, or in order when names are empty). Targets
that are not finite or outside the Elfin3 joint limits are refused (counted, logged) and the
previous target stays.

No stale command goes out silently: a period without a new command re-sends the last
target and counts it in ``held_cycles``; after ``hold_timeout_s`` without a command the
node stops pushing (``stale_stops``, diagnostics WARN) and the controller leaves online
control, holding the arm where it is; the next command starts servo again. A lost link is
reconnected with backoff, publishing nothing meanwhile. A device fault while active deactivates
the node through its error transition (link closed, ``unconfigured``, diagnostics ERROR with
the reason): a servo period the controller refuses (no reconnect), or a link lost for longer
than ``lost_timeout_s``. The status on ``/diagnostics`` carries ``lifecycle`` (the state) and
``lifecycle_error`` (why the last transition failed).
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
from dafoes_ros.errors import DeviceError
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import NodeContext
from dafoes_ros.nodes.lifecycle import LifecycleNode, State, Transition


@dataclass
class ElfinDriverConfig(DeviceNodeConfig):
    """Parameters of ``elfin_driver`` (the controller settings under ``elfin.``)."""

    elfin: ElfinConfig = field(default_factory=ElfinConfig)
    command_topic: str = topics.ROBOT_SERVO_COMMAND
    joint_states_topic: str = topics.ROBOT_JOINT_STATES
    #: Without a new command for this long, servoing stops.
    hold_timeout_s: float = 0.1
    #: A link lost this long while active is given up: the error transition.
    lost_timeout_s: float = 2.0


class ElfinDriver(LifecycleNode):
    """The Elfin3 driver node (see the module docstring)."""

    NAME = 'elfin_driver'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(ElfinDriverConfig)
        require_positive(
            ctx,
            **{
                'elfin.servo_period_s': cfg.elfin.servo_period_s,
                'hold_timeout_s': cfg.hold_timeout_s,
                'lost_timeout_s': cfg.lost_timeout_s,
            },
        )
        # The reconnect backoff runs on the host clock (deterministic on the in-process host).
        self.client = ElfinClient(cfg.elfin, clock=lambda: ctx.now_ns() * 1e-9)
        self._target: tuple[float, ...] | None = None
        self._target_ns = 0
        self._fresh = False
        self._stale = False
        self._refusing = False
        self._told_inactive = False
        self._joints_pub = ctx.create_publisher('sensor_msgs/msg/JointState', cfg.joint_states_topic)
        ctx.create_subscription('sensor_msgs/msg/JointState', cfg.command_topic, self._on_command, depth=1)
        self.device = DeviceRunner(
            ctx,
            self.client,
            cfg,
            period_s=cfg.elfin.servo_period_s,
            step=self._tick,
            refine_health=self._health,
            counters=(
                'commands',
                'inactive_commands',
                'held_cycles',
                'stale_stops',
                'servo_starts',
                'servo_restarts',
            ),
            managed=True,
            on_fault=self._on_fault,
            lost_timeout_s=cfg.lost_timeout_s,
            extra_values=lambda: {'lifecycle': self.state.value, 'lifecycle_error': self.last_error},
        )
        self.counters = self.device.counters

    # -- lifecycle (executor thread) -----------------------------------------------------
    def on_configure(self) -> None:
        """Connect and self-check (servo period accepted, joints read); publish the joints from now on."""
        self.device.start(self._self_check)

    def _self_check(self) -> None:
        client, elfin = self.client, self.config.elfin
        client.start_servo()  # ServoPeriodError: the controller refuses the period
        client.abandon_servo()  # no PushServoJ before activate: the controller leaves online control
        joints = client.read_joints_rad()
        self.ctx.logger.info(
            'elfin3 at %s: servo_period_s %s s accepted, joints %s rad',
            client.address,
            elfin.servo_period_s,
            np.round(joints, 4).tolist(),
        )

    def on_activate(self) -> None:
        """Start servo: from now on the commands received are pushed."""
        if self.device.fault:
            raise DeviceError(self.device.fault)
        self._reset()

    def on_deactivate(self) -> None:
        """Hold the arm: stop pushing; the controller leaves online control and holds the last position.

        A device fault makes this the error transition.
        """
        self._reset()
        if self.device.fault:
            raise DeviceError(self.device.fault)

    def on_cleanup(self) -> None:
        """Close the link."""
        self.device.stop()

    def on_shutdown(self) -> None:
        """Stop pushing and close the link (from any state)."""
        self._reset()
        self.device.stop()

    def on_error(self, error: str) -> None:
        """Stop pushing (the controller holds the arm) and close the link."""
        self.on_shutdown()

    def _reset(self) -> None:
        """No target, no servo: the next push, if any, starts servo from a new command."""
        self._target = None
        self._fresh = self._stale = self._told_inactive = False
        self.client.abandon_servo()

    def _on_fault(self, reason: str) -> None:
        if self.state is State.ACTIVE:
            self.request(Transition.DEACTIVATE)

    # -- commands ----------------------------------------------------------------------
    def _on_command(self, msg: Any) -> None:
        self.counters.inc('commands')
        if self.state is not State.ACTIVE:
            self.counters.inc('inactive_commands')
            if not self._told_inactive:
                self._told_inactive = True
                self.ctx.logger.warning(
                    '%s: command ignored, the driver is %s (activate to servo)',
                    self.config.command_topic,
                    self.state.value,
                )
            return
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
            if self.state is State.ACTIVE:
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
        """The client's health, refined: ERROR after a failed transition, WARN while not active or
        while servoing is stopped for lack of commands."""
        if self.state is not State.ACTIVE:
            if self.last_error:
                return Level.ERROR, f'{self.state.value}: {self.last_error}'
            return max(level, Level.WARN), f'{self.state.value}, not servoing: {text}'
        if level is Level.OK and self._stale:
            return Level.WARN, f'no command on {self.config.command_topic}: servo stopped'
        return level, text


main = ros_main(ElfinDriver)
