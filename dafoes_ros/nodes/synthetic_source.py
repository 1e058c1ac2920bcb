"""``synthetic_source``: a stand-in for the rig until the simulated devices exist.

Publishes, from :mod:`dafoes_ros.core.synthetic`, the rig state (``dafoes_msgs/RigState``)
and the compensated force (``geometry_msgs/WrenchStamped``) at ``state_rate_hz``, and the
rendered camera image (``sensor_msgs/Image``, rgb8) with its ``CameraInfo`` at
``camera_rate_hz``, all stamped with the host clock. Deterministic for a seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dafoes_ros.core.synthetic import SyntheticConfig, SyntheticSession, ToolSample
from dafoes_ros.core.synthetic_camera import CameraModel, SyntheticCamera
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext

RIG_STATE_TYPE = 'dafoes_msgs/msg/RigState'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
IMAGE_TYPE = 'sensor_msgs/msg/Image'
CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'


@dataclass
class SyntheticSourceConfig:
    """Parameters of ``synthetic_source`` (``session.*`` and ``camera.*`` are nested)."""

    state_rate_hz: float = 200.0
    camera_rate_hz: float = 30.0
    state_topic: str = topics.RIG_STATE
    force_topic: str = topics.FORCE_COMPENSATED
    image_topic: str = topics.CAMERA_IMAGE
    camera_info_topic: str = topics.CAMERA_INFO
    base_frame: str = 'base_link'
    tip_frame: str = 'forceps_tip'
    camera_frame: str = 'camera_color_optical_frame'
    session: SyntheticConfig = field(default_factory=SyntheticConfig)
    camera: CameraModel = field(default_factory=CameraModel)


class SyntheticSourceNode(Node):
    """Publishes a consistent synthetic rig session (state, force, image, camera info)."""

    NAME = 'synthetic_source'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(SyntheticSourceConfig)
        for name in ('state_rate_hz', 'camera_rate_hz'):
            if getattr(cfg, name) <= 0:
                raise ParameterError(
                    f'node {ctx.name!r}: parameter {name!r} must be > 0, got {getattr(cfg, name)}'
                )
        self.session = SyntheticSession(cfg.session)
        self.camera = SyntheticCamera(cfg.camera, cfg.session.surface_center, cfg.session.seed)
        self._start_ns = ctx.now_ns()
        self._state_pub = ctx.create_publisher(RIG_STATE_TYPE, cfg.state_topic)
        self._force_pub = ctx.create_publisher(WRENCH_TYPE, cfg.force_topic)
        self._image_pub = ctx.create_publisher(IMAGE_TYPE, cfg.image_topic)
        self._info_pub = ctx.create_publisher(CAMERA_INFO_TYPE, cfg.camera_info_topic)
        self.published = {
            cfg.state_topic: 0,
            cfg.force_topic: 0,
            cfg.image_topic: 0,
            cfg.camera_info_topic: 0,
        }
        ctx.create_timer(1.0 / cfg.state_rate_hz, self._publish_state)
        ctx.create_timer(1.0 / cfg.camera_rate_hz, self._publish_frame)

    def sample_now(self) -> tuple[int, ToolSample]:
        """Host time (ns) and the session sample at that time."""
        now = self.ctx.now_ns()
        return now, self.session.sample((now - self._start_ns) * 1e-9)

    def _header(self, now_ns: int, frame_id: str) -> Any:
        sec, nanosec = divmod(now_ns, 1_000_000_000)
        stamp = self.ctx.msg('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)
        return self.ctx.msg('std_msgs/msg/Header', stamp=stamp, frame_id=frame_id)

    def _pose(self, values: np.ndarray) -> Any:
        x, y, z, qx, qy, qz, qw = (float(v) for v in values)
        return self.ctx.msg(
            'geometry_msgs/msg/Pose',
            position=self.ctx.msg('geometry_msgs/msg/Point', x=x, y=y, z=z),
            orientation=self.ctx.msg('geometry_msgs/msg/Quaternion', x=qx, y=qy, z=qz, w=qw),
        )

    def _publish(self, publisher: Any, msg: Any) -> None:
        publisher.publish(msg)
        self.published[publisher.topic] += 1

    def _publish_state(self) -> None:
        now, sample = self.sample_now()
        cfg = self.config
        state = self.ctx.msg(
            RIG_STATE_TYPE,
            header=self._header(now, cfg.base_frame),
            robot_pose=self._pose(sample.robot_pose),
            robot_joints=np.asarray(sample.robot_joints, dtype=np.float64),
            haptic_pose=self._pose(sample.haptic_pose),
            haptic_joints=np.asarray(sample.haptic_joints, dtype=np.float64),
        )
        self._publish(self._state_pub, state)
        fx, fy, fz = (float(v) for v in sample.force)
        wrench = self.ctx.msg(
            'geometry_msgs/msg/Wrench', force=self.ctx.msg('geometry_msgs/msg/Vector3', x=fx, y=fy, z=fz)
        )
        self._publish(
            self._force_pub, self.ctx.msg(WRENCH_TYPE, header=self._header(now, cfg.tip_frame), wrench=wrench)
        )

    def _publish_frame(self) -> None:
        now, sample = self.sample_now()
        model = self.config.camera
        frame = self.camera.render(sample)
        header = self._header(now, self.config.camera_frame)
        image = self.ctx.msg(
            IMAGE_TYPE,
            header=header,
            height=model.height,
            width=model.width,
            encoding='rgb8',
            is_bigendian=0,
            step=3 * model.width,
            data=frame.reshape(-1),
        )
        self._publish(self._image_pub, image)
        self._publish(self._info_pub, self._camera_info(header))

    def _camera_info(self, header: Any) -> Any:
        model = self.config.camera
        k = model.k
        p = np.hstack([k, np.zeros((3, 1))])
        return self.ctx.msg(
            CAMERA_INFO_TYPE,
            header=header,
            height=model.height,
            width=model.width,
            distortion_model='plumb_bob',
            d=np.zeros(5),
            k=k.reshape(-1),
            r=np.eye(3).reshape(-1),
            p=p.reshape(-1),
        )


main = ros_main(SyntheticSourceNode)
