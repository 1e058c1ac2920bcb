"""The simulated Elfin3 controller times its servo timeout as the real one: on the wall clock when live."""

from __future__ import annotations

import contextlib
import itertools
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from dafoes_ros.devices.common import Level
from dafoes_ros.devices.elfin import sim as elfin_sim
from dafoes_ros.devices.elfin.client import ElfinClient, ElfinCommandError, ElfinConfig
from dafoes_ros.devices.elfin.sim import ElfinSimController, gap_counter
from dafoes_ros.formats import topics
from dafoes_ros.nodes.elfin_sim import ElfinSim
from dafoes_ros.nodes.host import InProcessHost, Node, NodeContext

#: A long servo cycle, so that a loaded machine does not make the test thread miss one.
CYCLE_S = 0.1
ZERO = (0.0,) * 6


@contextlib.contextmanager
def client_of(controller: ElfinSimController, servo_period_s: float = CYCLE_S) -> Iterator[ElfinClient]:
    """A connected client of ``controller`` servoing at ``servo_period_s``."""
    config = ElfinConfig(
        port=controller.port, servo_period_s=servo_period_s, lookahead_s=0.1, reply_timeout_s=2.0
    )
    client = ElfinClient(config)
    client.connect()
    try:
        yield client
    finally:
        client.disconnect()


def wait_for(done: Callable[[], bool], timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, 'condition not reached in time'
        time.sleep(0.005)


@pytest.fixture
def live() -> Iterator[ElfinSimController]:
    controller = ElfinSimController()
    controller.start(realtime=True)
    yield controller
    controller.stop()


def test_live_no_push_for_three_cycles_of_wall_time_ends_online_control(live: ElfinSimController) -> None:
    with client_of(live) as client:
        client.start_servo()
        started = time.monotonic()
        wait_for(lambda: live.mode == 'idle')
        assert time.monotonic() - started >= 2 * CYCLE_S  # never before 2 cycles of wall time
        time.sleep(CYCLE_S)  # a third cycle: one timeout, not one per cycle
        assert live.counters['servo_timeouts'] == 1
        with pytest.raises(ElfinCommandError) as err:
            client.push_servo_j(ZERO)
        assert err.value.error_code == elfin_sim.ERROR_NOT_IN_SERVO
    values = live.diagnostic_values()
    assert values['servo_clock'] == 'wall' and values['servo_timeouts'] == 1
    assert float(str(values['max_push_gap_s'])) >= 2 * CYCLE_S and values[gap_counter(2.0)] == 1


def test_live_a_push_every_cycle_keeps_online_control(live: ElfinSimController) -> None:
    with client_of(live) as client:
        client.start_servo()
        sent = [time.monotonic()]
        with contextlib.suppress(ElfinCommandError):  # online control ended: see below
            for _ in range(10):
                time.sleep(max(0.0, sent[0] + len(sent) * CYCLE_S - time.monotonic()))
                sent.append(time.monotonic())
                client.push_servo_j(ZERO)
    # A loaded machine may hold this thread: the controller must then judge the gaps it really got.
    late = max(b - a for a, b in itertools.pairwise(sent))
    assert live.max_push_gap_s == pytest.approx(late, abs=0.5 * CYCLE_S)
    timed_out = live.max_push_gap_s > 2 * CYCLE_S
    assert (live.counters['servo_timeouts'] > 0) == timed_out
    if not timed_out:  # the usual case: a push every cycle keeps online control
        assert live.mode == 'servo' and live.counters['pushes'] == 10
        assert live.counters[gap_counter(2.0)] == 0


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_the_servo_timeout_and_the_push_gaps_run_on_the_clock_given() -> None:
    clock = FakeClock()
    controller = ElfinSimController(clock=clock)
    controller.start()
    try:
        with client_of(controller, servo_period_s=0.005) as client:
            client.start_servo()
            for t in (0.004, 0.012, 0.0165):  # gaps of 0.8, 1.6 and 0.9 cycles of 5 ms
                clock.now = t
                client.push_servo_j(ZERO)
            controller.step(0.001)
            assert controller.mode == 'servo'
            clock.now = 0.0275  # 2.2 cycles on the clock given, 2 ms of steps
            controller.step(0.001)
            assert controller.mode == 'idle' and controller.counters['servo_timeouts'] == 1
            clock.now = 0.03
            with pytest.raises(ElfinCommandError):
                client.push_servo_j(ZERO)  # refused; its gap (2.7 cycles) is measured
        assert controller.max_push_gap_s == pytest.approx(0.0135)
        counts = [controller.counters[gap_counter(c)] for c in elfin_sim.GAP_CYCLES]
        assert counts == [2, 2, 1]  # > 1 cycle: 1.6 and 2.7; > 1.5: the same; > 2: 2.7
        assert controller.diagnostic_values()['servo_clock'] == 'given'
    finally:
        controller.stop()


def test_a_late_push_finds_online_control_ended_whenever_the_motion_last_stepped() -> None:
    clock = FakeClock()
    controller = ElfinSimController(clock=clock)
    controller.start()
    try:
        with client_of(controller, servo_period_s=0.005) as client:
            client.start_servo()
            clock.now = 0.011  # no step since: the push itself sees more than 2 cycles
            with pytest.raises(ElfinCommandError):
                client.push_servo_j(ZERO)
        assert controller.counters['servo_timeouts'] == 1 and controller.counters['pushes'] == 0
    finally:
        controller.stop()


class Monitor(Node):
    NAME = 'monitor'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.statuses: list[Any] = []
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray',
            topics.DIAGNOSTICS,
            lambda m: self.statuses.extend(m.status),
        )

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.statuses[-1].values}


