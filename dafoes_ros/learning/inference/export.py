"""The frame encoder exported to ONNX and run by onnxruntime or OpenVINO on the CPU.

* :func:`export_onnx`: the float32 encoder (images [N, 3, S, S] -> features [N, F]) to ONNX,
  cached under :func:`cache_dir` keyed by a hash of the encoder's weights and config (the
  checkpoint file is never touched; a cached file is reused, never trusted blindly: the
  backend's parity check runs on every start).
* :func:`quantize_int8`: post-training static quantization calibrated on preprocessed frames,
  per engine, cached beside the float32 export: onnxruntime's (QDQ, per-channel int8 weights),
  and for OpenVINO, NNCF's (OpenVINO's own quantizer; its transformer scheme for a ViT, which
  keeps LayerNorm, softmax and GELU in floating point), run in a process of its own.
* :class:`ExportedEncoder`: an ``nn.Module`` in place of ``ForceModel.encoder`` that runs an
  onnxruntime session or an OpenVINO compiled model; the rest of the model stays torch.

onnxruntime and OpenVINO are imported only when used (the command line stays free of them); NNCF
only ever in its own process.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.inference.openvino_import import import_openvino

#: The ONNX opset of the export (onnxruntime 1.31 and OpenVINO 2026 run it).
OPSET = 17
#: Where exports are cached: ``$DAFOES_ENCODER_CACHE``, else ``~/.cache/dafoes_ros/encoders``.
CACHE_ENV = 'DAFOES_ENCODER_CACHE'
#: Engines an exported encoder runs on, and the precisions each offers.
ENGINE_PRECISIONS = {'onnxruntime': ('float32', 'int8'), 'openvino': ('float32', 'bfloat16', 'int8')}
Runner = Callable[[np.ndarray], np.ndarray]
#: The longest an NNCF quantization may take (s).
QUANTIZE_TIMEOUT_S = 600.0


def cache_dir() -> Path:
    """The folder exported encoders are cached in (created on first export)."""
    root = os.environ.get(CACHE_ENV, '')
    return Path(root) if root else Path.home() / '.cache' / 'dafoes_ros' / 'encoders'


def encoder_key(encoder: nn.Module, image_size: int) -> str:
    """A hash of the encoder's float32 weights, its structure, the input size, opset and torch version."""
    digest = hashlib.sha256(f'{type(encoder).__name__}|{image_size}|{OPSET}|{torch.__version__}'.encode())
    for name, tensor in encoder.state_dict().items():
        digest.update(name.encode())
        digest.update(str(tuple(tensor.shape)).encode())
        digest.update(tensor.detach().to('cpu', torch.float32).contiguous().numpy().tobytes())
    return digest.hexdigest()[:24]


