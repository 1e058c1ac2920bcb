"""What every node that owns one device client shares, in one place.

A device node (``elfin_driver``, ``ft_sensor``, ``touch_x_bridge``, ``forceps_bridge``,
``camera``) declares a config dataclass inheriting :class:`DeviceNodeConfig`, builds its
client, its publishers and subscriptions, then hands the client to a :class:`DeviceRunner`,
which from then on owns the device's life in the node:

* connects it (a failure is logged and counted; the node starts anyway) and, while it is
  lost, reconnects it following its backoff;
* every ``period_s`` while the client is connected, calls the node's ``read`` (device I/O
  that may wait: a capture, a serial link and its heartbeats) and hands the items it
  returned to the node's ``handle`` (publish), then calls the node's ``step`` (work that
  never waits: polling a non-blocking socket, publishing);
* runs the node's commands to the device (:meth:`DeviceRunner.write`), only the newest of
  each kind when they pile up (counted);
* turns a link error escaping any of these into a lost connection, and any other device
  error into a logged, counted WARN (never a crash, never silence);
* publishes the client's diagnostics with the node's counters every
  ``diagnostics_period_s``, and closes the client on shutdown.

Where the device is served (``io_thread``): on a live host (rclpy) the connects,
reconnects and handshakes, ``read`` and every write run on the device's own I/O thread, so
the executor never waits on a device: its tick only hands what the I/O thread read to
``handle`` and runs ``step`` (skipped while not connected). With no ``read`` the I/O thread
sleeps while the device is connected, until a write, a loss seen by the tick or shutdown
wakes it. An error on the I/O thread is handled as above; an unexpected exception is raised
again on the executor thread (``ctx.post``), where it stops the node as it would have in the
tick. On the in-process host (simulated clock, deterministic) there is no I/O thread: the
device is connected in the constructor and served in the tick, and writes run at once.

A managed (lifecycle) node's runner (``managed``) connects nothing at construction: the node's
configure calls :meth:`DeviceRunner.start`, which connects and self-checks on the calling
thread (a transition waits for its answer anyway) and raises what failed, then serves the
device as above; its cleanup calls :meth:`DeviceRunner.stop`. With ``on_fault`` the node is
told once, on the executor, when the device failed (a fault reconnecting cannot fix) or stayed
lost for ``lost_timeout_s``; :attr:`DeviceRunner.fault` says why until it is connected again.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, Generic, TypeVar

from dafoes_ros.devices.common import (
    ConnectionState,
    Counters,
    DeviceClient,
    DeviceConnectionError,
    DeviceTimeoutError,
    Level,
    diagnostic_array,
)
from dafoes_ros.devices.link import Worker
from dafoes_ros.errors import DeviceError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.inprocess import InProcessContext
from dafoes_ros.nodes.host.interface import NodeContext, Publisher

D = TypeVar('D', bound=DeviceClient)
T = TypeVar('T')
R = TypeVar('R')
Health = tuple[Level, str]

#: Log one device error in this many when the same error repeats (all are counted).
LOG_EVERY = 1000

#: Longest wait at shutdown for the I/O thread to stop, seconds.
JOIN_S = 2.0

#: Items read and not yet handled that the I/O thread keeps by default (older ones are dropped, counted).
MAX_BUFFERED = 1000


def require_positive(ctx: NodeContext, **values: float) -> None:
    """Raise a :class:`ParameterError` naming the node and parameter unless every value is > 0."""
    for name, value in values.items():
        if not value > 0:
            raise ParameterError(f'node {ctx.name!r}: parameter {name!r} must be > 0, got {value}')


def deterministic_host(ctx: NodeContext) -> bool:
    """True on the in-process host: one thread, a simulated clock, the same run every time.

    There a device is served in its node's ticks and a simulated peer is stepped on the
    simulated clock; on a live host (rclpy) devices get I/O threads and peers run on wall time.
    """
    return isinstance(ctx, InProcessContext)


def peer_priority(ctx: NodeContext, priority: int) -> int:
    """The ``SCHED_FIFO`` priority a simulated peer's threads ask for: ``priority`` when live, else 0."""
    return 0 if deterministic_host(ctx) else priority


def _raise(exc: BaseException) -> None:
    raise exc


@dataclass
class DeviceNodeConfig:
    """The parameters every device node has (its config dataclass inherits them)."""

    diagnostics_topic: str = topics.DIAGNOSTICS
    diagnostics_period_s: float = 1.0


