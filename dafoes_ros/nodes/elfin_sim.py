"""``elfin_sim``: the simulated Elfin3 controller as a node of the graph.

It serves the Hans remote-command protocol on ``host:port`` (loopback by default; port 0
picks a free one, see :attr:`ElfinSim.port`). On the in-process host a timer advances the
simulation by ``step_period_s`` on every tick, so the motion and the controller's 2-cycle
servo timeout run on the simulated clock, deterministic. Under ``ros2 run`` the controller
runs live, as the separate machine it stands in for: a thread of its own integrates every
``step_period_s`` of wall time, the servo timeout is measured on the wall clock between the
commands received, and its threads ask for ``SCHED_FIFO`` at ``realtime_priority`` (0: normal
scheduling; granted or refused, it is logged) so that a loaded machine does not make it
miss a timeout a real controller would see.

Every ``diagnostics_period_s`` it publishes its status ``elfin_sim`` on ``diagnostics_topic``:
the mode, the ``PushServoJ`` accepted (``pushes``), the servo timeouts, the longest gap between
``PushServoJ`` and the counts of gaps over 1, 1.5 and 2 servo cycles, the simulated time and the
joints and their target (:meth:`~dafoes_ros.devices.elfin.sim.ElfinSimController.diagnostic_values`);
WARN when online control ended by a timeout since the last report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.devices.elfin.sim import ElfinSimConfig, ElfinSimController
from dafoes_ros.nodes.device_node import DeviceNodeConfig, deterministic_host, peer_priority, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.protocols.elfin import COMMAND_PORT


@dataclass
class ElfinSimNodeConfig(DeviceNodeConfig):
    """Parameters of ``elfin_sim`` (the controller's behaviour under ``sim.``)."""

    host: str = '127.0.0.1'
    port: int = COMMAND_PORT
    step_period_s: float = 0.001
    #: ``SCHED_FIFO`` priority of the controller's threads under ``ros2 run`` (0: none).
    realtime_priority: int = 0
    sim: ElfinSimConfig = field(default_factory=ElfinSimConfig)


class ElfinSim(Node):
    """Hosts an :class:`ElfinSimController`, stepped by a timer or live (see the module docstring)."""

    NAME = 'elfin_sim'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(ElfinSimNodeConfig)
        require_positive(ctx, step_period_s=cfg.step_period_s, diagnostics_period_s=cfg.diagnostics_period_s)
        live = not deterministic_host(ctx)
        self.controller = ElfinSimController(
            cfg.sim, host=cfg.host, port=cfg.port, realtime_priority=peer_priority(ctx, cfg.realtime_priority)
        )
        self.controller.logger = ctx.logger
        self.port = self.controller.start(realtime=live, step_s=cfg.step_period_s)
        ctx.add_on_shutdown(self.controller.stop)
        if not live:
            ctx.create_timer(cfg.step_period_s, lambda: self.controller.step(cfg.step_period_s))
        self._reported_timeouts = 0
        self._diag_pub = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', cfg.diagnostics_topic)
        ctx.create_timer(cfg.diagnostics_period_s, self.publish_diagnostics)
        ctx.logger.info(
            'simulated Elfin3 controller on %s:%d (%s)',
            cfg.host,
            self.port,
            'live, wall clock' if live else 'stepped on the host clock',
        )

    def publish_diagnostics(self) -> None:
        """Publish the controller's status: WARN after servo timeouts since the last report."""
        values = self.controller.diagnostic_values()
        timeouts = self.controller.counters['servo_timeouts']
        new, self._reported_timeouts = timeouts - self._reported_timeouts, timeouts
        if new:
            level = Level.WARN
            message = f'{new} servo timeout(s) since the last report: online control ended'
        else:
            level, message = Level.OK, f'serving, mode {values["mode"]}'
        ctx = self.ctx
        hardware_id = f'{self.config.host}:{self.port}'
        status = diagnostic_status(self.NAME, level, message, values, hardware_id=hardware_id, msg=ctx.msg)
        self._diag_pub.publish(diagnostic_array(ctx.now_ns(), [status], msg=ctx.msg))


main = ros_main(ElfinSim)
