"""The DeviceRunner every device node uses: connect, step, reconnect, errors, diagnostics."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import pytest

from dafoes_ros.devices.common import Backoff, DeviceClient, DeviceConnectionError, Level
from dafoes_ros.errors import DeviceError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner
from dafoes_ros.nodes.host import InProcessHost, Node, NodeContext


class Scripted(DeviceClient):
    """Opens while ``up``; its ``read`` raises whatever ``fault`` holds."""

    def __init__(self, clock_ns: Any) -> None:
        super().__init__('scripted', 'bench:1', backoff=Backoff(0.1, 0.1), clock=lambda: clock_ns() * 1e-9)
        self.up = True
        self.fault: Exception | None = None
        self.closed = 0

    def _open(self) -> None:
        if not self.up:
            raise OSError(111, 'Connection refused')

    def _close(self) -> None:
        self.closed += 1

    def read(self) -> int:
        if self.fault is not None:
            raise self.fault
        return 1


@dataclass
class BenchConfig(DeviceNodeConfig):
    device_up: bool = True


class Bench(Node):
    NAME = 'bench'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(BenchConfig)
        self.client = Scripted(ctx.now_ns)
        self.client.up = cfg.device_up
        self.steps = 0
        self._pub = ctx.create_publisher('std_msgs/msg/Int32', '/bench')
        self.device = DeviceRunner(ctx, self.client, cfg, period_s=0.01, step=self._step)
        self.diagnostics: list[Any] = []
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.diagnostics.append
        )

    def _step(self) -> None:
        self.steps += 1
        self.device.publish(self._pub, self.ctx.msg('std_msgs/msg/Int32', data=self.client.read()))

    def status(self) -> tuple[int, str, dict[str, str]]:
        status = self.diagnostics[-1].status[0]
        return status.level, status.message, {kv.key: kv.value for kv in status.values}


def _bench(**parameters: Any) -> tuple[InProcessHost, Bench]:
    host = InProcessHost()
    return host, host.add_node(Bench, parameters={'diagnostics_period_s': 0.1, **parameters})


def _report(host: InProcessHost, bench: Bench) -> tuple[int, str, dict[str, str]]:
    """Publish the diagnostics now and return them as received."""
    bench.device.publish_diagnostics()
    host.run_for(0.001)
    return bench.status()


def test_steps_run_while_connected_and_diagnostics_carry_the_counters() -> None:
    host, bench = _bench()
    host.run_for(0.1)
    assert bench.steps == 10
    level, message, values = _report(host, bench)
    assert (level, message) == (Level.OK, 'connected')
    assert values['published'] == '10' and values['device_errors'] == '0' and values['connects'] == '1'
    host.shutdown()
    assert bench.client.closed >= 1


def test_a_link_error_escaping_the_step_marks_the_device_lost_then_it_reconnects(
    caplog: pytest.LogCaptureFixture,
) -> None:
    host, bench = _bench()
    host.run_for(0.05)
    bench.client.fault = DeviceConnectionError('scripted: peer went away')
    bench.client.up = False
    with caplog.at_level(logging.ERROR, logger='dafoes.bench'):
        host.run_for(0.1)
    assert any('connection lost: scripted: peer went away' in r.getMessage() for r in caplog.records)
    steps = bench.steps
    level, message, values = bench.status()
    assert level == Level.ERROR and message.startswith('connection lost, reconnecting')
    assert values['connection_losses'] == '1' and values['state'] == 'lost'
    host.run_for(0.2)
    assert bench.steps == steps  # nothing runs, nothing is published while the link is down
    bench.client.fault, bench.client.up = None, True
    host.run_for(0.3)
    assert bench.steps > steps and bench.status()[0] == Level.OK
    assert int(bench.status()[2]['reconnect_attempts']) >= 2
    host.shutdown()


def test_another_device_error_is_counted_and_reported_never_raised() -> None:
    host, bench = _bench()
    bench.client.fault = DeviceError('scripted: reply malformed')
    host.run_for(0.1)
    level, message, values = _report(host, bench)
    assert level == Level.WARN and 'reply malformed' in message
    assert values['device_errors'] == '10' and values['published'] == '0'
    bench.client.fault = None
    host.run_for(0.1)
    assert bench.status()[0] == Level.OK  # new errors only: the warning clears
    host.shutdown()


def test_an_unreachable_device_leaves_the_node_up_and_reporting() -> None:
    host, bench = _bench(device_up=False)
    host.run_for(0.1)
    level, message, _ = bench.status()
    assert level == Level.ERROR and 'Connection refused' in message
    assert bench.steps == 0
    host.shutdown()


def test_a_non_positive_diagnostics_period_names_the_parameter() -> None:
    with pytest.raises(ParameterError, match="'diagnostics_period_s' must be > 0"):
        _bench(diagnostics_period_s=0.0)
