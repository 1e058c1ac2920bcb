"""The DataLoader of force samples, with image batches collated into reused shared buffers.

By default a worker collates every batch into freshly allocated shared memory, which the
main process maps again: each batch's pages are faulted in twice, a cost that dominates the
copy itself for uint8 image batches (megabytes per batch). Here each epoch's iteration owns a
small pool of shared slots: a worker stacks the images into a free slot and sends its number,
the main process copies the batch out (into memory it reuses) and frees the slot at once, so
no slot is ever seen by user code. With no free slot (or no workers, or pinned memory) the
batch is collated as usual.

With ``normalize`` (CPU training, or checks) the slot is normalized straight into a float32
output, the uint8 copy skipped. (Reusing the main process's output tensors as well would
need torch's private storage use count to know that no batch, view or array still holds
them: not done.)
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler, default_collate, get_worker_info

from dafoes_ros.learning.data.visual import VisualConfig, normalize_images


def normalize_into(images: torch.Tensor, config: VisualConfig, out: torch.Tensor) -> torch.Tensor:
    """:func:`~.visual.normalize_images` of CPU uint8 ``images`` written into float32 ``out``."""
    scale = [1.0 / (255.0 * s) for s in config.std]
    offset = [-m / s for m, s in zip(config.mean, config.std, strict=True)]
    planes = images.numpy().reshape(-1, images.shape[-2] * images.shape[-1])
    target = out.numpy().reshape(planes.shape)
    for i, plane in enumerate(planes):
        c = i % 3
        cv2.addWeighted(plane, scale[c], plane, 0.0, offset[c], dst=target[i], dtype=cv2.CV_32F)
    return out


@dataclass(frozen=True)
class PooledImages:
    """Where a worker left a batch's images: slot number and shape (sent instead of the tensor)."""

    slot: int
    shape: tuple[int, ...]


class SlotPool:
    """``slots`` shared uint8 buffers of ``nbytes`` each, with free flags under a lock."""

    def __init__(self, slots: int, nbytes: int) -> None:
        self.buffers = torch.empty((slots, nbytes), dtype=torch.uint8).share_memory_()
        self.free = torch.ones(slots, dtype=torch.bool).share_memory_()
        self.lock = multiprocessing.get_context().Lock()

    def acquire(self) -> int | None:
        """A free slot, now taken; None when all are in use."""
        with self.lock:
            free = self.free.nonzero()
            if len(free) == 0:
                return None
            slot = int(free[0])
            self.free[slot] = False
            return slot

    def take(self, where: PooledImages, normalize: VisualConfig | None = None) -> torch.Tensor:
        """The images of ``where`` copied out of their slot (normalized with ``normalize``);
        the slot is freed."""
        n = int(np.prod(where.shape))
        images = self.buffers[where.slot, :n].view(where.shape)
        dtype = torch.uint8 if normalize is None else torch.float32
        target = torch.empty(where.shape, dtype=dtype)
        if normalize is None:
            target.copy_(images)
        else:
            normalize_into(images, normalize, target)
        with self.lock:
            self.free[where.slot] = True
        return target


class PooledCollate:
    """``default_collate``, except that in a worker the 'image' tensors go into a pool slot."""

    def __init__(self) -> None:
        self.pool: SlotPool | None = None

    def __call__(self, samples: list[dict[str, Any]]) -> Any:
        pool = self.pool
        if pool is None or get_worker_info() is None or 'image' not in samples[0]:
            return default_collate(samples)
        images = [s['image'] for s in samples]
        shape = (len(images), *images[0].shape)
        n = images[0].numel() * len(images)
        slot = pool.acquire() if n <= pool.buffers.shape[1] and images[0].dtype == torch.uint8 else None
        if slot is None:
            return default_collate(samples)
        torch.stack(images, out=pool.buffers[slot, :n].view(shape))
        batch = _collate_inline([{k: v for k, v in s.items() if k != 'image'} for s in samples])
        batch['image'] = PooledImages(slot, shape)
        return batch


@dataclass(frozen=True)
class InlineArray:
    """A small batch tensor sent as plain pickled bytes: through shared memory each tensor would
    cost a shared-memory file, a descriptor hand-over and a mapping per batch, more than its copy."""

    array: np.ndarray


