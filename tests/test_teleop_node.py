"""The ``teleop`` node on the in-process host: topics, rates, re-engage, driver refusals, parameters."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from dafoes_ros.core.kinematics import ELFIN3_HOME, elfin3_model
from dafoes_ros.core.teleop import TeleopConfig
from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.formats import topics
from dafoes_ros.msgs import new_message
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.teleop import Teleop

ROOT_CONFIG = 'config/teleop.yaml'


class Rig(Node):
    """Plays the devices around ``teleop``: stylus, measured joints, force, forceps; records outputs."""

    NAME = 'rig'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.leader = np.zeros(3)
        self.joints = ELFIN3_HOME.copy()
        self.out: dict[str, list[Any]] = {t: [] for t in ('cmd', 'rig', 'pose', 'grasp', 'diag')}
        self.pub = {
            'haptic': ctx.create_publisher('dafoes_msgs/msg/HapticState', topics.HAPTIC_STATE),
            'joints': ctx.create_publisher('sensor_msgs/msg/JointState', topics.ROBOT_JOINT_STATES),
            'force': ctx.create_publisher('geometry_msgs/msg/WrenchStamped', topics.FORCE_COMPENSATED),
            'forceps': ctx.create_publisher('dafoes_msgs/msg/ForcepsState', topics.FORCEPS_STATE),
            'reengage': ctx.create_publisher('std_msgs/msg/Empty', '/teleop/reengage'),
            'diag': ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS),
        }
        for key, kind, topic in (
            ('cmd', 'sensor_msgs/msg/JointState', topics.ROBOT_SERVO_COMMAND),
            ('rig', 'dafoes_msgs/msg/RigState', topics.RIG_STATE),
            ('pose', 'geometry_msgs/msg/PoseStamped', topics.ROBOT_EE_POSE),
            ('grasp', 'dafoes_msgs/msg/ForcepsCommand', topics.FORCEPS_COMMAND),
            ('diag', 'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS),
        ):
            ctx.create_subscription(kind, topic, self.out[key].append, depth=1000)
        ctx.create_timer(0.001, self._tick)

    def _tick(self) -> None:
        msg = self.ctx.msg('dafoes_msgs/msg/HapticState')
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in self.leader)
        msg.pose.orientation.w = 1.0
        msg.joints = np.arange(6, dtype=np.float64) * 0.1
        self.pub['haptic'].publish(msg)
        joints = self.ctx.msg('sensor_msgs/msg/JointState')
        joints.name = [f'elfin_joint{i}' for i in range(6, 0, -1)]  # any order, by name
        joints.position = self.joints[::-1].copy()
        self.pub['joints'].publish(joints)
        self.pub['forceps'].publish(self.ctx.msg('dafoes_msgs/msg/ForcepsState', pressure=0.5))

    def force(self, fz: float) -> None:
        msg = self.ctx.msg('geometry_msgs/msg/WrenchStamped')
        msg.wrench.force.z = fz
        self.pub['force'].publish(msg)

    def driver_status(self, refused: int) -> None:
        status = diagnostic_status(
            'elfin3', Level.ERROR, 'Fail 20004', {'fail_replies': refused}, msg=self.ctx.msg
        )
        self.pub['diag'].publish(diagnostic_array(self.ctx.now_ns(), [status], msg=self.ctx.msg))


@pytest.fixture
def graph() -> Any:
    host = InProcessHost(param_files=[ROOT_CONFIG])
    teleop = host.add_node(Teleop)
    rig = host.add_node(Rig)
    yield host, teleop, rig
    host.shutdown()


def _teleop_status(rig: Rig) -> dict[str, str]:
    statuses = [s for msg in rig.out['diag'] for s in msg.status if s.name == 'teleop']
    return {kv.key: kv.value for kv in statuses[-1].values}


def test_parameter_file_matches_the_defaults(graph: Any) -> None:
    _, teleop, _ = graph
    assert teleop.config == TeleopConfig()


def test_publishes_commands_state_pose_and_grasp_at_200_hz(graph: Any) -> None:
    host, _, rig = graph
    host.run_for(0.05)
    rig.leader = np.array([0.01, 0.0, 0.0])
    host.run_for(0.95)
    assert len(rig.out['cmd']) == pytest.approx(200, abs=2)
    assert len(rig.out['rig']) == len(rig.out['cmd'])
    last = rig.out['cmd'][-1]
    assert list(last.name) == [f'elfin_joint{i}' for i in range(1, 7)]
    tip = elfin3_model().fk(np.asarray(last.position)).translation
    assert tip - elfin3_model().fk(ELFIN3_HOME).translation == pytest.approx([0.005, 0.0, 0.0], abs=1e-4)
    state = rig.out['rig'][-1]
    assert np.asarray(state.robot_joints) == pytest.approx(ELFIN3_HOME)  # measured, reordered by name
    assert state.haptic_pose.position.x == pytest.approx(0.01)
    assert np.asarray(state.haptic_joints) == pytest.approx(np.arange(6) * 0.1)
    assert rig.out['pose'][-1].pose.position.x == pytest.approx(state.robot_pose.position.x)
    assert rig.out['grasp'][-1].grasp > 0.4
    status = _teleop_status(rig)
    assert status['mode'] == 'following'
    assert float(status['command_latency_ms_median']) <= 5.0
    assert 'tracking_error_mm' in status


def test_force_stop_and_reengage_by_topic(graph: Any) -> None:
    host, teleop, rig = graph
    host.run_for(0.1)
    rig.force(12.0)
    host.run_for(0.1)
    assert teleop.controller.mode.value == 'stopped'
    grasp_before = rig.out['grasp'][-1].grasp
    rig.pub['reengage'].publish(new_message('std_msgs/msg/Empty'))
    host.run_for(0.02)
    assert teleop.controller.mode.value == 'stopped'  # force still high
    assert teleop.controller.counts['reengage_refused'] == 1
    rig.force(0.5)
    rig.pub['reengage'].publish(new_message('std_msgs/msg/Empty'))
    host.run_for(0.02)
    assert teleop.controller.mode.value == 'following'
    assert rig.out['grasp'][-1].grasp >= grasp_before


def test_controller_refusals_are_surfaced(graph: Any) -> None:
    host, teleop, rig = graph
    host.run_for(0.05)
    rig.driver_status(0)
    host.run_for(0.01)
    rig.driver_status(3)
    host.run_for(1.0)
    assert teleop.controller.counts['driver_refused'] == 1
    assert int(_teleop_status(rig)['driver_refused']) == 1


def test_unreadable_joint_states_are_counted(graph: Any) -> None:
    host, teleop, rig = graph
    bad = new_message('sensor_msgs/msg/JointState')
    bad.name = ['a', 'b']
    bad.position = np.zeros(2)
    rig.pub['joints'].publish(bad)
    host.spin_once()
    assert teleop.controller.counts['joints_invalid'] == 1
