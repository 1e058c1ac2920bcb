"""ft_sensor node with the simulated box on the in-process host (real sockets, wall-paced)."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.sri_ft.sim import FtSimBox, FtSimConfig
from dafoes_ros.formats import topics
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.ft_sensor import FtSensor
from dafoes_ros.nodes.host import InProcessHost, Node, NodeContext

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'ft_sensor.yaml'
BIAS = (0.8, -0.5, 2.0, 0.02, -0.03, 0.01)


class Sink(Node):
    NAME = 'sink'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.wrenches: list[tuple[int, Any]] = []
        self.diagnostics: list[Any] = []
        ctx.create_subscription('geometry_msgs/msg/WrenchStamped', topics.FT_RAW, self._on_wrench, 1000)
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.diagnostics.append
        )

    def _on_wrench(self, msg: Any) -> None:
        self.wrenches.append((self.ctx.now_ns(), msg))

    def status(self) -> tuple[int, str, dict[str, str]]:
        status = self.diagnostics[-1].status[0]
        return status.level, status.message, {kv.key: kv.value for kv in status.values}


@pytest.fixture
def box() -> Iterator[FtSimBox]:
    sim = FtSimBox(FtSimConfig(bias=BIAS))
    sim.start()
    yield sim
    sim.stop()


def start(box: FtSimBox, **params: Any) -> tuple[InProcessHost, Sink, FtSensor]:
    host = InProcessHost(realtime=True, param_files=[CONFIG])
    sink = host.add_node(Sink)
    overrides = {
        'sensor.host': '127.0.0.1',
        'sensor.port': box.port,
        'sensor.reconnect_initial_s': 0.01,
        'sensor.stall_timeout_s': 0.5,
        'diagnostics_period_s': 0.1,
    }
    node = host.add_node(FtSensor, parameters={**overrides, **params})
    return host, sink, node


def test_frames_are_published_as_wrenches_with_capture_stamps(box: FtSimBox) -> None:
    host, sink, node = start(box)
    host.run_for(0.3)
    host.shutdown()
    assert len(sink.wrenches) > 10
    assert box.sample_rate_hz == 200  # from config/ft_sensor.yaml
    msgs = [m for _, m in sink.wrenches]
    assert {m.header.frame_id for m in msgs} == {'ft_sensor'}
    stamps = [stamp_to_ns(m.header.stamp) for m in msgs]
    assert all(later > earlier for earlier, later in itertools.pairwise(stamps))
    assert all(stamp_to_ns(m.header.stamp) <= received for received, m in sink.wrenches)
    forces = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in msgs])
    torques = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in msgs])
    assert forces.mean(axis=0) == pytest.approx(BIAS[:3], abs=0.02)
    assert torques.mean(axis=0) == pytest.approx(BIAS[3:], abs=0.002)
    level, _, values = sink.status()
    assert level == Level.OK
    assert values['state'] == 'connected' and values['dropped'] == '0'
    assert 0 < int(values['published']) <= node.published == len(sink.wrenches)


def test_dropped_frames_raise_a_warning_in_the_diagnostics(box: FtSimBox) -> None:
    host, sink, _node = start(box)
    host.run_for(0.12)
    box.drop_next(4)
    box.corrupt_next(1)
    host.run_for(0.2)
    host.shutdown()
    levels = [d.status[0] for d in sink.diagnostics]
    assert any(s.level == Level.WARN and '5 frame(s) dropped' in s.message for s in levels)
    _, _, values = sink.status()
    assert values['dropped'] == '5' and values['bad_checksum'] == '1' and values['gaps'] == '1'


def test_a_restarted_box_is_reconnected_and_publishing_resumes(box: FtSimBox) -> None:
    host, sink, node = start(box)
    host.run_for(0.1)
    box.restart()
    restarted_ns = host.now_ns

    def resumed() -> bool:  # a wrench captured well after the restart, and diagnostics OK again
        last_ns = stamp_to_ns(sink.wrenches[-1][1].header.stamp) if sink.wrenches else 0
        late = last_ns > restarted_ns + 150_000_000
        return late and bool(sink.diagnostics) and sink.status()[0] == Level.OK

    host.run_for(3.0, until=resumed)  # bounded: a loaded machine may take longer than 0.35 s
    host.shutdown()
    assert resumed()
    assert node.client.counters['connects'] == 2
    assert node.client.counters['connection_losses'] == 1
    assert node.client.parser.stats.gaps == 0


def test_an_unreachable_box_publishes_nothing_and_reports_an_error() -> None:
    host = InProcessHost()
    sink = host.add_node(Sink)
    params = {'sensor.host': '127.0.0.1', 'sensor.port': 1, 'sensor.connect_timeout_s': 0.2}
    host.add_node(FtSensor, parameters={**params, 'diagnostics_period_s': 0.05})
    host.run_for(0.1)
    host.shutdown()
    assert sink.wrenches == []
    level, message, _ = sink.status()
    assert level == Level.ERROR and 'cannot connect to 127.0.0.1:1' in message
