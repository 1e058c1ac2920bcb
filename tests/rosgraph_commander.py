"""A servo commander over DDS: ``python tests/rosgraph_commander.py --ros-args --params-file FILE``.

Publishes ``sensor_msgs/JointState`` targets (the Elfin3 joint names, ``positions`` in rad) on
``topic`` every ``1 / rate_hz`` s until it is stopped (SIGINT): what a controller of the user's
own sends ``elfin_driver``. Its parameters are the ``servo_commander:`` section of the file.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from dafoes_ros.devices.elfin.spec import JOINT_NAMES  # noqa: E402
from dafoes_ros.formats import topics  # noqa: E402
from dafoes_ros.nodes.host.interface import Node, NodeContext  # noqa: E402


@dataclass
class CommanderConfig:
    """What is published, where, and how often."""

    topic: str = topics.ROBOT_SERVO_COMMAND
    rate_hz: float = 50.0
    positions: list[float] = field(default_factory=lambda: [0.0] * len(JOINT_NAMES))


class ServoCommander(Node):
    """Publishes the same joint target at ``rate_hz``."""

    NAME = 'servo_commander'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(CommanderConfig)
        self._pub = ctx.create_publisher('sensor_msgs/msg/JointState', cfg.topic)
        ctx.create_timer(1.0 / cfg.rate_hz, self.publish)

    def publish(self) -> None:
        """Publish the target once."""
        msg = self.ctx.msg('sensor_msgs/msg/JointState', name=list(JOINT_NAMES))
        msg.position = np.asarray(self.config.positions, dtype=np.float64)
        self._pub.publish(msg)


if __name__ == '__main__':
    from dafoes_ros.nodes.host.rclpy_host import run_node

    sys.exit(run_node(ServoCommander))
