"""``teleop``: Touch X stylus -> Elfin3 servo commands every 5 ms, forceps grasp, rig state.

Every ``period_s`` the node steps :class:`~dafoes_ros.core.teleop.TeleopController` and
publishes the joint command it returns on ``topics.servo_command`` (``sensor_msgs/JointState``,
rad, named joints; nothing while no measured joints arrived), the 26-element rig state
(``dafoes_msgs/RigState``: measured tip pose and joints, last stylus pose and joints), the
measured forceps-tip pose (``geometry_msgs/PoseStamped``) and the forceps command.
Clamps and refusals are counted and logged (at most once per second per kind); the
counters, the mode, the tracking error (commanded against measured tip) and the command
latency (age of the stylus sample a command is computed from) go to ``/diagnostics``.
A force stop is lifted by a message on ``topics.reengage`` (``std_msgs/Empty``). The robot
controller's own refusals are read from the driver's diagnostics (status
``topics.driver_status``, counters ``fail_replies`` and ``refused_targets``): each increase
is counted as ``driver_refused``, logged, and resynchronises the command on the measured joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dafoes_ros.core.kinematics import as_pose7
from dafoes_ros.core.teleop import GraspCommander, Mode, TeleopCommand, TeleopConfig, TeleopController
from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.joint_state import ordered_positions

#: Driver diagnostic counters that mean the controller refused something.
DRIVER_REFUSAL_KEYS = ('fail_replies', 'refused_targets')
#: Seconds between two log lines about the same kind of clamp or refusal.
LOG_INTERVAL_S = 1.0


@dataclass
class TeleopTopics:
    """Topic names of ``teleop`` (parameters ``topics.*``)."""

    haptic_state: str = topics.HAPTIC_STATE
    joint_states: str = topics.ROBOT_JOINT_STATES
    force: str = topics.FORCE_COMPENSATED
    forceps_state: str = topics.FORCEPS_STATE
    servo_command: str = topics.ROBOT_SERVO_COMMAND
    rig_state: str = topics.RIG_STATE
    ee_pose: str = topics.ROBOT_EE_POSE
    forceps_command: str = topics.FORCEPS_COMMAND
    diagnostics: str = topics.DIAGNOSTICS
    reengage: str = '/teleop/reengage'
    driver_status: str = 'elfin3'
    base_frame: str = 'elfin_base_link'
    diagnostics_period_s: float = 1.0


def _set_pose(pose: Any, seven: np.ndarray) -> None:
    p, q = pose.position, pose.orientation
    p.x, p.y, p.z = (float(v) for v in seven[:3])
    q.x, q.y, q.z, q.w = (float(v) for v in seven[3:])


class Teleop(Node):
    """The teleoperation node (see the module docstring)."""

    NAME = 'teleop'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(TeleopConfig)
        self.topics = names = ctx.declare_config(TeleopTopics, prefix='topics')
        self.controller = TeleopController(cfg)
        self.grasp = GraspCommander(cfg.grasp, cfg.period_s)
        self.robot = self.controller.robot.copy()  # for the measured pose
        self.last_command: TeleopCommand | None = None
        self.measured: np.ndarray | None = None
        self.haptic: Any = None
        self._haptic_ns = 0
        self.latency_ns: list[int] = []
        self._last_log_ns: dict[str, int] = {}
        self._driver_refusals: int | None = None
        self._pub_cmd = ctx.create_publisher('sensor_msgs/msg/JointState', names.servo_command, depth=1)
        self._pub_rig = ctx.create_publisher('dafoes_msgs/msg/RigState', names.rig_state)
        self._pub_pose = ctx.create_publisher('geometry_msgs/msg/PoseStamped', names.ee_pose)
        self._pub_grasp = ctx.create_publisher('dafoes_msgs/msg/ForcepsCommand', names.forceps_command)
        self._pub_diag = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', names.diagnostics)
        ctx.create_subscription('dafoes_msgs/msg/HapticState', names.haptic_state, self._on_haptic, depth=1)
        ctx.create_subscription('sensor_msgs/msg/JointState', names.joint_states, self._on_joints, depth=1)
        ctx.create_subscription('geometry_msgs/msg/WrenchStamped', names.force, self._on_force, depth=1)
        ctx.create_subscription(
            'dafoes_msgs/msg/ForcepsState', names.forceps_state, self._on_forceps, depth=1
        )
        ctx.create_subscription('std_msgs/msg/Empty', names.reengage, self._on_reengage)
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', names.diagnostics, self._on_diagnostics
        )
        ctx.create_timer(cfg.period_s, self._tick)
        ctx.create_timer(names.diagnostics_period_s, self.publish_diagnostics)

    # -- inputs --------------------------------------------------------------------------
    def _on_haptic(self, msg: Any) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        clutch = bool(int(msg.buttons) & int(msg.BUTTON_CLUTCH))
        now = self.ctx.now_ns()
        if self.controller.on_leader(np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w]), clutch, now):
            self.haptic, self._haptic_ns = msg, now
        else:
            self._log('leader_invalid', f'{self.topics.haptic_state}: invalid stylus pose ignored')

    def _on_joints(self, msg: Any) -> None:
        positions = ordered_positions(msg, self.robot.joint_names)
        if positions is not None and self.controller.on_joints(positions, self.ctx.now_ns()):
            self.measured = positions
            return
        if positions is None:
            self.controller.counts['joints_invalid'] += 1
        self._log('joints_invalid', f'{self.topics.joint_states}: unreadable or out-of-limit joints ignored')

    def _on_force(self, msg: Any) -> None:
        f = msg.wrench.force
        was_stopped = self.controller.stopped
        if not self.controller.on_force(np.array([f.x, f.y, f.z]), self.ctx.now_ns()) and not was_stopped:
            self.ctx.logger.error(
                '%s: force %.2f N above the %.2f N limit: robot stopped, publish on %s to re-engage',
                self.topics.force,
                self.controller.force,
                self.config.safety.force_limit_n,
                self.topics.reengage,
            )

    def _on_forceps(self, msg: Any) -> None:
        self.grasp.on_state(float(msg.pressure), self.ctx.now_ns())

    def _on_reengage(self, msg: Any) -> None:
        if self.controller.reengage():
            self.ctx.logger.info('re-engaged on %s', self.topics.reengage)
        else:
            self.ctx.logger.error(
                're-engage refused: force %.2f N still above the limit', self.controller.force
            )

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name != self.topics.driver_status:
                continue
            values = {kv.key: kv.value for kv in status.values}
            refusals = sum(int(values[k]) for k in DRIVER_REFUSAL_KEYS if str(values.get(k, '')).isdigit())
            if self._driver_refusals is not None and refusals > self._driver_refusals:
                self.controller.on_driver_refusal(status.message)
                self.ctx.logger.error(
                    'robot controller refused %d command(s): %s (last error: %s)',
                    refusals - self._driver_refusals,
                    status.message,
                    values.get('last_error', ''),
                )
            self._driver_refusals = refusals

    # -- cycle ---------------------------------------------------------------------------
    def _tick(self) -> None:
        now = self.ctx.now_ns()
        command = self.controller.step(now)
        if command is None:
            return
        stamp = ns_to_stamp(now)
        msg = self.ctx.msg('sensor_msgs/msg/JointState')
        msg.header.stamp = stamp
        msg.name = list(self.robot.joint_names)
        msg.position = np.asarray(command.joints, dtype=np.float64)
        self._pub_cmd.publish(msg)
        self.last_command = command
        if command.mode is Mode.FOLLOWING and self.haptic is not None:
            self.latency_ns.append(now - self._haptic_ns)
            del self.latency_ns[:-1000]
        for event in command.events:
            self._log(event, f'command limited: {event}')
        self._publish_state(stamp)
        grasp = self.grasp.step(now, hold=command.mode is Mode.STOPPED)
        if grasp is not None:
            out = self.ctx.msg(
                'dafoes_msgs/msg/ForcepsCommand', grasp=grasp.grasp, motor_command=grasp.motor_command
            )
            out.header.stamp = stamp
            self._pub_grasp.publish(out)

    def _publish_state(self, stamp: Any) -> None:
        if self.measured is None:
            return
        tip = as_pose7(self.robot.fk(self.measured))
        pose = self.ctx.msg('geometry_msgs/msg/PoseStamped')
        pose.header.stamp = stamp
        pose.header.frame_id = self.topics.base_frame
        _set_pose(pose.pose, tip)
        self._pub_pose.publish(pose)
        rig = self.ctx.msg('dafoes_msgs/msg/RigState')
        rig.header.stamp = stamp
        rig.header.frame_id = self.topics.base_frame
        _set_pose(rig.robot_pose, tip)
        rig.robot_joints = np.asarray(self.measured, dtype=np.float64)
        if self.haptic is not None:
            rig.haptic_pose = self.haptic.pose
            rig.haptic_joints = np.asarray(self.haptic.joints, dtype=np.float64)
        self._pub_rig.publish(rig)

    def _log(self, kind: str, text: str) -> None:
        now = self.ctx.now_ns()
        last = self._last_log_ns.get(kind)
        if last is None or now - last >= LOG_INTERVAL_S * 1e9:
            self._last_log_ns[kind] = now
            self.ctx.logger.warning('%s (%d so far)', text, self.controller.counts[kind])

    # -- diagnostics ---------------------------------------------------------------------
    def tracking_error_m(self) -> float | None:
        """Distance between the commanded and the measured forceps tip (m)."""
        if self.last_command is None or self.measured is None:
            return None
        return float(
            np.linalg.norm(self.last_command.tip_pose[:3] - self.robot.fk(self.measured).translation)
        )

    def publish_diagnostics(self) -> None:
        """Publish the mode, every counter, tracking error and latency on ``/diagnostics``."""
        mode = self.controller.mode
        level = {Mode.FOLLOWING: Level.OK, Mode.CLUTCHED: Level.OK, Mode.STOPPED: Level.ERROR}.get(
            mode, Level.WARN
        )
        values: dict[str, object] = {'mode': mode.value, **dict(sorted(self.controller.counts.items()))}
        error = self.tracking_error_m()
        if error is not None:
            values['tracking_error_mm'] = f'{error * 1e3:.3f}'
        if self.latency_ns:
            values['command_latency_ms_median'] = f'{np.median(self.latency_ns) * 1e-6:.3f}'
        status = diagnostic_status(self.ctx.name, level, f'teleop {mode.value}', values, msg=self.ctx.msg)
        self._pub_diag.publish(diagnostic_array(self.ctx.now_ns(), [status], msg=self.ctx.msg))


main = ros_main(Teleop)
