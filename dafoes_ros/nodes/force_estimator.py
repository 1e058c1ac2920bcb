"""``force_estimator``: camera frames + rig state -> the estimated tip force, and haptic feedback.

Loads ``checkpoint`` (:class:`~dafoes_ros.learning.inference.LiveForceEstimator`: weights
only, version checked; a missing or incompatible file stops the node with the loader's
:class:`~dafoes_ros.errors.ModelError`). Each ``sensor_msgs/Image`` on ``topics.image``
(rgb8 or bgr8, of ``image_width`` x ``image_height`` when those are set; not subscribed for a
state-only model) is kept until the next state; a frame replaced before any state took it is
counted ``frames_superseded``.
Each ``dafoes_msgs/RigState`` on ``topics.state`` steps the estimator with the kept frame,
if any, and publishes the force (N, forceps-tip frame ``frame_id``) on ``topics.force`` as a
``geometry_msgs/WrenchStamped`` stamped with the state's stamp: one per state once the
window of frames is full (before that ``warming_up``). States arriving while the last frame
is older than ``frame_timeout_s`` (camera lost) publish nothing (``stale_frames``) and restart
the window. A bad frame or state is dropped, counted and logged (at most once per second
per kind), never silently used.

With ``feedback_enabled`` each estimate also goes through
:class:`~dafoes_ros.core.haptic_feedback.HapticFeedback` (parameters ``feedback.*``) and the
force to render is published on ``topics.feedback`` (haptic device frame
``feedback_frame_id``); every ``watchdog_period_s`` a zero is published while the estimate
is stale. Counters, inference latency (wall clock, ms) and the feedback limits go to
``/diagnostics``.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from dafoes_ros.core.haptic_feedback import HapticFeedback, HapticFeedbackConfig
from dafoes_ros.core.kinematics import as_se3
from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.errors import DafoesError, ModelError, ParameterError
from dafoes_ros.formats.scene import rig_state_vector
from dafoes_ros.learning.inference import LiveForceEstimator
from dafoes_ros.msgs import ns_to_stamp, stamp_to_ns
from dafoes_ros.nodes import topics
from dafoes_ros.nodes.device_node import require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext, Publisher
from dafoes_ros.recording.frames import image_pixels

WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
#: Encodings the node takes (the models see RGB).
COLOUR_ENCODINGS = ('rgb8', 'bgr8')
#: Seconds between two log lines about the same kind of bad input.
LOG_INTERVAL_S = 1.0
DEVICES = ('auto', 'cpu', 'cuda')


class ImageError(ModelError):
    """A camera frame the model cannot take (encoding, size, layout)."""


@dataclass
class ForceEstimatorTopics:
    """Topic names of ``force_estimator`` (parameters ``topics.*``)."""

    image: str = topics.CAMERA_IMAGE
    state: str = topics.RIG_STATE
    force: str = topics.FORCE_ESTIMATED
    feedback: str = topics.HAPTIC_FEEDBACK
    diagnostics: str = topics.DIAGNOSTICS


@dataclass
class ForceEstimatorConfig:
    """Parameters of ``force_estimator``."""

    checkpoint: str = ''
    device: str = 'auto'
    #: torch intra-op threads on the CPU. 1: a step of a small model costs ~0.5 ms of CPU; with
    #: more, OpenMP's idle workers spin between the 5 ms state updates (measured here: 6 ms of
    #: CPU per step with 2 threads). 0: torch's default (one per core).
    cpu_threads: int = 1
    frame_id: str = 'forceps_tip'
    image_width: int = 0
    image_height: int = 0
    frame_timeout_s: float = 0.2
    feedback_enabled: bool = False
    feedback_frame_id: str = 'touch_x_base'
    watchdog_period_s: float = 0.01
    diagnostics_period_s: float = 1.0
    topics: ForceEstimatorTopics = field(default_factory=ForceEstimatorTopics)
    feedback: HapticFeedbackConfig = field(default_factory=HapticFeedbackConfig)


def select_device(node: str, device: str) -> str:
    """``auto`` -> ``cuda`` when available, else ``cpu``; refuse ``cuda`` without a GPU.

    Raises:
        ParameterError: Naming the node and the parameter.

    """
    if device not in DEVICES:
        raise ParameterError(f'node {node!r}: parameter device must be one of {DEVICES}, got {device!r}')
    if device == 'auto':
        return 'cuda' if torch.cuda.is_available() else 'cpu'
    if device == 'cuda' and not torch.cuda.is_available():
        raise ParameterError(f"node {node!r}: parameter device is 'cuda' but no CUDA device is available")
    return device


def rgb_frame(msg: Any, where: str, width: int = 0, height: int = 0) -> np.ndarray:
    """The pixels of a ``sensor_msgs/Image`` as an (H, W, 3) uint8 RGB array.

    ``width`` and ``height`` (0: any) are the size the node expects.

    Raises:
        ImageError: Another encoding than rgb8/bgr8, the wrong size, or a short buffer.

    """
    encoding = str(msg.encoding).lower()
    if encoding not in COLOUR_ENCODINGS:
        raise ImageError(f'{where}: encoding {msg.encoding!r} not supported (expected {COLOUR_ENCODINGS})')
    if (width and msg.width != width) or (height and msg.height != height):
        expected = f'{width or "any"}x{height or "any"}'
        raise ImageError(f'{where}: image is {msg.width}x{msg.height}, expected {expected}')
    try:
        pixels, _ = image_pixels(msg, where)
    except DafoesError as exc:
        raise ImageError(str(exc)) from None
    return pixels if encoding == 'rgb8' else np.ascontiguousarray(pixels[..., ::-1])


class ForceEstimator(Node):
    """The live force estimation node (see the module docstring)."""

    NAME = 'force_estimator'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(ForceEstimatorConfig)
        require_positive(
            ctx,
            frame_timeout_s=cfg.frame_timeout_s,
            watchdog_period_s=cfg.watchdog_period_s,
            diagnostics_period_s=cfg.diagnostics_period_s,
        )
        if cfg.image_width < 0 or cfg.image_height < 0:
            raise ParameterError(f'node {ctx.name!r}: parameters image_width, image_height must be >= 0')
        if not cfg.checkpoint:
            raise ParameterError(f'node {ctx.name!r}: parameter checkpoint (a .pt file) is required')
        self.device = select_device(ctx.name, cfg.device)
        if cfg.cpu_threads < 0:
            raise ParameterError(
                f'node {ctx.name!r}: parameter cpu_threads must be >= 0, got {cfg.cpu_threads}'
            )
        if cfg.cpu_threads:
            torch.set_num_threads(cfg.cpu_threads)
        try:
            self.estimator = LiveForceEstimator.from_file(cfg.checkpoint, device=self.device)
        except ModelError as exc:
            raise ModelError(f'node {ctx.name!r}: parameter checkpoint: {exc}') from None
        self.counts: Counter[str] = Counter()
        self.latency_ms: list[float] = []
        self._frame: np.ndarray | None = None
        self._frame_ns: int | None = None
        self._last_error = ''
        self._last_log_ns: dict[str, int] = {}
        names = cfg.topics
        self._force_pub = ctx.create_publisher(WRENCH_TYPE, names.force)
        self.feedback = HapticFeedback(cfg.feedback)
        self._feedback_pub: Publisher | None = None
        if cfg.feedback_enabled:
            self._feedback_pub = pub = ctx.create_publisher(WRENCH_TYPE, names.feedback, depth=1)
            ctx.create_timer(cfg.watchdog_period_s, lambda: self._watchdog(pub))
        self._diag_pub = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', names.diagnostics)
        if self.estimator.uses_images:
            ctx.create_subscription('sensor_msgs/msg/Image', names.image, self._on_image, depth=1)
        ctx.create_subscription('dafoes_msgs/msg/RigState', names.state, self._on_state)
        ctx.create_timer(cfg.diagnostics_period_s, self.publish_diagnostics)
        ctx.logger.info('%s: %s model from %s on %s, feedback %s', ctx.name, self.estimator.model.config.name,
                        cfg.checkpoint, self.device, 'on' if cfg.feedback_enabled else 'off')

    # -- inputs ------------------------------------------------------------------------
    def _on_image(self, msg: Any) -> None:
        self.counts['frames_received'] += 1
        try:
            cfg = self.config
            frame = rgb_frame(msg, cfg.topics.image, cfg.image_width, cfg.image_height)
        except ImageError as exc:
            self._reject('bad_frames', exc)
            return
        if self._frame is not None:
            self.counts['frames_superseded'] += 1
        self._frame = frame
        self._frame_ns = self.ctx.now_ns()

    def _on_state(self, msg: Any) -> None:
        self.counts['states_received'] += 1
        now = self.ctx.now_ns()
        if self.estimator.uses_images and self._frame_too_old(now):
            self.counts['stale_frames' if self._frame_ns is not None else 'no_frames'] += 1
            self.estimator.reset()
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        state = rig_state_vector(msg)
        frame, self._frame = self._frame, None
        start = time.perf_counter()
        try:
            force = self.estimator.step(stamp_ns, state, frame)
        except ModelError as exc:
            self.estimator.reset()
            self._reject('bad_states', ModelError(f'{self.config.topics.state}: {exc}'))
            return
        self.latency_ms.append((time.perf_counter() - start) * 1e3)
        if force is None:
            self.counts['warming_up'] += 1
            return
        self._publish(self._force_pub, msg.header.stamp, self.config.frame_id, force)
        self.counts['estimates'] += 1
        if self._feedback_pub is not None:
            command = self.feedback.update(now, stamp_ns, force, as_se3(state[:7], 'robot_pose').rotation)
            self._publish(self._feedback_pub, msg.header.stamp, self.config.feedback_frame_id, command.force)

    def _frame_too_old(self, now_ns: int) -> bool:
        return self._frame_ns is None or now_ns - self._frame_ns > self.config.frame_timeout_s * 1e9

    def _watchdog(self, publisher: Publisher) -> None:
        now = self.ctx.now_ns()
        command = self.feedback.watchdog(now)
        if command is not None:
            self._publish(publisher, ns_to_stamp(now), self.config.feedback_frame_id, command.force)

    # -- outputs -----------------------------------------------------------------------
    def _publish(self, publisher: Publisher, stamp: Any, frame_id: str, force: Any) -> None:
        msg = self.ctx.msg(WRENCH_TYPE)
        msg.header.stamp = stamp
        msg.header.frame_id = frame_id
        f = msg.wrench.force
        f.x, f.y, f.z = (float(v) for v in force)
        publisher.publish(msg)

    def _reject(self, kind: str, exc: Exception) -> None:
        self.counts[kind] += 1
        self._last_error = str(exc)
        now = self.ctx.now_ns()
        last = self._last_log_ns.get(kind)
        if last is None or now - last >= LOG_INTERVAL_S * 1e9:
            self._last_log_ns[kind] = now
            self.ctx.logger.error('%s (%d %s so far)', exc, self.counts[kind], kind)

    def diagnostics_values(self) -> dict[str, object]:
        """Counters, feedback limits and inference latency since the last report."""
        c = self.counts
        values: dict[str, object] = dict(c)
        values['states_dropped'] = c['bad_states'] + c['stale_frames'] + c['no_frames']
        values['frames_dropped'] = c['bad_frames'] + c['frames_superseded']
        if self._feedback_pub is not None:
            values.update({f'feedback_{k}': v for k, v in self.feedback.counts.items()})
        if self.latency_ms:
            values['latency_ms_mean'] = f'{np.mean(self.latency_ms):.3f}'
            values['latency_ms_max'] = f'{np.max(self.latency_ms):.3f}'
        if self._last_error:
            values['last_error'] = self._last_error
        return values

    def publish_diagnostics(self) -> None:
        """Publish the counters on ``/diagnostics``: WARN while no estimate, ERROR after bad input."""
        values = self.diagnostics_values()
        self.latency_ms.clear()
        if self._last_error:
            level, text = Level.ERROR, self._last_error
        elif not self.counts['estimates']:
            level, text = Level.WARN, 'no estimate yet'
        else:
            level, text = Level.OK, 'estimating'
        self._last_error = ''
        status = diagnostic_status(self.ctx.name, level, text, values, msg=self.ctx.msg)
        self._diag_pub.publish(diagnostic_array(self.ctx.now_ns(), [status], msg=self.ctx.msg))


main = ros_main(ForceEstimator)
