"""``forceps_bridge``: the ESP32 forceps controller on ROS topics (docs/protocols/forceps.md).

Every STATE from the board is published once on ``state_topic`` (``dafoes_msgs/ForcepsState``,
stamped with the receive time); commands from ``command_topic`` (``dafoes_msgs/ForcepsCommand``)
are clamped to their ranges (counted) and sent. A board that stops sending (no STATE and no
HEARTBEAT for ``forceps.heartbeat_timeout_s``) publishes nothing more, reports ERROR on
``diagnostics_topic``, and the link is reopened with backoff. Under ``ros2 run`` the link is
opened, read and written (heartbeats, commands: a serial write may wait 0.1 s, a BLE one
``forceps.ble_timeout_s``) on the node's I/O thread; a command waiting there is replaced by a
newer one (counted in ``writes_replaced``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

from dafoes_ros.devices.forceps.client import ForcepsClient, ForcepsConfig
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.protocols import forceps as proto

#: A STATE of the board and its receive time (host clock, ns).
Received = tuple[int, proto.Reading]


@dataclass
class ForcepsBridgeConfig(DeviceNodeConfig):
    """Parameters of ``forceps_bridge`` (the link settings under ``forceps.``)."""

    forceps: ForcepsConfig = field(default_factory=ForcepsConfig)
    state_topic: str = topics.FORCEPS_STATE
    command_topic: str = topics.FORCEPS_COMMAND
    frame_id: str = 'forceps'
    poll_rate_hz: float = 200.0


class ForcepsBridge(Node):
    """The forceps bridge node (see the module docstring)."""

    NAME = 'forceps_bridge'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(ForcepsBridgeConfig)
        require_positive(ctx, poll_rate_hz=cfg.poll_rate_hz)
        self.client = ForcepsClient(cfg.forceps, clock_ns=ctx.now_ns)
        self._state_pub = ctx.create_publisher('dafoes_msgs/msg/ForcepsState', cfg.state_topic)
        ctx.create_subscription(
            'dafoes_msgs/msg/ForcepsCommand', cfg.command_topic, self._on_command, depth=1
        )
        self.device = DeviceRunner(
            ctx, self.client, cfg, period_s=1.0 / cfg.poll_rate_hz, read=self._read, handle=self._publish
        )

    def _read(self) -> list[Received]:
        """The new readings, stamped now (the I/O side: reads, heartbeats, liveness)."""
        now_ns = self.ctx.now_ns()
        return [(now_ns, reading) for reading in self.client.poll()]

    def _publish(self, received: Sequence[Received]) -> None:
        for stamp_ns, reading in received:
            self.device.publish(self._state_pub, self._to_msg(stamp_ns, reading))

    def _to_msg(self, stamp_ns: int, reading: proto.Reading) -> Any:
        msg = self.ctx.msg('dafoes_msgs/msg/ForcepsState')
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = self.config.frame_id
        msg.pressure = reading.pressure
        msg.grasp = reading.grasp
        msg.motor_command = reading.motor
        msg.seq = reading.seq
        return msg

    def _on_command(self, msg: Any) -> None:
        command = partial(self.client.send_command, float(msg.grasp), float(msg.motor_command))
        self.device.write('command', command)


main = ros_main(ForcepsBridge)
