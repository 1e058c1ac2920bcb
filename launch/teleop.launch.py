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
    ``true``: the rig nodes ``touch_x_bridge``, ``teleop`` (the servo loop, which owns the
    Elfin3 link), ``ft_sensor``, ``ft_compensation`` and ``forceps_bridge`` run in one process on
    one executor (``ros2 run dafoes_ros compose NODE ...``, every node's file given to it: each
    node reads its own ``<node>:`` section). ``false``: one process per node. ``camera`` and,
    with ``sim:=true``, each simulated peer always run in a process of their own (a peer stands
    in for a separate machine).
``rig_nice`` (default ``-10``)
    Niceness of the rig's processes (composed or not): a larger CPU share than normal processes
    (a CPU hog, the estimator), so the inputs of the servo loop stay fresh. The loop itself runs
    in a process of its own at ``SCHED_FIFO`` (``loop.priority`` of config/teleop.yaml, 50).
    Where the OS refuses, the nodes say so and run at normal priority (README, "Real time").
``realtime_priority`` (default ``0``)
    ``SCHED_FIFO`` priority for every thread of the composed rig process (0: none). A whole
    Python process of ROS callbacks at real-time priority can take so much CPU that the kernel's
    real-time throttling (95 % per second) stops every real-time thread, the loop's included.
``peer_nice`` (default ``-10``)
    ``sim:=true``: niceness of each simulated peer's process; their serving threads ask for
    ``SCHED_FIFO`` themselves (``realtime_priority`` of config/<peer>.yaml, 45: below the loop).
    A peer stands in for a separate machine, so a CPU hog on this one must not make it answer
    late; the peers are not what is under test.
``recorder`` (default ``false``)
    ``true``: ``recorder`` too, with config/recorder.yaml, at ``recorder_nice`` (default 0: it
    must keep up with the rig; it never competes with the servo loop, which is real-time).
``estimator`` (default ``false``)
    ``true``: ``force_estimator`` too, with config/force_estimator.yaml and
    ``checkpoint``: the model file (default: the one that file names, the shipped R-ViT), at
    ``estimator_nice`` (default 5: the network yields the CPU to the camera and the recorder).
``fastdds_profile`` (default config/fastdds.xml)
    The Fast DDS profile of every process (``FASTRTPS_DEFAULT_PROFILES_FILE``); empty: Fast
    DDS's defaults.

Parameters go to the nodes as parameter files only, never as Python dicts, which launch_ros
writes under ``/**`` and so would reach every node of a composed process; the one exception
is ``checkpoint``, given to ``force_estimator`` alone in its own process.
"""

from launch.actions import DeclareLaunchArgument, GroupAction, SetEnvironmentVariable
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'dafoes_ros'
#: The rig nodes, composed in one process with ``composed:=true`` (``camera`` runs alone).
#: ``teleop`` owns the Elfin3 link (``elfin_driver`` is the driver for a controller of your own).
RIG = ('touch_x_bridge', 'teleop', 'ft_sensor', 'ft_compensation', 'forceps_bridge')
#: The simulated device peers (``sim:=true``), composed in a second process.
PEERS = ('elfin_sim', 'ft_sim', 'touch_x_sim', 'forceps_sim')
#: The parameter file of ``sim:=true``, after each node's own.
SIM = 'sim'
#: ``force_estimator``'s checkpoint by default: the ``checkpoint`` of config/force_estimator.yaml.
DEFAULT_CHECKPOINT = 'models/rvit-mixed.pt'


def _share(*parts: str) -> PathJoinSubstitution:
    """A file of the package's share directory."""
    return PathJoinSubstitution([FindPackageShare(PACKAGE), *parts])


def _config(name: str) -> PathJoinSubstitution:
    """``config/<name>.yaml`` in the package's share directory."""
    return _share('config', f'{name}.yaml')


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


#: The launch argument of the composed rig process's SCHED_FIFO priority.
RT = 'realtime_priority'


def _compose(
    nodes: tuple[str, ...],
    *,
    parameters: list[object],
    condition: object,
    nice: str,
    realtime: str | None = None,
) -> Node:
    """``nodes`` in one process, on one executor (no ``name``: it would rename every node).

    The process takes the niceness of the launch argument named ``nice`` and, with ``realtime``,
    ``SCHED_FIFO`` at that argument (0: nothing).
    """
    priority = ['--realtime-priority', LaunchConfiguration(realtime)] if realtime else []
    return Node(
        package=PACKAGE,
        executable='compose',
        arguments=[*nodes, '--nice', LaunchConfiguration(nice), *priority],
        parameters=parameters,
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
            DeclareLaunchArgument('rig_nice', default_value='-10', description="the rig processes' nice"),
            DeclareLaunchArgument(
                'realtime_priority',
                default_value='0',
                description='SCHED_FIFO priority of the composed rig process (0: none; the loop has its own)',
            ),
            DeclareLaunchArgument('peer_nice', default_value='-10', description="the simulated peers' nice"),
            DeclareLaunchArgument('recorder_nice', default_value='0', description="the recorder's niceness"),
            DeclareLaunchArgument('estimator_nice', default_value='5', description="the estimator's nice"),
            DeclareLaunchArgument(
                'fastdds_profile',
                default_value=_share('config', 'fastdds.xml'),
                description='Fast DDS profile of every process (empty: the defaults)',
            ),
            SetEnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE', LaunchConfiguration('fastdds_profile')),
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
                    _compose(
                        RIG, parameters=_files(RIG, sim=sim_), condition=when, nice='rig_nice', realtime=RT
                    )
                    for sim_, when in ((False, real_devices), (True, simulated))
                ],
            ),
            GroupAction(
                condition=UnlessCondition(composed),
                actions=[
                    _compose((name,), parameters=_files((name,), sim=on), condition=when, nice='rig_nice')
                    for on, when in ((False, real_devices), (True, simulated))
                    for name in RIG
                ],
            ),
            # Each simulated device stands in for a machine of its own: its own process (its own GIL),
            # composed or not; its serving threads ask for SCHED_FIFO themselves (config/<peer>.yaml).
            *(
                _compose((name,), parameters=_files((name,), sim=True), condition=simulated, nice='peer_nice')
                for name in PEERS
            ),
            _single(executable='camera', sim=False, condition=real_devices),
            _single(executable='camera', sim=True, condition=simulated),
            _compose(
                ('recorder',),
                parameters=[_config('recorder')],
                condition=IfCondition(LaunchConfiguration('recorder')),
                nice='recorder_nice',
            ),
            # Alone in its process, so the dict (written under /**) reaches force_estimator only. Not
            # `arguments=['--ros-args', '-p', ...]`: launch_ros puts its --params-file after the
            # arguments, and rcl lets the later one win, so the file's checkpoint would.
            _compose(
                ('force_estimator',),
                parameters=[
                    _config('force_estimator'),
                    {'checkpoint': ParameterValue(LaunchConfiguration('checkpoint'), value_type=str)},
                ],
                condition=IfCondition(LaunchConfiguration('estimator')),
                nice='estimator_nice',
            ),
        ]
    )
