"""Readers of the DaFoEs (converter and original) and dVRK formats, and their bad-input errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dafoes_ros.learning.data import BadInputError, ReaderOptions, read_dafoes_scene, read_dvrk_clip
from dafoes_ros.learning.data.cache import cache_clip
from dafoes_ros.learning.data.clip import SkipCounter
from dafoes_ros.learning.data.layout import JOINTS, POSITION
from dafoes_ros.learning.data.readers import discover
from dafoes_ros.learning.data.synthetic import (
    SyntheticCamera,
    forces_of,
    robot_states,
    write_dafoes_scene,
    write_dvrk_clip,
    write_original_scene,
)
from dafoes_ros.learning.data.visual import VisualConfig


def test_converted_scene_pairs_each_frame_with_the_first_row_after_it(tmp_path: Path) -> None:
    scene = write_dafoes_scene(
        tmp_path / 'E_S_C_1', 10, camera=SyntheticCamera(), metadata={'material': 'E', 'structure': 'S'}
    )
    clip = read_dafoes_scene(scene, 'dafoes')
    assert len(clip) == 10 and clip.states.shape == (10, 54)
    labels = np.loadtxt(scene / 'labels.csv', delimiter=',', skiprows=1)
    frames = np.loadtxt(scene / 'frames.csv', delimiter=',', skiprows=1, usecols=(0, 1))
    rows = np.searchsorted(labels[:, 0], frames[:, 1], side='left')
    assert np.all(labels[rows, 0] >= frames[:, 1]) and np.all(labels[rows - 1, 0] < frames[:, 1])
    np.testing.assert_allclose(clip.states[:, POSITION], labels[rows, 1:4])
    np.testing.assert_allclose(clip.forces, labels[rows, 27:30])
    before = np.searchsorted(labels[:, 0], frames[:, 1], side='right') - 1  # the zoom: the past only
    np.testing.assert_allclose(clip.tool_positions, labels[before, 1:4])
    assert clip.metadata == {'material': 'E', 'structure': 'S'}
    assert clip.camera_k is not None and clip.t_base_camera is not None
    assert clip.frames[3].name == 'frame_000003.png'


def test_original_scene_uses_row_ratio_averaging_and_trim(tmp_path: Path) -> None:
    scene = write_original_scene(tmp_path / 'E_P_S_P_C', 30, rows_per_frame=7)
    plain = read_dafoes_scene(scene, 'orig')
    assert len(plain) == 30
    assert plain.metadata == {
        'material': 'E',
        'geometry': 'P',
        'structure': 'S',
        'colour': 'P',
        'position': 'C',
    }
    ref = read_dafoes_scene(scene, 'orig', ReaderOptions(average_rows=7, trim_frames=5))
    assert len(ref) == 20 and ref.frame_ids[0] == 5
    table = robot_states(30 * 7)
    np.testing.assert_allclose(ref.states[0, JOINTS][:6], table[35:42, 7:13].mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(ref.forces[0], forces_of(210)[35:42].mean(axis=0), atol=1e-9)


def test_dvrk_clip_reads_state_force_and_images(tmp_path: Path) -> None:
    labels = write_dvrk_clip(tmp_path, 3, 8)
    clip = read_dvrk_clip(labels, 'dvrk')
    table = np.loadtxt(labels, delimiter=',')
    np.testing.assert_allclose(clip.states, table[:, 1:55], rtol=1e-8)
    np.testing.assert_allclose(clip.forces, table[:, 55:58], rtol=1e-8)
    assert clip.name == '3' and clip.frames[-1].name == 'img_7.jpg'
    assert discover(tmp_path, 'dvrk') == [labels]


def _replace_line(file: Path, line: int, text: str) -> None:
    lines = file.read_text().splitlines()
    lines[line - 1] = text
    file.write_text('\n'.join(lines) + '\n')


def test_nan_row_names_file_line_and_column_or_is_skipped(tmp_path: Path) -> None:
    scene = write_dafoes_scene(tmp_path / 's', 6)
    labels = scene / 'labels.csv'
    fields = labels.read_text().splitlines()[4].split(',')
    fields[5] = 'nan'
    _replace_line(labels, 5, ','.join(fields))
    with pytest.raises(BadInputError, match=r'labels.csv line 5 column robot_qy: non-finite'):
        read_dafoes_scene(scene, 's')
    counter = SkipCounter(skip=True)
    clip = read_dafoes_scene(scene, 's', counter=counter)
    assert counter.counts == {'nan_rows': 1} and len(clip) == 6


def test_missing_column_is_named(tmp_path: Path) -> None:
    scene = write_dafoes_scene(tmp_path / 's', 4)
    labels = scene / 'labels.csv'
    _replace_line(labels, 1, labels.read_text().splitlines()[0].replace('robot_j3', 'robot_jx'))
    with pytest.raises(BadInputError, match=r"labels.csv: missing columns \['robot_j3'\]"):
        read_dafoes_scene(scene, 's')


def test_frame_label_count_mismatch(tmp_path: Path) -> None:
    labels = write_dvrk_clip(tmp_path, 0, 6)
    (tmp_path / 'imageset_0' / 'img_5.jpg').unlink()
    with pytest.raises(BadInputError, match=r'labels_0.txt: 6 label rows but 5 images'):
        read_dvrk_clip(labels, 'dvrk')
    counter = SkipCounter(skip=True)
    assert len(read_dvrk_clip(labels, 'dvrk', counter=counter)) == 5
    assert counter.counts == {'missing_frames': 1}
    scene = write_original_scene(tmp_path / 'E_P_S_P_C', 4, rows_per_frame=1)
    _replace_line(scene / 'labels.csv', 5, '')
    with pytest.raises(BadInputError, match=r'3 label rows for 4 frames'):
        read_dafoes_scene(scene, 'orig')


def test_missing_frame_file_names_frames_csv_line(tmp_path: Path) -> None:
    scene = write_dafoes_scene(tmp_path / 's', 5)
    (scene / 'RGB_frames' / 'frame_000002.png').unlink()
    with pytest.raises(BadInputError, match=r'frames.csv line 4: frame file .*frame_000002.png'):
        read_dafoes_scene(scene, 's')


def test_corrupt_image_is_named_or_marked_invalid(tmp_path: Path) -> None:
    scene = write_dafoes_scene(tmp_path / 's', 5)
    (scene / 'RGB_frames' / 'frame_000001.png').write_bytes(b'not a png')
    clip = read_dafoes_scene(scene, 's')
    config = VisualConfig(size=16)
    with pytest.raises(BadInputError, match=r'frame_000001.png: cannot decode image'):
        cache_clip(clip, config, tmp_path / 'cache')
    counter = SkipCounter(skip=True)
    cached = cache_clip(clip, config, tmp_path / 'cache', counter)
    assert cached.valid.tolist() == [True, False, True, True, True]
    assert counter.counts == {'corrupt_frames': 1}


def test_short_and_non_numeric_rows(tmp_path: Path) -> None:
    labels = write_dvrk_clip(tmp_path, 1, 4)
    _replace_line(labels, 2, '0.1,2,3')
    with pytest.raises(BadInputError, match=r'labels_1.txt line 2: 3 values, expected 58'):
        read_dvrk_clip(labels, 'dvrk')
    _replace_line(labels, 2, ','.join(['x'] * 58))
    with pytest.raises(BadInputError, match=r"labels_1.txt line 2 column time: not a number 'x'"):
        read_dvrk_clip(labels, 'dvrk')
