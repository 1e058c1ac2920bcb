"""Servo the Elfin3 from ``/robot/servo_command``: ``ros2 launch dafoes_ros elfin_driver.launch.py``.

For a controller of your own (the rig's teleoperation uses launch/teleop.launch.py, whose
``teleop`` owns the Elfin3 link: do not start both on one arm). This file only describes: it
imports ``launch`` and ``launch_ros`` and names files of ``config/`` (under the package's share
directory, ``FindPackageShare``). Argument:

``sim`` (default ``false``)
    ``false``: ``elfin_driver`` with config/elfin_driver.yaml, at the controller's address
    there; a managed node left ``unconfigured`` until configured and activated
    (``ros2 run dafoes_ros lifecycle elfin_driver configure activate``).
    ``true``: ``elfin_sim`` (the simulated controller, starting in the home pose) in a process of
    its own as well, and ``config/sim.yaml`` after each node's own file: it points the driver at
    the simulated controller and sets its ``autostart``, so the driver configures and activates
    itself.
"""

from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'dafoes_ros'
#: The parameter file of ``sim:=true``, after each node's own.
SIM = 'sim'


def _config(name: str) -> PathJoinSubstitution:
    """``config/<name>.yaml`` in the package's share directory."""
    return PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', f'{name}.yaml'])


def _node(*, executable: str, sim: bool, condition: object) -> Node:
    """``executable`` alone in its process, with its own file (then config/sim.yaml when ``sim``)."""
    files = [_config(executable)] + ([_config(SIM)] if sim else [])
    return Node(
        package=PACKAGE, executable=executable, parameters=files, condition=condition, output='screen'
    )


def generate_launch_description() -> LaunchDescription:
    """The driver, for a real controller or, with ``sim:=true``, for the simulated one."""
    sim = LaunchConfiguration('sim')
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'sim', default_value='false', description='true: the simulated controller, autostarted'
            ),
            _node(executable='elfin_driver', sim=False, condition=UnlessCondition(sim)),
            _node(executable='elfin_sim', sim=True, condition=IfCondition(sim)),
            _node(executable='elfin_driver', sim=True, condition=IfCondition(sim)),
        ]
    )