def _collate_inline(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """``default_collate`` of dict samples with every tensor as an :class:`InlineArray`."""
    out: dict[str, Any] = {}
    for key in samples[0]:
        values = [s[key] for s in samples]
        if isinstance(values[0], torch.Tensor):
            out[key] = InlineArray(np.stack([v.numpy() for v in values]))
        else:
            out[key] = _inline(default_collate(values))
    return out


def _inline(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return InlineArray(value.numpy())
    if isinstance(value, dict):
        return {k: _inline(v) for k, v in value.items()}
    return value


def _restore(value: Any) -> Any:
    if isinstance(value, InlineArray):
        return torch.from_numpy(value.array)
    if isinstance(value, dict):
        return {k: _restore(v) for k, v in value.items()}
    return value


class PooledLoader(DataLoader):
    """A DataLoader whose workers hand uint8 image batches over through a :class:`SlotPool`.

    With ``normalize`` the images arrive float32, normalized in the main process.
    """

    def __init__(self, dataset: Dataset, *, image_bytes: int, normalize: VisualConfig | None = None,
                 **kwargs: Any) -> None:
        self._collate = PooledCollate()
        super().__init__(dataset, collate_fn=self._collate, **kwargs)
        self._slots = (self.prefetch_factor or 2) * self.num_workers + 2
        self._image_bytes = image_bytes
        self._normalize = normalize

    def __iter__(self) -> Iterator[Any]:  # type: ignore[override]
        pool = SlotPool(self._slots, self._image_bytes)  # before the workers start: they inherit it
        self._collate.pool = pool
        batches = super().__iter__()
        self._collate.pool = None
        return _unpooled(batches, pool, self._normalize)


def _unpooled(batches: Iterator[Any], pool: SlotPool, normalize: VisualConfig | None) -> Iterator[Any]:
    for batch in batches:
        if isinstance(batch, dict) and isinstance(batch.get('image'), PooledImages):
            batch = _restore(batch)
            batch['image'] = pool.take(batch['image'], normalize)
        elif normalize is not None:
            _normalize_batch(batch, normalize)
        yield batch


def _normalize_batch(batch: Any, normalize: VisualConfig) -> Any:
    if isinstance(batch, dict) and isinstance(batch.get('image'), torch.Tensor) \
            and batch['image'].dtype == torch.uint8:
        batch['image'] = normalize_images(batch['image'], normalize)
    return batch


class _NormalizingCollate:
    def __init__(self, normalize: VisualConfig) -> None:
        self.normalize = normalize

    def __call__(self, samples: list[Any]) -> Any:
        return _normalize_batch(default_collate(samples), self.normalize)


def make_loader(dataset: Dataset, *, batch_size: int, num_workers: int = 2, sampler: Sampler | None = None,
                shuffle: bool = False, drop_last: bool = False, pin_memory: bool = False,
                worker_init_fn: Callable[[int], None] | None = None,
                normalize: VisualConfig | None = None) -> DataLoader:
    """A DataLoader suited to :class:`~.dataset.ForceDataset` (any map-style dataset works).

    With workers, OpenCV is made single-threaded in this process *before* the workers fork
    (parallelism then comes from the workers; changing it inside a forked worker deadlocks
    OpenCV's thread pool). Workers are not persistent, so ``set_epoch`` reaches them at the
    start of every epoch. uint8 image batches of a ForceDataset go through reused shared
    slots (:class:`PooledLoader`) unless memory is pinned (CUDA training).

    Args:
        normalize: Deliver float32 images normalized with this pipeline (uint8 batches are
            normalized as they leave the shared slot: the way to train on the CPU). Leave it
            None on a GPU: move the uint8 batch and normalize there (4x fewer bytes).
    """
    kwargs: dict[str, Any] = dict(batch_size=batch_size, num_workers=num_workers, sampler=sampler,
                                  shuffle=shuffle and sampler is None, drop_last=drop_last,
                                  pin_memory=pin_memory,
                                  persistent_workers=False, worker_init_fn=worker_init_fn)
    plain = {} if normalize is None else {'collate_fn': _NormalizingCollate(normalize)}
    if num_workers == 0:
        return DataLoader(dataset, **kwargs, **plain)
    cv2.setNumThreads(1)
    image_shape = getattr(dataset, 'image_shape', None)
    if pin_memory or image_shape is None:
        return DataLoader(dataset, **kwargs, **plain)
    per_sample = 1
    for d in image_shape:
        per_sample *= d
    return PooledLoader(dataset, image_bytes=batch_size * per_sample, normalize=normalize, **kwargs)
