"""``recorder``: writes the configured topics to a session bag (rosbag2 layout, MCAP default).

Subscriptions are raw: the CDR bytes go to the bag untouched, stamped with the host clock
at reception (as ``ros2 bag record`` does); the ``latched_topics`` among them (``/tf_static``:
the camera pose, published once) are subscribed transient-local. The bag is closed, with
``metadata.yaml``, when the host shuts the node down. Storage, splitting and crash behaviour:
:mod:`dafoes_ros.recording.bag_writer`.

The subscription callbacks only stamp and queue each message; a writer thread writes the
queue to the bag (:class:`~dafoes_ros.recording.bag_writer.QueuedWriter`), so a slow disk
never holds up the executor. Each topic's subscription and writer queue hold
``queue_seconds`` of its expected rate. Every loss the recorder can see is counted per topic
(the writer queue full: ``dropped``; the middleware or the host's queue losing messages
before delivery: ``lost``), logged (at most once per second), published on ``/diagnostics``
every ``diagnostics_period_s`` (WARN once anything was lost) and stored in the bag's
``custom_data`` at close (``recorder.dropped.<topic>``, ``recorder.lost.<topic>``, ...).
``/diagnostics`` also says how many publishers each topic's subscription is matched with
(``<topic>.publishers``, logged as it changes): a message published before its publisher
matched the recorder is never delivered (volatile durability, as for ``ros2 bag record``), so
a session whose first messages matter starts once every publisher is matched.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from dafoes_ros.devices.common import Level, diagnostic_array, diagnostic_status
from dafoes_ros.errors import BagError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.device_node import deterministic_host
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.recording.bag_writer import BagOptions, BagWriter, QueuedWriter, session_custom_data

#: Message type of each rig topic, used when ``types`` is left at its default.
TOPIC_TYPES: dict[str, str] = {
    topics.RIG_STATE: 'dafoes_msgs/msg/RigState',
    topics.FORCE_COMPENSATED: 'geometry_msgs/msg/WrenchStamped',
    topics.CAMERA_IMAGE: 'sensor_msgs/msg/Image',
    topics.CAMERA_INFO: 'sensor_msgs/msg/CameraInfo',
    topics.HAPTIC_STATE: 'dafoes_msgs/msg/HapticState',
    topics.HAPTIC_FEEDBACK: 'geometry_msgs/msg/WrenchStamped',
    topics.FORCEPS_STATE: 'dafoes_msgs/msg/ForcepsState',
    topics.FORCEPS_COMMAND: 'dafoes_msgs/msg/ForcepsCommand',
    topics.ROBOT_JOINT_STATES: 'sensor_msgs/msg/JointState',
    topics.ROBOT_SERVO_COMMAND: 'sensor_msgs/msg/JointState',
    topics.ROBOT_EE_POSE: 'geometry_msgs/msg/PoseStamped',
    topics.FT_RAW: 'geometry_msgs/msg/WrenchStamped',
    topics.FORCE_ESTIMATED: 'geometry_msgs/msg/WrenchStamped',
    topics.DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    topics.TF_STATIC: 'tf2_msgs/msg/TFMessage',
}

#: Expected rate (Hz) of the rig topics, as their nodes publish them by default; sizes the
#: queues when ``rates_hz`` is left empty (a topic not listed gets ``depth``).
TOPIC_RATES_HZ: dict[str, float] = {
    topics.RIG_STATE: 200.0,
    topics.FORCE_COMPENSATED: 200.0,
    topics.FT_RAW: 200.0,
    topics.FORCE_ESTIMATED: 200.0,
    topics.HAPTIC_STATE: 200.0,
    topics.FORCEPS_STATE: 200.0,
    topics.ROBOT_JOINT_STATES: 200.0,
    topics.ROBOT_SERVO_COMMAND: 200.0,
    topics.FORCEPS_COMMAND: 200.0,
    topics.ROBOT_EE_POSE: 200.0,
    topics.HAPTIC_FEEDBACK: 300.0,  # one per state (200 Hz) and the stale-estimate watchdog's (100 Hz)
    topics.CAMERA_IMAGE: 30.0,
    topics.CAMERA_INFO: 30.0,
    topics.TF_STATIC: 1.0,
}

#: Shortest time between two warnings about lost messages, seconds.
WARN_PERIOD_S = 1.0

_DEFAULT_TOPICS = (
    topics.RIG_STATE,
    topics.FORCE_COMPENSATED,
    topics.CAMERA_IMAGE,
    topics.CAMERA_INFO,
    topics.TF_STATIC,
)
_LATCHED_TOPICS = (topics.TF_STATIC,)
_DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'


@dataclass
class SessionMetadata:
    """The session fields stored in the bag's ``custom_data`` (``SESSION_KEYS``)."""

    material: str = ''
    structure: str = ''
    position: str = ''
    clip_id: str = ''
    operator: str = ''
    notes: str = ''


