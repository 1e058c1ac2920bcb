"""Bring the rig up for teleoperation: ``ros2 launch dafoes_ros teleop.launch.py [ARG:=VALUE ...]``.

This file only describes: it imports ``launch`` and ``launch_ros`` and names files of
``config/`` (under the package's share directory, ``FindPackageShare``); every value lives
in those files. Arguments:

``sim`` (default ``false``)
    ``false``: the real devices, at the addresses and ports of each ``config/<node>.yaml``.
    ``true``: the simulated peers as well, each with its ``config/<peer>.yaml`` —
    ``elfin_sim`` (the Elfin3 controller, starting in the home pose with the forceps down),
    ``ft_sim`` (the SRI box, loaded by the tool's weight at the arm's pose with the gravity,
    load and tool frames of config/ft_compensation.yaml, which it reads itself: parameter
    ``compensation_file``), ``touch_x_sim`` (the Touch X playing ``motion`` of
    config/touch_x_sim.yaml to the bridge's port) and ``forceps_sim`` (the ESP32 on a pty
    behind the symbolic link ``link`` of config/forceps_sim.yaml) — and ``config/sim.yaml``
    after every node's own file: it points each client at its peer, sets the camera's
    simulated source and ``teleop``'s ``mapping.deadman: true`` (the scripted operator holds
    the grey button while drawing). The values it repeats from the peers' files and from
    ``ELFIN3_HOME`` are checked equal by tests/test_teleop_launch.py.
``composed`` (default ``true``)
    ``true``: the rig nodes ``touch_x_bridge``, ``teleop``, ``elfin_driver``, ``ft_sensor``,
    ``ft_compensation`` and ``forceps_bridge`` run in one process on one executor
    (``ros2 run dafoes_ros compose NODE ...``, every node's file given to it: each node reads
    its own ``<node>:`` section), and with ``sim:=true`` the four peers in a second one.
    ``false``: one process per node. ``camera`` always runs in its own process.
``recorder`` (default ``false``)
    ``true``: ``recorder`` too, with config/recorder.yaml.
``estimator`` (default ``false``)
    ``true``: ``force_estimator`` too, with config/force_estimator.yaml and
    ``checkpoint``: the model file (default: the one that file names).

Parameters go to the nodes as parameter files only, never as Python dicts, which launch_ros
writes under ``/**`` and so would reach every node of a composed process; the one exception
is ``checkpoint``, given to ``force_estimator`` alone in its own process.
"""

from launch.actions import DeclareLaunchArgument, GroupAction
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'dafoes_ros'
#: The rig nodes, composed in one process with ``composed:=true`` (``camera`` runs alone).
RIG = ('touch_x_bridge', 'teleop', 'elfin_driver', 'ft_sensor', 'ft_compensation', 'forceps_bridge')
#: The simulated device peers (``sim:=true``), composed in a second process.
PEERS = ('elfin_sim', 'ft_sim', 'touch_x_sim', 'forceps_sim')
#: The parameter file of ``sim:=true``, after each node's own.
SIM = 'sim'
#: ``force_estimator``'s checkpoint by default: the ``checkpoint`` of config/force_estimator.yaml.
DEFAULT_CHECKPOINT = 'models/rvit.pt'


def _config(name: str) -> PathJoinSubstitution:
    """``config/<name>.yaml`` in the package's share directory."""
    return PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', f'{name}.yaml'])


def _files(nodes: tuple[str, ...], *, sim: bool) -> list[PathJoinSubstitution]:
    """The parameter files of ``nodes``: each one's own, then config/sim.yaml when ``sim``."""
    return [_config(name) for name in nodes] + ([_config(SIM)] if sim else [])


def _single(*, executable: str, sim: bool, condition: object) -> Node:
    """``executable`` alone in its process."""
    return Node(
        package=PACKAGE,
        executable=executable,
        parameters=_files((executable,), sim=sim),
        condition=condition,
        output='screen',
    )


def _compose(nodes: tuple[str, ...], *, sim: bool, condition: object, realtime: bool = False) -> Node:
    """``nodes`` in one process, on one executor (no ``name``: it would rename every node).

    ``realtime``: the process asks for ``SCHED_FIFO`` at the ``realtime_priority`` argument.
    """
    priority = ['--realtime-priority', LaunchConfiguration('realtime_priority')] if realtime else []
    return Node(
        package=PACKAGE,
        executable='compose',
        arguments=[*nodes, *priority],
        parameters=_files(nodes, sim=sim),
        condition=condition,
        output='screen',
    )


def generate_launch_description() -> LaunchDescription:
    """The rig with real or simulated devices, composed or one process per node."""
    sim, composed = LaunchConfiguration('sim'), LaunchConfiguration('composed')
    real_devices, simulated = UnlessCondition(sim), IfCondition(sim)
    return LaunchDescription(
        [
            DeclareLaunchArgument('sim', default_value='false', description='true: simulated devices'),
            DeclareLaunchArgument(
                'composed',
                default_value='true',
                description='true: the rig nodes in one process, the peers in another',
            ),
            DeclareLaunchArgument(
                'realtime_priority',
                default_value='0',
                description='SCHED_FIFO priority of the composed rig process (0: normal scheduling)',
            ),
            DeclareLaunchArgument('recorder', default_value='false', description='true: start the recorder'),
            DeclareLaunchArgument(
                'estimator', default_value='false', description='true: start force_estimator'
            ),
            DeclareLaunchArgument(
                'checkpoint',
                default_value=DEFAULT_CHECKPOINT,
                description="force_estimator's model file (.pt)",
            ),
            GroupAction(
                condition=IfCondition(composed),
                actions=[
                    _compose(RIG, sim=False, condition=real_devices, realtime=True),
                    _compose(RIG, sim=True, condition=simulated, realtime=True),
                    _compose(PEERS, sim=True, condition=simulated, realtime=True),
                ],
            ),
            GroupAction(
                condition=UnlessCondition(composed),
                actions=[
                    *(_single(executable=name, sim=False, condition=real_devices) for name in RIG),
                    *(_single(executable=name, sim=True, condition=simulated) for name in RIG + PEERS),
                ],
            ),
            _single(executable='camera', sim=False, condition=real_devices),
            _single(executable='camera', sim=True, condition=simulated),
            _single(executable='recorder', sim=False, condition=IfCondition(LaunchConfiguration('recorder'))),
            # Alone in its process, so the dict (written under /**) reaches force_estimator only. Not
            # `arguments=['--ros-args', '-p', ...]`: launch_ros puts its --params-file after the
            # arguments, and rcl lets the later one win, so the file's checkpoint would.
            Node(
                package=PACKAGE,
                executable='force_estimator',
                parameters=[
                    _config('force_estimator'),
                    {'checkpoint': ParameterValue(LaunchConfiguration('checkpoint'), value_type=str)},
                ],
                condition=IfCondition(LaunchConfiguration('estimator')),
                output='screen',
            ),
        ]
    )
