"""Encoder backends: onnxruntime and OpenVINO against torch, auto's choice, int8's gate."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import torch
from test_inference_live import rig_stream, write_checkpoint

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.inference import LiveForceEstimator, backend, export
from dafoes_ros.learning.inference.backend import choose_backend, int8_record
from dafoes_ros.learning.models import load_checkpoint, model_from_checkpoint

SHIPPED = Path(__file__).resolve().parents[1] / 'models' / 'rvit-mixed.pt'
#: The parity bound at float32, on the estimate (N).
PARITY_N = 1e-3


def _estimates(estimator: LiveForceEstimator, steps: list[tuple[int, np.ndarray, np.ndarray | None]]
               ) -> np.ndarray:
    out = [estimator.step(t, s, f) for t, s, f in steps]
    return np.array([e for e in out if e is not None])


@pytest.fixture(scope='module')
def rcnn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small R-CNN (ResNet-18, 32 px) with random weights."""
    return write_checkpoint(tmp_path_factory.mktemp('rcnn'), 'rcnn')


@pytest.mark.parametrize('engine', ['onnxruntime', 'openvino'])
@pytest.mark.parametrize('which', ['shipped rvit', 'small rcnn'])
def test_an_exported_encoder_gives_torch_s_estimate_within_a_millinewton(engine: str, which: str,
                                                                          rcnn: Path) -> None:
    path = SHIPPED if which == 'shipped rvit' else rcnn
    digest = path.read_bytes()
    steps = rig_stream(12, seed=3)
    if which == 'shipped rvit':  # its pipeline takes 4:3 frames of any size
        steps = [(t, s, None if f is None else np.repeat(np.repeat(f, 3, 0), 3, 1)) for t, s, f in steps]
    reference = _estimates(LiveForceEstimator.from_file(path), steps)
    live = LiveForceEstimator.from_file(path, backend=engine, threads=1)
    got = _estimates(live, steps)
    assert live.backend.name == engine and live.backend.compute == 'float32'
    assert isinstance(live.model.encoder, export.ExportedEncoder)
    assert len(got) == len(reference) > 10
    assert np.abs(got - reference).max() < PARITY_N
    assert np.abs(reference).max() > 10 * PARITY_N  # the comparison is not of zeros
    assert path.read_bytes() == digest  # the checkpoint is never written


def test_the_export_is_cached_by_the_weights_and_reused(rcnn: Path) -> None:
    ckpt = load_checkpoint(rcnn)
    model = model_from_checkpoint(ckpt)
    first = export.export_onnx(model.encoder, model.config.image_size)
    stamp = first.stat().st_mtime_ns
    assert first.parent.parent == export.cache_dir()
    assert export.export_onnx(model_from_checkpoint(ckpt).encoder, model.config.image_size) == first
    assert first.stat().st_mtime_ns == stamp
    other = model_from_checkpoint(ckpt)
    with torch.no_grad():
        next(other.encoder.parameters()).add_(1.0)
    assert export.export_onnx(other.encoder, model.config.image_size) != first


def test_a_backend_that_misses_parity_is_refused_and_auto_skips_it(rcnn: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    ckpt = load_checkpoint(rcnn)
    std = ckpt['normalization']['force_std']
    real = export.load_exported

    def biased(*args: object, **kwargs: object) -> export.ExportedEncoder:
        encoder = real(*args, **kwargs)  # type: ignore[arg-type]
        if encoder.engine == 'openvino':
            run = encoder.runner
            encoder.runner = lambda x: run(x) + 0.5
        return encoder

    monkeypatch.setattr(export, 'load_exported', biased)
    with pytest.raises(ModelError, match=r'openvino float32: estimate .* N from torch float32'):
        choose_backend(model_from_checkpoint(ckpt), 'openvino', force_std=std)
    ticks = itertools.count()
    chosen = choose_backend(model_from_checkpoint(ckpt), 'auto', force_std=std, timer=lambda: next(ticks))
    assert 'openvino' not in chosen.reason.split(': ')[1].split(';')[0]
    assert 'openvino float32: estimate' in chosen.reason


def test_auto_keeps_the_fastest_and_caches_its_decision(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        rcnn: Path) -> None:
    monkeypatch.setenv(export.CACHE_ENV, str(tmp_path))
    ckpt = load_checkpoint(rcnn)
    std = ckpt['normalization']['force_std']
    cost = {'torch': 5.0, 'onnxruntime': 2.0, 'openvino': 3.0}
    clock = {'now': 0.0}

    def timer() -> float:
        return clock['now']

    real = export.load_exported

    def slow(*args: object, **kwargs: object) -> export.ExportedEncoder:
        encoder = real(*args, **kwargs)  # type: ignore[arg-type]
        run = encoder.runner

        def timed(x: np.ndarray) -> np.ndarray:
            clock['now'] += cost[encoder.engine]
            return run(x)

        encoder.runner = timed
        return encoder

    real_copy = backend._torch_copy

    class SlowTorch(torch.nn.Module):
        def __init__(self, inner: torch.nn.Module) -> None:
            super().__init__()
            self.inner = inner

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            clock['now'] += cost['torch']
            return self.inner(x)

    monkeypatch.setattr(export, 'load_exported', slow)
    monkeypatch.setattr(backend, '_torch_copy', lambda *a: SlowTorch(real_copy(*a)))
    model = model_from_checkpoint(ckpt)
    chosen = choose_backend(model, 'auto', force_std=std, timer=timer)
    assert (chosen.name, chosen.compute) == ('onnxruntime', 'float32')
    assert 'onnxruntime float32 2000.0 ms' in chosen.reason and 'torch' in chosen.reason
    assert chosen.parity_n is not None and chosen.parity_n < PARITY_N
    assert isinstance(model.encoder, export.ExportedEncoder)
    cost['onnxruntime'] = 50.0  # a second start reuses the decision instead of timing again
    again = choose_backend(model_from_checkpoint(ckpt), 'auto', force_std=std, timer=timer)
    assert again.name == 'onnxruntime' and 'decision cached' in again.reason


def test_clear_errors_for_a_wrong_backend(rcnn: Path) -> None:
    ckpt = load_checkpoint(rcnn)
    std = ckpt['normalization']['force_std']
    with pytest.raises(ModelError, match=r"backend: unknown value 'tensorrt'; valid: torch, onnxruntime"):
        choose_backend(model_from_checkpoint(ckpt), 'tensorrt', force_std=std)
    with pytest.raises(ModelError, match='backend onnxruntime: runs the encoder on the CPU only'):
        choose_backend(model_from_checkpoint(ckpt), 'onnxruntime', force_std=std, device='cuda')
    with pytest.raises(ModelError, match=r'no int8 qualification \(dafoes evaluate'):
        choose_backend(model_from_checkpoint(ckpt), 'onnxruntime', force_std=std, int8=True)


def test_an_int8_encoder_that_failed_its_bound_is_refused(rcnn: Path) -> None:
    ckpt = load_checkpoint(rcnn)
    model = model_from_checkpoint(ckpt)
    onnx_file = export.export_onnx(model.encoder, model.config.image_size)
    record = {'passed': False, 'rise': 0.051, 'file': onnx_file.name}
    export.write_record(onnx_file.parent, int8_record('openvino'), record)
    with pytest.raises(ModelError, match=r'raised the in-contact RMSE by 5.1 % \(at most 3 %\): refused'):
        choose_backend(model, 'openvino', force_std=ckpt['normalization']['force_std'], int8=True)
    (onnx_file.parent / f"{int8_record('openvino')}.json").unlink()
