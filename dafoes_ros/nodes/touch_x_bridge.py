"""``touch_x_bridge``: the robot side of the Touch X TCP link (docs/protocols/touch_x.md).

Listens on ``server.bind_host:server.port`` (loopback by default) and accepts only
``server.peer_host``. The Touch X sends STATEs at 1 kHz; the bridge polls the link at
``poll_rate_hz`` (200 Hz, the rate teleop consumes) and publishes the newest STATE of each
poll once on ``state_topic`` (``dafoes_msgs/HapticState``, stamped with the receive time;
``seq`` tells how many were skipped). ``publish_all: true`` publishes every STATE instead.
A stale leader (no STATE for
``server.stale_timeout_s``) publishes nothing and reports ERROR, never the old sample again.
Force feedback from ``feedback_topic`` (``geometry_msgs/WrenchStamped``, force part, N) is
clamped to ``server.max_force_n`` (counted) and sent to the haptic PC, naming the STATE it
answers: the newest received by the message's header stamp (the stamp of the estimate; zero:
the newest received), from which the haptic PC measures the feedback's age. Under ``ros2 run`` the
listener is opened (``server.peer_host`` resolved, which may wait on DNS) on the node's I/O
thread (:mod:`~dafoes_ros.nodes.device_node`); the polls and the feedback stay on the executor:
neither waits (sockets without blocking, feedback queued by
:meth:`~dafoes_ros.devices.link.TcpLink.queue`, a peer that leaves it unread dropped as stalled).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dafoes_ros.devices.touch_x.client import TouchXServer, TouchXServerConfig
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp, stamp_to_ns
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.protocols import touch_x as proto


@dataclass
class TouchXBridgeConfig(DeviceNodeConfig):
    """Parameters of ``touch_x_bridge`` (the link settings under ``server.``)."""

    server: TouchXServerConfig = field(default_factory=TouchXServerConfig)
    state_topic: str = topics.HAPTIC_STATE
    feedback_topic: str = topics.HAPTIC_FEEDBACK
    frame_id: str = 'touch_x_base'
    poll_rate_hz: float = 200.0
    publish_all: bool = False


class TouchXBridge(Node):
    """The Touch X bridge node (see the module docstring)."""

    NAME = 'touch_x_bridge'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(TouchXBridgeConfig)
        require_positive(ctx, poll_rate_hz=cfg.poll_rate_hz)
        self.server = TouchXServer(cfg.server, clock_ns=ctx.now_ns)
        self._state_pub = ctx.create_publisher('dafoes_msgs/msg/HapticState', cfg.state_topic)
        ctx.create_subscription(
            'geometry_msgs/msg/WrenchStamped', cfg.feedback_topic, self._on_feedback, depth=1
        )
        self.device = DeviceRunner(ctx, self.server, cfg, period_s=1.0 / cfg.poll_rate_hz, step=self._poll)

    def _poll(self) -> None:
        states = self.server.poll()
        for state in states if self.config.publish_all else states[-1:]:
            self.device.publish(self._state_pub, self._to_msg(state))

    def _to_msg(self, state: proto.State) -> Any:
        msg = self.ctx.msg('dafoes_msgs/msg/HapticState')
        msg.header.stamp = ns_to_stamp(self.ctx.now_ns())
        msg.header.frame_id = self.config.frame_id
        p, q = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = state.position
        q.x, q.y, q.z, q.w = state.orientation
        msg.joints = np.asarray(state.joints, dtype=np.float64)
        msg.buttons = state.buttons
        msg.seq = state.seq
        return msg

    def _on_feedback(self, msg: Any) -> None:
        f = msg.wrench.force
        stamp = stamp_to_ns(msg.header.stamp)
        self.server.send_feedback((float(f.x), float(f.y), float(f.z)), stamp_ns=stamp or None)


main = ros_main(TouchXBridge)
