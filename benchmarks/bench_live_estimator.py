"""The live estimator on a 200 Hz state / 30 Hz camera stream: rate and latencies, before and after.

For each model (FC, CNN, ViT, RCNN, RViT at their paper sizes, random weights: the cost is
what matters) the ``force_estimator`` node runs on the in-process host paced to the wall
clock, fed by the synthetic source (rgb8 frames of ``--width`` x ``--height``), twice in the
same run:

- **before**: ``encoder: inline`` with no modelled latency, i.e. frames encoded on the
  executor thread, as the node did before frames moved off the state path: a frame blocks
  the states behind it;
- **after**: ``encoder: thread``: frames encoded on the worker thread, newest frame wins;
  with ``--encoder thread process`` also ``encoder: process``: the same in a worker process
  (its own GIL), each encoder with each ``--backend``, in the same run.

Printed per model and mode: the estimate rate (estimates per wall second), the estimate lag
(wall time of the estimate minus the wall time its state was due, p50/p99), the
frame-to-estimate latency (a frame due -> the first estimate that uses it, p50/p99), the
state-callback time (p99), the encoder time and the time a frame waited for the busy encoder
(p50), against the targets: 200 Hz,
state callback p99 < 2 ms, frame-to-estimate p99 <= 45 ms from arrival at 30 Hz,
frame-to-estimate <= encoder + 5 ms (p99; and, p50, once the
wait for a busy encoder is taken off: an encoder slower than the camera period makes the
newest frame wait for the one being encoded). The encoder's precision
is the node's ``auto`` choice for this CPU (printed); ``--precision`` forces one.

    python benchmarks/bench_live_estimator.py [--models fc cnn vit rcnn rvit] [--seconds 3]
        [--width 640 --height 480] [--device cpu|cuda] [--precision auto] [--json FILE]
        [--backend torch auto]  (each backend's "after" row in one table)
        [--encoder thread process]  (each encoder's "after" rows in one table) [--encoder-nice 0]
        [--cpu-threads 1] [--encoder-threads 0]  (the node's cpu_threads and encoder_threads)
        [--int8]  (each exported backend also with its int8 model: speed only, see below)

With ``--int8`` each exported backend is run a second time with its int8 encoder (onnxruntime's
QDQ model, NNCF's for OpenVINO), calibrated on 8 random frames. The weights are random, so no accuracy can be
qualified here: the benchmark writes a qualification record marked as speed only, which no
real checkpoint gets (a trained one is qualified by ``dafoes evaluate --int8`` on its test
clips; ``tests/test_inference_int8.py`` checks that bound).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dafoes_ros.learning.constants import BACKENDS, ENCODERS
from dafoes_ros.learning.data import DatasetStats, VisualConfig
from dafoes_ros.learning.inference import export
from dafoes_ros.learning.inference.backend import ENGINES, int8_record
from dafoes_ros.learning.inference.precision import PRECISIONS
from dafoes_ros.learning.models import (
    ModelConfig,
    build_model,
    list_models,
    load_checkpoint,
    make_checkpoint,
    model_from_checkpoint,
    save_checkpoint,
)
from dafoes_ros.learning.models.config import VIT_MODELS
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.force_estimator import ForceEstimator
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode

STATE_HZ, CAMERA_HZ = 200.0, 30.0
#: Frame-to-estimate target, p99, from a frame's arrival (ms).
FRAME_TO_ESTIMATE_MS = 45.0


class TimedEstimator(ForceEstimator):
    """The node, with the wall time of each executor callback and of each estimate recorded."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.callback_ms: dict[str, list[float]] = {'state': [], 'image': []}
        self.estimates: list[tuple[float, int, int | None]] = []  # (wall, state stamp, newest frame)

    def _on_state(self, msg: Any) -> None:
        before = self.counts['estimates']
        start = time.perf_counter()
        super()._on_state(msg)
        end = time.perf_counter()
        self.callback_ms['state'].append((end - start) * 1e3)
        if self.counts['estimates'] > before:
            self.estimates.append((end, stamp_to_ns(msg.header.stamp), self.estimator.newest_frame_ns))

    def _on_image(self, msg: Any) -> None:
        start = time.perf_counter()
        super()._on_image(msg)
        self.callback_ms['image'].append((time.perf_counter() - start) * 1e3)


