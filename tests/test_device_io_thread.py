"""A device served on its own I/O thread: connects, handshakes and writes never hold the executor.

The in-process host serves devices in the tick (deterministic); these tests ask for the I/O
thread of a live host (``io_thread=True``) and count what the host's executor did meanwhile.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from dafoes_ros.devices.common import Backoff, ConnectionState, DeviceClient, DeviceConnectionError, Level
from dafoes_ros.devices.sri_ft.client import FtSample, FtSensorClient, FtSensorConfig
from dafoes_ros.devices.sri_ft.sim import FtSimBox
from dafoes_ros.errors import DeviceError
from dafoes_ros.formats import topics
from dafoes_ros.nodes import device_node
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner
from dafoes_ros.nodes.host import InProcessHost, Node, NodeContext

CONFIG = DeviceNodeConfig(diagnostics_period_s=0.1)
IO_THREAD = 'owner-io'


class Owner(Node):
    """Counts its own 100 Hz timer and keeps the diagnostics."""

    NAME = 'owner'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.ticks = 0
        self.diagnostics: list[Any] = []
        ctx.create_timer(0.01, self._tick)
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.diagnostics.append
        )

    def _tick(self) -> None:
        self.ticks += 1

    def status(self) -> tuple[int, str, dict[str, str]]:
        """The last diagnostics received (level -1 before the first)."""
        if not self.diagnostics:
            return -1, '', {}
        status = self.diagnostics[-1].status[0]
        return status.level, status.message, {kv.key: kv.value for kv in status.values}


class Gate(DeviceClient):
    """A device whose connect waits until :attr:`release` is set (a peer that does not answer)."""

    def __init__(self) -> None:
        super().__init__('gate', 'bench:2', backoff=Backoff(0.01, 0.01))
        self.release = threading.Event()
        self.opening = threading.Event()
        self.fault: Exception | None = None
        self.reads = 0
        self.closed = 0
        self.threads: set[str] = set()

    def _open(self) -> None:
        self.opening.set()
        self.release.wait()

    def _close(self) -> None:
        self.closed += 1

    def read(self) -> list[int]:
        self.threads.add(threading.current_thread().name)
        if self.fault is not None:
            raise self.fault
        self.reads += 1
        return [self.reads]


@pytest.fixture
def host() -> Iterator[InProcessHost]:
    with InProcessHost() as h:
        yield h


def run_until(host: InProcessHost, done: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Step the host 10 ms at a time until ``done()`` (the I/O thread runs on wall time)."""
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, 'condition not reached in time'
        host.run_for(0.01)
        time.sleep(0.001)  # let the I/O thread take the GIL


def io_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name == IO_THREAD]


def serve(
    host: InProcessHost, client: Gate, handled: list[int], **options: Any
) -> tuple[Owner, DeviceRunner[Gate]]:
    owner = host.add_node(Owner)
    runner = DeviceRunner(
        host.contexts['owner'],
        client,
        CONFIG,
        period_s=0.01,
        read=client.read,
        handle=handled.extend,
        io_thread=True,
        **options,
    )
    return owner, runner


def test_a_connect_that_never_returns_leaves_every_timer_of_the_host_firing(host: InProcessHost) -> None:
    client, handled = Gate(), list[int]()
    owner, runner = serve(host, client, handled)
    assert runner.io_thread and client.opening.wait(5.0)  # the I/O thread is inside the connect
    host.run_for(1.0)
    assert owner.ticks == 100  # all of them, while the connect was blocked
    assert handled == [] and client.reads == 0
    assert owner.status()[:2] == (Level.STALE, 'not connected')
    client.release.set()
    run_until(host, lambda: len(handled) >= 5)
    assert handled == list(range(1, len(handled) + 1))  # in order, none lost, none twice
    assert client.threads == {IO_THREAD}
    host.shutdown()
    assert io_threads() == []  # stopped and joined


def test_a_box_that_stalls_its_handshake_holds_the_io_thread_only(host: InProcessHost) -> None:
    box = FtSimBox()
    box.start()
    try:
        box.stalled.set()
        settings = FtSensorConfig(
            host='127.0.0.1', port=box.port, reply_timeout_s=30.0, reconnect_initial_s=0.01
        )
        client = FtSensorClient(settings)
        client.start_streaming()
        owner = host.add_node(Owner)
        samples: list[FtSample] = []
        # wired as ft_sensor: the connect on the I/O thread, the polls (never waiting) in the tick
        step = lambda: samples.extend(client.poll())  # noqa: E731
        DeviceRunner(host.contexts['owner'], client, CONFIG, period_s=0.005, step=step, io_thread=True)
        run_until(host, lambda: box.accepted == 1)  # connected; the first AT command waits 30 s for its ACK
        ticks = owner.ticks
        host.run_for(1.0)
        assert owner.ticks - ticks == 100 and samples == []
        assert client.state is ConnectionState.DISCONNECTED  # still in its first handshake
        box.stalled.clear()
        box.drop_connections()  # the waiting handshake fails now; the retry is answered
        run_until(host, lambda: len(samples) >= 5)
        assert client.counters['connect_failures'] == 1 and client.counters['connects'] == 1
        _, _, values = owner.status()
        assert values['connect_failures'] == '1'
    finally:
        host.shutdown()
        box.stop()


