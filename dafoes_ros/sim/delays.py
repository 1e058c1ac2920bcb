"""Transport and compute delays of the haptic loop, modelled on the simulated rig's host clock.

The in-process host delivers a message at the instant it is published; the real loop does not.
A feedback session (:class:`~dafoes_ros.sim.rig.FeedbackOptions`) applies:

* **encoder**: ``force_estimator`` with ``encoder: inline`` releases a frame's feature
  ``encoder_latency_ms`` after the frame arrived (the node's own parameter). Measured per frame
  by ``benchmarks/bench_models.py --encoders-only`` (the paper-size encoders on 2 AVX512 cores:
  7-25 ms on OpenVINO int8, 20-40 ms in torch bfloat16, ``docs/live_estimator.md``); the default
  0 leaves it out, as it only delays what image models see.
* **DDS**: each hop of the loop over DDS, ``/rig/state`` -> ``force_estimator`` and
  ``/haptic/force_feedback`` -> ``touch_x_bridge``, is delayed by ``dds_ms`` (a :class:`DelayLine`
  on each). Default 1 ms: above the p99 that ``benchmarks/bench_dds_latency.py`` measured for
  both hops between two processes on the idle 2-core VM (p50 0.22-0.28 ms, p99 0.57-0.63 ms);
  with a CPU hog per core the p99 was 4.1-4.3 ms (p50 0.13-0.17 ms).
* **Touch X link**: the bridge -> haptic PC TCP hop adds ``link_ms`` to the feedback hop.
  Default 0.05 ms: ``benchmarks/bench_haptic_links.py`` measured one STATE over loopback TCP at
  24 us median, 51 us p99 (2-core VM); a LAN adds its own.
* ``feedback_ms``: more delay on the feedback hop (estimator -> device), what
  ``benchmarks/bench_haptic_loop.py`` sweeps.

The state direction of the Touch X link (stylus -> teleop) is not delayed: it is the teleop's
path, the same with and without feedback.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from dafoes_ros.errors import ParameterError
from dafoes_ros.nodes.host.interface import Node, NodeContext

#: Period at which a :class:`DelayLine` releases what is due (s): the Touch X servo period.
RELEASE_PERIOD_S = 0.001


@dataclass(frozen=True)
class LoopDelays:
    """The modelled delays of a feedback session (ms; see the module docstring)."""

    encoder_ms: float = 0.0
    dds_ms: float = 1.0
    link_ms: float = 0.05
    feedback_ms: float = 0.0

    def __post_init__(self) -> None:
        for name in ('encoder_ms', 'dds_ms', 'link_ms', 'feedback_ms'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ParameterError(f'simulated loop delays: {name} must be >= 0 ms, got {value!r}')

    @property
    def feedback_hop_ms(self) -> float:
        """Estimator -> device: one DDS hop, the Touch X link and ``feedback_ms``."""
        return self.dds_ms + self.link_ms + self.feedback_ms

    @property
    def state_to_render_ms(self) -> float:
        """A rig state to the force it renders, the state's image features aside."""
        return self.dds_ms + self.feedback_hop_ms


@dataclass
class DelayLineConfig:
    """Parameters of a :class:`DelayLine`."""

    msg_type: str = 'dafoes_msgs/msg/RigState'
    source: str = ''
    target: str = ''
    delay_ms: float = 0.0


class DelayLine(Node):
    """Republishes ``source`` on ``target`` ``delay_ms`` later (0: at once), until ``until_ns``.

    Messages published from ``until_ns`` on (0: never) are dropped: a lost input, to check that
    the loop then falls silent.
    """

    NAME = 'sim_delay_line'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(DelayLineConfig)
        if not (cfg.source and cfg.target and cfg.delay_ms >= 0):
            raise ParameterError(f'{ctx.name}: needs source, target and delay_ms >= 0, got {cfg}')
        self.until_ns = 0
        self.forwarded = 0
        self._delay_ns = round(cfg.delay_ms * 1e6)
        self._queue: deque[tuple[int, Any]] = deque()
        self._pub = ctx.create_publisher(cfg.msg_type, cfg.target)
        ctx.create_subscription(cfg.msg_type, cfg.source, self._on_message)
        if self._delay_ns:
            ctx.create_timer(RELEASE_PERIOD_S, self._release)

    def _on_message(self, msg: Any) -> None:
        now = self.ctx.now_ns()
        if self.until_ns and now >= self.until_ns:
            return
        if self._delay_ns:
            self._queue.append((now + self._delay_ns, msg))
        else:
            self._forward(msg)

    def _release(self) -> None:
        now = self.ctx.now_ns()
        while self._queue and self._queue[0][0] <= now:
            self._forward(self._queue.popleft()[1])

    def _forward(self, msg: Any) -> None:
        self.forwarded += 1
        self._pub.publish(msg)
