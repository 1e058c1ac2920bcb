"""``ft_compensation``: raw F/T wrench + robot joints -> the contact force at the forceps tip (Eq. 2).

Each ``geometry_msgs/WrenchStamped`` on ``topics.ft_raw`` (sensor frame) is compensated with
the sensor orientation computed from the latest ``topics.joint_states`` (gravity, tool mass
and centre of mass, biases, attenuation ``s``; see :mod:`dafoes_ros.core.ft_compensation`)
and republished on ``topics.force_compensated`` in the forceps-tip frame, same stamp.
Nothing is published while the joints are missing or older than ``joints_timeout_s``
(counted as ``no_joints`` / ``stale_joints``); the counts go to ``/diagnostics``. The load
parameters (``load.*``) come from ``dafoes calibrate-ft``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from dafoes_ros.core.ft_compensation import CompensationConfig, Compensator
from dafoes_ros.core.kinematics import TOOL_FRAME, ToolConfig, elfin3_model
from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.joint_state import ordered_positions


@dataclass
class FtCompensationTopics:
    """Topic names and timing of ``ft_compensation`` (parameters ``topics.*``)."""

    ft_raw: str = topics.FT_RAW
    joint_states: str = topics.ROBOT_JOINT_STATES
    force_compensated: str = topics.FORCE_COMPENSATED
    diagnostics: str = topics.DIAGNOSTICS
    frame_id: str = 'forceps_tip'
    joints_timeout_s: float = 0.1
    diagnostics_period_s: float = 1.0


class FtCompensation(Node):
    """The F/T compensation node (see the module docstring)."""

    NAME = 'ft_compensation'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(CompensationConfig)
        tool = ctx.declare_config(ToolConfig, prefix='tool')
        self.topics = names = ctx.declare_config(FtCompensationTopics, prefix='topics')
        for name in ('joints_timeout_s', 'diagnostics_period_s'):
            if not getattr(names, name) > 0:
                raise ParameterError(f'node {ctx.name!r}: parameter topics.{name!r} must be > 0')
        self.robot = elfin3_model(tool)
        zero = np.zeros(self.robot.n_joints)
        sensor_to_tip = self.robot.fk(zero, 'ft_sensor').actInv(self.robot.fk(zero, TOOL_FRAME))
        self.compensator = Compensator(cfg, sensor_to_tip)
        self.counts: Counter[str] = Counter()
        self._rotation: np.ndarray | None = None
        self._joints_ns = 0
        self._pub = ctx.create_publisher('geometry_msgs/msg/WrenchStamped', names.force_compensated)
        self._pub_diag = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', names.diagnostics)
        ctx.create_subscription('geometry_msgs/msg/WrenchStamped', names.ft_raw, self._on_wrench)
        ctx.create_subscription('sensor_msgs/msg/JointState', names.joint_states, self._on_joints, depth=1)
        ctx.create_timer(names.diagnostics_period_s, self.publish_diagnostics)

    def _on_joints(self, msg: Any) -> None:
        positions = ordered_positions(msg, self.robot.joint_names)
        if positions is None:
            self.counts['joints_invalid'] += 1
            return
        self._rotation = self.robot.fk(positions, 'ft_sensor').rotation
        self._joints_ns = self.ctx.now_ns()

    def _on_wrench(self, msg: Any) -> None:
        if self._rotation is None:
            self.counts['no_joints'] += 1
            return
        if self.ctx.now_ns() - self._joints_ns > self.topics.joints_timeout_s * 1e9:
            self.counts['stale_joints'] += 1
            return
        f, t = msg.wrench.force, msg.wrench.torque
        out = self.compensator.compensate(np.array([f.x, f.y, f.z, t.x, t.y, t.z]), self._rotation)
        comp = self.ctx.msg('geometry_msgs/msg/WrenchStamped')
        comp.header.stamp = msg.header.stamp
        comp.header.frame_id = self.topics.frame_id
        w = comp.wrench
        w.force.x, w.force.y, w.force.z = (float(v) for v in out[:3])
        w.torque.x, w.torque.y, w.torque.z = (float(v) for v in out[3:])
        self._pub.publish(comp)
        self.counts['published'] += 1

    def publish_diagnostics(self) -> None:
        """Publish the counters on ``/diagnostics`` (WARN while nothing can be compensated)."""
        level = Level.OK if self._rotation is not None else Level.WARN
        status = diagnostic_status(
            self.ctx.name,
            level,
            'compensating' if level is Level.OK else 'no joint states',
            dict(self.counts),
            msg=self.ctx.msg,
        )
        self._pub_diag.publish(diagnostic_array(self.ctx.now_ns(), [status], msg=self.ctx.msg))


main = ros_main(FtCompensation)
