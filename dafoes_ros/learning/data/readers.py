"""Readers for DaFoEs scene folders (converter and original public layouts) and dVRK clips.

* DaFoEs, converter layout (see :mod:`dafoes_ros.formats.scene`): ``labels.csv`` with
  ``timestamp_ns`` at the state rate, ``frames.csv`` (index, timestamp_ns, file), ``scene.yaml``
  (session keys under ``session:`` or at the top level, ``camera: {K: 9 floats}``,
  ``camera_extrinsics: {T_base_camera: 16 floats}``, both row-major).
  Each frame takes the first label row at or after its timestamp (the sample's stamp comes
  after all it holds, as live inference sees it: :mod:`dafoes_ros.core.alignment`); the
  tool-tip zoom uses the tool position of the latest row at or before the frame (what the
  live estimator knows when the frame arrives).
* DaFoEs, original public layout: ``labels.csv`` of 26 + 3 columns without time, frames
  ``RGB_frames/*.png``; frame ``i`` takes row ``i * (rows // frames)`` (the reference's rule),
  rows are at ``state_rate_hz``; material, geometry, structure, colour and position come from
  the folder name (``E_P_S_P_C``).
* dVRK (Chua et al.): ``labels_N.txt`` rows ``time, 54 state values, 3 forces``, one per image
  ``imageset_N/img_K.jpg``.

Options reproduce the reference: ``average_rows=7`` averages 7 rows from the aligned one on,
``trim_frames=20`` drops 20 frames at both ends of a clip.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dafoes_ros.formats.scene import (
    FORCE_COLUMNS,
    FRAME_COLUMNS,
    FRAMES_DIR,
    FRAMES_FILE,
    LABEL_COLUMNS,
    LABELS_FILE,
    SCENE_FILE,
    SESSION_KEYS,
    STATE_COLUMNS,
    TIMESTAMP_COLUMN,
)
from dafoes_ros.learning.data.clip import BadInputError, Clip, SkipCounter
from dafoes_ros.learning.data.generalize import generalize
from dafoes_ros.learning.data.layout import POSITION, STATE_SIZE
from dafoes_ros.learning.data.tables import read_header, read_numeric

#: Folder-name fields of the original release, in order (e.g. ``E_P_S_P_C``).
FOLDER_FIELDS = ('material', 'geometry', 'structure', 'colour', 'position')
DVRK_LABELS = re.compile(r'^labels_(\w+)\.txt$')
_NUMBER = re.compile(r'(\d+)')


@dataclass(frozen=True)
class ReaderOptions:
    """How frames and label rows are paired.

    Attributes:
        average_rows: Label rows averaged per frame (1 = none; the reference uses 7).
        trim_frames: Frames dropped at the start and at the end of each clip (reference: 20).
        state_rate_hz: Row rate of label files without timestamps.
        skip_bad: Drop and count bad rows/frames instead of raising.
    """

    average_rows: int = 1
    trim_frames: int = 0
    state_rate_hz: float = 200.0
    skip_bad: bool = False

    def __post_init__(self) -> None:
        if self.average_rows < 1 or self.trim_frames < 0 or self.state_rate_hz <= 0:
            raise ValueError(f'invalid ReaderOptions {self}')


def _natural_key(path: Path) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in _NUMBER.split(path.name)]


def _pick_rows(values: np.ndarray, rows: np.ndarray, average: int) -> np.ndarray:
    """Rows ``rows`` of ``values``, each averaged with the ``average - 1`` rows after it."""
    if average == 1:
        return values[rows]
    csum = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)])
    end = np.minimum(rows + average, len(values))
    return (csum[end] - csum[rows]) / (end - rows)[:, None]


def _trim(n: int, trim: int) -> slice:
    return slice(trim, max(trim, n - trim))


def scene_metadata(path: Path) -> dict[str, Any]:
    """``scene.yaml`` of a scene folder as a dict ({} when the file is absent)."""
    file = path / SCENE_FILE
    if not file.exists():
        return {}
    try:
        data = yaml.safe_load(file.read_text()) or {}
    except yaml.YAMLError as exc:
        raise BadInputError(f'{file}: invalid YAML ({exc})') from None
    if not isinstance(data, dict):
        raise BadInputError(f'{file}: expected a mapping at the top level')
    return data


def _camera(file: Path, data: dict[str, Any]) -> tuple[np.ndarray | None, np.ndarray | None]:
    k = t = None
    camera = data.get('camera') or {}
    if 'K' in camera:
        k = np.asarray(camera['K'], dtype=np.float64)
        if k.size != 9:
            raise BadInputError(f'{file}: camera.K needs 9 values, got {k.size}')
        k = k.reshape(3, 3)
    extrinsics = data.get('camera_extrinsics') or {}
    if 'T_base_camera' in extrinsics:
        t = np.asarray(extrinsics['T_base_camera'], dtype=np.float64)
        if t.size != 16:
            raise BadInputError(f'{file}: camera_extrinsics.T_base_camera needs 16 values, got {t.size}')
        t = t.reshape(4, 4)
    return k, t


def folder_metadata(name: str) -> dict[str, str]:
    """Metadata encoded in an original DaFoEs folder name (``E_P_S_P_C``); {} if it does not fit."""
    parts = name.split('_')
    if len(parts) != len(FOLDER_FIELDS):
        return {}
    return dict(zip(FOLDER_FIELDS, parts, strict=True))


def read_dafoes_scene(path: Path, source: str, options: ReaderOptions = ReaderOptions(),
                      counter: SkipCounter | None = None) -> Clip:
    """Read one DaFoEs scene folder (either layout) into a :class:`Clip`."""
    counter = counter or SkipCounter(options.skip_bad)
    labels_file = path / LABELS_FILE
    header = read_header(labels_file)
    if TIMESTAMP_COLUMN in header:
        return _read_converted(path, source, header, options, counter)
    return _read_original(path, source, options, counter)


def _read_converted(path: Path, source: str, header: list[str], options: ReaderOptions,
                    counter: SkipCounter) -> Clip:
    labels_file = path / LABELS_FILE
    missing = [c for c in LABEL_COLUMNS if c not in header]
    if missing:
        raise BadInputError(f'{labels_file}: missing columns {missing}')
    order = [header.index(c) for c in LABEL_COLUMNS]
    raw, _ = read_numeric(labels_file, header, header=True, counter=counter)
    table = raw[:, order]
    stamps = table[:, 0].astype(np.int64)
    states = generalize(table[:, 1:1 + len(STATE_COLUMNS)], stamps * 1e-9)
    forces = table[:, 1 + len(STATE_COLUMNS):]

    frames_file = path / FRAMES_FILE
    frame_header = read_header(frames_file)
    if frame_header[:3] != list(FRAME_COLUMNS):
        raise BadInputError(f'{frames_file}: header {frame_header} is not {list(FRAME_COLUMNS)}')
    files, ids, frame_stamps = _frame_rows(frames_file, path, counter)
    row = np.searchsorted(stamps, frame_stamps, side='left')
    keep = row < len(stamps)
    files = [f for f, k in zip(files, keep, strict=True) if k]
    ids, row = ids[keep], row[keep]
    before = np.searchsorted(stamps, frame_stamps[keep], side='right') - 1
    tips = states[np.where(before >= 0, before, row)][:, POSITION]
    data = scene_metadata(path)
    k, t = _camera(path / SCENE_FILE, data)
    session = {**data, **(data.get('session') or {})}
    meta = {key: str(session[key]) for key in SESSION_KEYS if session.get(key) is not None}
    return _assemble(path, source, files, ids, row, states, forces, meta, options, k, t, tips)


def _frame_rows(frames_file: Path, scene: Path,
                counter: SkipCounter) -> tuple[list[Path], np.ndarray, np.ndarray]:
    files: list[Path] = []
    ids: list[int] = []
    stamps: list[int] = []
    lines = frames_file.read_text().splitlines()[1:]
    for line_no, line in enumerate(lines, start=2):
        if not line.strip():
            continue
        fields = [f.strip() for f in line.split(',')]
        try:
            index, stamp, name = int(fields[0]), int(fields[1]), fields[2]
        except (ValueError, IndexError):
            counter.fail('bad_frames', f'{frames_file} line {line_no}: expected index,timestamp_ns,file')
            continue
        file = scene / name
        if not file.exists() and (scene / FRAMES_DIR / name).exists():
            file = scene / FRAMES_DIR / name
        if not file.exists():
            counter.fail('missing_frames', f'{frames_file} line {line_no}: frame file {file} does not exist')
            continue
        files.append(file)
        ids.append(index)
        stamps.append(stamp)
    return files, np.array(ids, dtype=np.int64), np.array(stamps, dtype=np.int64)


def _read_original(path: Path, source: str, options: ReaderOptions, counter: SkipCounter) -> Clip:
    labels_file = path / LABELS_FILE
    names = [*STATE_COLUMNS, *FORCE_COLUMNS]
    table, _ = read_numeric(labels_file, names, header=True, counter=counter)
    files = sorted((path / FRAMES_DIR).glob('*.png'), key=_natural_key)
    if not files:
        raise BadInputError(f'{path / FRAMES_DIR}: no PNG frames')
    if len(table) < len(files):
        raise BadInputError(f'{labels_file}: {len(table)} label rows for {len(files)} frames in {FRAMES_DIR}')
    times = np.arange(len(table)) / options.state_rate_hz
    states = generalize(table[:, :len(STATE_COLUMNS)], times)
    step = len(table) // len(files)
    row = np.arange(len(files)) * step
    ids = np.arange(len(files), dtype=np.int64)
    meta = folder_metadata(path.name)
    return _assemble(path, source, files, ids, row, states, table[:, len(STATE_COLUMNS):], meta,
                     options, None, None)


def _assemble(path: Path, source: str, files: list[Path], ids: np.ndarray, row: np.ndarray,
              states: np.ndarray, forces: np.ndarray, meta: dict[str, str], options: ReaderOptions,
              k: np.ndarray | None, t: np.ndarray | None, tips: np.ndarray | None = None) -> Clip:
    keep = _trim(len(files), options.trim_frames)
    row = row[keep]
    return Clip(
        source=source, name=path.name, path=path, frames=files[keep], frame_ids=ids[keep],
        states=_pick_rows(states, row, options.average_rows),
        forces=_pick_rows(forces, row, options.average_rows),
        metadata=meta, camera_k=k, t_base_camera=t, tool_positions=None if tips is None else tips[keep],
    )


def read_dvrk_clip(labels_file: Path, source: str, options: ReaderOptions = ReaderOptions(),
                   counter: SkipCounter | None = None) -> Clip:
    """Read ``labels_N.txt`` with its ``imageset_N/img_K.jpg`` frames (one row per image)."""
    counter = counter or SkipCounter(options.skip_bad)
    match = DVRK_LABELS.match(labels_file.name)
    if match is None:
        raise BadInputError(f'{labels_file}: not a labels_N.txt file')
    clip = match.group(1)
    names = ['time', *(f'state{i}' for i in range(STATE_SIZE)), 'fx', 'fy', 'fz']
    table, lines = read_numeric(labels_file, names, header=False, counter=counter)
    images = labels_file.parent / f'imageset_{clip}'
    # A skipped row keeps its place: row r (0-based line r + 1) belongs to img_r.
    ids = lines - 1
    files = [images / f'img_{i}.jpg' for i in ids]
    present = np.array([f.exists() for f in files], dtype=bool)
    n_images = len(list(images.glob('img_*.jpg'))) if images.is_dir() else 0
    if n_images != (lines[-1] if len(lines) else 0) and not counter.skip:
        raise BadInputError(f'{labels_file}: {lines[-1] if len(lines) else 0} label rows '
                            f'but {n_images} images in {images}')
    if not present.all():
        missing = files[int(np.argmin(present))]
        counter.fail('missing_frames', f'{labels_file} line {int(ids[~present][0]) + 1}: no image {missing}')
    keep_files = [f for f, p in zip(files, present, strict=True) if p]
    table, ids = table[present], ids[present]
    keep = _trim(len(keep_files), options.trim_frames)
    return Clip(
        source=source, name=clip, path=labels_file, frames=keep_files[keep], frame_ids=ids[keep],
        states=table[keep, 1:1 + STATE_SIZE], forces=table[keep, 1 + STATE_SIZE:],
    )


def discover(path: Path, fmt: str) -> list[Path]:
    """Clip locations of a source: scene folders (dafoes) or ``labels_N.txt`` files (dvrk)."""
    if not path.exists():
        raise BadInputError(f'{path}: source does not exist')
    if fmt == 'dafoes':
        if (path / LABELS_FILE).exists():
            return [path]
        found = sorted(p for p in path.iterdir() if (p / LABELS_FILE).exists())
    elif fmt == 'dvrk':
        found = sorted((p for p in path.iterdir() if DVRK_LABELS.match(p.name)), key=_natural_key)
    else:
        raise ValueError(f"unknown source format {fmt!r} (expected 'dafoes' or 'dvrk')")
    if not found:
        raise BadInputError(f'{path}: no {fmt} clips found')
    return found


def read_clip(location: Path, fmt: str, source: str, options: ReaderOptions,
              counter: SkipCounter) -> Clip:
    """Read one clip location returned by :func:`discover`."""
    if fmt == 'dafoes':
        return read_dafoes_scene(location, source, options, counter)
    return read_dvrk_clip(location, source, options, counter)