def test_the_node_publishes_its_servo_timeouts_on_diagnostics_every_second() -> None:
    with InProcessHost() as host:
        node = host.add_node(ElfinSim, parameters={'port': 0, 'realtime_priority': 60})
        monitor = host.add_node(Monitor)
        assert node.controller.realtime_priority == 0  # stepped on the simulated clock: not a live peer
        with client_of(node.controller, servo_period_s=0.005) as client:
            client.start_servo()
            host.run_for(1.0)  # the stepped controller times out after 2 cycles of simulated time
        assert [s.name for s in monitor.statuses] == ['elfin_sim']
        assert monitor.statuses[-1].level == Level.WARN
        values = monitor.values()
        assert values['servo_timeouts'] == '1' and values['servo_clock'] == 'simulated'
        assert values['mode'] == 'idle'
        host.run_for(1.0)
        assert len(monitor.statuses) == 2 and monitor.statuses[-1].level == Level.OK
        assert monitor.values()['servo_timeouts'] == '1'


def test_the_node_publishes_its_pushes_time_and_joints_moving_toward_the_target_then_held() -> None:
    target = (0.5, -0.5, 0.5, -0.5, 0.5, -0.5)
    with InProcessHost() as host:
        node = host.add_node(ElfinSim, parameters={'port': 0})
        monitor = host.add_node(Monitor)
        with client_of(node.controller, servo_period_s=0.005) as client:
            client.start_servo()
            client.push_servo_j(target)
            host.run_for(0.005)
            assert node.controller.target_rad() == pytest.approx(target, abs=1e-6)
            host.run_for(0.995)  # no further push: online control ends 2 cycles later, the arm holds
        values = monitor.values()
    assert values['pushes'] == '1' and values['mode'] == 'idle'
    assert float(values['time_s']) == pytest.approx(1.0, abs=0.0015)  # the simulated seconds, to a step
    joints = [float(q) for q in values['joints_rad'].split()]
    assert [float(q) for q in values['target_rad'].split()] == joints  # held where servo ended
    assert all(0.0 < q / t < 0.1 for q, t in zip(joints, target, strict=True))  # moved toward it, briefly