class _Relay(Generic[T]):
    """What ``read`` returned on the I/O side, kept for ``handle`` on the executor.

    Beyond ``max_buffered`` items the oldest are dropped (counted in ``unhandled_dropped``).
    The I/O side only appends, the executor only takes from the other end.
    """

    def __init__(
        self,
        read: Callable[[], Sequence[T]],
        handle: Callable[[Sequence[T]], None],
        max_buffered: int,
        counters: Counters,
    ) -> None:
        self._read = read
        self._handle = handle
        self._counters = counters
        self._items: deque[T] = deque(maxlen=max_buffered)

    def read(self) -> None:
        """Call ``read`` and keep what it returned (its errors propagate)."""
        items = self._items
        for item in self._read():
            if len(items) == items.maxlen:
                self._counters.inc('unhandled_dropped')
            items.append(item)

    def hand_over(self) -> None:
        """Give ``handle`` what was kept, oldest first, if anything."""
        items = self._items
        taken = [items.popleft() for _ in range(len(items))]
        if taken:
            self._handle(taken)


class DeviceRunner(Generic[D]):
    """Runs one device client inside a node (see the module docstring).

    Args:
        ctx: The node's context.
        client: The device client (its logger becomes the node's).
        config: The node's config (diagnostics topic and period).
        period_s: Period of ``read`` and ``step``.
        step: The node's own work on the executor, while connected.
        refine_health: Adds the node's own faults to the client's health (level, message).
        counters: Names of the node's own counters, published with the diagnostics.
        read: The device I/O of one period (on the I/O thread when there is one); returns
            the items read, oldest first.
        handle: Receives on the executor what ``read`` returned since the last tick (never empty).
        io_thread: Serve the device on its own I/O thread; default: unless the host is
            deterministic (:func:`deterministic_host`).
        max_buffered: Items read and not yet handled the I/O thread keeps (the oldest are
            dropped beyond, counted in ``unhandled_dropped``).
        managed: Connect and serve only from :meth:`start` on (a managed node's configure).
        on_fault: Told once (on the executor, with :attr:`fault`) when the device failed or
            stayed lost for ``lost_timeout_s``.
        lost_timeout_s: How long a lost device may take to come back before ``on_fault``
            (0: only a failed device is a fault).
        extra_values: The node's own key/values for the diagnostics, besides its counters.

    """

    def __init__(
        self,
        ctx: NodeContext,
        client: D,
        config: DeviceNodeConfig,
        *,
        period_s: float,
        step: Callable[[], None] | None = None,
        refine_health: Callable[[Level, str], Health] | None = None,
        counters: Iterable[str] = (),
        read: Callable[[], Sequence[T]] | None = None,
        handle: Callable[[Sequence[T]], None] | None = None,
        io_thread: bool | None = None,
        max_buffered: int = MAX_BUFFERED,
        managed: bool = False,
        on_fault: Callable[[str], None] | None = None,
        lost_timeout_s: float = 0.0,
        extra_values: Callable[[], Mapping[str, object]] | None = None,
    ) -> None:
        require_positive(ctx, diagnostics_period_s=config.diagnostics_period_s)
        if (read is None) != (handle is None):
            raise TypeError('DeviceRunner: give both read and handle, or neither')
        self.ctx = ctx
        self.client = client
        self.counters = Counters(
            ('published', 'device_errors', 'writes_replaced', 'unhandled_dropped', *counters)
        )
        self._period_s = period_s
        self._step = step
        relay = None if read is None or handle is None else _Relay(read, handle, max_buffered, self.counters)
        self._read_once = relay.read if relay else None
        self._hand_over = relay.hand_over if relay else None
        self._refine = refine_health
        self._last_error = ''
        self._reported_errors = 0
        self._writes: dict[str, Callable[[], object]] = {}
        self._writes_lock = threading.Lock()
        self._wake = threading.Event()
        self._seen_connected = False
        self._on_fault = on_fault
        self._lost_timeout_s = lost_timeout_s
        self._lost_since_ns: int | None = None
        self._extra_values = extra_values
        #: Why the device is given up (failed, or lost too long), once told; empty otherwise.
        self.fault = ''
        client.logger = ctx.logger
        self._diag_pub = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', config.diagnostics_topic)
        ctx.create_timer(period_s, self.tick)
        ctx.create_timer(config.diagnostics_period_s, self.publish_diagnostics)
        use_thread = not deterministic_host(ctx) if io_thread is None else io_thread
        self._worker = Worker(f'{ctx.name}-io', self._serve) if use_thread else None
        ctx.add_on_shutdown(self.stop)
        if managed:
            return
        if self._worker is not None:
            self._worker.start()
        else:
            self._connect()

    @property
    def io_thread(self) -> bool:
        """True when the device is served on its own I/O thread."""
        return self._worker is not None

    # -- the executor side -------------------------------------------------------------
    def tick(self) -> None:
        """One period on the executor (see the module docstring); device errors are handled, never raised."""
        if self._worker is None:
            if not self.client.reconnect_if_due():
                self._watch()
                return
            if self._read_once is not None:
                self._guarded(self._read_once)
        if self._hand_over is not None:
            self._hand_over()
        connected = self.client.connected
        if connected and self._step is not None:
            self._guarded(self._step)
        still = self.client.connected
        if (connected or self._seen_connected) and not still:
            self._wake.set()  # lost: an idle I/O thread reconnects now
        self._seen_connected = still
        self._watch()

    def start(self, check: Callable[[], object] | None = None) -> None:
        """Connect now, run ``check`` (the node's self-check), then serve the device (``managed``).

        Runs on the calling thread; the reconnects that follow run on the I/O thread where
        there is one.

        Raises:
            DeviceError: The device cannot be reached, failed its handshake, or ``check``
                raised; the client is left disconnected.

        """
        client = self.client
        try:
            client.connect()
            if check is not None:
                check()
        except DeviceError:
            client.disconnect()
            raise
        self._seen_connected = True
        if self._worker is not None:
            self._worker.start()

    def _watch(self) -> None:
        """Tell ``on_fault`` once when the device failed or stayed lost for ``lost_timeout_s``."""
        if self._on_fault is None:
            return
        client = self.client
        if client.state in (ConnectionState.CONNECTED, ConnectionState.DISCONNECTED):
            self._lost_since_ns, self.fault = None, ''
            return
        now = self.ctx.now_ns()
        if self._lost_since_ns is None:
            self._lost_since_ns = now
        lost_s = (now - self._lost_since_ns) * 1e-9
        if client.state is ConnectionState.FAILED:
            fault = f'{client.name} failed: {client.last_error}'
        elif self._lost_timeout_s > 0 and lost_s >= self._lost_timeout_s:
            fault = (
                f'{client.name} at {client.address} lost for {lost_s:.2f} s '
                f'(lost_timeout_s {self._lost_timeout_s} s): {client.last_error}'
            )
        else:
            return
        if not self.fault:
            self.fault = fault
            self._on_fault(fault)

    def write(self, kind: str, action: Callable[[], object]) -> None:
        """Run ``action``, a command to the device, on the I/O thread (at once without one).

        Never waits. Of the actions of one ``kind`` waiting for the I/O thread only the
        newest runs: one it replaced is counted in ``writes_replaced``. Device errors are
        handled as those of ``read``.
        """
        if self._worker is None:
            self._guarded(action)
            return
        with self._writes_lock:
            if self._writes.pop(kind, None) is not None:
                self.counters.inc('writes_replaced')
            self._writes[kind] = action
        self._wake.set()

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
        extra: dict[str, object] = dict(self.counters.snapshot())
        if self._extra_values is not None:
            extra.update(self._extra_values())
        status = self.client.diagnostics(msg=ctx.msg, extra=extra, health=self.health())
        self._diag_pub.publish(diagnostic_array(ctx.now_ns(), [status], msg=ctx.msg))

    def stop(self) -> None:
        """Close the client: stop and join the I/O thread, which closes it last, or close it here.

        At shutdown, and at a managed node's cleanup (:meth:`start` serves it again).

        An I/O thread still inside a connect after :data:`JOIN_S` is left to close the client
        when the connect returns (logged).
        """
        if self._worker is None:
            self.client.disconnect()
            return
        self._wake.set()
        if not self._worker.stop(JOIN_S):
            self.ctx.logger.warning(
                '%s: I/O thread still busy after %.1f s (in a connect?); it closes the device when done',
                self.client.name,
                JOIN_S,
            )

    # -- the device side ---------------------------------------------------------------
    def _connect(self) -> None:
        with contextlib.suppress(DeviceError):  # logged, counted and reported by the client
            self.client.connect()

    def _serve(self, stop: threading.Event) -> None:
        """The I/O thread: connect; each period reconnect or read; writes as they come; close.

        Connected and with no ``read``, it sleeps until a write, a loss seen by the tick, or
        shutdown wakes it.
        """
        try:
            self._connect()
            due = time.monotonic()
            while not stop.is_set():
                self._wake.clear()
                now = time.monotonic()
                if now >= due:
                    due = max(due + self._period_s, now)
                    if self.client.reconnect_if_due() and self._read_once is not None:
                        self._guarded(self._read_once)
                self._run_writes()
                idle = self._read_once is None and self.client.connected
                self._wake.wait(None if idle else max(0.0, due - time.monotonic()))
        except Exception as exc:  # a bug, not a device fault: the executor raises it (stops the node)
            self.ctx.post(partial(_raise, exc))
        finally:
            self.client.disconnect()

    def _run_writes(self) -> None:
        with self._writes_lock:
            writes, self._writes = self._writes, {}
        for action in writes.values():
            self._guarded(action)

    def _guarded(self, action: Callable[[], R]) -> R | None:
        """``action()``; a link error marks the client lost, another device error is counted and logged."""
        try:
            return action()
        except (DeviceConnectionError, DeviceTimeoutError) as exc:
            self.client.mark_lost(str(exc))  # a no-op when the client marked itself lost already
        except DeviceError as exc:
            self.counters.inc('device_errors')
            count = self.counters['device_errors']
            if str(exc) != self._last_error or count % LOG_EVERY == 1:
                self.ctx.logger.error('%s (%d device errors so far)', exc, count)
            self._last_error = str(exc)
        return None
