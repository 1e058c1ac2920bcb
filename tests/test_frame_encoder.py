"""Where frames are encoded: inline with a modelled latency, or a worker thread where the newest wins."""

from __future__ import annotations

import threading
import time

import numpy as np
import torch

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.inference.frame_encoder import InlineEncoder, ThreadedEncoder

IMAGE = np.zeros((4, 4, 3), dtype=np.uint8)


def feature_of(image: np.ndarray, center: tuple[float, float] | None) -> torch.Tensor:
    return torch.full((1, 1, 2), float(image[0, 0, 0]))


def frame(value: int) -> np.ndarray:
    return np.full((4, 4, 3), value, dtype=np.uint8)


def test_inline_releases_each_frame_its_latency_after_arrival() -> None:
    enc = InlineEncoder(feature_of, latency_ns=40)
    enc.submit(frame(1), None, frame_ns=100, received_ns=110)
    assert enc.take(149) == []
    [done] = enc.take(150)
    assert (done.frame_ns, done.received_ns, float(done.feature[0, 0, 0])) == (100, 110, 1.0)
    assert done.error is None and done.encode_ms >= 0 and enc.take(1000) == []


def test_inline_models_one_worker_where_the_newest_waiting_frame_wins() -> None:
    enc = InlineEncoder(feature_of, latency_ns=50)
    enc.submit(frame(1), None, 0, 0)  # encoding 0..50
    enc.submit(frame(2), None, 20, 20)  # waits
    enc.submit(frame(3), None, 40, 40)  # replaces 2, starts at 50, done at 100
    assert [d.frame_ns for d in enc.take(99)] == [0]
    assert [d.frame_ns for d in enc.take(100)] == [40]
    assert enc.superseded == 1 and not enc.busy


class Gate:
    """An encoder that blocks until released, recording what it encoded."""

    def __init__(self) -> None:
        self.go = threading.Event()
        self.started = threading.Event()
        self.seen: list[int] = []

    def __call__(self, image: np.ndarray, center: tuple[float, float] | None) -> torch.Tensor:
        self.started.set()
        self.go.wait(5)
        self.seen.append(int(image[0, 0, 0]))
        return feature_of(image, center)


def wait_for(condition, timeout_s: float = 5.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, 'timed out'
        time.sleep(0.001)


def test_threaded_newest_frame_wins_and_submit_never_waits() -> None:
    gate = Gate()
    enc = ThreadedEncoder(gate)
    try:
        enc.submit(frame(1), None, 1, 1)
        assert gate.started.wait(5)  # frame 1 is being encoded, the worker is blocked
        for value in (2, 3, 4):  # the camera goes on; submit returns at once
            enc.submit(frame(value), None, value, value)
        assert enc.busy and enc.take(0) == []
        gate.go.set()
        wait_for(lambda: not enc.busy)
        done = enc.take(0)
        assert [d.frame_ns for d in done] == [1, 4] and gate.seen == [1, 4]
        assert enc.superseded == 2
    finally:
        gate.go.set()
        enc.close()


def test_threaded_encoder_errors_come_back_with_the_frame() -> None:
    def failing(image: np.ndarray, center: tuple[float, float] | None) -> torch.Tensor:
        if image[0, 0, 0] == 1:
            raise ModelError('frame: bad pixels')
        raise RuntimeError('out of memory')

    enc = ThreadedEncoder(failing)
    try:
        enc.submit(frame(1), None, 1, 1)
        wait_for(lambda: not enc.busy)
        enc.submit(frame(2), None, 2, 2)
        wait_for(lambda: not enc.busy)
        first, second = enc.take(0)
        assert isinstance(first.error, ModelError) and str(first.error) == 'frame: bad pixels'
        assert isinstance(second.error, ModelError)
        assert str(second.error) == 'frame encoder failed: RuntimeError: out of memory'
        assert first.feature is None and second.feature is None
    finally:
        enc.close()


def test_close_stops_the_worker() -> None:
    enc = ThreadedEncoder(feature_of, name='probe-encoder')
    enc.close()
    assert not any(t.name == 'probe-encoder' for t in threading.enumerate())
