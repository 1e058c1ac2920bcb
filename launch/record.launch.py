"""Record a synthetic session: ``ros2 launch dafoes_ros record.launch.py [params_file:=...]``.

Starts the synthetic rig source and the recorder, both reading ``config/recorder.yaml`` of the
package's share directory (``FindPackageShare``) or the file ``params_file`` names (each node
takes its own ``<node>: ros__parameters:`` section and the ``/**`` one). This file only
describes: it imports ``launch`` and ``launch_ros``.
"""

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'dafoes_ros'


def generate_launch_description() -> LaunchDescription:
    """The synthetic source and the recorder, with one parameter file."""
    default_params = PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', 'recorder.yaml'])
    params = LaunchConfiguration('params_file')
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file', default_value=default_params, description='ROS 2 parameter YAML file'
            ),
            Node(package=PACKAGE, executable='synthetic_source', parameters=[params], output='screen'),
            Node(package=PACKAGE, executable='recorder', parameters=[params], output='screen'),
        ]
    )
