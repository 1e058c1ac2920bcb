"""A probe node for the graph over DDS: ``python tests/rosgraph_probe.py OUT.json [--ros-args ...]``.

Subscribes to the rig's topics (decoded, so a custom type that does not cross the process
boundary intact fails here), notes each message's arrival time (host clock) and header
stamp, keeps the joints of servo commands and measured joints and the haptic positions
(for tracking figures), and writes it all as JSON when it is stopped (SIGINT).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dafoes_ros.msgs import stamp_to_ns  # noqa: E402
from dafoes_ros.nodes.host.interface import Node, NodeContext  # noqa: E402

#: Topic -> type that the probe listens to.
TOPICS = {
    '/haptic/state': 'dafoes_msgs/msg/HapticState',
    '/rig/state': 'dafoes_msgs/msg/RigState',
    '/forceps/state': 'dafoes_msgs/msg/ForcepsState',
    '/forceps/command': 'dafoes_msgs/msg/ForcepsCommand',
    '/robot/joint_states': 'sensor_msgs/msg/JointState',
    '/robot/servo_command': 'sensor_msgs/msg/JointState',
    '/force/compensated': 'geometry_msgs/msg/WrenchStamped',
    '/force/estimated': 'geometry_msgs/msg/WrenchStamped',
    '/camera/color/image_raw': 'sensor_msgs/msg/Image',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
#: Topics whose values are kept (the rest: arrival and stamp only).
KEEP = {'/robot/joint_states': 'position', '/robot/servo_command': 'position'}


class GraphProbe(Node):
    """Records arrivals of every topic in :data:`TOPICS`; writes them at shutdown."""

    NAME = 'graph_probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.out = Path(sys.argv[1])
        self.arrivals: dict[str, list[int]] = {t: [] for t in TOPICS}
        self.stamps: dict[str, list[int]] = {t: [] for t in TOPICS}
        self.values: dict[str, list[list[float]]] = {t: [] for t in (*KEEP, '/haptic/state')}
        self.diagnostics: dict[str, str] = {}
        for topic, msgtype in TOPICS.items():
            ctx.create_subscription(msgtype, topic, self._on(topic), depth=100)
        ctx.add_on_shutdown(self.write)

    def _on(self, topic: str) -> Any:
        def record(msg: Any) -> None:
            self.arrivals[topic].append(self.ctx.now_ns())
            if topic == '/diagnostics':
                for status in msg.status:
                    self.diagnostics[status.name] = f'{status.level}:{status.message}'
                return
            self.stamps[topic].append(stamp_to_ns(msg.header.stamp))
            if topic in KEEP:
                self.values[topic].append([float(v) for v in getattr(msg, KEEP[topic])])
            elif topic == '/haptic/state':
                p = msg.pose.position
                self.values[topic].append([p.x, p.y, p.z])

        return record

    def write(self) -> None:
        """Write what arrived as JSON to the output path."""
        data = {
            'arrivals': self.arrivals,
            'stamps': self.stamps,
            'values': self.values,
            'diagnostics': self.diagnostics,
        }
        self.out.write_text(json.dumps(data))


if __name__ == '__main__':
    from dafoes_ros.nodes.host.rclpy_host import run_node

    sys.exit(run_node(GraphProbe, [a for i, a in enumerate(sys.argv) if i != 1]))
