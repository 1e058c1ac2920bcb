"""Visual generalization (paper): centre crop, zoom towards the tool tip, resize, ImageNet normalization.

One square window of the source image goes to the output: the centre crop of side ``crop``
(clamped to the image), then a square of side ``crop / zoom`` inside it, centred on the tool
tip when known (clamped to stay inside the crop), image centre otherwise; it is resized to
``size``. Pixel coordinates follow OpenCV/ROS: pixel centres at integer coordinates.

The tool tip of a frame is the tool position the robot state gave when the frame was taken
(the latest state at or before it), projected with the camera calibration: one window per
frame, so that the live estimator, which knows only the past, cuts exactly what training
cut. (The paper zooms "towards the centroid of the image plane, close to the tool tip";
``zoom_center: image`` keeps the image centre.)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
import numpy as np
import torch

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
ZOOM_CENTERS = ('tool_tip', 'image')


@dataclass(frozen=True)
class VisualConfig:
    """The image pipeline a model was trained with (checkpoints carry it)."""

    crop: int = 300
    size: int = 256
    zoom: float = 1.0
    mean: tuple[float, float, float] = field(default=IMAGENET_MEAN)
    std: tuple[float, float, float] = field(default=IMAGENET_STD)
    #: 'tool_tip' (the projected tool position, where the calibration is known) or 'image'.
    zoom_center: str = 'tool_tip'

    def __post_init__(self) -> None:
        if self.zoom_center not in ZOOM_CENTERS:
            raise ValueError(
                f'VisualConfig.zoom_center must be one of {ZOOM_CENTERS}, got {self.zoom_center!r}'
            )
        if self.crop < 1 or self.size < 1:
            raise ValueError(f'VisualConfig crop and size must be positive, got {self.crop}, {self.size}')
        if self.zoom < 1.0:
            raise ValueError(f'VisualConfig.zoom must be >= 1, got {self.zoom}')
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ValueError('VisualConfig mean/std need 3 values, std positive')

    @property
    def needs_tool_tip(self) -> bool:
        """Whether the window depends on the tool tip (a zoom towards it), hence on a calibration."""
        return self.zoom > 1.0 and self.zoom_center == 'tool_tip'

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (ints, floats, lists, strings)."""
        d = asdict(self)
        d['mean'], d['std'] = list(self.mean), list(self.std)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VisualConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        unknown = set(data) - {'crop', 'size', 'zoom', 'mean', 'std', 'zoom_center'}
        if unknown:
            raise ValueError(f'VisualConfig: unknown keys {sorted(unknown)}')
        d = dict(data)
        for key in ('mean', 'std'):
            if key in d:
                d[key] = tuple(float(x) for x in d[key])
        return cls(**d)


@dataclass(frozen=True)
class Window:
    """Square source window ``[x0, x0+side) x [y0, y0+side)`` resized to ``size``."""

    x0: int
    y0: int
    side: int
    size: int

    @property
    def scale(self) -> float:
        return self.size / self.side

    def map_points(self, uv: np.ndarray) -> np.ndarray:
        """Source pixel coordinates (..., 2) -> output pixel coordinates."""
        uv = np.asarray(uv, dtype=np.float64)
        return (uv - [self.x0, self.y0] + 0.5) * self.scale - 0.5

    def intrinsics(self, k: np.ndarray) -> np.ndarray:
        """Camera matrix of the output image given the source's 3x3 ``k``."""
        out = np.array(k, dtype=np.float64).reshape(3, 3).copy()
        out[0, 0] *= self.scale
        out[1, 1] *= self.scale
        out[0, 1] *= self.scale
        out[:2, 2] = self.map_points(out[:2, 2])
        return out


def crop_window(height: int, width: int, config: VisualConfig,
                center: tuple[float, float] | None = None) -> Window:
    """The source window for an image of ``height`` x ``width`` (``center`` = tool tip, pixels)."""
    c = min(config.crop, height, width)
    cx0, cy0 = (width - c) // 2, (height - c) // 2
    side = max(1, round(c / config.zoom))
    if center is None or not np.all(np.isfinite(center)):
        u, v = cx0 + c / 2, cy0 + c / 2
    else:
        u, v = center
    x0 = int(np.clip(round(u - side / 2), cx0, cx0 + c - side))
    y0 = int(np.clip(round(v - side / 2), cy0, cy0 + c - side))
    return Window(x0=x0, y0=y0, side=side, size=config.size)


