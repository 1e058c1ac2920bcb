"""The frame encoder in a worker process: the inline features, newest wins, errors, exits, close;
and the node with it."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Iterator
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from test_frame_encoder import wait_for
from test_inference_live import rig_stream, write_checkpoint

from dafoes_ros.devices.common import Level
from dafoes_ros.errors import ModelError
from dafoes_ros.formats import topics
from dafoes_ros.learning.inference import LiveForceEstimator
from dafoes_ros.learning.inference.frame_encoder import EncodedFrame, InlineEncoder
from dafoes_ros.learning.inference.process_encoder import (
    EncoderProcessError,
    ProcessEncoder,
    WorkerSpec,
    options_of,
)
from dafoes_ros.nodes.force_estimator import ForceEstimator
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode

FRAMES = [f for _, _, f in rig_stream(6) if f is not None]
#: A worker starts in seconds (a fresh interpreter imports torch); on a busy machine, more.
START_S = 120.0


@pytest.fixture(scope='module')
def live(tmp_path_factory: pytest.TempPathFactory) -> LiveForceEstimator:
    path = write_checkpoint(tmp_path_factory.mktemp('ckpt'), 'rcnn')
    return LiveForceEstimator.from_file(path, backend='torch', precision='float32')


#: The shared worker's CPU and added niceness.
CPUS, NICE = tuple(sorted(os.sched_getaffinity(0))[-1:]), 2


def spec_of(live: LiveForceEstimator, **kwargs: Any) -> WorkerSpec:
    return WorkerSpec.resolved(live.source, live.backend, threads=1, **kwargs)


@pytest.fixture(scope='module')
def shared(live: LiveForceEstimator) -> Iterator[ProcessEncoder]:
    """One worker for the module (a start costs seconds), on one CPU, a little nicer."""
    enc = ProcessEncoder(spec_of(live, nice=NICE, cpus=CPUS), start_timeout_s=START_S)
    yield enc
    enc.close()


@pytest.fixture
def encoder(shared: ProcessEncoder) -> ProcessEncoder:
    wait_for(lambda: shared.available and not shared.busy, START_S)
    shared.take(0)
    return shared


def encode_all(enc: ProcessEncoder | InlineEncoder, frames: list[np.ndarray],
               center: tuple[float, float] | None = None) -> list[EncodedFrame]:
    out = []
    for i, image in enumerate(frames):
        enc.submit(image, center, 100 + i, 200 + i)
        if isinstance(enc, ProcessEncoder):
            wait_for(lambda: not enc.busy)
        out += enc.take(10**18)
    return out


def children() -> set[int]:
    """The process ids whose parent is this process, alive or not reaped yet."""
    found = set()
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == os.getpid():
                found.add(int(entry.name))
    return found


def test_the_worker_builds_what_the_node_resolved_with_its_own_cpus_and_niceness(
    live: LiveForceEstimator, encoder: ProcessEncoder
) -> None:
    assert encoder.spec.options == options_of(live.backend) == ('torch', 'float32', 'false', False)
    assert encoder.description.startswith('torch float32, contiguous')
    assert encoder.pid is not None and encoder.pid != os.getpid() and encoder.state == 'running'
    assert os.sched_getaffinity(encoder.pid) == set(CPUS)
    assert os.getpriority(os.PRIO_PROCESS, encoder.pid) == os.getpriority(os.PRIO_PROCESS, 0) + NICE


@pytest.mark.parametrize('center', [None, (20.0, 30.0)])
def test_features_equal_the_inline_encoders(live: LiveForceEstimator, encoder: ProcessEncoder,
                                            center: tuple[float, float] | None) -> None:
    got = encode_all(encoder, FRAMES, center)
    expected = encode_all(InlineEncoder(live.encode_frame), FRAMES, center)
    assert [(d.frame_ns, d.received_ns) for d in got] == [(d.frame_ns, d.received_ns) for d in expected]
    for d, e in zip(got, expected, strict=True):
        assert d.error is None and d.feature is not None and e.feature is not None
        assert d.feature.dtype == torch.float32 and d.feature.shape == e.feature.shape
        torch.testing.assert_close(d.feature, e.feature, atol=1e-5, rtol=0)
        assert d.encode_ms > 0 and d.wait_ms >= 0


def test_the_newest_frame_wins_and_submit_never_waits(encoder: ProcessEncoder) -> None:
    assert encoder.pid is not None
    before = encoder.superseded
    os.kill(encoder.pid, signal.SIGSTOP)  # the worker is held: frames pile up in the slot
    try:
        for i, image in enumerate(FRAMES[:4]):
            start = time.perf_counter()
            encoder.submit(image, None, i + 1, i + 1)
            assert time.perf_counter() - start < 0.02
        assert encoder.busy and encoder.take(0) == []
    finally:
        os.kill(encoder.pid, signal.SIGCONT)
    wait_for(lambda: not encoder.busy)
    assert [d.frame_ns for d in encoder.take(0)] == [4]
    assert encoder.superseded - before == 3


def test_an_encoder_error_comes_back_as_an_error_record(live: LiveForceEstimator,
                                                        encoder: ProcessEncoder) -> None:
    grey = FRAMES[0][..., 0]  # no channel axis: the worker's preprocessing refuses it
    [inline] = encode_all(InlineEncoder(live.encode_frame), [grey])
    [worker] = encode_all(encoder, [grey])
    assert isinstance(worker.error, ModelError) and worker.feature is None
    assert str(worker.error) == str(inline.error) and 'HxWx3 uint8' in str(worker.error)
    encoder.submit(FRAMES[0].astype(np.float32), None, 7, 7)  # cannot go through the uint8 slot
    [record] = encoder.take(0)
    assert isinstance(record.error, ModelError) and record.frame_ns == 7
    [after] = encode_all(encoder, FRAMES[:1])  # the worker goes on
    assert after.error is None and after.feature is not None


def test_a_worker_killed_from_outside_is_reported_and_started_again(live: LiveForceEstimator,
                                                                    encoder: ProcessEncoder) -> None:
    pid, exits = encoder.pid, encoder.exits
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    wait_for(lambda: not encoder.available)
    [record] = encoder.take(0)
    assert isinstance(record.error, EncoderProcessError) and record.feature is None
    assert f'process {pid} was killed by SIGKILL' in str(record.error)
    assert (encoder.exits - exits, encoder.exit_code, encoder.state) == (1, -signal.SIGKILL, 'restarting')
    assert encoder.report()['encoder_exit_code'] == -9 and pid not in children()
    encoder.submit(FRAMES[0], None, 1, 1)  # the next frame starts it again, and is encoded
    assert encoder.pid not in (None, pid)
    wait_for(lambda: encoder.available and not encoder.busy, START_S)
    [done] = encoder.take(0)
    torch.testing.assert_close(done.feature, live.encode_frame(FRAMES[0], None), atol=1e-5, rtol=0)


def test_a_load_error_is_raised_naming_the_checkpoint(live: LiveForceEstimator, tmp_path: Path) -> None:
    bad = tmp_path / 'bad.pt'
    bad.write_bytes(b'not a checkpoint')
    spec = WorkerSpec(str(bad))
    with pytest.raises(ModelError, match=f'frame encoder process for {bad}: checkpoint {bad}'):
        ProcessEncoder(spec, start_timeout_s=START_S)


def test_close_leaves_no_process_and_no_slot(live: LiveForceEstimator) -> None:
    enc = ProcessEncoder(spec_of(live), start_timeout_s=START_S)
    pid = enc.pid
    encode_all(enc, FRAMES[:1])
    slot = enc.slot_name
    assert slot is not None
    enc.close()
    assert pid not in children() and not any(p.pid == pid for p in multiprocessing.active_children())
    with pytest.raises(FileNotFoundError):
        SharedMemory(name=slot)
    assert (enc.state, enc.available, enc.pid, enc.slot_name) == ('closed', False, None, None)
    enc.close()  # twice is fine


def test_the_node_reports_a_dead_worker_and_stops_estimating(live: LiveForceEstimator) -> None:
    host = InProcessHost(realtime=True)
    source = host.add_node(SyntheticSourceNode, parameters={'camera.width': 96, 'camera.height': 64})
    arrays: list[Any] = []
    source.ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, arrays.append)
    node = host.add_node(ForceEstimator, parameters={
        'checkpoint': live.source, 'encoder': 'process', 'backend': 'torch', 'precision': 'float32',
        'device': 'cpu', 'encoder_restarts': 0, 'diagnostics_period_s': 0.25})

    def status() -> tuple[int, str, dict[str, str]]:
        s = next(s for a in reversed(arrays) for s in a.status if s.name == 'force_estimator')
        return s.level, s.message, {kv.key: kv.value for kv in s.values}

    try:
        host.run_for(1.0)
        level, _, values = status()
        running = (values['encoder'], values['encoder_state'], values['encoder_exits'])
        assert running == ('process', 'running', '0')
        assert node.counts['estimates'] > 100 and level == Level.OK
        assert isinstance(node.encoder, ProcessEncoder) and node.encoder.pid is not None
        pid = node.encoder.pid
        os.kill(pid, signal.SIGKILL)
        host.run_for(1.0, until=lambda: node.counts['encoder_exits'] > 0)
        estimates = node.counts['estimates']
        host.run_for(0.6)
        assert node.counts['estimates'] == estimates and node.counts['encoder_down'] > 50
        level, message, values = status()
        assert level == Level.ERROR and 'not running' in message
        assert (values['encoder_state'], values['encoder_exits'], values['encoder_exit_code']) == (
            'stopped', '1', str(-signal.SIGKILL))
    finally:
        host.shutdown()
    assert node.encoder.state == 'closed' and pid not in children()
