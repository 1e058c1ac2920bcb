"""PNG writing: both encoders round-trip every supported layout pixel-exact."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dafoes_ros.recording.frames import ENCODINGS, PROCESS_MIN_BYTES, FrameError, PngPool, image_pixels


class _Image:
    """The fields of ``sensor_msgs/Image`` that ``image_pixels`` reads."""

    def __init__(self, pixels: np.ndarray, encoding: str, pad: int) -> None:
        self.height, self.width = pixels.shape[:2]
        self.encoding = encoding
        row = pixels.reshape(self.height, -1)
        self.step = row.shape[1] + pad
        self.data = np.concatenate([row, np.full((self.height, pad), 77, np.uint8)], axis=1).reshape(-1)


@pytest.mark.parametrize('encoder', ['fpng', 'opencv'])
@pytest.mark.parametrize('encoding', sorted(ENCODINGS))
def test_every_encoding_round_trips(tmp_path: Path, encoder: str, encoding: str) -> None:
    channels = ENCODINGS[encoding][0]
    rng = np.random.default_rng(channels)
    shape = (23, 31) if channels == 1 else (23, 31, channels)
    sent = rng.integers(0, 256, shape, dtype=np.uint8)
    pixels, conversion = image_pixels(_Image(sent, encoding, pad=5), 'test')
    with PngPool(encoder=encoder, workers=2) as pool:
        pool.submit(tmp_path / 'f.png', pixels, conversion)
    read = cv2.imread(str(tmp_path / 'f.png'), cv2.IMREAD_UNCHANGED)
    if encoding.startswith('rgb'):
        read = cv2.cvtColor(read, cv2.COLOR_BGR2RGB if channels == 3 else cv2.COLOR_BGRA2RGBA)
    np.testing.assert_array_equal(read, sent)


def test_unknown_encoder_is_named() -> None:
    with pytest.raises(FrameError, match=r"encoder must be one of .*'webp'"):
        PngPool(encoder='webp')


def test_unwritable_path_is_a_clear_error(tmp_path: Path) -> None:
    pixels = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(FrameError, match='cannot write'), PngPool() as pool:
        pool.submit(tmp_path / 'missing' / 'f.png', pixels, cv2.COLOR_RGB2BGR)


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'bgra8'])
def test_camera_size_frames_go_through_worker_processes_pixel_exact(tmp_path: Path, encoding: str) -> None:
    channels = ENCODINGS[encoding][0]
    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 256, (240, 400, channels), dtype=np.uint8) for _ in range(12)]
    assert frames[0].nbytes >= PROCESS_MIN_BYTES
    with PngPool(workers=2) as pool:
        for i, sent in enumerate(frames):  # padded rows: a view, not a contiguous array
            pixels, conversion = image_pixels(_Image(sent, encoding, pad=5), 'test')
            pool.submit(tmp_path / f'{i}.png', pixels, conversion)
        assert len(pool.processes) == 2  # the process path was taken
    for i, sent in enumerate(frames):
        read = cv2.imread(str(tmp_path / f'{i}.png'), cv2.IMREAD_UNCHANGED)
        if encoding.startswith('rgb'):
            read = cv2.cvtColor(read, cv2.COLOR_BGR2RGB)
        np.testing.assert_array_equal(read, sent)


def test_a_worker_process_failure_is_raised_and_the_workers_stop(tmp_path: Path) -> None:
    pixels = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(FrameError, match='cannot write'), PngPool(workers=2) as pool:
        pool.submit(tmp_path / 'missing' / 'f.png', pixels, cv2.COLOR_RGB2BGR)
    assert pool.processes and not any(p.is_alive() for p in pool.processes)
