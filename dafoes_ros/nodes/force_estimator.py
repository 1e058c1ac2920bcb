"""``force_estimator``: camera frames + rig state -> the estimated tip force, and haptic feedback.

Loads ``checkpoint`` (:class:`~dafoes_ros.learning.inference.LiveForceEstimator`: weights
only, version checked; a missing or incompatible file stops the node with the loader's
:class:`~dafoes_ros.errors.ModelError`) and applies its training pipeline exactly (see
there: the state generalization and occlusion, the visual pipeline, the pairing of frames
and states).

Frames (``sensor_msgs/Image`` on ``topics.image``, rgb8 or bgr8, of ``image_width`` x
``image_height`` when those are set; not subscribed for a state-only model) never wait on
the state path: ``encoder: thread`` encodes them on a worker thread, newest frame wins (a
frame replaced before its turn is counted ``frames_superseded``); ``encoder: process`` does the
same in a worker process of its own (its own GIL; it builds the backend the node chose, with
``cpu_threads`` threads, niceness ``encoder_nice`` and CPUs ``encoder_cpus``): a worker that dies
is reported (``encoder_exits``, ``encoder_exit_code``, log) and started again with the next frame,
at most ``encoder_restarts`` times without a frame encoded in between; while it is not running no
estimate is published (``encoder_down``) and the status is ERROR; ``encoder: inline``
encodes them in the frame callback and releases each ``encoder_latency_ms`` after it
arrived on the host clock (deterministic on the in-process host's simulated clock).

Each ``dafoes_msgs/RigState`` on ``topics.state`` takes the frames encoded so far and
publishes the force (N, forceps-tip frame ``frame_id``) on ``topics.force`` as a
``geometry_msgs/WrenchStamped`` stamped with the state's stamp: one per state once the
window of frames is full (before that ``warming_up``). States arriving while the last frame
is older than ``frame_timeout_s`` (camera lost) publish nothing (``stale_frames``) and restart
the window. A bad frame or state is dropped, counted and logged (at most once per second
per kind), never silently used.

With ``mapping`` (a topic mapping file, ``config/mappings/``; layout ``rig``) the node reads another
rig's standard topics instead: the state is assembled from the mapping's sources (``JointState``
by name or index, TF chains with the static transforms, ...) exactly as ``dafoes bag2dataset``
assembles it from that mapping (:class:`~dafoes_ros.recording.mapped_state.MappedStateStream`:
a row once every source has a sample at or after its stamp), the frames are the mapping's
``Image`` or ``CompressedImage``, and the mapping's camera info, static transforms and
``extrinsics.base`` / ``extrinsics.camera`` replace ``topics.camera_info``, ``topics.tf_static``
and ``base_frame``. Messages with bad data are left out and counted (``states_left_out``).

A checkpoint whose pipeline zooms towards the tool tip needs the camera calibration: the
intrinsics from ``topics.camera_info`` and the pose ``base_frame`` -> the camera's frame
from ``topics.tf_static`` (latched, as the camera node publishes it); without both after
``calibration_timeout_s`` the node stops with a clear error.

With ``feedback_enabled`` each estimate (zero when its input lies outside the training data)
also goes through
:class:`~dafoes_ros.core.haptic_feedback.HapticFeedback` (parameters ``feedback.*``) and the
force to render is published on ``topics.feedback`` (haptic device frame
``feedback_frame_id``); every ``watchdog_period_s`` a zero is published while the estimate
is stale. The dead band is the checkpoint's own, ``feedback.scale`` times its measured
out-of-contact noise (``dafoes evaluate --store-dead-band``), unless
``feedback_dead_band_from_checkpoint`` is false or the checkpoint carries none: then
``feedback.dead_band_n`` (``/diagnostics``: ``feedback_dead_band_N``). Counters, the
state-callback time, the encoder time, the age of the newest frame used, the
frame-to-estimate latency and the spacing of the frames in the window (ms; wall clock for the
first two, host clock for the others) and the feedback limits go to ``/diagnostics``. A window
spacing above the camera's period means superseded frames: a recurrent model then sees its
frames further apart than in training. An estimate whose window's frames are on average more
than ``max_window_spacing_ms`` apart counts as ``window_stretched``: the feedback renders zero
for it (as for an input outside the training data), and the status is WARN while more than
10 % of the estimates since the last report were.

Every estimate is clamped to 1.5 times the training label range about its centre and measured
against the training data (:mod:`dafoes_ros.learning.inference.ood`); ``/diagnostics`` carries
``estimates_clamped``, the clamp bounds (``clamp_low_N``, ``clamp_high_N``), the newest state's
``ood_state_fraction`` (share of state slots beyond 4 training std), the newest frame's
``ood_image_distance`` (in training 99th percentiles; absent for a checkpoint without feature
statistics) and ``ood_outside`` (estimates outside the training data so far); the status is
WARN while more than 10 % of the estimates since the last report were outside.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dafoes_ros.core.haptic_feedback import HapticFeedback, HapticFeedbackConfig, rendered_dead_band
from dafoes_ros.core.kinematics import as_se3
from dafoes_ros.core.kinematics.static_tree import StaticTree, add_transforms, static_transform
from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.errors import DafoesError, ModelError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.formats.scene import rig_state_vector
from dafoes_ros.learning.constants import BACKENDS
from dafoes_ros.learning.inference import LiveForceEstimator
from dafoes_ros.learning.inference.frame_encoder import ENCODERS, InlineEncoder, ThreadedEncoder
from dafoes_ros.learning.inference.ood import FAR_SHARE
from dafoes_ros.learning.inference.ood import outside as is_outside
from dafoes_ros.learning.inference.process_encoder import EncoderProcessError, ProcessEncoder, WorkerSpec
from dafoes_ros.msgs import ns_to_stamp, stamp_to_ns
from dafoes_ros.nodes.device_node import require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext, Publisher
from dafoes_ros.recording.frames import compressed_rgb, image_pixels
from dafoes_ros.recording.mapped_state import MappedStateStream
from dafoes_ros.recording.mapping import IMAGE_TYPES, MappingError, load_mapping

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
    camera_info: str = topics.CAMERA_INFO
    tf_static: str = topics.TF_STATIC


@dataclass
class ForceEstimatorConfig:
    """Parameters of ``force_estimator``."""

    checkpoint: str = ''
    #: A topic mapping file of another rig ('': the rig's own RigState and camera topics).
    mapping: str = ''
    device: str = 'auto'
    #: torch intra-op threads on the CPU. 1: a step of a small model costs ~0.5 ms of CPU; with
    #: more, OpenMP's idle workers spin between the 5 ms state updates (measured here: 6 ms of
    #: CPU per step with 2 threads). 0: torch's default (one per core).
    cpu_threads: int = 1
    #: Intra-op threads of the frame encoder (torch in the worker, onnxruntime or OpenVINO), apart
    #: from the state path's ``cpu_threads``; 0: ``cpu_threads``. An encoder that is given cores
    #: of its own (``encoder_cpus``) can use them all while the state path stays on one thread.
    encoder_threads: int = 0
    #: 'thread' (a worker thread, newest frame wins), 'process' (a worker process, newest frame
    #: wins) or 'inline' (in the frame callback).
    encoder: str = 'thread'
    #: process only: added to the worker's niceness; the CPUs it may run on (empty: the node's).
    encoder_nice: int = 0
    encoder_cpus: tuple[int, ...] = ()
    #: process only: a worker that died is started again this many times without a frame
    #: encoded in between; then frames are no longer encoded and no estimate is published.
    encoder_restarts: int = 3
    #: inline only: the encoder's modelled time, after which a frame's feature is released.
    encoder_latency_ms: float = 0.0
    #: The encoder's dtype: 'auto' (what the device runs natively: bfloat16 with AVX512-BF16 /
    #: AMX or on CUDA, else float32), 'measure' (the fastest in a short start-up measurement),
    #: or forced: 'float32', 'bfloat16', 'float16'.
    precision: str = 'auto'
    #: Channels-last encoder layout: 'auto' (for a convolutional encoder in 16 bits), 'true', 'false'.
    channels_last: str = 'auto'
    #: What runs the frame encoder: 'torch', 'onnxruntime', 'openvino' (an ONNX export on the CPU,
    #: ``cpu_threads`` intra-op threads), or 'auto' (the fastest that matches torch, measured once).
    backend: str = 'auto'
    #: Use (with auto: consider) the encoder's int8 model, where ``dafoes evaluate --int8`` qualified it.
    int8: bool = False
    frame_id: str = 'forceps_tip'
    image_width: int = 0
    image_height: int = 0
    frame_timeout_s: float = 0.2
    #: An estimate whose window's frames are on average further apart than this (ms) is
    #: ``window_stretched``: outside what a recurrent model learnt from the 30 Hz camera, so the
    #: feedback renders zero for it. 0: no limit.
    max_window_spacing_ms: float = 50.0
    #: The robot base frame the camera pose is looked up in (tool-tip zoom).
    base_frame: str = 'elfin_base_link'
    calibration_timeout_s: float = 5.0
    feedback_enabled: bool = False
    feedback_frame_id: str = 'touch_x_base'
    #: The feedback dead band from the checkpoint's measured out-of-contact noise, where it has one.
    feedback_dead_band_from_checkpoint: bool = True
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
    """The pixels of a ``sensor_msgs/Image`` or ``CompressedImage`` as an (H, W, 3) uint8 RGB array.

    ``width`` and ``height`` (0: any) are the size the node expects.

    Raises:
        ImageError: An Image in another encoding than rgb8/bgr8, the wrong size, a short
            buffer, or compressed data that does not decode.

    """
    compressed = not hasattr(msg, 'encoding')
    encoding = '' if compressed else str(msg.encoding).lower()
    if not compressed and encoding not in COLOUR_ENCODINGS:
        raise ImageError(f'{where}: encoding {msg.encoding!r} not supported (expected {COLOUR_ENCODINGS})')
    try:
        pixels = compressed_rgb(msg, where) if compressed else image_pixels(msg, where)[0]
    except DafoesError as exc:
        raise ImageError(str(exc)) from None
    rows, cols = pixels.shape[:2]
    if (width and cols != width) or (height and rows != height):
        expected = f'{width or "any"}x{height or "any"}'
        raise ImageError(f'{where}: image is {cols}x{rows}, expected {expected}')
    return pixels if encoding != 'bgr8' else np.ascontiguousarray(pixels[..., ::-1])


class Timings:
    """Samples (ms) of the quantities reported on ``/diagnostics``, cleared at each report.

    ``history`` (off unless set to a dict, e.g. by a replay) keeps every sample.
    """

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = {}
        self.history: dict[str, list[float]] | None = None

    def add(self, name: str, value_ms: float) -> None:
        """One sample of ``name``."""
        self.samples.setdefault(name, []).append(value_ms)
        if self.history is not None:
            self.history.setdefault(name, []).append(value_ms)

    def report(self) -> dict[str, str]:
        """``<name>_mean``, ``_p99`` and ``_max`` of each quantity since the last report."""
        out: dict[str, str] = {}
        for name, values in self.samples.items():
            if values:
                out[f'{name}_mean'] = f'{np.mean(values):.3f}'
                out[f'{name}_p99'] = f'{np.percentile(values, 99):.3f}'
                out[f'{name}_max'] = f'{np.max(values):.3f}'
        self.samples.clear()
        return out


class ForceEstimator(Node):
    """The live force estimation node (see the module docstring)."""

    NAME = 'force_estimator'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        cfg = ctx.declare_config(ForceEstimatorConfig)
        self.mapped = self._mapped_stream(ctx, cfg)
        if self.mapped is not None:
            m = self.mapped.mapping
            cfg = replace(cfg, base_frame=m.base_frame or cfg.base_frame,
                          topics=replace(cfg.topics, state=m.clock, image=m.image_topic,
                                         camera_info=m.info_topic, tf_static=m.tf_static_topic))
        self.config = cfg
        require_positive(
            ctx,
            frame_timeout_s=cfg.frame_timeout_s,
            watchdog_period_s=cfg.watchdog_period_s,
            diagnostics_period_s=cfg.diagnostics_period_s,
            calibration_timeout_s=cfg.calibration_timeout_s,
        )
        if cfg.image_width < 0 or cfg.image_height < 0:
            raise ParameterError(f'node {ctx.name!r}: parameters image_width, image_height must be >= 0')
        if not cfg.checkpoint:
            raise ParameterError(f'node {ctx.name!r}: parameter checkpoint (a .pt file) is required')
        if cfg.encoder not in ENCODERS:
            raise ParameterError(f'node {ctx.name!r}: parameter encoder must be one of {ENCODERS}, '
                                 f'got {cfg.encoder!r}')
        if cfg.backend not in BACKENDS:
            raise ParameterError(f'node {ctx.name!r}: parameter backend must be one of {BACKENDS}, '
                                 f'got {cfg.backend!r}')
        if cfg.encoder_latency_ms < 0:
            raise ParameterError(f'node {ctx.name!r}: parameter encoder_latency_ms must be >= 0')
        if not cfg.max_window_spacing_ms >= 0:
            raise ParameterError(f'node {ctx.name!r}: parameter max_window_spacing_ms must be >= 0 '
                                 f'(0: no limit), got {cfg.max_window_spacing_ms}')
        if cfg.encoder_restarts < 0:
            raise ParameterError(f'node {ctx.name!r}: parameter encoder_restarts must be >= 0')
        self.device = select_device(ctx.name, cfg.device)
        if cfg.cpu_threads < 0:
            raise ParameterError(
                f'node {ctx.name!r}: parameter cpu_threads must be >= 0, got {cfg.cpu_threads}'
            )
        if cfg.encoder_threads < 0:
            raise ParameterError(
                f'node {ctx.name!r}: parameter encoder_threads must be >= 0, got {cfg.encoder_threads}'
            )
        if cfg.cpu_threads:
            torch.set_num_threads(cfg.cpu_threads)
        self.encoder_threads = encoder_threads = cfg.encoder_threads or cfg.cpu_threads
        try:
            self.estimator = LiveForceEstimator.from_file(cfg.checkpoint, device=self.device,
                                                          precision=cfg.precision,
                                                          channels_last=cfg.channels_last,
                                                          backend=cfg.backend, int8=cfg.int8,
                                                          threads=encoder_threads)
        except ModelError as exc:
            raise ModelError(f'node {ctx.name!r}: parameter checkpoint: {exc}') from None
        self.counts: Counter[str] = Counter()
        self.timings = Timings()
        self._frame_ns: int | None = None
        self._first_use: list[int] = []
        self._last_error = ''
        self._last_log_ns: dict[str, int] = {}
        self._reported: dict[str, tuple[int, int]] = {}  # (samples, hits) at the last report, by kind
        names = cfg.topics
        self._force_pub = ctx.create_publisher(WRENCH_TYPE, names.force)
        if cfg.feedback_dead_band_from_checkpoint:
            band = rendered_dead_band(cfg.feedback, self.estimator.out_of_contact_noise_n)
            cfg = self.config = replace(cfg, feedback=replace(cfg.feedback, dead_band_n=band))
        self.feedback = HapticFeedback(cfg.feedback)
        self._feedback_pub: Publisher | None = None
        if cfg.feedback_enabled:
            self._feedback_pub = pub = ctx.create_publisher(WRENCH_TYPE, names.feedback, depth=1)
            ctx.create_timer(cfg.watchdog_period_s, lambda: self._watchdog(pub))
        self._diag_pub = ctx.create_publisher('diagnostic_msgs/msg/DiagnosticArray', names.diagnostics)
        self.encoder: InlineEncoder | ThreadedEncoder | ProcessEncoder
        if cfg.encoder == 'process' and self.estimator.uses_images:
            spec = WorkerSpec.resolved(cfg.checkpoint, self.estimator.backend, device=self.device,
                                       threads=encoder_threads, nice=cfg.encoder_nice, cpus=cfg.encoder_cpus)
            try:
                self.encoder = ProcessEncoder(spec, restarts=cfg.encoder_restarts)
            except ModelError as exc:
                raise ModelError(f'node {ctx.name!r}: parameter encoder: {exc}') from None
        elif cfg.encoder == 'thread':
            self.encoder = ThreadedEncoder(self.estimator.encode_frame, self.device, threads=encoder_threads)
        else:
            self.encoder = InlineEncoder(self.estimator.encode_frame, round(cfg.encoder_latency_ms * 1e6))
        ctx.add_on_shutdown(self.encoder.close)
        self._static: StaticTree = {}
        self._camera_info: tuple[np.ndarray, str] | None = None
        types = self.mapped.mapping.live_types() if self.mapped is not None else {}
        if self.estimator.needs_camera:
            ctx.create_subscription('sensor_msgs/msg/CameraInfo', names.camera_info, self._on_camera_info,
                                    depth=1)
            self._calibration_timer = ctx.create_timer(cfg.calibration_timeout_s, self._check_calibration)
        if self.estimator.needs_camera or self.mapped is not None:
            ctx.create_subscription('tf2_msgs/msg/TFMessage', names.tf_static, self._on_tf_static,
                                    latched=True)
        if self.estimator.uses_images:
            ctx.create_subscription(types.pop(names.image, IMAGE_TYPES[0]), names.image, self._on_image,
                                    depth=1)
        types.pop(names.image, None)
        for topic, msgtype in types.items():
            ctx.create_subscription(msgtype, topic, partial(self._on_mapped, topic))
        if self.mapped is None:
            ctx.create_subscription('dafoes_msgs/msg/RigState', names.state, self._on_state)
        ctx.create_timer(cfg.diagnostics_period_s, self.publish_diagnostics)
        ctx.logger.info('%s: %s model from %s on %s, encoder %s in %s, feedback %s', ctx.name,
                        self.estimator.model.config.name, cfg.checkpoint, self.device, cfg.encoder,
                        self.estimator.backend,
                        f'on (dead band {cfg.feedback.dead_band_n:.3f} N)' if cfg.feedback_enabled else 'off')
        if self.estimator.ood_note:
            ctx.logger.info('%s: %s', ctx.name, self.estimator.ood_note)

    @staticmethod
    def _mapped_stream(ctx: NodeContext, cfg: ForceEstimatorConfig) -> MappedStateStream | None:
        """The state assembled from the mapping's topics (None without a mapping).

        Raises:
            ParameterError: A mapping that cannot be read, or whose state is not the rig's
                26 values assembled from sources.

        """
        if not cfg.mapping:
            return None
        try:
            mapping = load_mapping(Path(cfg.mapping))
            if mapping.layout != 'rig' or mapping.native:
                raise MappingError(f'{mapping.source}: the live estimator takes a state of layout rig '
                                   'assembled from sources (for the RigState, leave mapping empty)')
            mapping.live_types()
        except MappingError as exc:
            raise ParameterError(f'node {ctx.name!r}: parameter mapping: {exc}') from None
        return MappedStateStream(mapping, f'node {ctx.name!r}')

    # -- calibration ---------------------------------------------------------------------
    def _on_camera_info(self, msg: Any) -> None:
        camera = self.mapped.mapping.camera_frame if self.mapped is not None else ''
        self._camera_info = (np.asarray(msg.k, dtype=np.float64).reshape(3, 3),
                             camera or str(msg.header.frame_id))
        self._calibrate()

    def _on_tf_static(self, msg: Any) -> None:
        if self.mapped is not None:
            self._on_mapped(self.config.topics.tf_static, msg)
        if self.estimator.needs_camera:
            add_transforms(self._static, msg.transforms)
            self._calibrate()

    def _calibrate(self) -> None:
        if self._camera_info is None or not self._static:
            return
        k, camera = self._camera_info
        try:
            t = static_transform(self._static, self.config.base_frame, camera)
        except DafoesError as exc:
            self._reject('bad_calibration', ModelError(f'{self.config.topics.tf_static}: {exc}'))
            return
        known = self.estimator.t_base_camera
        if t is not None and (known is None or not np.array_equal(t, known)):
            self.estimator.set_camera(k, t)
            self.ctx.logger.info('%s: camera calibration %s -> %s received: tool-tip zoom on', self.ctx.name,
                                 self.config.base_frame, camera)

    def _check_calibration(self) -> None:
        self._calibration_timer.cancel()
        if self.estimator.camera_k is not None:
            return
        cfg = self.config
        missing = [f'the intrinsics on {cfg.topics.camera_info}'] if self._camera_info is None else []
        if self._camera_info is None or not self._static:
            missing.append(f'the static transforms on {cfg.topics.tf_static}')
        else:
            missing.append(f'a static transform {cfg.base_frame} -> {self._camera_info[1]} on '
                           f'{cfg.topics.tf_static} (it has {sorted(self._static)})')
        raise ModelError(
            f'node {self.ctx.name!r}: checkpoint {cfg.checkpoint} zooms towards the tool tip '
            f'(image_pipeline zoom {self.estimator.visual.zoom}, zoom_center tool_tip) and needs the camera '
            f'calibration; after calibration_timeout_s = {cfg.calibration_timeout_s} s it has not received '
            + ' nor '.join(missing)
        )

    # -- inputs ------------------------------------------------------------------------
    def _on_image(self, msg: Any) -> None:
        self.counts['frames_received'] += 1
        now = self.ctx.now_ns()
        cfg = self.config
        try:
            frame = rgb_frame(msg, cfg.topics.image, cfg.image_width, cfg.image_height)
        except ImageError as exc:
            self._reject('bad_frames', exc)
            return
        frame_ns = stamp_to_ns(msg.header.stamp) or now
        try:
            center = self.estimator.zoom_center(frame_ns)
        except ModelError as exc:
            kind = 'frames_uncalibrated' if self.estimator.camera_k is None else 'frames_before_state'
            self._reject(kind, ModelError(f'{cfg.topics.image} frame at {frame_ns} ns: {exc}'))
            return
        self._frame_ns = now
        self.counts['frames_accepted'] += 1
        self.encoder.submit(frame, center, frame_ns, now)

    def _on_mapped(self, topic: str, msg: Any) -> None:
        """A message of a mapped topic: estimate at each state row it completes."""
        assert self.mapped is not None
        try:
            rows = self.mapped.add(topic, msg, self.ctx.now_ns())
        except MappingError as exc:
            self._reject('bad_states', ModelError(f'{topic}: {exc}'))
            return
        for stamp_ns, state in rows:
            self._estimate_at(stamp_ns, state)

    def _on_state(self, msg: Any) -> None:
        self._estimate_at(stamp_to_ns(msg.header.stamp), rig_state_vector(msg))

    def _estimate_at(self, stamp_ns: int, state: np.ndarray) -> None:
        """One state (26 values, stamped): the estimate from the frames encoded so far."""
        start = time.perf_counter()
        self.counts['states_received'] += 1
        now = self.ctx.now_ns()
        down = self.estimator.uses_images and not self.encoder.available
        stale = down or (self.estimator.uses_images and self._frame_too_old(now))
        if stale:
            kind = 'stale_frames' if self._frame_ns is not None else 'no_frames'
            self.counts['encoder_down' if down else kind] += 1
            self._take_frames(now, add=False)
            self.estimator.reset_window()
            self._first_use.clear()
        else:
            self._take_frames(now)
        try:
            self.estimator.update_state(stamp_ns, state)
            force = None if stale else self.estimator.estimate()
        except ModelError as exc:
            self.estimator.reset()
            self._reject('bad_states', ModelError(f'{self.config.topics.state}: {exc}'))
            return
        if stale:
            return
        if force is None:
            self.counts['warming_up'] += 1
            self._first_use.clear()  # frames filling the window: no estimate to measure them by
            self.timings.add('state_callback_ms', (time.perf_counter() - start) * 1e3)
            return
        stamp = ns_to_stamp(stamp_ns)
        self._publish(self._force_pub, stamp, self.config.frame_id, force)
        self.counts['estimates'] += 1
        stretched = self._window_stretched()
        self.counts['window_stretched'] += stretched
        if self._feedback_pub is not None:
            tip = as_se3(state[:7], 'robot_pose').rotation
            command = self.feedback.update(now, stamp_ns, force, tip, outside=stretched or self._outside())
            self._publish(self._feedback_pub, stamp, self.config.feedback_frame_id, command.force)
        self.timings.add('state_callback_ms', (time.perf_counter() - start) * 1e3)
        newest = self.estimator.newest_frame_ns
        if newest is not None:
            self.timings.add('frame_age_ms', (stamp_ns - newest) * 1e-6)
        for received_ns in self._first_use:
            self.timings.add('frame_to_estimate_ms', (now - received_ns) * 1e-6)
        self._first_use.clear()

    def _outside(self) -> bool:
        """Whether the newest estimate's state or frame lies outside the training data."""
        distance = self.estimator.frame_distance
        return bool(is_outside(np.asarray(self.estimator.state_fraction),
                               None if distance is None else np.asarray(distance)))

    def _window_stretched(self) -> bool:
        """Whether the window's frames are further apart than ``max_window_spacing_ms``."""
        spacing, limit = self.estimator.window_spacing_ms, self.config.max_window_spacing_ms
        return limit > 0 and spacing is not None and spacing > limit

    def _take_frames(self, now_ns: int, *, add: bool = True) -> None:
        """Add the frames encoded since the last state to the window (``add`` False: drop them);
        an exit of the encoder process is reported either way."""
        for done in self.encoder.take(now_ns):
            if isinstance(done.error, EncoderProcessError):
                self._reject('encoder_exits', done.error)
                continue
            if not add:
                continue
            if done.error is not None:
                where = f'{self.config.topics.image} frame at {done.frame_ns} ns'
                self._reject('bad_frames', ModelError(f'{where}: {done.error}'))
                continue
            self.timings.add('encode_ms', done.encode_ms)
            self.timings.add('encoder_wait_ms', done.wait_ms)
            assert done.feature is not None
            previous = self.estimator.newest_frame_ns  # None: the window restarts
            if self.estimator.add_frame(done.frame_ns, done.feature):
                self._first_use.append(done.received_ns)
                if previous is not None:  # wider than the camera's period: frames superseded
                    self.timings.add('window_spacing_ms', (done.frame_ns - previous) * 1e-6)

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
        """Counters, feedback limits and timings since the last report."""
        c = self.counts
        values: dict[str, object] = dict(c)
        values['frames_superseded'] = self.encoder.superseded
        values.update({k: v for k, v in self.estimator.counts.items() if v})
        values['states_dropped'] = c['bad_states'] + c['stale_frames'] + c['no_frames'] + c['encoder_down']
        if self.mapped is not None:
            values['states_left_out'] = sum(len(v) for v in self.mapped.bad.stamps.values())
            values.update({f'state_{k}': v for k, v in self.mapped.counts.items()})
            if self.mapped.chain_error:
                values['tf_chain'] = self.mapped.chain_error
        values['frames_dropped'] = (c['bad_frames'] + c['frames_uncalibrated'] + c['frames_before_state']
                                    + self.encoder.superseded + sum(self.estimator.counts.values()))
        ood, tally = self.estimator.ood, self.estimator.ood_tally
        values['estimates_clamped'] = tally.clamped
        values['clamp_low_N'] = ' '.join(f'{v:.3f}' for v in ood.force_low)
        values['clamp_high_N'] = ' '.join(f'{v:.3f}' for v in ood.force_high)
        values['ood_state_fraction'] = f'{self.estimator.state_fraction:.3f}'
        if self.estimator.frame_distance is not None:
            values['ood_image_distance'] = f'{self.estimator.frame_distance:.3f}'
        values['ood_outside'] = tally.outside
        values['window_stretched'] = c['window_stretched']
        values['encoder'] = self.config.encoder
        values['encoder_threads'] = self.encoder_threads
        if isinstance(self.encoder, ProcessEncoder):
            values.update(self.encoder.report())
        values['precision'] = self.estimator.precision.describe()
        values['backend'] = self.estimator.backend.describe()
        if self._feedback_pub is not None:
            values.update({f'feedback_{k}': v for k, v in self.feedback.counts.items()})
            values['feedback_dead_band_N'] = f'{self.config.feedback.dead_band_n:.4f}'
        values.update(self.timings.report())
        if self._last_error:
            values['last_error'] = self._last_error
        return values

    def _far_since_report(self, kind: str, samples: int, hits: int) -> bool:
        """Whether more than FAR_SHARE of the ``samples`` since the last report were ``hits``."""
        last_samples, last_hits = self._reported.get(kind, (0, 0))
        self._reported[kind] = (samples, hits)
        return samples > last_samples and hits - last_hits > FAR_SHARE * (samples - last_samples)

    def publish_diagnostics(self) -> None:
        """Publish the counters on ``/diagnostics``: WARN while no estimate, ERROR after bad input
        or while the frame encoder process is not running."""
        values = self.diagnostics_values()
        tally, c = self.estimator.ood_tally, self.counts
        far = self._far_since_report('outside', tally.samples, tally.outside)
        stretched = self._far_since_report('window_stretched', c['estimates'], c['window_stretched'])
        if self._last_error:
            level, text = Level.ERROR, self._last_error
        elif self.estimator.uses_images and not self.encoder.available:
            level, text = Level.ERROR, 'no frames encoded: the frame encoder process is not running'
        elif not self.counts['estimates']:
            level, text = Level.WARN, 'no estimate yet'
        elif far:
            level, text = Level.WARN, 'estimating outside the training data'
        elif stretched:
            level, text = Level.WARN, (f'frames further apart than {self.config.max_window_spacing_ms:g} ms '
                                       'in the window (superseded): no feedback from those estimates')
        else:
            level, text = Level.OK, 'estimating'
        self._last_error = ''
        status = diagnostic_status(self.ctx.name, level, text, values, msg=self.ctx.msg)
        self._diag_pub.publish(diagnostic_array(self.ctx.now_ns(), [status], msg=self.ctx.msg))


main = ros_main(ForceEstimator)