def _atomic_write(target: Path, write: Callable[[Path], None]) -> None:
    """``write`` a temporary file beside ``target``, then rename it into place."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=target.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, target)
    finally:
        Path(tmp).unlink(missing_ok=True)


def export_onnx(encoder: nn.Module, image_size: int, *, folder: Path | None = None) -> Path:
    """The ONNX file of ``encoder`` (float32, eval mode, batch dimension dynamic), cached.

    The encoder is not changed (a float32 copy is exported when it is in another dtype).

    Raises:
        ModelError: If torch cannot export it.

    """
    folder = folder or cache_dir() / encoder_key(encoder, image_size)
    target = folder / 'encoder.onnx'
    if target.is_file():
        return target
    module = encoder if _is_float32(encoder) else _float32_copy(encoder)
    example = torch.zeros(1, 3, image_size, image_size)
    was_training = module.training
    module.eval()

    def write(path: Path) -> None:
        torch.onnx.export(module, (example,), str(path), dynamo=False, opset_version=OPSET,
                          input_names=['images'], output_names=['features'],
                          dynamic_axes={'images': {0: 'batch'}, 'features': {0: 'batch'}})

    try:
        _atomic_write(target, write)
    except Exception as exc:  # the exporter raises many types
        raise ModelError(f'ONNX export of the encoder failed: {type(exc).__name__}: {exc}') from None
    finally:
        module.train(was_training)
    return target


def _is_float32(module: nn.Module) -> bool:
    return all(p.dtype == torch.float32 for p in module.parameters())


def _float32_copy(module: nn.Module) -> nn.Module:
    import copy

    return copy.deepcopy(module).float().to(memory_format=torch.contiguous_format)


def _calibration(frames: Sequence[np.ndarray]) -> tuple[np.ndarray, str]:
    """The calibration frames as one float32 batch, and a hash naming it."""
    if not frames:
        raise ModelError('int8 quantization: no calibration frames')
    batch = np.stack([np.asarray(f, dtype=np.float32) for f in frames])
    return batch, hashlib.sha256(batch.tobytes()).hexdigest()[:16]


def quantize_int8(onnx_file: Path, frames: Sequence[np.ndarray], engine: str = 'onnxruntime', *,
                  transformer: bool = False) -> Path:
    """The int8 model of ``onnx_file`` for ``engine``, calibrated on ``frames``, cached.

    ``frames`` are preprocessed images [3, S, S] float32 (the calibration set). onnxruntime:
    its static quantization (QDQ, per-channel int8 weights), ``encoder-int8-<hash>.onnx``.
    openvino: NNCF's post-training quantization of the OpenVINO model, with its transformer
    scheme where ``transformer`` (a ViT encoder), ``encoder-int8-openvino-<hash>.xml`` and its
    ``.bin``. Re-made when the calibration's hash differs.

    Raises:
        ModelError: Without frames, an unknown engine, or a quantization that fails.

    """
    batch, calibration = _calibration(frames)
    if engine == 'onnxruntime':
        target = onnx_file.with_name(f'encoder-int8-{calibration}.onnx')
    elif engine == 'openvino':
        kind = '-transformer' if transformer else ''
        target = onnx_file.with_name(f'encoder-int8-openvino{kind}-{calibration}.xml')
    else:
        valid = ', '.join(ENGINE_PRECISIONS)
        raise ModelError(f'int8 quantization: unknown engine {engine!r}; valid: {valid}')
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        if engine == 'onnxruntime':
            _onnxruntime_int8(onnx_file, batch, target)
        else:
            _openvino_int8(onnx_file, batch, target, transformer)
    except Exception as exc:  # onnxruntime, OpenVINO and NNCF raise many types
        why = f'{type(exc).__name__}: {exc}'
        raise ModelError(f'{engine} int8 quantization of {onnx_file} failed: {why}') from None
    return target


def _onnxruntime_int8(onnx_file: Path, batch: np.ndarray, target: Path) -> None:
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._items = iter([{'images': batch[i:i + 1]} for i in range(len(batch))])

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self._items, None)

    def write(path: Path) -> None:
        prepared = path.with_name(path.stem + '-prep.onnx')
        try:
            quant_pre_process(str(onnx_file), str(prepared), skip_symbolic_shape=True)
            quantize_static(str(prepared), str(path), Reader(), quant_format=QuantFormat.QDQ,
                            per_channel=True, activation_type=QuantType.QInt8,
                            weight_type=QuantType.QInt8)
        finally:
            prepared.unlink(missing_ok=True)

    _atomic_write(target, write)


def _openvino_int8(onnx_file: Path, batch: np.ndarray, target: Path, transformer: bool) -> None:
    """NNCF in a process of its own (:mod:`~dafoes_ros.learning.inference.nncf_quantize`: it hooks torch)."""
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        frames, saved = Path(tmp) / 'frames.npy', Path(tmp) / target.name
        np.save(frames, batch)
        command = [sys.executable, '-m', 'dafoes_ros.learning.inference.nncf_quantize', str(onnx_file),
                   str(frames), str(saved), *(['--transformer'] if transformer else [])]
        # stdin closed: nothing of the caller's (a terminal, a test runner's channel) is the child's to read
        done = subprocess.run(command, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=QUANTIZE_TIMEOUT_S, check=False)
        if done.returncode != 0 or not saved.is_file():
            tail = '\n'.join((done.stderr or done.stdout).strip().splitlines()[-5:])
            raise ModelError(f'NNCF exited with {done.returncode}: {tail}')
        # OpenVINO reads the .bin of the .xml's name: the weights first, the .xml (the cache hit) last
        os.replace(saved.with_suffix('.bin'), target.with_suffix('.bin'))
        os.replace(saved, target)


def onnxruntime_runner(onnx_file: Path, threads: int = 0) -> Runner:
    """An onnxruntime CPU session of ``onnx_file``; ``threads`` intra-op threads (0: its default)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = max(0, threads)
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # no busy-waiting of the pool's threads between frames: they would take the cores the state
    # path (and, while `auto` measures, the other candidates) need
    options.add_session_config_entry('session.intra_op.allow_spinning', '0')
    try:
        session = ort.InferenceSession(str(onnx_file), options, providers=['CPUExecutionProvider'])
    except Exception as exc:  # onnxruntime's own exception types
        raise ModelError(f'onnxruntime cannot load {onnx_file}: {exc}') from None
    return lambda images: session.run(None, {'images': images})[0]