def write_checkpoint(folder: Path, name: str) -> Path:
    """A paper-size model with random weights (no download) and neutral statistics."""
    torch.manual_seed(0)
    model = build_model(ModelConfig(name=name)).eval()
    rng = np.random.default_rng(0)
    stats = DatasetStats.compute([rng.normal(0.0, 1.0, (64, 54))], [rng.normal(0.0, 1.0, (64, 3))])
    ckpt = make_checkpoint(model, normalization=stats.to_dict(), image_pipeline=VisualConfig().to_dict(),
                           state_layout={'size': 54, 'occluded_indices': []})
    return save_checkpoint(folder / f'{name}.pt', ckpt)


def speed_only_int8(checkpoint: Path) -> None:
    """Quantize the random-weight model's encoder per engine and mark it usable, for timing only."""
    model = model_from_checkpoint(load_checkpoint(checkpoint))
    assert model.encoder is not None
    onnx_file = export.export_onnx(model.encoder, model.config.image_size)
    g = torch.Generator().manual_seed(0)
    frames = [torch.randn(3, model.config.image_size, model.config.image_size, generator=g).numpy()
              for _ in range(8)]
    for engine in ENGINES:
        file = export.quantize_int8(onnx_file, frames, engine, transformer=model.config.name in VIT_MODELS)
        export.write_record(onnx_file.parent, int8_record(engine), {
            'passed': True, 'rise': 0.0, 'file': file.name,
            'note': 'bench_live_estimator: random weights, calibrated on random frames; speed only'})


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float('nan')


def run_mode(checkpoint: Path, encoder: str, args: argparse.Namespace,
             backend: str = 'torch', int8: bool = False) -> dict[str, Any]:
    """One realtime run of ``args.seconds``; the figures of one mode."""
    host = InProcessHost(realtime=True)
    host.add_node(SyntheticSourceNode, parameters={'camera.width': args.width, 'camera.height': args.height,
                                                   'state_rate_hz': STATE_HZ, 'camera_rate_hz': CAMERA_HZ})
    node = host.add_node(TimedEstimator, parameters={
        'checkpoint': str(checkpoint), 'encoder': encoder, 'device': args.device, 'precision': args.precision,
        'backend': backend, 'frame_timeout_s': 10.0, 'cpu_threads': args.cpu_threads,
        'encoder_threads': args.encoder_threads, 'int8': int8,
        'encoder_nice': args.encoder_nice,
        'diagnostics_period_s': 3600.0})
    node.timings.history = {}
    host.run_for(1.0)  # warm-up: the first frames fill the window, first-use costs
    node.estimates.clear()
    node.callback_ms = {'state': [], 'image': []}
    node.timings.history = {}
    start_ns, wall0, cpu0 = host.now_ns, time.perf_counter(), time.process_time()
    host.run_for(args.seconds)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    host.shutdown()

    def due(stamp_ns: int) -> float:
        when = host.due_wall_s(stamp_ns)  # the host's own pacing origin
        assert when is not None
        return when

    lag = [(t - due(s)) * 1e3 for t, s, _ in node.estimates if s >= start_ns]
    first_use: dict[int, float] = {}
    for t, _, frame in node.estimates:
        if frame is not None and frame >= start_ns and frame not in first_use:
            first_use[frame] = (t - due(frame)) * 1e3
    encode = node.timings.history.get('encode_ms', [])
    wait = node.timings.history.get('encoder_wait_ms', [])
    executor = node.callback_ms['state'] + (node.callback_ms['image'] if encoder == 'inline' else [])
    return {
        'encoder': encoder,
        'precision': node.estimator.precision.describe(),
        'backend': node.estimator.backend.describe(),
        'rate_hz': len(lag) / wall,
        'states_due': round(args.seconds * STATE_HZ),
        'estimates': len(lag),
        'lag_ms_p50': pct(lag, 50), 'lag_ms_p99': pct(lag, 99),
        'frame_to_estimate_ms_p50': pct(list(first_use.values()), 50),
        'frame_to_estimate_ms_p99': pct(list(first_use.values()), 99),
        'frames_used': len(first_use),
        'state_callback_ms_p99': pct(node.callback_ms['state'], 99),
        'executor_callback_ms_p99': pct(executor, 99),
        'encode_ms_p50': pct(encode, 50),
        'encoder_wait_ms_p50': pct(wait, 50),
        'frames_superseded': node.encoder.superseded,
        # every thread of this process (the synthetic source's too; not an encoder process's)
        'cpu_cores': cpu / wall,
    }


