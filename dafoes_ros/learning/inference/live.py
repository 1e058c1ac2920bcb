"""Live force estimation from a checkpoint: raw rig inputs in, newtons out.

Takes what the rig publishes: the 26-element state (paper Eq. 1) at 200 Hz, stamped, and
RGB frames (uint8 H x W x 3) at 30 Hz, stamped. Applies the training pipeline one item at
a time, exactly as the dataset builds a sample (:mod:`dafoes_ros.learning.data.readers`):

- the state: 26 -> 54 generalization with finite-difference velocities, normalization,
  occlusion;
- a frame: the visual pipeline, its zoom centred on the tool position of the latest state
  at or before the frame's stamp projected with the camera calibration
  (:meth:`LiveForceEstimator.set_camera`), when the checkpoint's pipeline zooms towards the
  tool tip;
- pairing: a frame's window slot takes the first state at or after the frame's stamp, and
  each estimate the newest state; at the state a frame is paired with, the estimate is the
  model's output on the training sample of that frame.

Each estimate is bounded and measured against the training data
(:mod:`dafoes_ros.learning.inference.ood`): clamped to 1.5 times the training label range,
with the state's and the newest frame's out-of-distribution measures, summed in ``ood_tally``.

Frame work is split so that it can run off the state path: :meth:`zoom_center` (on the
thread that feeds states), :meth:`encode_frame` (anywhere: a worker thread), then
:meth:`add_frame`. :meth:`step` does it all in one call.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.data import DatasetStats, StateStream, VisualConfig, preprocess_image
from dafoes_ros.learning.data.layout import POSITION
from dafoes_ros.learning.data.visual import project_point
from dafoes_ros.learning.evaluation.contact import NOISE_KEY
from dafoes_ros.learning.inference.backend import choose_backend
from dafoes_ros.learning.inference.ood import OodReference, OodTally
from dafoes_ros.learning.inference.streaming import StreamingEstimator
from dafoes_ros.learning.models import load_checkpoint, model_from_checkpoint

#: States kept to pair frames that were encoded late (1 s at 200 Hz).
HISTORY = 200
#: Encoded frames waiting for their state.
PENDING = 8


class LiveForceEstimator:
    """``step(stamp_ns, state26, image) -> force in N [3] or None`` (None until the window fills)."""

    def __init__(self, checkpoint: Mapping[str, Any], *, device: str | torch.device = 'cpu',
                 source: str = 'checkpoint', precision: str = 'float32',
                 channels_last: bool | str = 'auto', backend: str = 'torch', int8: bool = False,
                 threads: int = 0) -> None:
        self.source = source
        self.model = model_from_checkpoint(checkpoint, device=device, source=source)
        try:
            self.stats = DatasetStats.from_dict(checkpoint['normalization'])
            self.visual = VisualConfig.from_dict(checkpoint['image_pipeline'])
        except (ValueError, TypeError) as exc:
            raise ModelError(f'{source}: {exc}') from None
        #: What runs the encoder (:func:`~dafoes_ros.learning.inference.backend.choose_backend`);
        #: torch float32 by default, as training and ``dafoes evaluate``. ``threads``: the
        #: intra-op threads of onnxruntime / OpenVINO.
        self.backend = choose_backend(self.model, backend, force_std=self.stats.force_std, device=device,
                                      precision=precision, channels_last=channels_last, threads=threads,
                                      int8=int8)
        #: The encoder's dtype and layout as torch feeds it.
        self.precision = self.backend.precision
        self.occluded = list(checkpoint['state_layout'].get('occluded_indices', []))
        self.stream = StateStream()
        self.core = StreamingEstimator(self.model, device=device, encoder_dtype=self.precision.dtype,
                                       channels_last=self.precision.channels_last)
        self.camera_k: np.ndarray | None = None
        self.t_base_camera: np.ndarray | None = None
        #: (stamp, normalized state, tool position) of the recent states, oldest first.
        self._history: deque[tuple[int, torch.Tensor, np.ndarray]] = deque(maxlen=HISTORY)
        self._pending: deque[tuple[int, torch.Tensor]] = deque()
        self._newest_frame_ns: int | None = None
        #: Stamps of the frames in the model's window, oldest first.
        self._window_ns: deque[int] = deque(maxlen=self.model.config.window)
        self.counts = {'frames_out_of_order': 0, 'frames_too_late': 0}
        self.ood = OodReference.from_checkpoint(checkpoint)
        #: Why there is no image measure (None where there is, or for a state-only model).
        self.ood_note = OodReference.missing_image_statistics(checkpoint, source)
        self.ood_tally = OodTally()
        #: The model's measured out-of-contact noise (N; ``dafoes evaluate --store-dead-band``), None
        #: where the checkpoint does not carry it.
        self.out_of_contact_noise_n: float | None = (checkpoint.get(NOISE_KEY) or {}).get('abs_force_N')
        #: The measures of the newest state and of the newest frame in the window (None: none).
        self.state_fraction = 0.0
        self.frame_distance: float | None = None

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], **kwargs: Any) -> LiveForceEstimator:
        """Load ``path`` (weights only, version checked) and build the estimator."""
        return cls(load_checkpoint(path), source=str(path), **kwargs)

    @property
    def uses_images(self) -> bool:
        """Whether frames matter (False for FC)."""
        return self.model.config.uses_images

    @property
    def needs_camera(self) -> bool:
        """Whether frames need the camera calibration (the pipeline zooms towards the tool tip)."""
        return self.uses_images and self.visual.needs_tool_tip

    @property
    def newest_frame_ns(self) -> int | None:
        """Stamp of the newest frame in the window (None when empty)."""
        return self._newest_frame_ns

    @property
    def window_spacing_ms(self) -> float | None:
        """Mean spacing of the frames in the window (ms; None with fewer than two): the camera's
        period when every frame is encoded, wider when frames were superseded."""
        if len(self._window_ns) < 2:
            return None
        return (self._window_ns[-1] - self._window_ns[0]) * 1e-6 / (len(self._window_ns) - 1)

    def set_camera(self, k: np.ndarray, t_base_camera: np.ndarray) -> None:
        """The calibration of the camera: 3x3 intrinsics, 4x4 pose in the robot base frame."""
        self.camera_k = np.asarray(k, dtype=np.float64).reshape(3, 3)
        self.t_base_camera = np.asarray(t_base_camera, dtype=np.float64).reshape(4, 4)

    def reset(self) -> None:
        """Forget the window, the pending frames and the previous states (a gap in the stream)."""
        self.stream.reset()
        self._history.clear()
        self.reset_window()

    def reset_window(self) -> None:
        """Forget the frames only (the camera was lost); the states go on."""
        self.core.reset()
        self._pending.clear()
        self._window_ns.clear()
        self._newest_frame_ns = None
        self.frame_distance = None

    # -- frames ---------------------------------------------------------------------------
    def zoom_center(self, frame_ns: int) -> tuple[float, float] | None:
        """Tool tip in source pixels for a frame stamped ``frame_ns`` (None: the image centre).

        Raises:
            ModelError: The pipeline zooms towards the tool tip but the camera calibration is
                unknown, or no state at or before the frame has arrived yet.

        """
        if not self.needs_camera:
            return None
        if self.camera_k is None or self.t_base_camera is None:
            raise ModelError(f'{self.source}: the image pipeline zooms towards the tool tip '
                             f'(zoom {self.visual.zoom}) and needs the camera calibration, not known yet')
        before = [h for h in self._history if h[0] <= frame_ns]
        if not before:
            raise ModelError('no state at or before the frame yet, for the tool-tip zoom')
        uv = project_point(self.camera_k, self.t_base_camera, before[-1][2])
        return float(uv[0]), float(uv[1])

    def encode_frame(self, image: np.ndarray, center: tuple[float, float] | None) -> torch.Tensor:
        """Preprocess and encode one RGB frame (H, W, 3) uint8; safe on a worker thread.

        Raises:
            ModelError: An image that is not H x W x 3 uint8, or a model without encoder.

        """
        try:
            frame = preprocess_image(image, self.visual, center)
        except ValueError as exc:
            raise ModelError(str(exc)) from None
        return self.core.encode(frame)

    def add_frame(self, frame_ns: int, feature: torch.Tensor) -> bool:
        """Add an encoded frame; it takes the first state at or after ``frame_ns``.

        Returns False (and counts it) for a frame older than the window's newest or than the
        kept states.
        """
        if self._newest_frame_ns is not None and frame_ns <= self._newest_frame_ns:
            self.counts['frames_out_of_order'] += 1
            return False
        if self._history and frame_ns < self._history[0][0]:
            self.counts['frames_too_late'] += 1
            return False
        self._newest_frame_ns = frame_ns
        distance = self.ood.feature_distance(feature.float().cpu().numpy().reshape(-1))
        self.frame_distance = None if distance is None else float(distance)
        paired = next((h for h in self._history if h[0] >= frame_ns), None)
        if paired is not None:
            self._push(frame_ns, feature, paired[1])
        else:
            self._pending.append((frame_ns, feature))
            while len(self._pending) > PENDING:
                self._pending.popleft()
        return True

    # -- states ---------------------------------------------------------------------------
    def update_state(self, stamp_ns: int, state26: np.ndarray) -> None:
        """Take one state: generalize, normalize, occlude; pair the frames waiting for it.

        Raises:
            ModelError: On a wrong state size, non-finite values or a stamp not after the
                previous one.

        """
        state = np.asarray(state26, dtype=np.float64)
        if state.shape != (26,):
            raise ModelError(f'state must have 26 values (paper Eq. 1), got shape {list(state.shape)}')
        if not np.isfinite(state).all():
            raise ModelError('state holds NaN or infinite values')
        try:
            generalized = self.stream.push(stamp_ns, state)
        except ValueError as exc:
            raise ModelError(f'state at {stamp_ns} ns: {exc}') from None
        normalized = self.stats.normalize_state(generalized)
        normalized[self.occluded] = 0.0
        self.state_fraction = float(self.ood.state_fraction(normalized))
        tensor = self.core.state_tensor(torch.from_numpy(normalized.astype(np.float32)))
        self._history.append((int(stamp_ns), tensor, generalized[POSITION].copy()))
        while self._pending and self._pending[0][0] <= stamp_ns:
            self._push(*self._pending.popleft(), tensor)

    def _push(self, frame_ns: int, feature: torch.Tensor, state: torch.Tensor) -> None:
        self.core.push(feature, state)
        self._window_ns.append(frame_ns)

    def estimate(self) -> np.ndarray | None:
        """The force (N, clamped) at the newest state; None before any state or until the window fills.

        Each estimate adds its measures to ``ood_tally``.
        """
        if not self._history:
            return None
        force = self.core.predict(self._history[-1][1])
        if force is None:
            return None
        bounded, clamped = self.ood.clamp(self.stats.denormalize_force(force.cpu().numpy()))
        self.ood_tally.add(np.asarray(self.state_fraction),
                           None if self.frame_distance is None else np.asarray(self.frame_distance), clamped)
        return bounded

    def step(self, stamp_ns: int, state26: np.ndarray, image: np.ndarray | None = None,
             image_ns: int | None = None) -> np.ndarray | None:
        """One state update, with the new camera frame (stamped ``image_ns``, default
        ``stamp_ns``) if one arrived since the last step: all of the above in one call.

        Raises:
            ModelError: On a bad state or image, or a tool-tip zoom without calibration.

        """
        frame_ns = stamp_ns if image_ns is None else image_ns
        if image is not None and self.uses_images and frame_ns < stamp_ns:
            self._add_image(frame_ns, image)
        self.update_state(stamp_ns, state26)
        if image is not None and self.uses_images and frame_ns >= stamp_ns:  # this state is its zoom's
            self._add_image(frame_ns, image)
        return self.estimate()

    def _add_image(self, frame_ns: int, image: np.ndarray) -> None:
        try:
            self.add_frame(frame_ns, self.encode_frame(image, self.zoom_center(frame_ns)))
        except ModelError as exc:
            raise ModelError(f'frame at {frame_ns} ns: {exc}') from None
