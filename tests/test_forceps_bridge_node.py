"""forceps_bridge in the in-process host against the simulated ESP32 on a pty."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.forceps.sim import SimulatedEsp32
from dafoes_ros.formats import topics
from dafoes_ros.nodes.forceps_bridge import ForcepsBridge
from dafoes_ros.nodes.host.inprocess import InProcessHost

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'forceps_bridge.yaml'


class Graph:
    def __init__(self) -> None:
        self.board = SimulatedEsp32()
        self.host = InProcessHost(param_files=[CONFIG])
        params = {
            'forceps.port': self.board.port,
            'forceps.heartbeat_timeout_s': 0.1,
            'diagnostics_period_s': 0.05,
        }
        self.node = self.host.add_node(ForcepsBridge, parameters=params)
        ctx = self.host.contexts['forceps_bridge']
        self.states: list[Any] = []
        self.diagnostics: list[Any] = []
        ctx.create_subscription(
            'dafoes_msgs/msg/ForcepsState', topics.FORCEPS_STATE, self.states.append, depth=1000
        )
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.diagnostics.append
        )
        self.commands = ctx.create_publisher('dafoes_msgs/msg/ForcepsCommand', topics.FORCEPS_COMMAND)

    def run(self, ms: int, *, board: bool = True) -> None:
        for _ in range(ms):
            if board and self.board.step(0.001):
                time.sleep(0.002)  # the pty carries bytes with a delay; the node polls without waiting
            self.host.run_for(0.001)


@pytest.fixture
def graph() -> Iterator[Graph]:
    g = Graph()
    yield g
    g.host.shutdown()
    g.board.close()


def test_readings_are_published_once_each(graph: Graph) -> None:
    graph.run(300)
    assert len(graph.states) >= 25
    seqs = [m.seq for m in graph.states]
    assert len(set(seqs)) == len(seqs) and seqs == sorted(seqs)
    sent = {r.seq: r for r in graph.board.sent}
    for msg in graph.states:
        r = sent[msg.seq]
        assert (msg.pressure, msg.grasp, msg.motor_command) == pytest.approx((r.pressure, r.grasp, r.motor))
        assert msg.header.frame_id == 'forceps'
    assert graph.diagnostics[-1].status[0].level == Level.OK


def test_a_command_topic_message_is_clamped_and_reaches_the_board(graph: Graph) -> None:
    graph.run(20)
    cmd = graph.host.contexts['forceps_bridge'].msg(
        'dafoes_msgs/msg/ForcepsCommand', grasp=0.4, motor_command=5.0
    )
    graph.commands.publish(cmd)
    graph.run(30)
    assert graph.board.commands and graph.board.commands[-1].motor == 1.0
    assert graph.board.commands[-1].grasp == pytest.approx(0.4)
    assert graph.node.client.counters['commands_clamped'] == 1
    assert graph.states[-1].motor_command == pytest.approx(1.0)


def test_heartbeat_loss_publishes_nothing_and_reports_error(graph: Graph) -> None:
    graph.run(100)
    graph.board.pause()
    graph.run(10, board=False)
    before = len(graph.states)
    graph.run(200, board=False)
    assert len(graph.states) == before
    status = graph.diagnostics[-1].status[0]
    assert status.level == Level.ERROR
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['heartbeat_losses']) >= 1


def test_garbage_and_a_board_restart_are_counted_in_the_diagnostics(graph: Graph) -> None:
    graph.run(100)
    graph.board.send_raw(b'\xa5\x5a garbage \x00\xff' * 8)
    graph.run(50)
    graph.board.restart()
    before = len(graph.states)
    graph.run(150)
    assert len(graph.states) > before + 10  # readings go on after the reboot
    assert graph.states[-1].seq < 40  # numbered from the reboot, none lost as "old"
    status = graph.diagnostics[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['bad_frames']) >= 1 and values['board_restarts'] == '1'
    assert values['out_of_order'] == '0' and status.level == Level.OK