@dataclass
class RecorderConfig:
    """Parameters of ``recorder``.

    ``types`` lists one message type per entry of ``topics``; left at its default, each
    topic's type comes from :data:`TOPIC_TYPES`. ``bag_name`` empty: ``dafoes_<UTC time>``.
    ``max_bag_size`` (payload bytes) and ``max_bag_duration_s`` split the bag; 0 disables.
    Recorded topics listed in ``latched_topics`` are subscribed transient-local.

    Queues: each topic's subscription depth, and its share of the writer queue, is
    ``ceil(rate * queue_seconds)`` messages and at least ``depth``; ``rates_hz`` lists one
    expected rate per entry of ``topics`` (empty: :data:`TOPIC_RATES_HZ`). ``writer_thread``
    false writes the queue on the executor (every ``chunk_interval_s``, else every
    ``queue_seconds / 2``, and at close): deterministic, and what a simulated clock running
    faster than real time needs, where a writer thread would fall behind and drop; the
    in-process host (simulated clock) always writes so.
    ``pace_writeback`` puts each MCAP chunk on disk as soon as it is written. Counters go to
    ``/diagnostics`` every ``diagnostics_period_s`` (0: never).
    """

    topics: tuple[str, ...] = _DEFAULT_TOPICS
    types: tuple[str, ...] = tuple(TOPIC_TYPES[t] for t in _DEFAULT_TOPICS)
    output_dir: str = 'bags'
    bag_name: str = ''
    storage: str = 'mcap'
    max_bag_size: int = 0
    max_bag_duration_s: float = 0.0
    chunk_interval_s: float = 1.0
    #: MCAP chunk compression: none | zstd | lz4 (chunks carry CRCs either way).
    compression: str = 'none'
    depth: int = 100
    queue_seconds: float = 5.0
    rates_hz: tuple[float, ...] = ()
    writer_thread: bool = True
    pace_writeback: bool = True
    diagnostics_period_s: float = 1.0
    latched_topics: tuple[str, ...] = _LATCHED_TOPICS
    session: SessionMetadata = field(default_factory=SessionMetadata)


def resolve_types(node: str, config: RecorderConfig) -> list[tuple[str, str]]:
    """(topic, type) pairs of ``config``.

    Raises:
        ParameterError: ``types`` does not match ``topics``, or a topic has no known type.

    """
    if len(set(config.topics)) != len(config.topics):
        raise ParameterError(f'node {node!r}: parameter topics lists a topic twice: {list(config.topics)}')
    if len(config.types) == len(config.topics) and config.types != RecorderConfig.types:
        return list(zip(config.topics, config.types, strict=True))
    if config.types != RecorderConfig.types:
        raise ParameterError(
            f'node {node!r}: parameter types has {len(config.types)} entries for {len(config.topics)} topics'
        )
    unknown = [t for t in config.topics if t not in TOPIC_TYPES]
    if unknown:
        raise ParameterError(f'node {node!r}: no known type for topic(s) {unknown}; set parameter types')
    return [(t, TOPIC_TYPES[t]) for t in config.topics]


def queue_depths(node: str, config: RecorderConfig) -> dict[str, int]:
    """Queue depth of each topic: ``queue_seconds`` at its expected rate, at least ``depth``.

    Raises:
        ParameterError: ``rates_hz`` does not match ``topics``, or a value is out of range.

    """
    if config.depth < 1 or not config.queue_seconds > 0:
        raise ParameterError(
            f'node {node!r}: parameters depth >= 1 and queue_seconds > 0 needed, '
            f'got {config.depth} and {config.queue_seconds}'
        )
    if config.rates_hz:
        if len(config.rates_hz) != len(config.topics) or any(not r >= 0 for r in config.rates_hz):
            raise ParameterError(
                f'node {node!r}: parameter rates_hz needs one rate >= 0 per topic '
                f'({len(config.topics)}), got {list(config.rates_hz)}'
            )
        rates = dict(zip(config.topics, config.rates_hz, strict=True))
    else:
        rates = {t: TOPIC_RATES_HZ.get(t, 0.0) for t in config.topics}
    return {t: max(config.depth, math.ceil(rate * config.queue_seconds)) for t, rate in rates.items()}


def default_bag_name(now_ns: int) -> str:
    """``dafoes_YYYY_MM_DD-HH_MM_SS`` of ``now_ns`` in UTC (rosbag2's naming style)."""
    return 'dafoes_' + datetime.fromtimestamp(now_ns / 1e9, tz=UTC).strftime('%Y_%m_%d-%H_%M_%S')


