"""A probe node over DDS: ``python tests/rosgraph_probe.py OUT.json [TOPIC ...] [--ros-args ...]``.

Subscribes to the rig's topics (all of :data:`TOPICS`, or the ones named), decoding the
project's own types (a custom type that does not cross the process boundary intact fails
here), notes each message's arrival time (host clock) and header stamp, keeps the joints of
servo commands and measured joints, the haptic positions, the measured and leader tip of
``/rig/state`` and teleop's reported tracking error (for tracking figures), and writes it all
as JSON when it is stopped (SIGINT).
"""

from __future__ import annotations

import json
import struct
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
#: Seconds between two snapshots of what arrived so far (``OUT.live.json``), for tests that await
#: a condition of the running graph.
LIVE_PERIOD_S = 0.25
#: Topics whose values are kept (the rest: arrival and stamp only).
KEEP = {'/robot/joint_states': 'position', '/robot/servo_command': 'position'}
#: Topics decoded on arrival (the project's own types, the kept values, diagnostics); the
#: others are taken raw and only their header stamp is read, so the probe stays light.
DECODED = {'/haptic/state', '/rig/state', '/forceps/state', '/forceps/command', '/diagnostics', *KEEP}


class GraphProbe(Node):
    """Records arrivals of every topic in :data:`TOPICS`; writes them at shutdown."""

    NAME = 'graph_probe'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.out = Path(sys.argv[1])
        chosen = [a for a in sys.argv[2:] if a.startswith('/')] or list(TOPICS)
        self.arrivals: dict[str, list[int]] = {t: [] for t in TOPICS}
        self.stamps: dict[str, list[int]] = {t: [] for t in TOPICS}
        self.values: dict[str, list[list[float]]] = {t: [] for t in (*KEEP, '/haptic/state', '/rig/state')}
        self.diagnostics: dict[str, str] = {}
        #: The last values of each diagnostic status, by status name.
        self.diagnostic_values: dict[str, dict[str, str]] = {}
        self.teleop_tracking_mm: list[float] = []
        for topic in chosen:
            msgtype = TOPICS[topic]
            raw = topic not in DECODED
            callback = self._raw(topic) if raw else self._on(topic)
            ctx.create_subscription(msgtype, topic, callback, 100, raw=raw)
        ctx.add_on_shutdown(self.write)
        ctx.create_timer(LIVE_PERIOD_S, self.write_live)

    def _raw(self, topic: str) -> Any:
        def record(data: bytes) -> None:
            self.arrivals[topic].append(self.ctx.now_ns())
            sec, nanosec = struct.unpack_from('<iI', data, 4)  # CDR header, then Header.stamp
            self.stamps[topic].append(sec * 1_000_000_000 + nanosec)

        return record

    def _on(self, topic: str) -> Any:
        def record(msg: Any) -> None:
            self.arrivals[topic].append(self.ctx.now_ns())
            if topic == '/diagnostics':
                for status in msg.status:
                    self.diagnostics[status.name] = f'{status.level}:{status.message}'
                    values = {kv.key: kv.value for kv in status.values}
                    self.diagnostic_values[status.name] = values
                    if status.name == 'teleop' and 'tracking_error_mm' in values:
                        self.teleop_tracking_mm.append(float(values['tracking_error_mm']))
                return
            self.stamps[topic].append(stamp_to_ns(msg.header.stamp))
            if topic in KEEP:
                self.values[topic].append([float(v) for v in getattr(msg, KEEP[topic])])
            elif topic == '/haptic/state':
                p = msg.pose.position
                self.values[topic].append([p.x, p.y, p.z])
            elif topic == '/rig/state':
                r, h = msg.robot_pose.position, msg.haptic_pose.position
                self.values[topic].append([r.x, r.y, r.z, h.x, h.y, h.z])

        return record

    def write_live(self) -> None:
        """Write the arrival counts and the last diagnostics to ``OUT.live.json`` (atomically)."""
        live = {
            'arrivals': {t: len(a) for t, a in self.arrivals.items()},
            'diagnostic_values': self.diagnostic_values,
        }
        tmp = self.out.with_suffix('.live.tmp')
        tmp.write_text(json.dumps(live))
        tmp.replace(self.out.with_suffix('.live.json'))

    def write(self) -> None:
        """Write what arrived as JSON to the output path."""
        data = {
            'teleop_tracking_mm': self.teleop_tracking_mm,
            'arrivals': self.arrivals,
            'stamps': self.stamps,
            'values': self.values,
            'diagnostics': self.diagnostics,
            'diagnostic_values': self.diagnostic_values,
        }
        self.out.write_text(json.dumps(data))


if __name__ == '__main__':
    import os

    from dafoes_ros.nodes.host.rclpy_host import run_node
    from dafoes_ros.realtime.process import realtime_process

    print(realtime_process(int(os.environ.get('DAFOES_PROBE_PRIORITY', '0'))).text, flush=True)

    ros = sys.argv.index('--ros-args') if '--ros-args' in sys.argv else len(sys.argv)
    sys.exit(run_node(GraphProbe, [sys.argv[0], *sys.argv[ros:]]))
