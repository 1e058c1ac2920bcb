"""The simulated device peers as nodes, and the whole ``sim:=true`` graph on the in-process host."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dafoes_ros.core.ft_compensation import ToolLoad, load_wrench
from dafoes_ros.core.kinematics import ELFIN3_HOME, elfin3_model
from dafoes_ros.devices.touch_x.motion import demo_motion
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.forceps_sim import ForcepsSim
from dafoes_ros.nodes.ft_sim import FtSim
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.host.params import load_yaml_overrides
from dafoes_ros.nodes.teleop_graph import SimulatedRig, simulated_rig
from dafoes_ros.nodes.touch_x_sim import TouchXSim, TouchXSimConfig, scripted_motion

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / 'config').glob('*.yaml'))
#: A tool heavier than the uncalibrated default, so that compensation has something to remove.
LOAD = ToolLoad(0.25, (0.01, -0.005, 0.06), (0.8, -0.5, 2.0), (0.02, -0.03, 0.01))
LOAD_PARAMETERS = {
    'load.mass': LOAD.mass,
    'load.com': list(LOAD.com),
    'load.force_bias': list(LOAD.force_bias),
    'load.torque_bias': list(LOAD.torque_bias),
}


def _force(msg: Any) -> np.ndarray:
    f = msg.wrench.force
    return np.array([f.x, f.y, f.z])


class Probe(Node):
    """Records what the rig publishes."""

    NAME = 'probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.raw: list[np.ndarray] = []
        self.compensated: list[np.ndarray] = []
        self.forceps: list[Any] = []
        self.rig: list[np.ndarray] = []
        self.images: list[tuple[int, int]] = []
        sub = ctx.create_subscription
        sub('geometry_msgs/msg/WrenchStamped', topics.FT_RAW, lambda m: self.raw.append(_force(m)), 100)
        sub(
            'geometry_msgs/msg/WrenchStamped',
            topics.FORCE_COMPENSATED,
            lambda m: self.compensated.append(_force(m)),
            100,
        )
        sub('dafoes_msgs/msg/ForcepsState', topics.FORCEPS_STATE, self.forceps.append, 100)
        sub(
            'dafoes_msgs/msg/RigState',
            topics.RIG_STATE,
            lambda m: self.rig.append(np.array(m.robot_joints)),
            100,
        )
        sub(
            'sensor_msgs/msg/Image',
            topics.CAMERA_IMAGE,
            lambda m: self.images.append((m.width, m.height)),
            10,
        )

    def clear(self) -> None:
        """Forget what was recorded so far."""
        for name in ('raw', 'compensated', 'forceps', 'rig', 'images'):
            getattr(self, name).clear()


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[tuple[SimulatedRig, Probe]]:
    host = InProcessHost(
        realtime=True, param_files=CONFIGS
    )  # the launch's files; the F/T box runs on wall time
    graph = simulated_rig(
        host,
        scripted_motion(TouchXSimConfig(motion='still')),
        forceps_link=str(tmp_path / 'forceps'),
        parameters={
            'teleop': {'mapping.deadman': True},  # the scripts hold the grey button
            'ft_compensation': LOAD_PARAMETERS,
            'camera': {'camera.width': 64, 'camera.height': 48},
        },
    )
    probe = host.add_node(Probe)
    yield graph, probe
    graph.close()


def test_the_sim_graph_compensates_to_zero_at_rest_and_follows_the_touch_x(
    rig: tuple[SimulatedRig, Probe],
) -> None:
    graph, probe = rig
    host = graph.loop.host
    host.run_for(0.3)  # links up
    probe.clear()
    host.run_for(0.9)

    # At rest in the home pose: the box weighs the tool as the Elfin3 model says ...
    assert len(probe.raw) > 50 and len(probe.compensated) > 50
    robot = elfin3_model()
    rotation = robot.fk(np.array(ELFIN3_HOME), 'ft_sensor').rotation
    expected = load_wrench(LOAD, rotation, np.array([0.0, 0.0, -9.81]))[:3]
    raw = np.mean(probe.raw, axis=0)
    assert np.linalg.norm(expected) > 2.0
    assert np.linalg.norm(raw - expected) < 0.01
    # ... and ft_compensation, with the same tool model, leaves the noise alone.
    compensated = np.linalg.norm(probe.compensated, axis=1)
    assert np.linalg.norm(np.mean(probe.compensated, axis=0)) < 0.05
    assert np.percentile(compensated, 95) < 0.05
    assert graph.ft_box.joints_received > 0

    # Forceps: the board's STATEs reach the bridge, teleop commands the grasp back to the board.
    assert len(probe.forceps) > 0.5 * 0.9 * graph.board.config.state_rate_hz
    pressures = [m.pressure for m in probe.forceps]
    assert max(pressures) - min(pressures) > 0.1  # the scripted squeeze
    assert graph.board.board.commands
    assert os.readlink(graph.board.link) == graph.board.port

    # Teleop publishes the rig state every cycle; the camera its simulated frames.
    assert len(probe.rig) > 0.8 * 0.9 / 0.005
    assert probe.images and set(probe.images) == {(64, 48)}
    start = robot.fk(probe.rig[-1]).translation
    assert np.linalg.norm(start - robot.fk(np.array(ELFIN3_HOME)).translation) < 1e-3

    # The Touch X draws its demo square: the robot follows.
    graph.loop.leader.set_motion(demo_motion(side_m=0.04, period_s=2.0))
    probe.clear()
    host.run_for(1.2)
    reach = max(np.linalg.norm(robot.fk(q).translation - start) for q in probe.rig)
    assert reach > 0.008
    moving = np.linalg.norm(probe.compensated, axis=1)
    print(
        f'\nsim rig: compensated force at rest mean {compensated.mean():.4f} N, p95 '
        f'{np.percentile(compensated, 95):.4f} N; while moving p95 {np.percentile(moving, 95):.4f} N; '
        f'tip reach {reach * 1e3:.1f} mm'
    )


def test_ft_sim_weighs_the_tool_at_the_pose_of_the_joint_states() -> None:
    with InProcessHost() as host:
        box = host.add_node(FtSim, parameters={'port': 0, **LOAD_PARAMETERS})
        ctx = host.contexts[FtSim.NAME]
        pub = ctx.create_publisher('sensor_msgs/msg/JointState', topics.ROBOT_JOINT_STATES)
        q = np.array([0.3, -0.8, 1.1, 0.5, 0.9, -0.4])
        pub.publish(ctx.msg('sensor_msgs/msg/JointState', name=list(box.robot.joint_names), position=q))
        host.spin_once()  # the subscription keeps the last message only
        pub.publish(ctx.msg('sensor_msgs/msg/JointState', position=np.zeros(3)))  # not the Elfin3: ignored
        host.spin_once()
        robot, gravity = elfin3_model(), np.array([0.0, 0.0, -9.81])
        expected = load_wrench(LOAD, robot.fk(q, 'ft_sensor').rotation, gravity)
        at_zero = load_wrench(LOAD, robot.fk(np.zeros(6), 'ft_sensor').rotation, gravity)
        assert np.allclose(box.applied, expected)
        assert np.linalg.norm(expected[:3] - at_zero[:3]) > 1.0  # the pose matters
        assert (box.joints_received, box.joints_invalid) == (1, 1)


PEER_OVERRIDES: dict[str, dict[str, Any]] = {'ft_sim': {'port': 0}, 'touch_x_sim': {}, 'forceps_sim': {}}
#: What the files set beyond the defaults: real-time priority under ``ros2 run`` (by default none).
NOT_DEFAULTS = {'realtime_priority'}


@pytest.mark.parametrize('cls', [FtSim, TouchXSim, ForcepsSim], ids=lambda c: c.NAME)
def test_each_peer_loads_its_parameter_file_which_lists_its_defaults(cls: type[Node], tmp_path: Path) -> None:
    path = ROOT / 'config' / f'{cls.NAME}.yaml'
    overrides = {**PEER_OVERRIDES[cls.NAME]}
    if cls is ForcepsSim:
        overrides['link'] = str(tmp_path / 'link')
    with InProcessHost(param_files=[path]) as host:
        host.add_node(cls, parameters=overrides)
        declared = host.contexts[cls.NAME].parameters.values
        from_file = load_yaml_overrides(path, cls.NAME)
        assert set(from_file) == set(declared), f'{path.name} must list every parameter of {cls.NAME}'
        assert {k: v for k, v in declared.items() if k not in overrides} == {
            k: v for k, v in from_file.items() if k not in overrides
        }
    with InProcessHost() as host:  # the file holds the defaults
        host.add_node(cls, parameters=overrides)
        defaults = host.contexts[cls.NAME].parameters.values
        assert {k: v for k, v in defaults.items() if k not in overrides.keys() | NOT_DEFAULTS} == {
            k: v for k, v in from_file.items() if k not in overrides.keys() | NOT_DEFAULTS
        }
        assert defaults['realtime_priority'] == 0 and from_file['realtime_priority'] > 0


def test_forceps_link_replaces_an_old_link_refuses_a_file_and_goes_on_shutdown(tmp_path: Path) -> None:
    link = tmp_path / 'forceps'
    link.symlink_to('/dev/null-old-board')
    with InProcessHost() as host:
        board = host.add_node(ForcepsSim, parameters={'link': str(link)})
        assert os.readlink(link) == board.port
    assert not link.is_symlink()
    link.write_text('not a link')
    with InProcessHost() as host, pytest.raises(ParameterError, match='link'):
        host.add_node(ForcepsSim, parameters={'link': str(link)})
    assert link.read_text() == 'not a link'


def test_touch_x_motion_selects_a_script_and_names_a_bad_file(tmp_path: Path) -> None:
    still = scripted_motion(TouchXSimConfig(motion='still'))
    assert still.sample(0.0) == still.sample(3.0) and still.sample(0.0).buttons == 1
    demo = scripted_motion(TouchXSimConfig(motion='demo', demo_side_m=0.02, demo_period_s=1.0))
    assert demo.sample(0.25).position != demo.sample(0.0).position
    missing = tmp_path / 'missing.csv'
    with pytest.raises(ParameterError, match=r'missing\.csv'):
        scripted_motion(TouchXSimConfig(motion=str(missing)))
    with pytest.raises(ParameterError, match='motion'):
        scripted_motion(TouchXSimConfig(motion='demo', demo_period_s=0.0))