def verdict(r: dict[str, Any], uses_images: bool) -> str:
    rate = r['rate_hz'] >= 0.98 * STATE_HZ
    callback = r['state_callback_ms_p99'] < 2.0
    arrival = not uses_images or r['frame_to_estimate_ms_p99'] <= FRAME_TO_ESTIMATE_MS
    latency = not uses_images or r['frame_to_estimate_ms_p99'] <= r['encode_ms_p50'] + 5.0
    served = not uses_images or (r['frame_to_estimate_ms_p50'] - r['encoder_wait_ms_p50']
                                 <= r['encode_ms_p50'] + 5.0)
    marks = [('200 Hz', rate), ('cb<2ms', callback), (f'f2e<={FRAME_TO_ESTIMATE_MS:.0f}', arrival),
             ('f2e<=enc+5', latency), ('f2e-wait<=enc+5', served)]
    return ' '.join(f'{name}:{"ok" if ok else "MISS"}' for name, ok in marks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--models', nargs='+', default=list_models(), choices=list_models())
    parser.add_argument('--seconds', type=float, default=3.0)
    parser.add_argument('--width', type=int, default=640)
    parser.add_argument('--height', type=int, default=480)
    parser.add_argument('--device', default='cpu')
    parser.add_argument('--precision', default='auto', choices=PRECISIONS)
    parser.add_argument('--backend', nargs='+', default=['torch'], choices=BACKENDS,
                        help='encoder backends, each run after the worker (before: the first only)')
    workers = [e for e in ENCODERS if e != 'inline']
    parser.add_argument('--encoder', nargs='+', default=['thread'], choices=workers,
                        help='where "after" encodes frames: worker thread, worker process, or each in turn')
    parser.add_argument('--cpu-threads', type=int, default=1, help="the node's cpu_threads (default 1)")
    parser.add_argument('--encoder-threads', type=int, default=0,
                        help="the node's encoder_threads (default 0: cpu_threads)")
    parser.add_argument('--int8', action='store_true',
                        help='each exported backend also with its int8 encoder (random weights: speed only)')
    parser.add_argument('--encoder-nice', type=int, default=0,
                        help="process: the node's encoder_nice (default 0)")
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args()
    print(f'{os.cpu_count()} CPUs, torch {torch.__version__}, device {args.device}, '
          f'{args.width}x{args.height} rgb8 at {CAMERA_HZ:.0f} Hz, states at {STATE_HZ:.0f} Hz, '
          f'{args.seconds:.1f} s per run (wall clock)')
    header = (f"{'model':6} {'mode':20} {'rate Hz':>8} {'lag p50/p99 ms':>16} {'frame->est p50/p99':>19} "
              f"{'cb p99':>7} {'exec p99':>8} {'enc p50':>8} {'wait p50':>8} {'supers.':>7} {'cores':>5}"
              '  targets')
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        if args.int8:  # the speed-only int8 records stay out of the user's encoder cache
            os.environ[export.CACHE_ENV] = str(Path(tmp) / 'encoders')
        for name in args.models:
            checkpoint = write_checkpoint(Path(tmp), name)
            uses_images = ModelConfig(name=name).uses_images
            if args.int8 and uses_images:
                speed_only_int8(checkpoint)
            modes = [('inline', args.backend[0], False)]
            if uses_images:
                for e in args.encoder:
                    modes += [(e, b, False) for b in args.backend]
                    modes += [(e, b, True) for b in args.backend if args.int8 and b != 'torch']
            results[name] = {}
            for encoder, backend, int8 in modes:
                r = run_mode(checkpoint, encoder, args, backend, int8)
                key = 'before' if encoder == 'inline' else 'after'
                label = key if uses_images else 'state'
                named = len(args.backend) > 1 or args.int8
                parts = [encoder] * (args.encoder != ['thread']) + [backend] * named + ['int8'] * int8
                if encoder != 'inline' and parts:
                    key = label = '-'.join(['after', *parts])
                results[name][key] = r
                print(f'{name} {label}: precision {r["precision"]}; backend {r["backend"]}')
                if encoder == 'inline':
                    print(header)
                print(f"{name:6} {label:20} {r['rate_hz']:8.1f} "
                      f"{r['lag_ms_p50']:7.1f}/{r['lag_ms_p99']:8.1f} "
                      f"{r['frame_to_estimate_ms_p50']:9.1f}/{r['frame_to_estimate_ms_p99']:9.1f} "
                      f"{r['state_callback_ms_p99']:7.2f} {r['executor_callback_ms_p99']:8.1f} "
                      f"{r['encode_ms_p50']:8.1f} {r['encoder_wait_ms_p50']:8.1f} "
                      f"{r['frames_superseded']:7d} {r['cpu_cores']:5.2f}  {verdict(r, uses_images)}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + '\n')


if __name__ == '__main__':
    main()
