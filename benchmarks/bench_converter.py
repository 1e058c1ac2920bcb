"""Converter speed as a multiple of real time (target: at least 20x).

Records a synthetic session (848 x 480 rgb8 at 30 Hz, state and force at 200 Hz) with the
``dafoes record`` machinery, then converts it with ``dafoes bag2dataset``'s converter under a
few settings. The baseline is OpenCV's libpng on one thread at its fast level, run in the
same process; the default is fpng.

    python benchmarks/bench_converter.py [--duration 20] [--workdir DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from dafoes_ros.cli.record import record_synthetic
from dafoes_ros.recording.converter import ConvertConfig, convert_bag

TARGET = 20.0


def _size_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob('*') if p.is_file()) / 1e6


def run(duration_s: float, workdir: Path) -> list[tuple[str, float]]:
    """Record ``duration_s`` seconds, convert under each setting; return (setting, x real time)."""
    t0 = time.perf_counter()
    params = {'output_dir': str(workdir), 'bag_name': 'bench'}
    recording = record_synthetic(duration_s, recorder_parameters=params)
    print(f'recorded {recording.bag}: {recording.duration_s:.1f} s, {_size_mb(recording.bag):.0f} MB, '
          f'{recording.recorded} in {time.perf_counter() - t0:.1f} s')
    cpus = os.cpu_count() or 1
    settings = [
        ('baseline: opencv, 1 thread, PNG level 1', ConvertConfig(png_encoder='opencv', workers=1)),
        (f'opencv, {cpus} threads, PNG level 1', ConvertConfig(png_encoder='opencv')),
        (f'opencv, {cpus} threads, level 0 (uncompressed)', ConvertConfig(png_encoder='opencv', png_level=0)),
        (f'default: fpng, {cpus} processes', ConvertConfig()),
    ]
    results = []
    for name, config in settings:
        config.progress, config.overwrite = False, True
        start, cpu_start = time.perf_counter(), time.process_time()
        result = convert_bag(recording.bag, workdir / 'scenes', config)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        ratio = recording.duration_s / wall
        frames, rows = result.report['frames']['written'], result.report['states']['rows']
        # CPU seconds per second of session: the cores a 20x conversion needs, if it scales
        cores = cpu / recording.duration_s * TARGET
        print(f'{name:<46} {wall:6.2f} s  {ratio:6.1f}x real time  {frames} frames, {rows} rows, '
              f'{_size_mb(result.scene_dir):.0f} MB, {cpu:.1f} CPU s ({cores:.1f} cores for {TARGET:.0f}x)')
        results.append((name, ratio))
    return results


def main() -> None:
    """Command-line entry: print the figures and the ratios against baseline and target."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='seconds of session (default 20)')
    parser.add_argument('--workdir', type=Path, help='where the bag and scenes go (default: a temp dir)')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix='bench_converter_') as tmp:
        results = run(args.duration, args.workdir or Path(tmp))
    base = results[0][1]
    for name, ratio in results:
        print(f'{name:<46} {ratio / base:5.2f}x baseline, {ratio / TARGET:5.2f}x the {TARGET:.0f}x target')


if __name__ == '__main__':
    main()
