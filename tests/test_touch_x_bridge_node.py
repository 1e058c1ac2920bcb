"""touch_x_bridge in the in-process host: HapticState out, clamped feedback in, stale leader."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.touch_x.motion import demo_motion
from dafoes_ros.devices.touch_x.sender import SenderConfig
from dafoes_ros.devices.touch_x.sim import SimulatedTouchX
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp, stamp_to_ns
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.params import load_yaml_overrides
from dafoes_ros.nodes.touch_x_bridge import TouchXBridge
from dafoes_ros.nodes.touch_x_sim import TouchXSim

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'touch_x_bridge.yaml'


class Graph:
    def __init__(self, **parameters: Any) -> None:
        self.host = InProcessHost(param_files=[CONFIG])
        self.node = self.host.add_node(
            TouchXBridge,
            parameters={
                'server.port': 0,
                'server.max_force_n': 2.0,
                'diagnostics_period_s': 0.05,
                'poll_rate_hz': 1000.0,
                **parameters,
            },
        )
        self.states: list[Any] = []
        self.diagnostics: list[Any] = []
        probe = self.host.contexts['touch_x_bridge']
        probe.create_subscription(
            'dafoes_msgs/msg/HapticState', topics.HAPTIC_STATE, self.states.append, depth=1000
        )
        probe.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.diagnostics.append
        )
        self.feedback = probe.create_publisher('geometry_msgs/msg/WrenchStamped', topics.HAPTIC_FEEDBACK)
        self.sim = SimulatedTouchX(SenderConfig(port=self.node.server.port), demo_motion())

    def run(self, ms: int, *, device: bool = True) -> None:
        for _ in range(ms):
            if device:
                self.sim.step()
            self.host.run_for(0.001)


@pytest.fixture
def graph() -> Iterator[Graph]:
    g = Graph()
    yield g
    g.host.shutdown()


@pytest.fixture
def graph_all() -> Iterator[Graph]:
    g = Graph(publish_all=True)
    yield g
    g.host.shutdown()


def test_parameters_come_from_the_config_file(graph: Graph) -> None:
    cfg = graph.node.config
    assert (cfg.server.bind_host, cfg.server.peer_host, cfg.publish_all) == ('127.0.0.1', '127.0.0.1', False)
    assert cfg.server.max_force_n == 2.0  # the override wins over the file
    assert load_yaml_overrides(CONFIG, 'touch_x_bridge')['poll_rate_hz'] == 200.0  # teleop's servo rate


def test_the_default_publishes_the_newest_state_of_each_poll() -> None:
    g = Graph(poll_rate_hz=200.0)
    try:
        g.run(300)  # 300 STATEs at 1 kHz, polled every 5 ms
        assert 55 <= len(g.states) <= 61
        seqs = [m.seq for m in g.states]
        assert seqs == sorted(seqs) and min(np.diff(seqs)) >= 4  # each poll: its newest sample
        assert g.states[-1].seq >= g.sim.sent[-1].seq - 5
    finally:
        g.host.shutdown()


def test_every_state_is_published_once_with_its_fields(graph_all: Graph) -> None:
    graph = graph_all
    graph.run(300)
    assert len(graph.states) > 250
    seqs = [m.seq for m in graph.states]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    by_seq = {s.seq: s for s in graph.sim.sent}
    for msg in graph.states[::25]:
        sent = by_seq[msg.seq]
        p, q = msg.pose.position, msg.pose.orientation
        assert (p.x, p.y, p.z) == sent.position
        assert (q.x, q.y, q.z, q.w) == sent.orientation
        assert tuple(msg.joints) == sent.joints
        assert msg.buttons == sent.buttons == 1
        assert msg.header.frame_id == 'touch_x_base'
    stamps = [stamp_to_ns(m.header.stamp) for m in graph.states]
    assert stamps == sorted(stamps)


def test_feedback_from_the_topic_is_clamped_and_reaches_the_device(graph: Graph) -> None:
    graph.run(20)
    wrench = graph.host.contexts['touch_x_bridge'].msg('geometry_msgs/msg/WrenchStamped')
    wrench.wrench.force.x, wrench.wrench.force.z = 3.0, 4.0
    graph.feedback.publish(wrench)
    graph.run(5)
    assert graph.sim.feedback, 'no feedback reached the device'
    force = graph.sim.feedback[-1].force
    assert math.hypot(*force) == pytest.approx(2.0)
    assert force[0] / force[2] == pytest.approx(0.75)
    assert graph.node.server.counters['force_clamped'] == 1


def test_a_stale_leader_publishes_nothing_and_reports_error(graph: Graph) -> None:
    graph.run(100)
    before = len(graph.states)
    graph.run(300, device=False)  # the device stops sending
    assert len(graph.states) == before
    last = graph.diagnostics[-1].status[0]
    assert last.level == Level.ERROR
    assert 'stale' in last.message or 'gone' in last.message
    values = {kv.key: kv.value for kv in last.values}
    assert int(values['stale_events']) == 1


def test_diagnostics_are_ok_while_streaming(graph: Graph) -> None:
    graph.run(200)
    status = graph.diagnostics[-1].status[0]
    assert status.level == Level.OK
    assert status.name == 'touch_x'


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_a_hang_up_is_published_as_an_error_and_a_restarted_sender_streams_again(graph: Graph) -> None:
    graph.run(100)
    graph.sim.pause()
    graph.sim.hang_up()
    graph.run(100, device=False)
    before = len(graph.states)
    graph.run(100, device=False)
    assert len(graph.states) == before  # nothing while the peer is gone
    last = graph.diagnostics[-1].status[0]
    assert last.level == Level.ERROR and 'peer gone' in last.message
    assert _values(last)['peer_disconnects'] == '1'
    graph.sim.restart()  # a new sender process: sequence numbers from 0
    graph.sim.pause(False)
    graph.run(100)
    assert graph.states[before].seq == 0 and len(graph.states) > before + 80
    assert graph.diagnostics[-1].status[0].level == Level.OK


def test_garbage_is_counted_in_the_diagnostics_and_publishing_goes_on(graph: Graph) -> None:
    graph.run(50)
    graph.sim.send_raw(bytes(range(256)) + b'TX\x01\x10\x75\x00' + b'\x00' * 40)
    before = len(graph.states)
    graph.run(100)
    assert len(graph.states) > before + 90
    last = graph.diagnostics[-1].status[0]
    assert int(_values(last)['bad_frames']) >= 1 and last.level == Level.OK


def test_the_simulated_touch_x_reports_the_feedback_it_received_and_its_age() -> None:
    # The bridge and the simulated Touch X as nodes on one host: feedback stamped 20 ms in the
    # past (an estimate of the input of 20 ms ago) arrives 20 ms and the link's steps old.
    g = Graph(poll_rate_hz=200.0)
    try:
        device = g.host.add_node(
            TouchXSim, parameters={'sender.port': g.node.server.port, 'diagnostics_period_s': 0.05}
        )
        status: list[Any] = []
        g.host.contexts['touch_x_bridge'].create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray',
            topics.DIAGNOSTICS,
            lambda m: status.extend(s for s in m.status if s.name == 'touch_x_sim'),
        )
        g.run(30, device=False)
        assert device.leader.sender.connected
        ctx = g.host.contexts['touch_x_bridge']
        for _ in range(10):
            wrench = ctx.msg('geometry_msgs/msg/WrenchStamped')
            wrench.header.stamp = ns_to_stamp(ctx.now_ns() - 20_000_000)
            wrench.wrench.force.z = 1.0
            g.feedback.publish(wrench)
            g.run(10, device=False)
        g.run(150, device=False)  # past the device's feedback_timeout_s (0.1 s)
        last = status[-1]
        values = _values(last)
        assert last.level == Level.OK and values['connected'] == 'True'
        counts = [values[k] for k in ('feedback', 'feedback_unmatched', 'feedback_age_samples')]
        assert counts == ['10', '0', '10']
        assert 20.0 <= float(values['feedback_age_p50_ms']) <= float(values['feedback_age_max_ms']) <= 27.0
        assert values['feedback_force_max_N'] == '1.0000'
        assert 0.0 < float(values['rendered_force_max_N']) <= 3.0
        assert values['rendered_force_N'] == '0.0000 0.0000 0.0000'  # the last feedback is stale now
    finally:
        g.host.shutdown()