class RecorderNode(Node):
    """Records the configured topics to one session bag."""

    NAME = 'recorder'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(RecorderConfig)
        pairs = resolve_types(ctx.name, cfg)
        depths = queue_depths(ctx.name, cfg)
        if not cfg.diagnostics_period_s >= 0:
            raise ParameterError(
                f'node {ctx.name!r}: parameter diagnostics_period_s must be >= 0, '
                f'got {cfg.diagnostics_period_s}'
            )
        try:
            options = BagOptions(
                cfg.storage,
                cfg.max_bag_size,
                cfg.max_bag_duration_s,
                cfg.chunk_interval_s,
                cfg.compression,
                cfg.pace_writeback,
            )
        except BagError as exc:
            raise ParameterError(f'node {ctx.name!r}: {exc}') from None
        start = ctx.now_ns()
        self.bag_path = Path(cfg.output_dir) / (cfg.bag_name or default_bag_name(start))
        custom = session_custom_data(vars(cfg.session), start)
        writer = BagWriter(self.bag_path, options=options, custom_data=custom)
        threaded = cfg.writer_thread and not deterministic_host(ctx)
        self.queue = QueuedWriter(writer, dict(pairs), depths, thread=threaded, logger=ctx.logger)
        self._warned_at = -math.inf
        #: Publishers each subscription is matched with (what they sent before is not delivered).
        self.publishers: dict[str, int] = {topic: 0 for topic, _ in pairs}
        # Subscribe first: a message type the ROS environment lacks fails here, before the bag
        # folder exists (no empty bag is left behind). Nothing arrives before the node spins.
        for topic, msgtype in pairs:
            latched = topic in cfg.latched_topics
            ctx.create_subscription(
                msgtype,
                topic,
                self._recorder_of(topic),
                depths[topic],
                raw=True,
                latched=latched,
                on_lost=self._lost_of(topic),
                on_matched=self._matched_of(topic),
            )
        self.queue.start()
        if not threaded:
            ctx.create_timer(cfg.chunk_interval_s or cfg.queue_seconds / 2, self._write_queued)
        self._diagnostics = ctx.create_publisher(_DIAGNOSTICS_TYPE, topics.DIAGNOSTICS)
        if cfg.diagnostics_period_s > 0:
            ctx.create_timer(cfg.diagnostics_period_s, self.publish_diagnostics)
        ctx.add_on_shutdown(self.close)
        ctx.logger.info(
            'recording %d topic(s) to %s (queues: %s)',
            len(pairs),
            self.bag_path,
            ', '.join(f'{t} {d}' for t, d in depths.items()),
        )

    def _recorder_of(self, topic: str) -> Callable[[bytes], None]:
        def record(data: bytes) -> None:
            if not self.queue.put(topic, self.ctx.now_ns(), data):
                self._warn_losses()

        return record

    def _lost_of(self, topic: str) -> Callable[[int], None]:
        def lost(count: int) -> None:
            self.queue.count_lost(topic, count)
            self._warn_losses()

        return lost

    def _matched_of(self, topic: str) -> Callable[[int], None]:
        def matched(count: int) -> None:
            if count != self.publishers[topic]:
                self.ctx.logger.info('%s: %d publisher(s) matched', topic, count)
            self.publishers[topic] = count

        return matched

    def _write_queued(self) -> None:
        self.queue.write_queued()
        if self.config.chunk_interval_s > 0:
            self.queue.writer.flush()

    def _warn_losses(self) -> None:
        now = time.monotonic()
        if now - self._warned_at >= WARN_PERIOD_S:
            self._warned_at = now
            self.ctx.logger.warning('messages lost so far: %s', self.loss_summary())

    def loss_summary(self) -> str:
        """Per topic that lost any: ``/topic: N dropped (writer queue full), M lost (before delivery)``."""
        parts = [
            f'{topic}: {c.dropped} dropped (writer queue full), {c.lost} lost (before delivery)'
            for topic, c in self.queue.counters.items()
            if c.dropped or c.lost
        ]
        return '; '.join(parts) or 'none'

    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        return self.queue.counts()

    def publish_diagnostics(self) -> None:
        """Publish the recorder's counters: per topic received, written, dropped, lost; queue high water."""
        queue = self.queue
        values: dict[str, object] = {
            f'{topic}.{name}': value
            for topic, c in queue.counters.items()
            for name, value in asdict(c).items()
        }
        values.update({f'{topic}.publishers': n for topic, n in self.publishers.items()})
        values['queue_high_water'] = queue.high_water
        values['queue_high_water_bytes'] = queue.high_water_bytes
        if queue.failure is not None:
            level, message = Level.ERROR, f'writing {self.bag_path} stopped: {queue.failure}'
        elif queue.losses():
            level, message = Level.WARN, f'messages lost: {self.loss_summary()}'
        else:
            level, message = Level.OK, f'recording to {self.bag_path}'
        status = diagnostic_status(self.ctx.name, level, message, values, msg=self.ctx.msg)
        self._diagnostics.publish(diagnostic_array(self.ctx.now_ns(), [status], msg=self.ctx.msg))

    def close(self) -> None:
        """Write what is queued and close the bag, with ``metadata.yaml`` and the counters (idempotent)."""
        path = self.queue.close()
        if self.queue.losses():
            self.ctx.logger.warning('%s: messages lost: %s', path, self.loss_summary())
        self.ctx.logger.info('closed %s: %s', path, self.counts())


main = ros_main(RecorderNode)
