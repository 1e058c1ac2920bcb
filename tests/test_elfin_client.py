"""Elfin3 client against the simulated controller over real loopback sockets."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator

import pytest

from dafoes_ros.devices.common import ConnectionState, DeviceConnectionError, DeviceTimeoutError
from dafoes_ros.devices.elfin import sim as elfin_sim
from dafoes_ros.devices.elfin.client import (
    ElfinClient,
    ElfinCommandError,
    ElfinConfig,
    ElfinError,
    ElfinTargetError,
    ServoPeriodError,
)
from dafoes_ros.devices.elfin.sim import ElfinSimConfig, ElfinSimController
from dafoes_ros.devices.elfin.spec import MAX_VELOCITY_RAD_S
from dafoes_ros.devices.loopback import LoopbackServer


@pytest.fixture
def controller() -> Iterator[ElfinSimController]:
    sim = ElfinSimController()
    sim.start()
    yield sim
    sim.stop()


def make_client(sim: ElfinSimController, **overrides: object) -> ElfinClient:
    settings = {'reply_timeout_s': 0.25, 'connect_timeout_s': 0.5, 'reconnect_initial_s': 0.01}
    settings.update(overrides)
    return ElfinClient(ElfinConfig(port=sim.port, **settings))  # type: ignore[arg-type]


@pytest.fixture
def client(controller: ElfinSimController) -> Iterator[ElfinClient]:
    with make_client(controller) as c:
        yield c  # type: ignore[misc]


def test_reads_state_and_position(client: ElfinClient) -> None:
    state = client.read_robot_state()
    assert state.powered and not state.moving and not state.error
    position = client.read_position()
    assert position.joints_deg == (0.0,) * 6
    assert position.pose[2] == pytest.approx(937.5, abs=0.01)  # 192.5 + 266 + 324 + 155 mm, arm upright


def test_movej_integrates_under_the_velocity_limits(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    target = (1.0, 1.0, -1.0, 0.5, 0.0, 0.0)
    sent = client.move_j(target)
    assert sent == pytest.approx(target, abs=1e-7)
    controller.step(0.1)
    joints = client.read_joints_rad()
    expected = [
        math.copysign(min(abs(t), v * 0.1), t) for t, v in zip(target, MAX_VELOCITY_RAD_S, strict=True)
    ]
    assert joints == pytest.approx(expected, abs=1e-5)
    assert client.read_robot_state().moving
    for _ in range(20):
        controller.step(0.1)
    assert client.read_joints_rad() == pytest.approx(target, abs=1e-5)
    assert not client.read_robot_state().moving


def test_servo_follows_pushes_at_the_servo_period(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    client.start_servo()
    for k in range(1, 41):
        client.push_servo_j((0.001 * k, 0.0, 0.0, 0.0, 0.0, -0.001 * k))
        controller.step(0.005)
    assert controller.mode == 'servo'
    assert client.read_joints_rad()[0] == pytest.approx(0.04, abs=1e-6)
    assert controller.counters['pushes'] == client.counters['servo_pushes'] == 40


def test_servo_ends_after_two_cycles_without_a_push_and_fail_is_surfaced(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    client.start_servo()
    client.push_servo_j((0.0,) * 6)
    controller.step(0.009)  # < 2 cycles of 5 ms: still online
    client.push_servo_j((0.0,) * 6)
    controller.step(0.011)  # > 2 cycles
    assert controller.counters['servo_timeouts'] == 1
    with pytest.raises(ElfinCommandError, match='error code 20003') as err:
        client.push_servo_j((0.01,) * 6)
    assert err.value.error_code == elfin_sim.ERROR_NOT_IN_SERVO
    assert not client.servo_active
    assert client.connected
    assert client.last_fail == ('PushServoJ', elfin_sim.ERROR_NOT_IN_SERVO)
    client.start_servo()
    client.push_servo_j((0.01,) * 6)


def test_a_servo_period_the_controller_rejects_is_refused_with_a_clear_error() -> None:
    sim = ElfinSimController(ElfinSimConfig(min_servo_time_s=0.015))
    sim.start()
    try:
        with make_client(sim) as client, pytest.raises(ServoPeriodError) as err:
            client.start_servo()
        assert 'servo_period_s=0.005' in str(err.value)
        assert err.value.error_code == elfin_sim.ERROR_SERVO_TIME
        with make_client(sim, servo_period_s=0.02) as client:
            client.start_servo()
            assert client.servo_active
    finally:
        sim.stop()


def test_fail_replies_carry_their_error_code_and_the_link_stays_up(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    controller.fail_next('ReadActPos', 4242)
    with pytest.raises(ElfinCommandError, match=r'ReadActPos.*4242') as err:
        client.read_position()
    assert (err.value.command, err.value.error_code) == ('ReadActPos', 4242)
    assert client.read_position().joints_deg == (0.0,) * 6
    assert client.counters['fail_replies'] == 1
    with pytest.raises(ElfinCommandError) as err:
        client.request('Teleport')
    assert err.value.error_code == elfin_sim.ERROR_UNKNOWN_COMMAND


@pytest.mark.parametrize(
    ('target', 'reason'),
    [
        ((math.nan, 0, 0, 0, 0, 0), 'elfin_joint1 is nan'),
        ((0, 2.4, 0, 0, 0, 0), r'elfin_joint2 = 2.4000 rad outside \+-2.35'),
        ((0, 0, 0, 0, 0), 'needs 6 joints'),
    ],
)
def test_bad_targets_are_refused_before_anything_is_sent(
    client: ElfinClient, controller: ElfinSimController, target: tuple[float, ...], reason: str
) -> None:
    client.start_servo()
    commands = controller.counters['commands']
    with pytest.raises(ElfinTargetError, match=reason):
        client.push_servo_j(target)
    with pytest.raises(ElfinTargetError):
        client.move_j(target)
    assert controller.counters['commands'] == commands
    assert client.counters['refused_targets'] == 2


def test_a_dropped_connection_is_detected_and_reconnected(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    client.start_servo()
    controller.drop_connections()
    with pytest.raises(DeviceConnectionError, match='closed the connection'):
        client.read_robot_state()
    assert client.state is ConnectionState.LOST
    assert client.counters['connection_losses'] == 1
    assert client.reconnect_if_due()
    assert not client.servo_active  # servo must be started again on the new link
    assert client.read_robot_state().powered


def test_a_stalled_controller_times_out_and_recovers(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    controller.stalled.set()
    start = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match=r'no ReadActPos reply within 0\.25 s'):
        client.read_position()
    assert time.monotonic() - start < 1.0
    assert client.state is ConnectionState.LOST
    assert not client.reconnect_if_due()  # still stalled: the handshake times out
    controller.stalled.clear()
    time.sleep(0.03)  # past the backoff
    assert client.reconnect_if_due()
    assert client.read_position().joints_deg == (0.0,) * 6


def test_garbage_before_a_reply_is_skipped_and_counted(
    client: ElfinClient, controller: ElfinSimController
) -> None:
    controller.send_garbage(b'\x00\xff\x13junk;more junk ')
    assert client.read_robot_state().powered
    assert client.counters['bad_messages'] == 1
    controller.send_garbage(b'\xfe\xfe no separator ')
    assert client.read_position().joints_deg == (0.0,) * 6


def test_a_restarted_controller_is_reconnected(client: ElfinClient, controller: ElfinSimController) -> None:
    client.start_servo()
    controller.restart()
    assert controller.mode == 'idle'
    with pytest.raises(DeviceConnectionError):
        client.read_robot_state()
    assert client.reconnect_if_due()
    client.start_servo()
    client.push_servo_j((0.1,) * 6)
    assert controller.mode == 'servo'


def test_only_the_first_valid_message_of_a_packet_is_processed(controller: ElfinSimController) -> None:
    with socket.create_connection(('127.0.0.1', controller.port), timeout=1.0) as sock:
        sock.sendall(b'junk;ReadRobotState,0,;MoveJ,0,10,0,0,0,0,0,;')
        reply = sock.recv(4096)
    assert reply == b'ReadRobotState,OK,0,1,0,0,0,0,;'
    assert controller.counters['ignored_messages'] == 2
    assert controller.target_rad() == (0.0,) * 6


def test_realtime_mode_integrates_on_wall_time() -> None:
    sim = ElfinSimController()
    sim.start(realtime=True)
    try:
        with make_client(sim) as client:
            client.move_j((1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            start = time.monotonic()
            time.sleep(0.05)
            moved = client.read_joints_rad()[0]
            elapsed = time.monotonic() - start
        assert 0.0 < moved <= MAX_VELOCITY_RAD_S[0] * (elapsed + 0.01)
    finally:
        sim.stop()


class ShortReplies(LoopbackServer):
    """A peer that answers ReadRobotState properly and ReadActPos with too few values."""

    def handle(self, conn: socket.socket) -> None:
        while self.running:
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            if not data:
                return
            name = data.split(b',')[0]
            conn.sendall(
                b'ReadRobotState,OK,0,1,0,0,0,0,;' if name == b'ReadRobotState' else name + b',OK,1,2,;'
            )


def test_a_malformed_reply_is_an_elfin_error_and_counted() -> None:
    with ShortReplies() as peer, ElfinClient(ElfinConfig(port=peer.port, reply_timeout_s=0.5)) as client:
        with pytest.raises(ElfinError, match=r'malformed ReadActPos reply: .*expected >= 12 values, got 2'):
            client.read_position()
        assert client.counters['bad_messages'] == 1
        assert client.connected
