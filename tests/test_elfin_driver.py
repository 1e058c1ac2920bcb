"""elfin_driver node with the simulated controller on the in-process host (real sockets).

The driver is a managed node: ``Rig`` autostarts it (configure and activate at once) unless
told otherwise; the lifecycle tests drive the transitions themselves.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dafoes_ros.devices.common import ConnectionState, Level
from dafoes_ros.devices.elfin.client import JOINT_NAMES
from dafoes_ros.devices.elfin.sim import ERROR_SERVO_TIME
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.elfin_driver import ElfinDriver
from dafoes_ros.nodes.elfin_sim import ElfinSim
from dafoes_ros.nodes.host import InProcessHost, Node, NodeContext
from dafoes_ros.nodes.lifecycle import State

CONFIGS = [
    Path(__file__).resolve().parents[1] / 'config' / f'{name}.yaml' for name in ('elfin_driver', 'elfin_sim')
]


class Operator(Node):
    """Publishes ``self.target`` every 5 ms while set; records joint states and diagnostics."""

    NAME = 'operator'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.target: list[float] | None = None
        self.names: list[str] = []
        self.states: list[Any] = []
        self.diagnostics: list[Any] = []
        self._pub = ctx.create_publisher('sensor_msgs/msg/JointState', topics.ROBOT_SERVO_COMMAND)
        ctx.create_subscription(
            'sensor_msgs/msg/JointState', topics.ROBOT_JOINT_STATES, self.states.append, 1000
        )
        ctx.create_subscription(
            'diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, self.diagnostics.append
        )
        ctx.create_timer(0.005, self._tick)

    def _tick(self) -> None:
        if self.target is not None:
            msg = self.ctx.msg('sensor_msgs/msg/JointState', name=list(self.names))
            msg.position = np.asarray(self.target, dtype=np.float64)
            self._pub.publish(msg)

    def last_status(self) -> Any:
        return self.diagnostics[-1].status[0]

    def last_values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.last_status().values}


class Rig:
    def __init__(
        self, sim_params: dict[str, Any] | None = None, *, autostart: bool = True, **driver_params: Any
    ) -> None:
        self.host = InProcessHost(param_files=CONFIGS)
        self.sim = self.host.add_node(ElfinSim, parameters={'port': 0, **(sim_params or {})})
        self.operator = self.host.add_node(Operator)
        params = {
            'autostart': autostart,
            'elfin.port': self.sim.port,
            'diagnostics_period_s': 0.05,
            'elfin.reconnect_initial_s': 0.01,
            'elfin.reply_timeout_s': 0.5,
        }
        self.driver = self.host.add_node(ElfinDriver, parameters={**params, **driver_params})
        self.lifecycle = self.host.lifecycles['elfin_driver']
        self.controller = self.sim.controller


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.host.shutdown()


def test_commands_are_pushed_every_period_and_joints_published(rig: Rig) -> None:
    rig.operator.target = [0.1, -0.2, 0.3, 0.0, 0.2, -0.1]
    rig.host.run_for(0.5)
    assert rig.controller.mode == 'servo'
    assert rig.controller.target_rad() == pytest.approx(rig.operator.target, abs=1e-7)
    assert rig.controller.joints_rad() == pytest.approx(rig.operator.target, abs=1e-6)
    states = rig.operator.states
    assert len(states) == 100  # one per 5 ms tick
    assert list(states[-1].name) == list(JOINT_NAMES)
    assert list(states[-1].position) == pytest.approx(rig.operator.target, abs=1e-6)
    stamps = [stamp_to_ns(s.header.stamp) for s in states]
    assert np.diff(stamps).tolist() == [5_000_000] * 99
    assert rig.driver.client.counters['servo_pushes'] == rig.controller.counters['pushes'] >= 99
    assert rig.controller.counters['servo_timeouts'] == 0
    assert rig.operator.last_status().level == Level.OK


def test_joints_are_matched_by_name(rig: Rig) -> None:
    rig.operator.names = list(reversed(JOINT_NAMES))
    rig.operator.target = [0.6, 0.5, 0.4, 0.3, 0.2, 0.1]
    rig.host.run_for(0.05)
    assert rig.controller.target_rad() == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], abs=1e-7)
    rig.operator.names = ['a', 'b', 'c', 'd', 'e', 'f']
    rig.host.run_for(0.02)
    assert rig.driver.client.counters['refused_targets'] >= 3
    assert rig.controller.target_rad() == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], abs=1e-7)


def test_no_command_holds_then_stops_servo_and_restarts_on_a_new_one(rig: Rig) -> None:
    rig.operator.target = [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
    rig.host.run_for(0.1)
    rig.operator.target = None
    rig.host.run_for(0.3)
    counters = rig.driver.counters.snapshot()
    assert counters['held_cycles'] == 20  # hold_timeout_s 0.1 s at 5 ms, each held cycle counted
    assert counters['stale_stops'] == 1
    assert rig.controller.mode == 'idle'  # the controller left online control by itself
    assert rig.controller.counters['servo_timeouts'] == 1
    status = rig.operator.last_status()
    assert status.level == Level.WARN and 'servo stopped' in status.message
    rig.operator.target = [0.06, 0.0, 0.0, 0.0, 0.0, 0.0]
    rig.host.run_for(0.1)
    assert rig.controller.mode == 'servo'
    assert rig.driver.counters['servo_starts'] == 2
    assert rig.controller.target_rad()[0] == pytest.approx(0.06)
    assert rig.operator.last_status().level == Level.OK


def test_nan_and_out_of_limit_targets_are_refused_counted_and_logged(
    rig: Rig, caplog: pytest.LogCaptureFixture
) -> None:
    rig.operator.target = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    rig.host.run_for(0.05)
    rig.operator.target = [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]
    with caplog.at_level(logging.ERROR, logger='dafoes.elfin_driver'):
        rig.host.run_for(0.05)
    rig.operator.target = [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]
    rig.host.run_for(0.05)
    assert rig.driver.client.counters['refused_targets'] == 20
    assert rig.controller.target_rad()[0] == pytest.approx(0.1)
    assert max(abs(q) for q in rig.controller.joints_rad()) <= 0.1 + 1e-9
    assert [r.message for r in caplog.records if 'refused' in r.message][:1]
    assert len([r for r in caplog.records if 'refused' in r.message]) == 1  # not once per message


def test_a_rejected_servo_period_fails_configure_with_a_clear_error() -> None:
    rig = Rig(sim_params={'sim.min_servo_time_s': 0.015}, autostart=False)
    try:
        rig.operator.target = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
        assert rig.lifecycle.trigger('configure') is State.UNCONFIGURED  # error processing ran
        rig.host.run_for(0.2)
        error = rig.driver.last_error
        assert error.startswith('configure failed: ') and 'servo_period_s=0.005' in error
        assert 'error code 20002' in error
        client = rig.driver.client
        assert client.state is ConnectionState.DISCONNECTED  # the link is closed, never retried
        assert rig.controller.counters['pushes'] == 0 and rig.operator.states == []
        assert client.counters['reconnect_attempts'] == 0
        status = rig.operator.last_status()
        assert status.level == Level.ERROR and 'servo_period_s=0.005' in status.message
        assert rig.operator.last_values()['lifecycle'] == 'unconfigured'
        assert 'servo_period_s=0.005' in rig.operator.last_values()['lifecycle_error']
    finally:
        rig.host.shutdown()


def test_a_restarted_controller_is_reconnected_and_servo_resumes(rig: Rig) -> None:
    rig.operator.target = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    rig.host.run_for(0.1)
    published = len(rig.operator.states)
    rig.controller.restart()
    rig.host.run_for(0.2)
    client = rig.driver.client
    assert client.counters['connection_losses'] == 1
    assert client.counters['connects'] == 2
    assert rig.driver.counters['servo_starts'] == 2
    assert rig.controller.mode == 'servo'
    assert len(rig.operator.states) < published + 40  # the tick of the loss published nothing
    assert rig.operator.last_status().level == Level.OK


def test_unreachable_controller_fails_configure_is_reported_and_nothing_published() -> None:
    host = InProcessHost()
    operator = host.add_node(Operator)
    params = {'elfin.port': 1, 'elfin.connect_timeout_s': 0.2, 'diagnostics_period_s': 0.05}
    driver = host.add_node(ElfinDriver, parameters=params)
    operator.target = [0.0] * 6
    assert host.lifecycles['elfin_driver'].trigger('configure') is State.UNCONFIGURED
    host.run_for(0.1)
    assert operator.states == []
    assert 'configure failed' in driver.last_error and '127.0.0.1:1' in driver.last_error
    assert driver.client.state is ConnectionState.DISCONNECTED
    assert driver.counters['inactive_commands'] >= 15
    status = operator.last_status()
    assert status.level == Level.ERROR and '127.0.0.1:1' in status.message
    host.shutdown()


def test_a_non_positive_servo_period_is_a_parameter_error() -> None:
    host = InProcessHost()
    with pytest.raises(ParameterError, match=r"'elfin\.servo_period_s' must be > 0"):
        host.add_node(ElfinDriver, parameters={'elfin.servo_period_s': 0.0})


def test_a_stalled_controller_is_reported_publishes_nothing_and_servo_resumes() -> None:
    rig = Rig(**{'elfin.reply_timeout_s': 0.05})
    try:
        rig.operator.target = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
        rig.host.run_for(0.1)
        rig.controller.stalled.set()
        rig.host.run_for(0.05)
        published = len(rig.operator.states)
        rig.host.run_for(0.2)
        assert len(rig.operator.states) == published  # no joints while the controller is silent
        status = rig.operator.last_status()
        values = {kv.key: kv.value for kv in status.values}
        assert status.level == Level.ERROR and 'reply within 0.05 s' in status.message
        assert values['connection_losses'] == '1' and int(values['reconnect_attempts']) >= 2
        rig.controller.stalled.clear()
        rig.host.run_for(1.0)  # the next attempt, after the backoff, succeeds
        assert len(rig.operator.states) > published + 20
        assert rig.controller.mode == 'servo' and rig.driver.counters['servo_starts'] == 2
        assert rig.operator.last_status().level == Level.OK
    finally:
        rig.host.shutdown()


# -- the lifecycle -------------------------------------------------------------------------
def test_the_arm_does_not_move_before_activate_then_follows_the_commands() -> None:
    rig = Rig(autostart=False)
    try:
        target = [0.3, -0.2, 0.1, 0.0, 0.2, -0.1]
        rig.operator.target = target
        rig.host.run_for(0.1)
        assert rig.driver.state is State.UNCONFIGURED
        assert rig.controller.counters['commands'] == 0 and rig.operator.states == []  # not connected
        assert rig.lifecycle.trigger('configure') is State.INACTIVE
        rig.host.run_for(0.2)
        assert rig.controller.counters['pushes'] == 0  # no PushServoJ before activate
        assert rig.controller.mode == 'idle'  # configure's StartServo check timed out, arm in place
        assert rig.controller.joints_rad() == pytest.approx([0.0] * 6)
        assert len(rig.operator.states) >= 35  # the joints are published once configured
        assert list(rig.operator.states[-1].position) == pytest.approx([0.0] * 6, abs=1e-9)
        assert rig.driver.counters['inactive_commands'] >= 55  # received, counted, not pushed
        assert rig.driver.counters['servo_starts'] == 0
        status, values = rig.operator.last_status(), rig.operator.last_values()
        assert status.level == Level.WARN and values['lifecycle'] == 'inactive'
        assert values['state'] == 'connected'
        dropped = rig.driver.counters['inactive_commands']
        assert rig.lifecycle.trigger('activate') is State.ACTIVE
        rig.host.run_for(0.5)
        assert rig.controller.mode == 'servo' and rig.controller.counters['pushes'] >= 95
        assert rig.controller.joints_rad() == pytest.approx(target, abs=1e-6)
        assert rig.driver.counters['inactive_commands'] == dropped
        assert rig.operator.last_status().level == Level.OK
        assert rig.operator.last_values()['lifecycle'] == 'active'
    finally:
        rig.host.shutdown()


def test_deactivate_holds_the_arm_and_activate_resumes(rig: Rig) -> None:
    rig.operator.target = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # about 0.64 s away at 1.57 rad/s
    rig.host.run_for(0.2)
    assert rig.lifecycle.trigger('deactivate') is State.INACTIVE
    pushes = rig.controller.counters['pushes']
    rig.host.run_for(0.05)
    assert rig.controller.mode == 'idle'  # the controller left online control: it holds the arm
    held = rig.controller.joints_rad()
    assert 0.2 < held[0] < 0.6  # stopped on the way
    published = len(rig.operator.states)
    rig.host.run_for(0.3)  # the commands keep coming
    assert rig.controller.counters['pushes'] == pushes
    assert rig.controller.joints_rad() == pytest.approx(held, abs=1e-12)
    assert len(rig.operator.states) == published + 60  # the joints are still published
    assert list(rig.operator.states[-1].position) == pytest.approx(held, abs=1e-6)
    assert rig.driver.counters['inactive_commands'] >= 65
    assert rig.lifecycle.trigger('activate') is State.ACTIVE
    rig.host.run_for(0.1)
    assert rig.controller.counters['pushes'] > pushes and rig.controller.mode == 'servo'
    assert rig.controller.joints_rad()[0] > held[0]


def test_a_refused_servo_period_while_active_goes_to_the_error_transition() -> None:
    rig = Rig()
    try:
        rig.operator.target = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
        rig.host.run_for(0.1)
        assert rig.driver.state is State.ACTIVE
        rig.controller.fail_next('PushServoJ')  # the controller leaves online control ...
        rig.controller.fail_next('StartServo', ERROR_SERVO_TIME)  # ... and refuses to start again
        rig.host.run_for(0.1)
        assert rig.driver.state is State.UNCONFIGURED
        error = rig.driver.last_error
        assert error.startswith('deactivate failed: ') and 'servo_period_s=0.005' in error
        pushes = rig.controller.counters['pushes']
        rig.host.run_for(0.2)
        assert rig.controller.counters['pushes'] == pushes
        assert rig.driver.client.state is ConnectionState.DISCONNECTED
        status, values = rig.operator.last_status(), rig.operator.last_values()
        assert status.level == Level.ERROR and 'servo_period_s=0.005' in status.message
        assert values['lifecycle'] == 'unconfigured' and values['lifecycle_error'] == error
    finally:
        rig.host.shutdown()


def test_a_link_lost_for_good_goes_to_the_error_transition_and_is_reported() -> None:
    rig = Rig(lost_timeout_s=0.3)
    try:
        rig.operator.target = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
        rig.host.run_for(0.1)
        rig.controller.stop()  # the controller goes away and does not come back
        rig.host.run_for(0.25)
        assert rig.driver.state is State.ACTIVE  # still reconnecting
        assert rig.driver.client.counters['reconnect_attempts'] >= 2
        rig.host.run_for(0.15)
        assert rig.driver.state is State.UNCONFIGURED
        error = rig.driver.last_error
        assert error.startswith('deactivate failed: ') and 'lost_timeout_s 0.3 s' in error
        attempts = rig.driver.client.counters['reconnect_attempts']
        rig.host.run_for(0.3)
        assert rig.driver.client.counters['reconnect_attempts'] == attempts  # given up
        status, values = rig.operator.last_status(), rig.operator.last_values()
        assert status.level == Level.ERROR and 'lost for' in status.message
        assert values['lifecycle'] == 'unconfigured'
    finally:
        rig.host.shutdown()
