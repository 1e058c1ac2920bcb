"""The simulated peers ask for real-time priority for their threads; a refusal warns, never raises."""

from __future__ import annotations

import logging
import os
import socket
import threading
import time

import pytest

from dafoes_ros.devices import loopback
from dafoes_ros.devices.sim_priority import request_thread_priority
from dafoes_ros.devices.sri_ft.sim import FtSimBox

LOG = logging.getLogger('dafoes.test.priority')


def in_thread(priority: int) -> tuple[bool, int]:
    """``request_thread_priority`` in a fresh thread: its answer, and the policy the thread then has."""
    out: list[tuple[bool, int]] = []

    def run() -> None:
        out.append((request_thread_priority(priority, LOG), os.sched_getscheduler(0)))

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return out[0]


def test_priority_zero_asks_nothing(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger=LOG.name):
        assert in_thread(0) == (False, os.SCHED_OTHER)
    assert caplog.records == []


def test_the_answer_is_the_scheduling_the_thread_gets(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger=LOG.name):
        granted, policy = in_thread(1)
    assert policy == (os.SCHED_FIFO if granted else os.SCHED_OTHER)
    assert [r.levelno for r in caplog.records] == [logging.INFO if granted else logging.WARNING]


@pytest.mark.parametrize('priority', [60, 1000])
def test_a_refusal_is_a_warning(
    priority: int, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def refuse(pid: int, policy: int, param: os.sched_param) -> None:
        raise PermissionError(1, 'Operation not permitted')

    if priority == 60:
        monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    with caplog.at_level(logging.INFO, logger=LOG.name):
        assert in_thread(priority) == (False, os.SCHED_OTHER)  # 1000: out of range, refused by the OS
    assert [r.levelno for r in caplog.records] == [logging.WARNING]


def test_every_thread_of_a_loopback_peer_asks(monkeypatch: pytest.MonkeyPatch) -> None:
    asked: list[tuple[str, int]] = []
    monkeypatch.setattr(
        loopback,
        'request_thread_priority',
        lambda p, _log: asked.append((threading.current_thread().name, p)),
    )
    with FtSimBox(realtime_priority=42) as box, socket.create_connection(('127.0.0.1', box.port)):
        deadline = time.monotonic() + 5.0
        while len(asked) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert asked == [('sri_ft_sim-accept', 42), ('sri_ft_sim-conn', 42)]
