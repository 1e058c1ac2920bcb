"""What runs the frame encoder: torch, onnxruntime or OpenVINO, chosen for the hardware.

Only the frame encoder (the per-frame image part of CNN, ViT, R-CNN and R-ViT) changes; the
decoder (MLP or LSTM) stays torch float32. :func:`choose_backend` takes a parameter value:

- ``torch``: the encoder in the precision :func:`~dafoes_ros.learning.inference.precision.choose`
  gives (``precision``, ``channels_last``);
- ``onnxruntime`` / ``openvino``: the float32 encoder exported to ONNX
  (:mod:`dafoes_ros.learning.inference.export`, cached by the weights' hash) and run on the CPU.
  OpenVINO computes in bfloat16 where the torch precision is 16-bit (native bfloat16 CPUs),
  else float32; onnxruntime in float32. With ``int8``, each runs the int8 model
  :func:`~dafoes_ros.learning.evaluation.int8.qualify_int8` quantized and measured for that
  engine (onnxruntime's QDQ model; NNCF's for OpenVINO), and only if its in-contact RMSE rose
  by at most :data:`INT8_MAX_RISE`;
- ``auto``: each candidate above that loads is checked for parity, the passing ones are timed
  (one frame, interleaved, median), the fastest is kept. The decision is cached beside the
  export, keyed by the CPU, the thread count and the options: a restart reuses it (its
  parity is checked again).

**Parity**: on a fixed probe (seeded frames and states), the force of the decoder on the
candidate's features against the float32 torch encoder's, in newtons: within
:data:`PARITY_N` for a float32 candidate; a bfloat16 one within twice torch bfloat16's own
deviation (at least :data:`PARITY_N`). An int8 candidate is held to its measured accuracy instead.
"""

from __future__ import annotations

import copy
import dataclasses
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.constants import BACKENDS, INT8_MAX_RISE
from dafoes_ros.learning.inference import export
from dafoes_ros.learning.inference.precision import Precision, choose, cpu_name
from dafoes_ros.learning.models import ForceModel

#: Parity of a float32 backend with torch, on the estimate (N).
PARITY_N = 1e-3
ENGINES = ('onnxruntime', 'openvino')


def int8_record(engine: str) -> str:
    """The name of ``engine``'s int8 qualification record, in the export's cache folder."""
    return f'int8-{engine}'


@dataclasses.dataclass(frozen=True)
class Backend:
    """The engine running the encoder, what it computes in, and why it was chosen."""

    name: str = 'torch'
    #: For torch, the encoder's dtype and layout; for an export, float32 input (contiguous).
    precision: Precision = dataclasses.field(default_factory=Precision)
    #: 'float32', 'bfloat16', 'float16' or 'int8'.
    compute: str = 'float32'
    reason: str = ''
    #: Largest estimate difference from the float32 torch encoder on the probe (N; None: not checked).
    parity_n: float | None = None

    def describe(self) -> str:
        """E.g. 'openvino bfloat16 (measured: ...)' or 'torch bfloat16, channels-last (AVX512 CPU ...)'."""
        head = f'torch {self.precision.describe()}' if self.name == 'torch' else f'{self.name} {self.compute}'
        return f'{head}; {self.reason}' if self.reason and self.name != 'torch' else head

    def __str__(self) -> str:
        return self.describe()


@dataclasses.dataclass
class _Candidate:
    name: str
    compute: str
    encoder: nn.Module
    precision: Precision
    tolerance_n: float | None = PARITY_N
    parity_n: float | None = None


def _probe(model: ForceModel) -> tuple[torch.Tensor, torch.Tensor]:
    """Seeded frames [T + 1, 3, S, S] and states [2, T, S_dim] for the parity check."""
    c = model.config
    g = torch.Generator().manual_seed(0)
    frames = torch.randn(c.window + 1, 3, c.image_size, c.image_size, generator=g)
    return frames, torch.randn(2, c.window, c.state_dim, generator=g)


@torch.inference_mode()
def _force_n(model: ForceModel, encoder: nn.Module, precision: Precision, frames: torch.Tensor,
             states: torch.Tensor, force_std: np.ndarray) -> np.ndarray:
    """The decoder's force (N about the mean) on ``encoder``'s features of the probe: [2, 3]."""
    x = frames.to(precision.dtype)
    if precision.channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    features = encoder(x).float()
    t = model.config.window
    windows = torch.stack([features[:t], features[1:t + 1]])
    return model.decode(windows, states).float().cpu().numpy() * force_std


def _torch_copy(model: ForceModel, precision: Precision) -> nn.Module:
    fmt = torch.channels_last if precision.channels_last else torch.contiguous_format
    assert model.encoder is not None
    return copy.deepcopy(model.encoder).to(precision.dtype).to(memory_format=fmt).eval()


