"""Visual pipeline (crop, zoom to the tool tip, resize, normalize) and the decode-once cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from dafoes_ros.learning.data import VisualConfig, preprocess_image, project_point, read_dafoes_scene
from dafoes_ros.learning.data import cache as cache_module
from dafoes_ros.learning.data.cache import cache_clip, decode_rgb, tool_tip_centers
from dafoes_ros.learning.data.synthetic import SyntheticCamera, write_dafoes_scene
from dafoes_ros.learning.data.visual import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    crop_window,
    normalize_images,
    to_chw,
    to_tensor,
)


def test_centre_crop_then_zoom_window() -> None:
    config = VisualConfig(crop=300, size=256, zoom=1.5)
    w = crop_window(480, 640, config)
    assert (w.side, w.x0, w.y0) == (200, 220, 140)
    # Towards a tip near the crop's corner: the zoom window stays inside the 300 crop.
    w = crop_window(480, 640, config, center=(0.0, 479.0))
    assert (w.x0, w.y0) == (170, 190)
    w = crop_window(480, 640, config, center=(350.0, 250.0))
    assert (w.x0, w.y0) == (250, 150)
    small = crop_window(48, 64, VisualConfig(crop=300, size=32))
    assert (small.side, small.x0, small.y0) == (48, 8, 0)


def test_preprocess_image_shape_and_imagenet_normalization() -> None:
    image = np.zeros((480, 640, 3), dtype=np.uint8)
    image[:, :, 0] = 255
    out = preprocess_image(image, VisualConfig())
    assert out.shape == (3, 256, 256) and out.dtype == torch.float32
    expected = (np.array([1.0, 0.0, 0.0]) - IMAGENET_MEAN) / IMAGENET_STD
    np.testing.assert_allclose(out.mean(dim=(1, 2)).numpy(), expected, rtol=1e-5)
    with pytest.raises(ValueError, match='uint8'):
        preprocess_image(image.astype(np.float32), VisualConfig())


def test_uint8_planes_and_batch_normalization_match_the_float_path() -> None:
    frames = np.random.default_rng(1).integers(0, 256, (2, 5, 7, 3), dtype=np.uint8)
    planes = to_chw(frames)
    assert planes.shape == (2, 3, 5, 7) and np.array_equal(planes, frames.transpose(0, 3, 1, 2))
    assert np.array_equal(to_chw(frames, lambda f: 255 - f), 255 - planes)
    config = VisualConfig(mean=(0.5, 0.4, 0.3), std=(0.2, 0.25, 0.3))
    got = normalize_images(torch.from_numpy(planes)[None], config)
    assert got.dtype == torch.float32 and got.shape == (1, 2, 3, 5, 7)
    by_hand = (frames.transpose(0, 3, 1, 2) / 255.0 - np.reshape(config.mean, (3, 1, 1))) \
        / np.reshape(config.std, (3, 1, 1))
    np.testing.assert_allclose(got[0].numpy(), by_hand, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(to_tensor(frames, config), got[0])
    with pytest.raises(ValueError, match='uint8'):
        normalize_images(got, config)


def test_visual_config_round_trip() -> None:
    config = VisualConfig(crop=280, size=224, zoom=1.3)
    assert VisualConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match='unknown keys'):
        VisualConfig.from_dict({'crop': 1, 'colour': 2})


def test_window_maps_points_and_intrinsics() -> None:
    w = crop_window(480, 640, VisualConfig(zoom=1.5), center=(350.0, 250.0))
    k = np.array([[400.0, 0, 330.0], [0, 410.0, 238.0], [0, 0, 1]])
    p_cam = np.array([0.02, -0.01, 0.1])
    uv = (k @ p_cam)[:2] / p_cam[2]
    k_out = w.intrinsics(k)
    np.testing.assert_allclose(w.map_points(uv), (k_out @ p_cam)[:2] / p_cam[2])


def test_cache_decodes_once_and_keys_on_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scene = write_dafoes_scene(tmp_path / 's', 6, camera=SyntheticCamera())
    clip = read_dafoes_scene(scene, 's')
    calls = []

    def counting(file: Path) -> np.ndarray | None:
        calls.append(file)
        return decode_rgb(file)

    monkeypatch.setattr(cache_module, 'decode_rgb', counting)
    config = VisualConfig(size=24, zoom=1.2)
    first = cache_clip(clip, config, tmp_path / 'cache')
    assert len(calls) == 6
    again = cache_clip(clip, config, tmp_path / 'cache')
    assert len(calls) == 6
    np.testing.assert_array_equal(first.array, again.array)
    assert first.array.shape == (6, 24, 24, 3) and first.array.dtype == np.uint8
    centers = tool_tip_centers(clip, config)
    center = None if centers is None else tuple(centers[2])
    expected = preprocess_image(decode_rgb(clip.frames[2]), config, center)
    got = to_tensor(np.array(again.array[2]), config)
    torch.testing.assert_close(got, expected)
    cache_clip(clip, VisualConfig(size=20), tmp_path / 'cache')
    assert len(calls) == 12


def test_zoom_centres_on_projected_tool_tip(tmp_path: Path) -> None:
    camera = SyntheticCamera(width=160, height=120, focal=150.0)
    scene = write_dafoes_scene(tmp_path / 's', 3, camera=camera, width=160, height=120)
    clip = read_dafoes_scene(scene, 's')
    config = VisualConfig(zoom=2.0)
    centers = tool_tip_centers(clip, config)
    assert centers is not None and centers.shape == (len(clip), 2)
    uv = project_point(clip.camera_k, clip.t_base_camera, clip.tool_positions)
    np.testing.assert_allclose(centers, uv)
    assert tool_tip_centers(clip, VisualConfig(zoom=2.0, zoom_center='image')) is None
    cached = cache_clip(clip, config, tmp_path / 'cache')
    for i, center in enumerate(centers):
        w = crop_window(120, 160, config, tuple(center))
        assert cached.windows[i] == w and w.side == 60
        assert abs(w.x0 + 30 - center[0]) <= 1 and abs(w.y0 + 30 - center[1]) <= 1
