"""Streaming inference: encode each new frame once, predict at every state update.

The estimator keeps a window of the last ``window`` slots, one per camera frame, each
holding that frame's encoder feature and the state paired with it (as a training sample
pairs each frame with its labelled state row). :meth:`encode` is separate from the window
so that frames can be encoded elsewhere (a worker thread, a CUDA stream) while the state
path goes on; :meth:`push` adds an encoded frame with its state; :meth:`predict` runs only
the decoder over the cached window, the newest slot's state replaced by the current one,
so between frames (200 Hz state, 30 Hz camera) a prediction costs the decoder alone. At
the state a frame is paired with, the output equals ``model(images, states)`` on the same
window.
"""

from __future__ import annotations

import torch

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.models import ForceModel


def check_finite(tensor: torch.Tensor, what: str) -> None:
    """Raise ModelError if ``tensor`` holds NaN or infinity, naming ``what``."""
    if not bool(torch.isfinite(tensor).all()):
        raise ModelError(f'{what} holds NaN or infinite values')


class StreamingEstimator:
    """Per-step force prediction in the model's normalized units.

    Args:
        model: A built or loaded force model (switched to eval mode and moved to ``device``).
        device: Where to run (default: the model's device).
        encoder_dtype: Converts the model's encoder to this dtype (e.g. ``torch.bfloat16``);
            the decoder and the output stay float32. None keeps float32.
        channels_last: Converts the encoder to channels-last memory format (fast with
            bfloat16 convolutions on CPUs with AVX512-BF16).

    """

    def __init__(self, model: ForceModel, *, device: str | torch.device | None = None,
                 encoder_dtype: torch.dtype | None = None, channels_last: bool = False) -> None:
        self.model = model.eval()
        self.config = model.config
        self.device = torch.device(device) if device is not None else next(model.parameters()).device
        self.model.to(self.device)
        self.dtype = encoder_dtype or torch.float32
        if model.encoder is not None:
            model.encoder.to(self.dtype)
            model.set_channels_last(channels_last)
        self.window = self.config.window
        self._features: torch.Tensor | None = None
        self._states = torch.zeros(0)
        self._frames = 0
        self.reset()

    def reset(self) -> None:
        """Forget every cached frame and state."""
        self._features = None
        self._states = torch.zeros(1, self.window, self.config.state_dim, device=self.device)
        self._frames = 0

    @property
    def ready(self) -> bool:
        """Whether the window is full (FC is always ready)."""
        return not self.config.uses_images or self._frames >= self.window

    def state_tensor(self, state: torch.Tensor) -> torch.Tensor:
        """A normalized state [S] checked and on the device.

        Raises:
            ModelError: Wrong shape or NaN/infinite values.

        """
        s = torch.as_tensor(state, dtype=torch.float32)
        if s.shape != (self.config.state_dim,):
            raise ModelError(f'state must have shape [{self.config.state_dim}], got {list(s.shape)}')
        check_finite(s, 'state')
        return s.to(self.device)

    @torch.inference_mode()
    def encode(self, image: torch.Tensor) -> torch.Tensor:
        """A preprocessed frame [3, H, W] -> its feature [1, 1, F] (float32); touches no window.

        Safe to call from another thread than :meth:`push` / :meth:`predict`.

        Raises:
            ModelError: A model without encoder, a wrong shape, or NaN/infinite values.

        """
        if not self.config.uses_images:
            raise ModelError(f'{self.config.name}: this model takes no images')
        img = torch.as_tensor(image, dtype=torch.float32)
        size = self.config.image_size
        if img.shape != (3, size, size):
            raise ModelError(f'image must have shape [3, {size}, {size}], got {list(img.shape)}')
        check_finite(img, 'image')
        return self.model.encode(img.to(self.device, self.dtype)[None, None]).float()

    def push(self, feature: torch.Tensor, state: torch.Tensor) -> None:
        """Add an encoded frame (from :meth:`encode`) and the state paired with it."""
        s = self.state_tensor(state)
        feature = feature.to(self.device)
        if self._features is None:
            self._features = feature.new_zeros(1, self.window, feature.shape[-1])
        self._features = torch.cat([self._features[:, 1:], feature], dim=1)
        self._states = torch.cat([self._states[:, 1:], s[None, None]], dim=1)
        self._frames += 1

    @torch.inference_mode()
    def predict(self, state: torch.Tensor) -> torch.Tensor | None:
        """The force [3] for the current normalized state [S]; None until the window is full.

        The newest slot takes ``state`` for this prediction; the slots keep their own states.
        """
        s = self.state_tensor(state)
        if not self.ready:
            return None
        states = torch.cat([self._states[:, :-1], s[None, None]], dim=1)
        return self.model.decode(self._features, states)[0].float()

    def step(self, image: torch.Tensor | None, state: torch.Tensor) -> torch.Tensor | None:
        """:meth:`encode` + :meth:`push` the new frame (or None), then :meth:`predict` (in one call).

        ``image`` is a preprocessed frame [3, H, W], ``state`` a normalized state [S]. FC ignores
        images.

        Raises:
            ModelError: On a wrong image or state shape, or NaN/infinite values.

        """
        if image is not None and self.config.uses_images:
            self.push(self.encode(image), state)
        return self.predict(state)
