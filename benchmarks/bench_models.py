"""Per-prediction latency of the five models on this CPU against the reference's forward structure.

2 threads, batch 1, 256 x 256 images, full-size models (random weights: speed does not depend
on them). The reference's forward structure is rebuilt minimally here and timed in the same
run: the CNN flattens ResNet50's 2048 x 8 x 8 map into one 131,072 -> 512 layer; the ViT adds
its 1024 -> 512 head and a 512 -> 512 block; the recurrent models loop over the batch,
re-encode all 5 frames for every prediction and start two LSTMs from random states.

This project's figures:

* ``forward``: one ``model(images, states)`` call, float32, inference mode (what the
  paper times); ``fwd chosen``: the same with the encoder in the precision chosen for this
  CPU (``dafoes_ros.learning.inference.precision``: ``--precision auto`` detects native
  bfloat16, AVX512-BF16 / AMX-BF16, and takes bfloat16 + channels-last for a ResNet only
  there; ``measure`` times float32 and the candidates at start-up; or force a dtype). Where
  the choice is float32 contiguous, both columns are the same path and it is timed once.
* ``stream frame`` / ``stream state``: a streaming-estimator step with a new frame (encode
  it once, decode the cached window) and one with a state update only (decode only), with
  the chosen precision.
* ``stream 200 Hz``: mean latency per prediction in the rig's stream, one frame per 20/3
  state updates (30 Hz camera, 200 Hz state); its rate is the prediction rate.

The accuracy cost of a 16-bit choice is measured as the relative error of the force against
float32 on the same inputs.

The encoder table: one 256 x 256 frame through the frame encoder alone, per backend
(``dafoes_ros.learning.inference.backend``): torch float32, torch bfloat16 (channels-last
for a ResNet), onnxruntime float32, OpenVINO float32 and bfloat16, and int8 calibrated on 8
random frames (onnxruntime: its static QDQ quantization; OpenVINO: NNCF's, the transformer
scheme for a ViT; on a trained checkpoint ``dafoes evaluate --int8`` decides whether it may
run), each with its
largest feature deviation from torch float32 relative to the features' scale. Run:
``.venv/bin/python benchmarks/bench_models.py [--passes 20] [--precision auto] [--models cnn vit]
[--encoders-only]``
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from dafoes_ros.learning.inference.precision import PRECISIONS, Precision, choose
from dafoes_ros.learning.inference.streaming import StreamingEstimator
from dafoes_ros.learning.models import ForceModel, ModelConfig, build_model, list_models, parameter_count
from dafoes_ros.learning.models.blocks import DenseBlock
from dafoes_ros.learning.models.config import VIT_MODELS

#: Reference figures measured on this machine (PAPER.md), ms per prediction.
REFERENCE_MS = {'fc': 0.4, 'cnn': 70.0, 'vit': 121.0, 'rcnn': 325.0, 'rvit': 565.0}
#: State updates per camera frame in the rig's stream (200 Hz / 30 Hz).
STATES_PER_FRAME = 200.0 / 30.0
SIZE = 256
#: Idle time before each timed encoder pass (see :func:`interleaved_ms`).
ENGINE_GAP_S = 0.05


def interleaved_ms(
    fns: dict[str, Callable[[], object]],
    passes: int,
    repeats: dict[str, int] | None = None,
    gap_s: float = 0.0,
) -> dict[str, float]:
    """Median ms per call of each function, timed round-robin so that all see the same load.

    ``gap_s`` idles before each timed call: the thread pool of the engine before (torch's OpenMP,
    onnxruntime's) busy-waits after its work and would take the cores from the next one.
    """
    repeats = repeats or {}
    for fn in fns.values():
        fn()
        fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(passes):
        for key, fn in fns.items():
            n = repeats.get(key, 1)
            time.sleep(gap_s)
            start = time.perf_counter()
            for _ in range(n):
                fn()
            times[key].append((time.perf_counter() - start) / n)
    return {k: statistics.median(v) * 1e3 for k, v in times.items()}


class ReferenceStructure(nn.Module):
    """The reference implementation's forward structure around this project's backbones."""

    def __init__(self, model: ForceModel) -> None:
        super().__init__()
        c = model.config
        self.config = c
        self.recurrent = c.recurrent
        backbone = copy.deepcopy(model.encoder.backbone)
        if c.name in ('cnn', 'rcnn'):  # conv layers only, flattened 2048 x 8 x 8
            self.backbone = nn.Sequential(*list(backbone.children())[:-2], nn.Flatten())
            self.embed = DenseBlock(2048 * (SIZE // 32) ** 2, 512)
        else:  # CLS token, LayerNorm + Linear to 512, then a 512 -> 512 block
            self.backbone = backbone
            self.embed = nn.Sequential(
                nn.LayerNorm(c.vit_dim), nn.Linear(c.vit_dim, 512), DenseBlock(512, 512)
            )
        if self.recurrent:
            self.lstm1 = nn.LSTM(512, 12, num_layers=2, batch_first=True)
            self.lstm2 = nn.LSTM(12, 12, num_layers=2, batch_first=True)
            self.fc = nn.Linear(12, 3)
        else:
            self.decoder = copy.deepcopy(model.decoder)

    def forward(self, images: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        if not self.recurrent:
            feature = self.embed(self.backbone(images[:, -1]))
            return self.decoder(feature[:, None], states)
        batch = images.shape[0]
        features = torch.zeros(batch, images.shape[1], 512)
        for i in range(batch):  # the reference loops over the batch, re-encoding every frame
            features[i] = self.embed(self.backbone(images[i]))
        padded = F.pad(states, (1, 512 - states.shape[-1] - 1))
        x = torch.cat([features, padded], dim=1)
        h0, c0 = torch.randn(2, batch, 12), torch.randn(2, batch, 12)
        x, (h, c) = self.lstm1(x, (h0, c0))
        x, _ = self.lstm2(x, (h, c))
        return self.fc(x[:, -1])


def precise_copy(model: ForceModel, precision: Precision) -> ForceModel:
    """A copy of ``model`` with its encoder in ``precision``."""
    return precision.apply(copy.deepcopy(model))


def precision_error(model: ForceModel, precision: Precision) -> float:
    """Relative force error of the encoder in ``precision`` against float32, same inputs."""
    g = torch.Generator().manual_seed(0)
    c = model.config
    images = torch.randn(4, c.window, 3, SIZE, SIZE, generator=g)
    states = torch.randn(4, c.window, c.state_dim, generator=g)
    with torch.inference_mode():
        ref = model(images, states)
        fast = precise_copy(model, precision)
        got = fast.decode(fast.encode(images.to(precision.dtype)).float(), states)
    return float((got - ref).norm() / ref.norm())


def time_model(model: ForceModel, passes: int, precision: Precision) -> dict[str, float]:
    """ms of: the reference structure, forward (fp32, chosen), streaming steps (chosen), 200 Hz mix."""
    c = model.config
    images = torch.randn(1, c.window, 3, SIZE, SIZE)
    states = torch.randn(1, c.window, c.state_dim)
    reference = ReferenceStructure(model).eval()
    fns: dict[str, Callable[[], object]] = {
        'reference': lambda: reference(images, states),
        'forward': lambda: model(images, states),
    }
    if not precision.same_path(Precision()):
        fast = precise_copy(model, precision)
        fast_images = images.to(precision.dtype)
        fns['forward_chosen'] = lambda: fast.decode(fast.encode(fast_images).float(), states)
    est = StreamingEstimator(
        copy.deepcopy(model), encoder_dtype=precision.dtype, channels_last=precision.channels_last
    )
    frame, state = torch.randn(3, SIZE, SIZE), torch.randn(c.state_dim)
    for _ in range(c.window):
        est.step(frame, state)
    fns['frame'] = lambda: est.step(frame, state)
    fns['state'] = lambda: est.step(None, state)
    with torch.inference_mode():
        out = interleaved_ms(fns, passes, repeats={'state': 20})
    out.setdefault('forward_chosen', out['forward'])
    out['mixed'] = (out['frame'] + (STATES_PER_FRAME - 1) * out['state']) / STATES_PER_FRAME
    return out


def pick(model: ForceModel, requested: str, passes: int) -> Precision:
    """The encoder precision for this CPU (``choose`` on a copy: the timed model stays float32)."""
    return choose(copy.deepcopy(model), 'cpu', requested, passes=max(2, min(passes, 5)))


def encoder_table(names: list[str], passes: int, threads: int = 2) -> None:
    """ms per 256 x 256 frame of the encoder alone, per backend, against the 25 ms target."""
    from dafoes_ros.learning.inference import export

    print(f'\nframe encoder alone, one {SIZE} x {SIZE} frame, {threads} threads, median of {passes} '
          'interleaved passes (ms; dev: max |feature - torch float32| / feature RMS):')
    g = torch.Generator().manual_seed(0)
    frame = torch.randn(1, 3, SIZE, SIZE, generator=g)
    calibration = [torch.randn(3, SIZE, SIZE, generator=g).numpy() for _ in range(8)]
    for name in names:
        model = build_model(ModelConfig(name=name)).eval()
        if model.encoder is None:
            continue
        bf16 = Precision(torch.bfloat16, model.config.name in ('cnn', 'rcnn'))
        runs: dict[str, Callable[[], torch.Tensor]] = {
            'torch float32': lambda m=model.encoder: m(frame),
        }
        fast = precise_copy(model, bf16).encoder
        fast_frame = frame.to(torch.bfloat16).contiguous(
            memory_format=torch.channels_last if bf16.channels_last else torch.contiguous_format)
        runs['torch bfloat16'] = lambda m=fast, x=fast_frame: m(x).float()
        onnx_file = export.export_onnx(model.encoder, SIZE)
        ort_int8 = export.quantize_int8(onnx_file, calibration)
        ov_int8 = export.quantize_int8(onnx_file, calibration, 'openvino', transformer=name in VIT_MODELS)
        exports = (('onnxruntime', 'float32', onnx_file), ('openvino', 'float32', onnx_file),
                   ('openvino', 'bfloat16', onnx_file), ('onnxruntime', 'int8', ort_int8),
                   ('openvino', 'int8', ov_int8))
        for engine, compute, file in exports:
            enc = export.load_exported(file, engine, compute, threads=threads)
            runs[f'{engine} {compute}'] = lambda m=enc: m(frame)
        with torch.inference_mode():
            ref = runs['torch float32']()
            scale = float(ref.pow(2).mean().sqrt())
            dev = {k: float((fn() - ref).abs().max()) / scale for k, fn in runs.items()}
            ms = interleaved_ms(runs, passes, gap_s=ENGINE_GAP_S)
        best = min(ms, key=ms.__getitem__)
        for key, value in ms.items():
            verdict = 'met' if value <= 25.0 else 'NOT met'
            mark = '  <- fastest' if key == best else ''
            print(f'  {name:<5} {key:<20} {value:>7.1f} ms  dev {dev[key]:.1e}  (25 ms: {verdict}){mark}')


def run(passes: int, requested: str = 'auto', models: list[str] | None = None) -> None:
    torch.set_num_threads(2)
    torch.manual_seed(0)
    print(
        f'torch {torch.__version__}, {torch.get_num_threads()} threads, batch 1, {SIZE} x {SIZE}, '
        f'median of {passes} interleaved passes (ms);\n'
        'ref struct = the reference forward structure, same run; '
        f'fwd chosen / st.* = the encoder in the precision chosen by --precision {requested}\n'
    )
    print(
        f"{'model':<5} {'params':>8} {'ref struct':>10} {'forward':>8} {'fwd chosen':>10} "
        f"{'st.frame':>8} {'st.state':>8} {'st.200Hz':>8} {'x ref':>7} {'err':>8}"
    )
    summary = []
    chosen: dict[str, Precision] = {}
    for name in models or list_models():
        model = build_model(ModelConfig(name=name)).eval()
        params = parameter_count(model) / 1e6
        if not model.config.uses_images:
            states = torch.randn(1, 1, model.config.state_dim)
            with torch.inference_mode():
                timed = interleaved_ms({'forward': lambda m=model, s=states: m(None, s)}, passes * 10)
            forward = timed['forward']
            print(f'{name:<5} {params:>7.2f}M {REFERENCE_MS[name]:>9.1f}* {forward:>8.2f}')
            continue
        precision = chosen[name] = pick(model, requested, passes)
        t = time_model(model, passes, precision)
        err = precision_error(model, precision) if precision.dtype != torch.float32 else 0.0
        speedup = t['reference'] / t['mixed']
        summary.append((name, t, speedup))
        print(
            f'{name:<5} {params:>7.2f}M {t["reference"]:>10.1f} {t["forward"]:>8.1f} '
            f'{t["forward_chosen"]:>10.1f} {t["frame"]:>8.1f} {t["state"]:>8.3f} {t["mixed"]:>8.1f} '
            f'{speedup:>6.1f}x {err:>8.4f}'
        )
    print(
        '\n* FC: the reference figure from PAPER.md (its FC is 54-500-1000-1000-500-50-3, this one '
        "the paper's 54-84-180-50-3 MLP)"
    )
    print('\nencoder precision (used for fwd chosen and the streaming figures):')
    for name, precision in chosen.items():
        print(f'  {name}: {precision}')
    print('\nprediction rates (Hz) and targets:')
    for name, t, speedup in summary:
        ref_hz = 1e3 / t['reference']
        path = f'{chosen[name].name} {chosen[name].layout}'
        if name in ('rcnn', 'rvit'):
            verdict = 'met' if speedup >= 10 else 'NOT met'
            print(
                f'  {name}: reference {ref_hz:.1f} Hz; streaming ({path}) {1e3 / t["mixed"]:.1f} Hz '
                f'in the 200 Hz stream ({speedup:.1f}x, target 10x: {verdict}); '
                f'a frame step alone {1e3 / t["frame"]:.1f} Hz '
                f'({t["reference"] / t["frame"]:.1f}x); a state step alone {1e3 / t["state"]:.0f} Hz'
            )
        else:
            best = min(t['forward'], t['forward_chosen'])
            verdict = 'met' if best <= t['reference'] else 'NOT met'
            slower = t['forward_chosen'] > t['forward'] * 1.05
            note = '; the chosen path is SLOWER than float32 here' if slower else ''
            print(
                f'  {name}: reference {ref_hz:.1f} Hz; forward {1e3 / t["forward"]:.1f} Hz fp32, '
                f'{1e3 / t["forward_chosen"]:.1f} Hz {path} (no slower: {verdict}){note}; '
                f'streaming ({path}) {1e3 / t["mixed"]:.1f} Hz in the 200 Hz stream'
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--passes', type=int, default=20, help='timed passes per figure (median)')
    parser.add_argument(
        '--precision', choices=PRECISIONS, default='auto',
        help='encoder precision for the chosen and streaming figures (default: auto, detected)',
    )
    parser.add_argument('--models', nargs='+', choices=list_models(), help='a subset of the models')
    parser.add_argument('--encoders-only', action='store_true', help='only the table of encoder backends')
    args = parser.parse_args()
    if not args.encoders_only:
        run(args.passes, args.precision, args.models)
    torch.set_num_threads(2)
    encoder_table(args.models or list_models(), args.passes)


if __name__ == '__main__':
    main()