def _int8_file(folder: Path, engine: str) -> tuple[Path | None, str]:
    """The qualified int8 file of an export for ``engine`` (None and why not, when there is none)."""
    record = export.read_record(folder, int8_record(engine))
    if record is None:
        return None, f'no int8 qualification (dafoes evaluate --backend {engine} --int8 makes one)'
    rise = float(record.get('rise', float('inf')))  # type: ignore[arg-type]
    if not record.get('passed'):
        return None, (f'int8 raised the in-contact RMSE by {rise * 100:.1f} % '
                      f'(at most {INT8_MAX_RISE * 100:.0f} %): refused')
    file = folder / str(record.get('file', ''))
    if not file.is_file():
        return None, f'the qualified int8 model {file} is missing'
    note = f" ({record['note']})" if record.get('note') else ''
    return file, f'int8 qualified: in-contact RMSE {rise * 100:+.1f} %{note}'


def _timed_ms(candidates: Sequence[_Candidate], frame: torch.Tensor, passes: int,
              timer: Callable[[], float]) -> list[float]:
    """Median ms of one-frame passes of each candidate, interleaved (one untimed pass first)."""
    times: list[list[float]] = [[] for _ in candidates]
    with torch.inference_mode():
        for rep in range(passes + 1):
            for i, cand in enumerate(candidates):
                x = frame.to(cand.precision.dtype)
                if cand.precision.channels_last:
                    x = x.contiguous(memory_format=torch.channels_last)
                start = timer()
                cand.encoder(x)
                if rep:
                    times[i].append((timer() - start) * 1e3)
    return [statistics.median(t) for t in times]


class _Chooser:
    """One choice: the torch precision, the export, the candidates and their parity."""

    def __init__(self, model: ForceModel, device: torch.device, precision: str, channels_last: bool | str,
                 threads: int, force_std: Sequence[float]) -> None:
        self.model = model
        self.threads = threads
        self.force_std = np.asarray(force_std, dtype=np.float64)
        self.torch_precision = choose(copy.deepcopy(model), device, precision, channels_last=channels_last)
        assert model.encoder is not None
        self.frames, self.states = _probe(model)
        self.reference = _force_n(model, model.encoder, Precision(), self.frames, self.states, self.force_std)
        self.folder = export.cache_dir() / export.encoder_key(model.encoder, model.config.image_size)
        self.notes: list[str] = []

    def deviation(self, cand: _Candidate) -> float:
        got = _force_n(self.model, cand.encoder, cand.precision, self.frames, self.states, self.force_std)
        if not np.isfinite(got).all():
            return float('inf')
        return float(np.abs(got - self.reference).max())

    def torch_candidate(self) -> _Candidate:
        p = self.torch_precision
        return _Candidate('torch', p.name, _torch_copy(self.model, p), p, None)

    def exported(self, engine: str, compute: str) -> _Candidate:
        """Export (cached) and load for ``engine``; raises ModelError when it cannot."""
        assert self.model.encoder is not None
        if compute == 'int8':
            file, why = _int8_file(self.folder, engine)
            if file is None:
                raise ModelError(f'{engine} int8: {why}')
            self.notes.append(why)
        else:
            file = export.export_onnx(self.model.encoder, self.model.config.image_size, folder=self.folder)
        tolerance: float | None = PARITY_N
        if compute == 'bfloat16':
            tolerance = max(PARITY_N, 2 * self.deviation(self.torch_candidate()))
        elif compute == 'int8':
            tolerance = None
        encoder = export.load_exported(file, engine, compute, threads=self.threads)
        return _Candidate(engine, compute, encoder, Precision(reason=f'{engine} {compute}'), tolerance)

    def checked(self, cand: _Candidate) -> _Candidate:
        """``cand`` with its parity; raises ModelError when it misses its tolerance."""
        cand.parity_n = self.deviation(cand)
        if not np.isfinite(cand.parity_n):
            raise ModelError(f'{cand.name} {cand.compute}: NaN or infinite estimate on the parity probe')
        if cand.tolerance_n is not None and cand.parity_n > cand.tolerance_n:
            raise ModelError(f'{cand.name} {cand.compute}: estimate {cand.parity_n:.2e} N from torch float32 '
                             f'(parity {cand.tolerance_n:.0e} N)')
        return cand

    def engine_compute(self, engine: str, int8: bool) -> str:
        if int8:
            return 'int8'
        if engine == 'openvino' and self.torch_precision.dtype != torch.float32:
            return 'bfloat16'
        return 'float32'

    def apply(self, cand: _Candidate, reason: str) -> Backend:
        if cand.name == 'torch':
            self.torch_precision.apply(self.model)
            p = self.torch_precision
            why = f'{p.reason}; {reason}' if reason else p.reason
            return Backend('torch', dataclasses.replace(p, reason=why), cand.compute, reason, cand.parity_n)
        self.model.encoder = cand.encoder
        self.model.channels_last = False
        return Backend(cand.name, cand.precision, cand.compute, reason, cand.parity_n)


