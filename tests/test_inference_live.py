"""The live estimator from a checkpoint: the training pipeline one item at a time, clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from test_models_registry import small_config

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.data import DatasetStats, StateStream, VisualConfig, preprocess_image
from dafoes_ros.learning.inference import LiveForceEstimator
from dafoes_ros.learning.models import FORMAT_VERSION, build_model, make_checkpoint, save_checkpoint

OCCLUDED = list(range(6))  # the force-sensor slots
SMALL_VISUAL = VisualConfig(crop=40, size=32)


def write_checkpoint(tmp: Path, name: str = 'rvit', version: int = FORMAT_VERSION,
                     visual: VisualConfig = SMALL_VISUAL) -> Path:
    torch.manual_seed(0)
    model = build_model(small_config(name, vit_depth=1)).eval()
    rng = np.random.default_rng(0)
    stats = DatasetStats.compute([rng.normal(1.0, 2.0, (50, 54))], [rng.normal(0.5, 3.0, (50, 3))])
    ckpt = make_checkpoint(model, normalization=stats.to_dict(), image_pipeline=visual.to_dict(),
                           state_layout={'size': 54, 'occluded_indices': OCCLUDED})
    ckpt['format_version'] = version
    return save_checkpoint(tmp / f'{name}.pt', ckpt)


def rig_stream(n_frames: int, seed: int = 0) -> list[tuple[int, np.ndarray, np.ndarray | None]]:
    """(stamp, 26-state, frame or None) at 200 Hz with a 48x64 frame every 6 or 7 states."""
    rng = np.random.default_rng(seed)
    steps = []
    for i in range(n_frames * 20 // 3):
        state = rng.normal(size=26)
        state[3:7] = [0.0, 0.0, np.sin(i * 0.01), np.cos(i * 0.01)]
        frame = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) if (i * 3) % 20 < 3 else None
        steps.append((1_000_000_000 + i * 5_000_000, state, frame))
    return steps


def test_live_estimator_matches_the_pipeline_by_hand(tmp_path: Path) -> None:
    path = write_checkpoint(tmp_path)
    live = LiveForceEstimator.from_file(path)
    ckpt = torch.load(path, weights_only=True)
    stats = DatasetStats.from_dict(ckpt['normalization'])
    visual = VisualConfig.from_dict(ckpt['image_pipeline'])
    stream, frames, states, outputs = StateStream(), [], [], 0
    for stamp, s26, frame in rig_stream(8):
        got = live.step(stamp, s26, frame)
        s = stats.normalize_state(stream.push(stamp, s26))
        s[OCCLUDED] = 0.0
        if frame is not None:  # a slot keeps its frame's state; the newest takes the current one
            frames.append(preprocess_image(frame, visual))
            states.append(s)
        if len(frames) < 5:
            assert got is None
            continue
        with torch.no_grad():
            expected = live.model(torch.stack(frames[-5:])[None],
                                  torch.from_numpy(np.stack([*states[-5:-1], s])).float()[None])[0].numpy()
        np.testing.assert_allclose(got, stats.denormalize_force(expected), rtol=1e-4, atol=1e-4)
        outputs += 1
    assert outputs > 20


def test_the_window_spacing_is_that_of_the_frames_in_the_window(tmp_path: Path) -> None:
    live = LiveForceEstimator.from_file(write_checkpoint(tmp_path))
    stamps = []
    for stamp, s26, frame in rig_stream(8):
        live.step(stamp, s26, frame)
        stamps += [stamp] if frame is not None else []
        expected = None if len(stamps) < 2 else (stamps[-1] - stamps[-5:][0]) * 1e-6 / (len(stamps[-5:]) - 1)
        assert live.window_spacing_ms == (None if expected is None else pytest.approx(expected))
    assert live.window_spacing_ms == pytest.approx(1000 / 30, abs=2)  # the stream's 30 Hz frames
    live.reset_window()
    assert live.window_spacing_ms is None
    fc = LiveForceEstimator.from_file(write_checkpoint(tmp_path, 'fc'))
    fc.step(1, np.zeros(26), None)
    assert fc.window_spacing_ms is None


def test_fc_needs_no_frames(tmp_path: Path) -> None:
    live = LiveForceEstimator.from_file(write_checkpoint(tmp_path, 'fc'))
    assert not live.uses_images
    out = live.step(1, np.zeros(26), None)
    assert out is not None and out.shape == (3,) and np.isfinite(out).all()


def test_live_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    live = LiveForceEstimator.from_file(write_checkpoint(tmp_path))
    state = np.zeros(26)
    state[6] = state[19] = 1.0  # unit quaternions
    with pytest.raises(ModelError, match=r'state must have 26 values \(paper Eq. 1\), got shape \[54\]'):
        live.step(1, np.zeros(54))
    with pytest.raises(ModelError, match='state holds NaN'):
        live.step(1, np.full(26, np.nan))
    live.step(10, state)
    with pytest.raises(ModelError, match=r'state at 10 ns: .*is not after the previous'):
        live.step(10, state)
    with pytest.raises(ModelError, match=r'frame at 20 ns: .*expected an HxWx3 uint8 RGB array'):
        live.step(20, state, np.zeros((48, 64, 3), dtype=np.float32))
    with pytest.raises(ModelError, match=r'state at 30 ns: .*quaternion'):
        live.step(30, np.zeros(26))


def test_checkpoint_of_another_version_is_refused(tmp_path: Path) -> None:
    path = write_checkpoint(tmp_path, version=FORMAT_VERSION + 1)
    with pytest.raises(ModelError, match=f'{path}: format version {FORMAT_VERSION + 1}, this software reads '
                                         f'version {FORMAT_VERSION}'):
        LiveForceEstimator.from_file(path)
