"""Samples/s of the training input pipeline against a per-sample, reference-style pipeline.

Both read the same synthetic DaFoEs scenes (640 x 480 PNG frames), serve windows of 5 frames
at 256 x 256 with their states and forces, and run through a DataLoader with 2 workers:

* this project's pipeline: frames decoded once into the memory-mapped cache (its build time is
  printed apart), then generalize, kinematic-aware augmentation with IK, task-independent
  augmentation and batching in the workers; uint8 image batches (through reused shared slots)
  are normalized to float in the main process as they leave the slots (``make_loader``'s
  ``normalize``, the CPU-training path; on a GPU the device would do it);
* the reference style: every sample decodes its 5 PNGs and applies PIL operations (centre crop,
  resize, rotation, flip, colour jitter) every time, as the public reference code does.

Besides samples/s (wall clock after the first batch), each line gives the CPU time per sample
of the main process and its workers together (from /proc): on a shared machine the wall-clock
rates move with the load of other processes, the CPU cost much less.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_data_pipeline.py [--clips 4 --frames 60]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from PIL import Image, ImageEnhance
from torch.utils.data import DataLoader, Dataset, RandomSampler

from dafoes_ros.learning.data import (
    DataConfig,
    ForceDataset,
    SourceConfig,
    build_datasets,
    make_loader,
)
from dafoes_ros.learning.data.synthetic import SyntheticCamera, write_dafoes_scene
from dafoes_ros.learning.data.visual import IMAGENET_MEAN, IMAGENET_STD

WINDOW = 5
MEAN = torch.tensor(IMAGENET_MEAN).view(3, 1, 1)
STD = torch.tensor(IMAGENET_STD).view(3, 1, 1)


class ReferenceStyle(Dataset):
    """Per-sample decode + PIL transforms, the way the public reference does it."""

    def __init__(self, clips: list, seed: int = 0) -> None:
        self.items = [(c, end) for c in clips for end in range(WINDOW - 1, len(c))]
        self.seed = seed

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        clip, end = self.items[i]
        rng = np.random.default_rng([self.seed, i])
        angle, flip = rng.uniform(-20, 20), rng.random() < 0.5
        images = []
        for file in clip.frames[end - WINDOW + 1:end + 1]:
            img = Image.open(file).convert('RGB')
            w, h = img.size
            box = ((w - 300) // 2, (h - 300) // 2, (w + 300) // 2, (h + 300) // 2)
            img = img.crop(box).resize((256, 256))
            img = img.rotate(angle)
            if flip:
                img = img.transpose(Image.Transpose.FLIP_LEFT_RIGHT)
            img = ImageEnhance.Brightness(img).enhance(1.1)
            img = ImageEnhance.Contrast(img).enhance(0.9)
            x = torch.from_numpy(np.asarray(img, dtype=np.float32) / 255.0).permute(2, 0, 1)
            images.append((x - MEAN) / STD)
        state = torch.from_numpy(clip.states[end - WINDOW + 1:end + 1].astype(np.float32))
        return {'image': torch.stack(images), 'state': state,
                'force': torch.from_numpy(clip.forces[end].astype(np.float32))}


class Rate(NamedTuple):
    """Wall-clock samples/s after the first batch, and CPU time per sample of every process."""

    per_s: float
    cpu_ms: float


def _cpu_s() -> float:
    """CPU seconds of this process and of its live children (the loader's workers), from /proc."""
    me, tick, total = str(os.getpid()), os.sysconf('SC_CLK_TCK'), time.process_time()
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        if fields[1] == me:
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def _rate(loader: DataLoader, batches: int, tags: list[str] | None = None) -> Rate:
    it = iter(loader)
    next(it)  # worker start-up is not pipeline throughput
    start, cpu = time.perf_counter(), _cpu_s()
    n = 0
    for _ in range(batches):
        batch = next(it)
        n += len(batch['force'])
        if tags is not None and 'meta' in batch:
            tags += batch['meta']['augmented']
    per_s = n / (time.perf_counter() - start)
    return Rate(per_s, (_cpu_s() - cpu) * 1e3 / n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--clips', type=int, default=4)
    parser.add_argument('--frames', type=int, default=60)
    parser.add_argument('--batches', type=int, default=30)
    parser.add_argument('--batch-size', type=int, default=8)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        camera = SyntheticCamera(width=640, height=480, focal=420.0)
        for i in range(args.clips):
            write_dafoes_scene(root / 'dafoes' / f'E_D_C_{i}', args.frames, camera=camera, width=640,
                               height=480, metadata={'material': 'E', 'structure': 'D'}, seed=i)
        config = DataConfig(sources=(SourceConfig(str(root / 'dafoes'), zoom=1.2),), window=WINDOW,
                            augment=True, cache_dir=str(root / 'cache'), held_out_clips=('E_D_C_0',),
                            val_fraction=0.0)
        start = time.perf_counter()
        train, _, _, _ = build_datasets(config, progress=False)
        build_s = time.perf_counter() - start
        frames = sum(len(c) for c in train.clips) + args.frames
        draws = (args.batches + 1) * args.batch_size

        tags: list[str] = []

        def ours_rate(dataset: ForceDataset, tags: list[str] | None = None) -> Rate:
            normalize = config.visual if dataset.uint8_images and dataset.with_images else None
            loader = make_loader(dataset, batch_size=args.batch_size, num_workers=args.workers,
                                 sampler=dataset.sampler(num_samples=draws), drop_last=True,
                                 normalize=normalize)
            return _rate(loader, args.batches, tags=tags)

        ours = ours_rate(train, tags=tags)
        geometric = sum(t not in ('', 'ik_failed') for t in tags)
        failed = tags.count('ik_failed')
        train.uint8_images = False
        ours_float = ours_rate(train)
        plain = ours_rate(ForceDataset(train.clips, train.stats, window=WINDOW, frames=train.frames))
        reference_set = ReferenceStyle(train.clips)
        sampler = RandomSampler(reference_set, replacement=True, num_samples=draws)
        reference = _rate(DataLoader(reference_set, batch_size=args.batch_size, num_workers=args.workers,
                                     sampler=sampler, drop_last=True), args.batches)
        print(f'frames cached: {frames} in {build_s:.2f} s ({frames / build_s:.0f} frames/s, once)')
        print(f'kinematic-aware: {geometric} of {len(tags)} samples transformed, {failed} IK failures '
              '(kept un-augmented)')
        def line(name: str, r: Rate, what: str) -> None:
            print(f'{name:16s}: {r.per_s:7.1f} samples/s, {r.cpu_ms:5.2f} CPU ms/sample  {what}')

        line('this pipeline', ours, f'(window {WINDOW}, augment on, {args.workers} workers, '
             'uint8 batches normalized in the main process)')
        line('  float samples', ours_float, '(same, normalized in the workers)')
        line('  augment off', plain, '(cache + batch + normalize only)')
        line('reference style', reference, '')
        print(f'speed-up        : {ours.per_s / reference.per_s:6.1f}x samples/s, '
              f'{reference.cpu_ms / ours.cpu_ms:.1f}x CPU time per sample '
              f'(float samples: {ours_float.per_s / reference.per_s:.1f}x; target >= 10x)')


if __name__ == '__main__':
    main()
