"""Decode-once frame cache: preprocessed frames of a clip in a memory-mapped uint8 array.

Each clip's frames are decoded once, cut to their visual window (one per frame: the zoom
follows the tool tip, :mod:`~dafoes_ros.learning.data.visual`) and resized, and stored as
``<cache_dir>/<key>.u8`` (N, size, size, 3) with ``<key>.json`` (shape, windows, valid
frames) written last as the completion mark. The key hashes the clip path, each frame
file's name, size and modification time, the visual config and the zoom centres, so a
changed input or pipeline builds a new entry and never reads a stale one.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from dafoes_ros.learning.data.clip import BadInputError, Clip, SkipCounter
from dafoes_ros.learning.data.layout import POSITION
from dafoes_ros.learning.data.visual import VisualConfig, Window, apply_window, crop_window, project_point

DEFAULT_CACHE_DIR = Path(os.environ.get('DAFOES_CACHE', Path.home() / '.cache' / 'dafoes_ros' / 'frames'))


def decode_rgb(file: Path) -> np.ndarray | None:
    """Decode an image file to (H, W, 3) uint8 RGB; None when it cannot be decoded."""
    data = np.fromfile(file, dtype=np.uint8) if file.exists() else np.empty(0, np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None:
        return None
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def tool_tip_centers(clip: Clip, config: VisualConfig) -> np.ndarray | None:
    """Zoom centre of each frame (N, 2), source pixels: its projected tool position.

    None when the window does not follow the tool tip (``config``) or the clip has no
    calibration; NaN rows (tool behind the camera) fall back to the image centre.
    """
    if config.zoom_center != 'tool_tip' or clip.camera_k is None or clip.t_base_camera is None:
        return None
    positions = clip.tool_positions if clip.tool_positions is not None else clip.states[:, POSITION]
    return project_point(clip.camera_k, clip.t_base_camera, positions)


@dataclass
class CachedFrames:
    """A clip's preprocessed frames; the memory map opens lazily in each process."""

    file: Path
    shape: tuple[int, int, int, int]
    #: The source window of each frame.
    windows: tuple[Window, ...]
    valid: np.ndarray
    _array: np.ndarray | None = field(default=None, repr=False)

    @property
    def array(self) -> np.ndarray:
        """(N, size, size, 3) uint8, memory-mapped read-only."""
        if self._array is None:
            self._array = np.memmap(self.file, dtype=np.uint8, mode='r', shape=self.shape)
        return self._array

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state['_array'] = None
        return state


def _cache_key(clip: Clip, config: VisualConfig, centers: np.ndarray | None) -> str:
    h = hashlib.sha256()
    h.update(str(Path(clip.path).resolve()).encode())
    h.update(json.dumps(config.to_dict(), sort_keys=True).encode())
    if centers is not None:
        h.update(np.ascontiguousarray(centers, dtype=np.float64).tobytes())
    for f in clip.frames:
        st = f.stat() if f.exists() else None
        h.update(f'{f.name}:{st.st_size if st else -1}:{st.st_mtime_ns if st else -1};'.encode())
    return h.hexdigest()[:32]


def cache_clip(clip: Clip, config: VisualConfig, cache_dir: Path | None = None,
               counter: SkipCounter | None = None) -> CachedFrames:
    """Preprocessed frames of ``clip``, built on first use and reused afterwards.

    Raises:
        BadInputError: a frame cannot be decoded or has another size than the first (unless
            ``counter.skip``: the frame is then marked invalid and counted).
    """
    counter = counter or SkipCounter()
    cache_dir = Path(cache_dir or DEFAULT_CACHE_DIR)
    centers = tool_tip_centers(clip, config)
    key = _cache_key(clip, config, centers)
    data_file, meta_file = cache_dir / f'{key}.u8', cache_dir / f'{key}.json'
    if meta_file.exists():
        meta = json.loads(meta_file.read_text())
        windows = tuple(Window(x0, y0, side, config.size) for x0, y0, side in meta['windows'])
        return CachedFrames(data_file, tuple(meta['shape']), windows, np.array(meta['valid'], dtype=bool))
    cache_dir.mkdir(parents=True, exist_ok=True)
    shape = (len(clip), config.size, config.size, 3)
    valid = np.zeros(len(clip), dtype=bool)
    tmp = data_file.with_suffix(f'.tmp{os.getpid()}')
    out = np.memmap(tmp, dtype=np.uint8, mode='w+', shape=shape)
    windows: list[Window | None] = [None] * len(clip)
    size_hw: tuple[int, int] | None = None
    for i, file in enumerate(clip.frames):
        image = decode_rgb(file)
        if image is None:
            counter.fail('corrupt_frames', f'{file}: cannot decode image (frame {clip.frame_ids[i]})')
            continue
        if size_hw is None:
            size_hw = image.shape[:2]
        elif image.shape[:2] != size_hw:
            counter.fail('corrupt_frames', f'{file}: size {image.shape[:2]} is not {size_hw} as frame 0')
            continue
        center = None if centers is None else (float(centers[i, 0]), float(centers[i, 1]))
        windows[i] = window = crop_window(*size_hw, config, center)
        out[i] = apply_window(image, window)
        valid[i] = True
    if size_hw is None:
        tmp.unlink(missing_ok=True)
        raise BadInputError(f'{clip.path}: no decodable frame')
    fallback = crop_window(*size_hw, config)
    done = tuple(w or fallback for w in windows)
    out.flush()
    del out
    os.replace(tmp, data_file)
    meta_tmp = meta_file.with_suffix(f'.tmp{os.getpid()}')
    meta_tmp.write_text(json.dumps({'shape': shape, 'windows': [[w.x0, w.y0, w.side] for w in done],
                                    'valid': valid.tolist(), 'clip': str(clip.path),
                                    'visual': config.to_dict()}))
    os.replace(meta_tmp, meta_file)
    return CachedFrames(data_file, shape, done, valid)