def _decision_name(chooser: _Chooser, precision: str, int8: bool) -> str:
    cpu = ''.join(ch if ch.isalnum() else '-' for ch in cpu_name())
    return f'auto-{cpu}-{chooser.threads}t-{precision}-{"int8" if int8 else "noint8"}'


def choose_backend(
    model: ForceModel,
    requested: str = 'torch',
    *,
    force_std: Sequence[float],
    device: str | torch.device = 'cpu',
    precision: str = 'float32',
    channels_last: bool | str = 'auto',
    threads: int = 0,
    int8: bool = False,
    passes: int = 3,
    timer: Callable[[], float] = time.perf_counter,
) -> Backend:
    """The encoder backend for a parameter value, applied to ``model`` (its encoder replaced).

    Args:
        model: The float32 force model (as loaded); left in the chosen backend and precision.
        requested: 'torch', 'onnxruntime', 'openvino' or 'auto'.
        force_std: The checkpoint's force std (N per normalized unit): parity is in newtons.
        device: Where the model runs; onnxruntime and OpenVINO run on the CPU only.
        precision: The torch precision (:func:`~dafoes_ros.learning.inference.precision.choose`).
        channels_last: The torch layout.
        threads: Intra-op threads of onnxruntime / OpenVINO (0: their default).
        int8: Use (or, with auto, consider) the qualified int8 encoder.
        passes: Timed passes per candidate for auto.
        timer: Clock in seconds (tests inject one).

    Raises:
        ModelError: An unknown value, an export engine on a non-CPU device, an int8 encoder that
            is not qualified, or a backend that misses parity (naming it and the deviation).

    """
    key = str(requested).strip().lower()
    if key not in BACKENDS:
        raise ModelError(f'backend: unknown value {requested!r}; valid: {", ".join(BACKENDS)}')
    dev = torch.device(device)
    if model.encoder is None:
        p = choose(model, dev, precision, channels_last=channels_last)
        return Backend('torch', p, p.name, f'{model.config.name}: no image encoder')
    if dev.type != 'cpu' and key in ENGINES:
        raise ModelError(f'backend {key}: runs the encoder on the CPU only, the model is on {dev}')
    if key == 'torch' or (key == 'auto' and dev.type != 'cpu'):
        p = choose(model, dev, precision, channels_last=channels_last)
        note = '' if key == 'torch' else f'auto on {dev}: torch'
        return Backend('torch', p, p.name, note)
    chooser = _Chooser(model, dev, precision, channels_last, threads, force_std)
    if key in ENGINES:
        compute = chooser.engine_compute(key, int8)
        cand = chooser.checked(chooser.exported(key, compute))
        return chooser.apply(cand, '; '.join([*chooser.notes, f'parity {cand.parity_n:.1e} N']))
    return _auto(chooser, precision, int8, passes, timer)


def _auto(chooser: _Chooser, precision: str, int8: bool, passes: int, timer: Callable[[], float]) -> Backend:
    """Check, time and keep the fastest candidate; reuse a cached decision when one holds."""
    name = _decision_name(chooser, precision, int8)
    todo = [('torch', chooser.torch_precision.name)]
    todo += [(e, chooser.engine_compute(e, False)) for e in ENGINES]
    if int8:
        todo += [(e, 'int8') for e in ENGINES]
    cached = export.read_record(chooser.folder, name)
    key = None if cached is None else (str(cached.get('name')), str(cached.get('compute')))
    if key in todo:
        try:
            cand = chooser.checked(chooser.torch_candidate() if key[0] == 'torch' else chooser.exported(*key))
            return chooser.apply(cand, f'auto, the decision cached in {chooser.folder} ({cached["timings"]})')
        except ModelError:  # the cached choice no longer holds: measure again
            pass
    passed: list[_Candidate] = []
    failed: list[str] = []
    for engine, compute in todo:
        try:
            cand = chooser.torch_candidate() if engine == 'torch' else chooser.exported(engine, compute)
            passed.append(chooser.checked(cand))
        except ModelError as exc:
            failed.append(str(exc))
    if not passed:
        raise ModelError('backend auto: no candidate passes: ' + '; '.join(failed))
    ms = _timed_ms(passed, chooser.frames[:1], max(1, passes), timer)
    best = passed[int(np.argmin(ms))]
    timings = ', '.join(f'{c.name} {c.compute} {t:.1f} ms' for c, t in zip(passed, ms, strict=True))
    decision = {'name': best.name, 'compute': best.compute, 'timings': timings}
    export.write_record(chooser.folder, name, decision)
    reason = f'auto, measured one frame, median of {passes}: {timings}' + ''.join(f'; {f}' for f in failed)
    return chooser.apply(best, reason)
