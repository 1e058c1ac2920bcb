"""The Elfin3 as the loop's hardware component: late replies, a reconnect in progress, refusals."""

from __future__ import annotations

import logging
import time

from dafoes_ros.devices.elfin.client import ElfinClient, ElfinConfig
from dafoes_ros.devices.elfin.hardware import ElfinHardware, Refusal
from dafoes_ros.devices.elfin.sim import ElfinSimController

HOME = (0.0, 0.0894, 1.6986, 0.0, 1.5324, 0.0)


def _pair(exchange_s: float = 0.05) -> tuple[ElfinSimController, ElfinHardware]:
    sim = ElfinSimController()
    port = sim.start()
    hardware = ElfinHardware(
        ElfinClient(ElfinConfig(port=port)), logging.getLogger('test'), exchange_timeout_s=exchange_s
    )
    hardware.configure()
    return sim, hardware


def test_a_late_reply_costs_one_exchange_not_the_link_and_is_skipped_when_it_comes() -> None:
    sim, hardware = _pair()
    try:
        hardware.activate()
        assert hardware.write(HOME).sent is not None
        sim.stalled.set()  # the controller stops answering for a moment
        result = hardware.write(HOME)
        assert result.sent is not None and result.detail == 'late reply'  # went out, reply given up
        sim.stalled.clear()
        time.sleep(0.05)
        assert hardware.read() == pytest_approx(sim.joints_rad())  # its own reply, not the late one
        client = hardware.client
        assert client.connected and client.counters['given_up'] == 1
    finally:
        hardware.close()
        sim.stop()


def test_a_reconnect_in_progress_never_blocks_the_loop() -> None:
    sim, hardware = _pair()
    try:
        hardware.activate()
        hardware._io_lock.acquire()  # as the I/O thread holds it while reconnecting
        start = time.monotonic()
        assert hardware.read() is None
        assert hardware.write(HOME).refusal is Refusal.NOT_CONNECTED
        assert time.monotonic() - start < 0.05 and hardware.busy_cycles == 2
        hardware._io_lock.release()
    finally:
        hardware.close()
        sim.stop()


def test_nothing_is_pushed_before_activate_and_a_refused_period_is_fatal() -> None:
    sim = ElfinSimController()
    sim.config.min_servo_time_s = 0.015  # old firmware
    port = sim.start()
    hardware = ElfinHardware(ElfinClient(ElfinConfig(port=port)), logging.getLogger('test'))
    try:
        hardware.configure()
        assert hardware.write(HOME).refusal is Refusal.NOT_CONNECTED and sim.counters['pushes'] == 0
        hardware.activate()
        result = hardware.write(HOME)
        assert result.refusal is Refusal.SERVO_REFUSED and 'servo_period_s=0.005' in hardware.fatal
        assert not hardware.connected
    finally:
        hardware.close()
        sim.stop()


def pytest_approx(values: tuple[float, ...]) -> object:
    import pytest

    return pytest.approx(values, abs=1e-4)
