"""``touch_x_sim``: the simulated Touch X as a node of the graph, streaming a motion script.

It connects to ``touch_x_bridge`` at ``sender.host:sender.port`` like the sender of the
haptic PC and sends one STATE of the script every ``1 / sender.rate_hz`` seconds. On the
in-process host a timer steps :class:`~dafoes_ros.devices.touch_x.sim.SimulatedTouchX`, so
the script runs on the simulated clock, deterministic. Under ``ros2 run`` the device runs
live, as the haptic PC it stands in for: a thread of its own streams on wall time and asks
for ``SCHED_FIFO`` at ``realtime_priority`` (0: normal scheduling; granted or refused, it is
logged), so that a loaded machine does not slow or bunch its samples. ``motion`` selects
the script:

* ``demo`` — a looping square of ``demo_side_m`` every ``demo_period_s`` in the stylus'
  horizontal plane;
* ``still`` — the stylus held at its origin;
* a path to a motion CSV file (columns of :data:`~dafoes_ros.devices.touch_x.motion.CSV_COLUMNS`),
  replayed in a loop.

``demo`` and ``still`` hold the grey button (button 1) throughout, as ``teleop`` expects
with ``mapping.deadman: true``. The force feedback received is recorded by the device.
With ``hand.enabled`` the force the device renders acts on the stylus through the operator's
hand model (:mod:`~dafoes_ros.devices.touch_x.hand`, parameters ``hand.*``): the samples sent
are the script displaced by the hand's deflection, and on the in-process host each step's
rendered force and deflection are kept in ``rendered`` (host time, for the simulated rig's
measurements).

Every ``diagnostics_period_s`` it publishes its status ``touch_x_sim`` on ``diagnostics_topic``:
the sender's counters (STATEs sent, ``feedback`` received, ``feedback_stale``,
``feedback_unmatched``), the feedback's age since the STATE it answers left the device
(``feedback_age_p50_ms``, ``_p99_ms``, ``_max_ms`` over the most recent FEEDBACKs,
:mod:`~dafoes_ros.devices.touch_x.feedback_age`), the largest force a FEEDBACK commanded
(``feedback_force_max_N``) and the force rendered now and at most so far (``rendered_force_N``,
``rendered_force_max_N``); WARN while not connected to the bridge.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.devices.touch_x.hand import HandConfig
from dafoes_ros.devices.touch_x.motion import (
    HapticSample,
    Motion,
    Vec3,
    Waypoint,
    WaypointMotion,
    demo_motion,
    load_csv,
)
from dafoes_ros.devices.touch_x.sender import SenderConfig
from dafoes_ros.devices.touch_x.sim import SimulatedTouchX
from dafoes_ros.errors import DafoesError, ParameterError
from dafoes_ros.nodes.device_node import DeviceNodeConfig, deterministic_host, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext


@dataclass(frozen=True)
class SimSenderConfig(SenderConfig):
    """The sender's link settings, named ``touch_x_sim`` in HELLO."""

    name: str = 'touch_x_sim'


@dataclass
class TouchXSimConfig(DeviceNodeConfig):
    """Parameters of ``touch_x_sim`` (the link settings under ``sender.``)."""

    sender: SimSenderConfig = field(default_factory=SimSenderConfig)
    #: ``SCHED_FIFO`` priority of the streaming thread under ``ros2 run`` (0: none).
    realtime_priority: int = 0
    motion: str = 'demo'
    demo_side_m: float = 0.04
    demo_period_s: float = 4.0
    hand: HandConfig = field(default_factory=HandConfig)


@dataclass(frozen=True)
class RenderedSample:
    """One step of the simulated device with the hand model: host time, rendered force, deflection."""

    stamp_ns: int
    force: Vec3
    deflection: Vec3


def scripted_motion(cfg: TouchXSimConfig) -> Motion:
    """The motion script parameter ``motion`` selects.

    Raises:
        ParameterError: A demo period that is not positive, or a CSV file that cannot be read.

    """
    if cfg.motion == 'still':
        return WaypointMotion([Waypoint(0.0, HapticSample(buttons=1))])
    try:
        if cfg.motion == 'demo':
            return demo_motion(side_m=cfg.demo_side_m, period_s=cfg.demo_period_s)
        return load_csv(cfg.motion, loop=True)
    except DafoesError as exc:
        raise ParameterError(f'touch_x_sim: parameter motion={cfg.motion!r}: {exc}') from None


class TouchXSim(Node):
    """Steps a :class:`SimulatedTouchX` from a timer (see the module docstring)."""

    NAME = 'touch_x_sim'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(TouchXSimConfig)
        require_positive(ctx, diagnostics_period_s=cfg.diagnostics_period_s)
        hand = cfg.hand if cfg.hand.enabled else None
        self.leader = SimulatedTouchX(cfg.sender, scripted_motion(cfg), hand=hand)
        #: Per step with the hand model: what the device rendered and the stylus deflection.
        self.rendered: list[RenderedSample] = []
        ctx.add_on_shutdown(self.leader.stop)
        live = not deterministic_host(ctx)
        if live:
            self.leader.start(realtime_priority=cfg.realtime_priority, logger=ctx.logger)
        else:
            ctx.create_timer(1.0 / cfg.sender.rate_hz, self._step)
        self._diag_pub = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', cfg.diagnostics_topic)
        ctx.create_timer(cfg.diagnostics_period_s, self.publish_diagnostics)
        ctx.logger.info(
            'simulated Touch X (%s) to %s:%d%s, %s',
            cfg.motion,
            cfg.sender.host,
            cfg.sender.port,
            ', rendering on the hand model' if hand else '',
            'live, wall clock' if live else 'stepped on the host clock',
        )

    def _step(self) -> None:
        self.leader.step()
        hand = self.leader.hand
        if hand is not None:
            sample = RenderedSample(self.ctx.now_ns(), self.leader.rendered_force, hand.deflection)
            self.rendered.append(sample)

    def publish_diagnostics(self) -> None:
        """Publish the device's status: the sender's counters, the feedback ages, the rendered force."""
        sender = self.leader.sender
        values = sender.diagnostic_values()
        if sender.connected:
            level, message = Level.OK, f'streaming, {values["feedback"]} feedback received'
        else:
            level, message = Level.WARN, f'not connected to the bridge: {sender.last_error or "connecting"}'
        ctx, cfg = self.ctx, self.config.sender
        hardware_id = f'{cfg.host}:{cfg.port}'
        status = diagnostic_status(self.NAME, level, message, values, hardware_id=hardware_id, msg=ctx.msg)
        self._diag_pub.publish(diagnostic_array(ctx.now_ns(), [status], msg=ctx.msg))


main = ros_main(TouchXSim)