def apply_window(image: np.ndarray, window: Window) -> np.ndarray:
    """Cut and resize ``image`` (H, W, 3) uint8 to (size, size, 3) uint8."""
    patch = image[window.y0:window.y0 + window.side, window.x0:window.x0 + window.side]
    if window.side == window.size:
        return np.ascontiguousarray(patch)
    interp = cv2.INTER_AREA if window.side > window.size else cv2.INTER_LINEAR
    return cv2.resize(patch, (window.size, window.size), interpolation=interp)


def to_chw(frames: np.ndarray, per_frame: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """uint8 (T, H, W, 3) frames -> (T, 3, H, W) channel planes, ``per_frame`` applied first.

    One pass per frame (the planes are split straight into the output).
    """
    out = np.empty((len(frames), 3, *frames.shape[1:3]), dtype=np.uint8)
    for t, frame in enumerate(frames):
        cv2.split(per_frame(frame) if per_frame is not None else frame, list(out[t]))
    return out


def to_tensor(frames: np.ndarray, config: VisualConfig) -> torch.Tensor:
    """uint8 (..., H, W, 3) RGB -> float32 (..., 3, H, W) normalized with ``config.mean/std``."""
    frames = np.asarray(frames)
    lead, (h, w) = frames.shape[:-3], frames.shape[-3:-1]
    planes = to_chw(frames.reshape(-1, h, w, 3)).reshape(*lead, 3, h, w)
    return normalize_images(torch.from_numpy(planes), config)


def normalize_images(images: torch.Tensor, config: VisualConfig) -> torch.Tensor:
    """uint8 (..., 3, H, W) batches -> float32 normalized with ``config.mean/std``, on their device.

    On the CPU one OpenCV pass per plane (uint8 in, float32 out: about half the memory
    traffic of converting first and scaling after); elsewhere the same in torch.
    """
    if images.dtype != torch.uint8 or images.dim() < 3 or images.shape[-3] != 3:
        raise ValueError(f'normalize_images: expected uint8 (..., 3, H, W) images, got {images.dtype} '
                         f'{list(images.shape)}')
    scale = [1.0 / (255.0 * s) for s in config.std]
    offset = [-m / s for m, s in zip(config.mean, config.std, strict=True)]
    if images.device.type != 'cpu':
        shape = (3, 1, 1)
        return images.to(torch.float32).mul_(torch.tensor(scale, device=images.device).view(shape)) \
            .add_(torch.tensor(offset, device=images.device).view(shape))
    out = torch.empty(images.shape, dtype=torch.float32)
    src = images.contiguous().numpy().reshape(-1, 3, images.shape[-2] * images.shape[-1])
    dst = out.numpy().reshape(src.shape)
    for frame, target in zip(src, dst, strict=True):
        for c in range(3):
            cv2.addWeighted(frame[c], scale[c], frame[c], 0.0, offset[c], dst=target[c], dtype=cv2.CV_32F)
    return out


def check_image(image: np.ndarray, name: str = 'image') -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB array; raises ValueError naming ``name``."""
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f'{name}: expected an HxWx3 uint8 RGB array, got {image.dtype} {image.shape}')
    return image


def preprocess_image(image: np.ndarray, config: VisualConfig,
                     center: tuple[float, float] | None = None) -> torch.Tensor:
    """One live RGB image (H, W, 3) uint8 -> float32 tensor (3, size, size), as in training.

    ``center`` is the tool tip in source pixels (see :func:`project_point`), image centre if None.
    """
    image = check_image(image)
    window = crop_window(image.shape[0], image.shape[1], config, center)
    return to_tensor(apply_window(image, window), config)


def project_point(k: np.ndarray, t_base_camera: np.ndarray, p_base: np.ndarray) -> np.ndarray:
    """Pixel coordinates (..., 2) of base-frame points (..., 3) for a pinhole camera (no distortion).

    Points behind the camera give NaN.
    """
    t = np.asarray(t_base_camera, dtype=np.float64).reshape(4, 4)
    p = np.asarray(p_base, dtype=np.float64)
    p_cam = (p - t[:3, 3]) @ t[:3, :3]
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    uvw = p_cam @ k.T
    with np.errstate(divide='ignore', invalid='ignore'):
        uv = uvw[..., :2] / uvw[..., 2:3]
    uv[p_cam[..., 2] <= 0] = np.nan
    return uv
