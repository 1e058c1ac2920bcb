"""``recorder``: writes the configured topics to a session bag (rosbag2 layout, MCAP default).

Subscriptions are raw: the CDR bytes go to the bag untouched, stamped with the host clock
at reception (as ``ros2 bag record`` does); the ``latched_topics`` among them (``/tf_static``:
the camera pose, published once) are subscribed transient-local. The bag is closed, with ``metadata.yaml``,
when the host shuts the node down. Storage, splitting and crash behaviour:
:mod:`dafoes_ros.recording.bag_writer`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from rosbags.interfaces import Connection

from dafoes_ros.errors import BagError, ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.recording.bag_writer import BagOptions, BagWriter, session_custom_data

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

_DEFAULT_TOPICS = (
    topics.RIG_STATE,
    topics.FORCE_COMPENSATED,
    topics.CAMERA_IMAGE,
    topics.CAMERA_INFO,
    topics.TF_STATIC,
)
_LATCHED_TOPICS = (topics.TF_STATIC,)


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
        try:
            options = BagOptions(cfg.storage, cfg.max_bag_size, cfg.max_bag_duration_s, cfg.chunk_interval_s,
                                 cfg.compression)
        except BagError as exc:
            raise ParameterError(f'node {ctx.name!r}: {exc}') from None
        start = ctx.now_ns()
        self.bag_path = Path(cfg.output_dir) / (cfg.bag_name or default_bag_name(start))
        # Subscribe first: a message type the ROS environment lacks fails here, before the bag
        # folder exists (no empty bag is left behind). Nothing arrives before the node spins.
        self._connections: dict[str, Connection] = {}
        for topic, msgtype in pairs:
            latched = topic in cfg.latched_topics
            ctx.create_subscription(
                msgtype, topic, self._recorder_of(topic), cfg.depth, raw=True, latched=latched
            )
        custom = session_custom_data(vars(cfg.session), start)
        self.writer = BagWriter(self.bag_path, options=options, custom_data=custom).open()
        for topic, msgtype in pairs:
            self._connections[topic] = self.writer.add_connection(topic, msgtype)
        if cfg.chunk_interval_s > 0:
            ctx.create_timer(cfg.chunk_interval_s, self.writer.flush)
        ctx.add_on_shutdown(self.close)
        ctx.logger.info('recording %d topic(s) to %s', len(pairs), self.bag_path)

    def _recorder_of(self, topic: str) -> Callable[[bytes], None]:
        def record(data: bytes) -> None:
            self.writer.write(self._connections[topic], self.ctx.now_ns(), data)

        return record

    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        return self.writer.counts()

    def close(self) -> None:
        """Close the bag, writing ``metadata.yaml`` (idempotent)."""
        path = self.writer.close()
        self.ctx.logger.info('closed %s: %s', path, self.writer.counts())


main = ros_main(RecorderNode)
