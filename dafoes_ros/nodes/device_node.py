"""What every node that owns one device client shares, in one place.

A device node (``elfin_driver``, ``ft_sensor``, ``touch_x_bridge``, ``forceps_bridge``,
``camera``) declares a config dataclass inheriting :class:`DeviceNodeConfig`, builds its
client, its publishers and subscriptions, then hands the client to a :class:`DeviceRunner`,
which from then on owns the device's life in the node:

* connects it at once (a failure is logged and counted; the node starts anyway);
* calls the node's ``step`` every ``period_s`` while the client is connected, and asks the
  client to reconnect, following its backoff, while it is not;
* turns a link error escaping ``step`` into a lost connection, and any other device error
  into a logged, counted WARN (never a crash, never silence);
* publishes the client's diagnostics with the node's counters every
  ``diagnostics_period_s``, and closes the client on shutdown.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from dafoes_ros.devices.common import (
    Counters,
    DeviceClient,
    DeviceConnectionError,
    DeviceTimeoutError,
    Level,
    diagnostic_array,
)
from dafoes_ros.errors import DeviceError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.interface import NodeContext, Publisher

D = TypeVar('D', bound=DeviceClient)
Health = tuple[Level, str]

#: Log one device error in this many when the same error repeats (all are counted).
LOG_EVERY = 1000


def require_positive(ctx: NodeContext, **values: float) -> None:
    """Raise a :class:`ParameterError` naming the node and parameter unless every value is > 0."""
    for name, value in values.items():
        if not value > 0:
            raise ParameterError(f'node {ctx.name!r}: parameter {name!r} must be > 0, got {value}')


@dataclass
class DeviceNodeConfig:
    """The parameters every device node has (its config dataclass inherits them)."""

    diagnostics_topic: str = topics.DIAGNOSTICS
    diagnostics_period_s: float = 1.0


class DeviceRunner(Generic[D]):
    """Runs one device client inside a node (see the module docstring).

    Args:
        ctx: The node's context.
        client: The device client (its logger becomes the node's).
        config: The node's config (diagnostics topic and period).
        period_s: Period of ``step``.
        step: The node's work while connected: poll, publish, command.
        refine_health: Adds the node's own faults to the client's health (level, message).
        counters: Names of the node's own counters, published with the diagnostics.

    """

    def __init__(
        self,
        ctx: NodeContext,
        client: D,
        config: DeviceNodeConfig,
        *,
        period_s: float,
        step: Callable[[], None],
        refine_health: Callable[[Level, str], Health] | None = None,
        counters: Iterable[str] = (),
    ) -> None:
        require_positive(ctx, diagnostics_period_s=config.diagnostics_period_s)
        self.ctx = ctx
        self.client = client
        self.counters = Counters(('published', 'device_errors', *counters))
        self._step = step
        self._refine = refine_health
        self._last_error = ''
        self._reported_errors = 0
        client.logger = ctx.logger
        self._diag_pub = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', config.diagnostics_topic)
        ctx.create_timer(period_s, self.tick)
        ctx.create_timer(config.diagnostics_period_s, self.publish_diagnostics)
        ctx.add_on_shutdown(client.disconnect)
        with contextlib.suppress(DeviceError):  # logged, counted and reported by the client
            client.connect()

    def tick(self) -> None:
        """Reconnect if due, else run ``step``; device errors are handled, never raised."""
        client = self.client
        if not client.reconnect_if_due():
            return
        try:
            self._step()
        except (DeviceConnectionError, DeviceTimeoutError) as exc:
            client.mark_lost(str(exc))  # a no-op when the client marked itself lost already
        except DeviceError as exc:
            self.counters.inc('device_errors')
            count = self.counters['device_errors']
            if str(exc) != self._last_error or count % LOG_EVERY == 1:
                self.ctx.logger.error('%s (%d device errors so far)', exc, count)
            self._last_error = str(exc)

    def publish(self, publisher: Publisher, msg: Any) -> None:
        """Publish ``msg`` and count it in ``published``."""
        publisher.publish(msg)
        self.counters.inc('published')

    def health(self) -> Health:
        """The client's health, refined by the node, WARN after new device errors."""
        level, message = self.client.health()
        if self._refine is not None:
            level, message = self._refine(level, message)
        errors = self.counters['device_errors']
        new, self._reported_errors = errors - self._reported_errors, errors
        if level is Level.OK and new:
            return Level.WARN, f'{new} device error(s) since the last report: {self._last_error}'
        return level, message

    def publish_diagnostics(self) -> None:
        """Publish the device's ``DiagnosticArray`` (client values and the node's counters)."""
        ctx = self.ctx
        status = self.client.diagnostics(msg=ctx.msg, extra=self.counters.snapshot(), health=self.health())
        self._diag_pub.publish(diagnostic_array(ctx.now_ns(), [status], msg=ctx.msg))