def openvino_runner(onnx_file: Path, threads: int = 0, precision: str = 'float32') -> Runner:
    """An OpenVINO CPU compiled model of ``onnx_file`` (ONNX or IR) in ``precision`` (float32 or bfloat16)."""
    ov = import_openvino()

    config: dict[str, object] = {'INFERENCE_PRECISION_HINT': 'bf16' if precision == 'bfloat16' else 'f32',
                                 'PERFORMANCE_HINT': 'LATENCY'}
    if threads > 0:
        config['INFERENCE_NUM_THREADS'] = threads
    try:
        compiled = ov.Core().compile_model(str(onnx_file), 'CPU', config)
    except Exception as exc:  # OpenVINO raises RuntimeError subclasses of its own
        raise ModelError(f'OpenVINO cannot compile {onnx_file}: {exc}') from None
    request = compiled.create_infer_request()
    lock = threading.Lock()

    def run(images: np.ndarray) -> np.ndarray:
        with lock:  # one infer request: callers take turns
            return np.array(request.infer({0: images})[0])

    return run


class ExportedEncoder(nn.Module):
    """Takes ``ForceModel.encoder``'s place: images [N, 3, S, S] -> features [N, F] float32, on the CPU."""

    def __init__(self, runner: Runner, engine: str, precision: str, source: Path, threads: int = 0) -> None:
        super().__init__()
        self.runner = runner
        self.engine = engine
        self.precision = precision
        self.source = source
        #: The engine's intra-op threads (0: its default).
        self.threads = threads

    def __deepcopy__(self, memo: dict[int, object]) -> ExportedEncoder:
        """Itself: it holds no parameters, and an engine's session cannot be copied."""
        return self

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Run the exported encoder on ``images`` (converted to contiguous float32 on the CPU)."""
        array = np.ascontiguousarray(images.detach().to('cpu', torch.float32).numpy())
        return torch.from_numpy(np.asarray(self.runner(array), dtype=np.float32))


def load_exported(onnx_file: Path, engine: str, precision: str, *, threads: int = 0) -> ExportedEncoder:
    """The exported encoder in ``onnx_file`` loaded by ``engine``, computing in ``precision``.

    ``onnx_file`` may be an int8 model :func:`quantize_int8` made for that engine (an OpenVINO
    IR ``.xml`` for openvino).

    Raises:
        ModelError: An unknown engine or a precision it does not offer, or a failed load.

    """
    if precision not in ENGINE_PRECISIONS.get(engine, ()):
        offered = ', '.join(f'{e}: {"/".join(p)}' for e, p in ENGINE_PRECISIONS.items())
        raise ModelError(f'encoder backend {engine} {precision}: not offered ({offered})')
    if engine == 'onnxruntime':
        runner = onnxruntime_runner(onnx_file, threads)
    else:
        runner = openvino_runner(onnx_file, threads, 'bfloat16' if precision == 'bfloat16' else 'float32')
    return ExportedEncoder(runner, engine, precision, onnx_file, threads)


def read_record(folder: Path, name: str) -> dict[str, object] | None:
    """The JSON record ``name`` in an export's cache folder (None when absent or unreadable)."""
    try:
        return json.loads((folder / f'{name}.json').read_text())
    except (OSError, ValueError):
        return None


def write_record(folder: Path, name: str, record: dict[str, object]) -> Path:
    """Store the JSON record ``name`` in an export's cache folder."""
    target = folder / f'{name}.json'
    _atomic_write(target, lambda path: path.write_text(json.dumps(record, indent=1)))
    return target
