"""``ft_sensor``: the SRI F/T box streamed to ``geometry_msgs/WrenchStamped``.

The node connects to the box, configures it (``sensor.sample_rate_hz``, SUM checksums,
zeroing if ``sensor.zero_on_connect``), starts the stream and, every ``poll_period_s``,
publishes each frame received on ``topic`` (default ``/ft/raw``, in the sensor frame
``frame_id``, uncompensated) stamped with its capture time. Dropped frames, package-number
gaps, bad checksums, stalls and reconnects are counted in the diagnostics; while the box is
unreachable nothing is published (no stale values). The box streams on wall time, so on
the in-process host run this node with ``realtime=True``; stamps come from the host clock.
Under ``ros2 run`` the connects and the box's configuration (a reply timeout per setting)
run on the node's I/O thread (:mod:`~dafoes_ros.nodes.device_node`); the executor only polls
the connected socket, which never waits, and publishes.

Gravity and tool-mass compensation (paper Eq. 2) is not done here: the ``ft_compensation``
node consumes ``/ft/raw``. Every sample passes through :meth:`FtSensor.handle_sample`, the
one place to call a compensation core in-process should the two nodes ever be merged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.sri_ft.client import FtSample, FtSensorClient, FtSensorConfig
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext


@dataclass
class FtSensorNodeConfig(DeviceNodeConfig):
    """Parameters of ``ft_sensor`` (the box settings under ``sensor.``)."""

    sensor: FtSensorConfig = field(default_factory=FtSensorConfig)
    topic: str = topics.FT_RAW
    frame_id: str = 'ft_sensor'
    poll_period_s: float = 0.005


class FtSensor(Node):
    """The F/T sensor node (see the module docstring)."""

    NAME = 'ft_sensor'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(FtSensorNodeConfig)
        require_positive(ctx, poll_period_s=cfg.poll_period_s)
        self.client = FtSensorClient(cfg.sensor, clock_ns=ctx.now_ns)
        self._reported_dropped = 0
        self._pub = ctx.create_publisher('geometry_msgs/msg/WrenchStamped', cfg.topic)
        self.client.start_streaming()  # not connected yet: streams from every connect on
        self.device = DeviceRunner(
            ctx, self.client, cfg, period_s=cfg.poll_period_s, step=self._poll, refine_health=self._health
        )

    @property
    def published(self) -> int:
        """Wrenches published so far."""
        return self.device.counters['published']

    def _poll(self) -> None:
        for sample in self.client.poll():
            self.handle_sample(sample)

    def handle_sample(self, sample: FtSample) -> None:
        """Publish one sample on ``topic`` (the place where compensation will hook in)."""
        msg = self.ctx.msg('geometry_msgs/msg/WrenchStamped')
        msg.header.stamp = ns_to_stamp(sample.stamp_ns)
        msg.header.frame_id = self.config.frame_id
        fx, fy, fz, mx, my, mz = sample.wrench
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = fx, fy, fz
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = mx, my, mz
        self.device.publish(self._pub, msg)

    def _health(self, level: Level, text: str) -> tuple[Level, str]:
        """WARN when frames were dropped since the last report (the client's health otherwise)."""
        dropped = self.client.parser.stats.dropped
        new, self._reported_dropped = dropped - self._reported_dropped, dropped
        if level is Level.OK and new:
            return Level.WARN, f'{new} frame(s) dropped since the last report'
        return level, text


main = ros_main(FtSensor)