def test_writes_wait_on_the_io_thread_and_only_the_newest_of_a_kind_runs(host: InProcessHost) -> None:
    client, handled = Gate(), list[int]()
    client.release.set()
    owner, runner = serve(host, client, handled)
    run_until(host, lambda: client.connected)
    stuck, ran = threading.Event(), []

    def slow_write() -> None:  # a BLE write that does not return
        ran.append(('slow', threading.current_thread().name))
        stuck.wait()

    runner.write('command', slow_write)
    run_until(host, lambda: bool(ran))
    ticks, reads = owner.ticks, client.reads
    host.run_for(0.5)
    assert owner.ticks - ticks == 50  # the executor is not held by the write
    runner.write('command', lambda: ran.append(('first', '')))
    runner.write('command', lambda: ran.append(('second', threading.current_thread().name)))
    runner.write('feedback', lambda: ran.append(('feedback', threading.current_thread().name)))
    assert client.reads == reads  # the I/O thread is still in the slow write
    stuck.set()
    run_until(host, lambda: len(ran) == 3)
    assert ran == [('slow', IO_THREAD), ('second', IO_THREAD), ('feedback', IO_THREAD)]
    run_until(host, lambda: owner.status()[2].get('writes_replaced') == '1')


def test_device_errors_on_the_io_thread_are_counted_reported_and_reconnected(host: InProcessHost) -> None:
    client, handled = Gate(), list[int]()
    client.release.set()
    owner, _ = serve(host, client, handled)
    run_until(host, lambda: len(handled) >= 1)
    client.fault = DeviceError('gate: reply malformed')
    run_until(host, lambda: owner.status()[0] == Level.WARN)
    assert 'reply malformed' in owner.status()[1]
    client.fault = DeviceConnectionError('gate: peer went away')
    run_until(host, lambda: client.counters['connection_losses'] >= 1)
    client.fault = None
    run_until(host, lambda: client.counters['connects'] >= 2 and owner.status()[0] == Level.OK)
    assert int(owner.status()[2]['device_errors']) >= 1


def test_an_unexpected_exception_on_the_io_thread_is_raised_on_the_executor(host: InProcessHost) -> None:
    client, handled = Gate(), list[int]()
    client.release.set()
    client.fault = RuntimeError('gate: a bug in read')
    serve(host, client, handled)
    with pytest.raises(RuntimeError, match='a bug in read'):
        run_until(host, lambda: False)


def test_the_in_process_host_serves_a_device_in_its_ticks(host: InProcessHost) -> None:
    client, handled = Gate(), list[int]()
    client.release.set()
    host.add_node(Owner)
    runner = DeviceRunner(
        host.contexts['owner'], client, CONFIG, period_s=0.01, read=client.read, handle=handled.extend
    )
    assert not runner.io_thread and client.connected  # connected in the constructor
    host.run_for(0.1)
    assert handled == list(range(1, 11)) and client.threads == {threading.current_thread().name}
    assert io_threads() == []


def test_shutdown_during_a_connect_returns_and_the_io_thread_closes_the_device_after(
    host: InProcessHost, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(device_node, 'JOIN_S', 0.05)
    client, handled = Gate(), list[int]()
    serve(host, client, handled)
    assert client.opening.wait(5.0)
    host.shutdown()  # returns although the connect does not
    closed = client.closed
    client.release.set()
    deadline = time.monotonic() + 5.0
    while io_threads():
        assert time.monotonic() < deadline, 'the I/O thread did not end'
        time.sleep(0.01)
    assert client.closed > closed and client.state is ConnectionState.DISCONNECTED


def test_a_loss_seen_in_the_tick_wakes_the_idle_io_thread_to_reconnect(host: InProcessHost) -> None:
    client = Gate()
    client.release.set()
    owner = host.add_node(Owner)
    steps: list[int] = []
    step = lambda: steps.extend(client.read())  # noqa: E731 - polled in the tick, as ft_sensor and touch_x_bridge
    DeviceRunner(host.contexts['owner'], client, CONFIG, period_s=0.01, step=step, io_thread=True)
    run_until(host, lambda: len(steps) >= 3)
    assert client.threads == {threading.current_thread().name}  # the polls ran on the executor
    client.fault = DeviceConnectionError('gate: peer went away')
    run_until(host, lambda: client.counters['connection_losses'] == 1)
    client.fault = None
    run_until(host, lambda: client.counters['connects'] == 2 and len(steps) >= 6)
    run_until(host, lambda: owner.status()[0] == Level.OK)


def test_a_managed_device_is_served_from_start_told_when_lost_too_long_and_closed_at_stop(
    host: InProcessHost,
) -> None:
    client, handled, faults = Gate(), list[int](), list[str]()
    client.release.set()
    owner, runner = serve(host, client, handled, managed=True, on_fault=faults.append, lost_timeout_s=0.2)
    host.run_for(0.1)
    assert client.state is ConnectionState.DISCONNECTED and io_threads() == [] and handled == []

    def refuse() -> None:
        raise DeviceError('gate: not a gate')

    with pytest.raises(DeviceError, match='not a gate'):
        runner.start(refuse)  # a failed self-check: the client is closed again, nothing served
    assert client.state is ConnectionState.DISCONNECTED and io_threads() == []
    runner.start()  # connected when it returns, served on the I/O thread from then on
    assert client.connected and io_threads() == [IO_THREAD]
    run_until(host, lambda: len(handled) >= 3)
    client.release.clear()  # the reconnect will hang
    client.fault = DeviceConnectionError('gate: peer went away')
    run_until(host, lambda: bool(faults))
    assert faults == [runner.fault] and 'lost for' in faults[0] and 'peer went away' in faults[0]
    host.run_for(0.3)
    assert len(faults) == 1  # told once
    client.fault = None
    client.release.set()
    run_until(host, lambda: client.connected and owner.ticks > 0)
    host.run_for(0.02)
    assert runner.fault == ''  # connected again
    runner.stop()
    assert client.state is ConnectionState.DISCONNECTED and io_threads() == []
