"""``camera``: RGB frames as ``sensor_msgs/Image`` (rgb8) and ``CameraInfo`` at ``camera.fps``.

The source is a RealSense (pyrealsense2, when installed), any OpenCV device or video file,
or the simulated camera (``camera.source``). Image and CameraInfo share one header, stamped
with the host clock when the frame was captured. A missed frame publishes nothing (counted);
a camera that stops delivering is reopened with backoff and reported on ``diagnostics_topic``.
Under ``ros2 run`` the camera is opened and read (a capture waits for the next frame, up to
a second for a RealSense) on the node's I/O thread; the executor publishes what was captured.

The calibrated camera pose (``extrinsics.*``), when given, is published once at start on
``tf_static_topic`` (latched, as ``static_transform_publisher`` does): ``base_frame`` ->
``frame_id``, so recorded bags carry it and the converter writes it into the scene.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from dafoes_ros.core.kinematics.chain import KinematicsError
from dafoes_ros.core.kinematics.pose import as_pose7, as_se3
from dafoes_ros.devices.camera.client import CameraClient, CameraConfig, Frame
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.msgs import ns_to_stamp
from dafoes_ros.nodes.device_node import DeviceNodeConfig, DeviceRunner
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext

#: Tolerance on the orthonormality of a given rotation and on its homogeneous last row.
POSE_TOLERANCE = 1e-6
#: Frames captured and not yet published that the I/O thread keeps (older ones are dropped, counted).
MAX_FRAMES_BUFFERED = 3


@dataclass
class CameraExtrinsics:
    """The calibrated pose of the camera's optical frame in ``base_frame``.

    Either ``T_base_camera`` (16 values, the 4x4 transform row-major) or ``xyz`` (m) with
    ``quaternion_xyzw`` (normalised); all empty: no pose is published.
    """

    base_frame: str = 'elfin_base_link'
    T_base_camera: tuple[float, ...] = ()
    xyz: tuple[float, ...] = ()
    quaternion_xyzw: tuple[float, ...] = ()


@dataclass
class CameraNodeConfig(DeviceNodeConfig):
    """Parameters of ``camera`` (the source settings under ``camera.``)."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    extrinsics: CameraExtrinsics = field(default_factory=CameraExtrinsics)
    image_topic: str = topics.CAMERA_IMAGE
    info_topic: str = topics.CAMERA_INFO
    tf_static_topic: str = topics.TF_STATIC
    frame_id: str = 'camera_color_optical_frame'


def camera_pose(node: str, extrinsics: CameraExtrinsics) -> np.ndarray | None:
    """``[x, y, z, qx, qy, qz, qw]`` of the configured camera pose; None when none is given.

    Raises:
        ParameterError: Both forms given, or one malformed (wrong length, not finite, not a
            rigid transform, zero quaternion), naming the parameter.

    """
    e = extrinsics
    matrix, xyz, quat = (np.asarray(v, dtype=float) for v in (e.T_base_camera, e.xyz, e.quaternion_xyzw))
    if matrix.size and (xyz.size or quat.size):
        raise ParameterError(
            f'node {node!r}: give extrinsics.T_base_camera or extrinsics.xyz + quaternion_xyzw, not both'
        )
    if matrix.size:
        return _pose_of_matrix(node, matrix)
    if not (xyz.size or quat.size):
        return None
    if xyz.size != 3 or quat.size != 4:
        raise ParameterError(
            f'node {node!r}: extrinsics.xyz needs 3 values and extrinsics.quaternion_xyzw 4, '
            f'got {xyz.size} and {quat.size}'
        )
    try:
        return as_pose7(as_se3(np.concatenate([xyz, quat]), f'node {node!r}: extrinsics.quaternion_xyzw'))
    except KinematicsError as exc:
        raise ParameterError(str(exc)) from None


def _pose_of_matrix(node: str, values: np.ndarray) -> np.ndarray:
    where = f'node {node!r}: parameter extrinsics.T_base_camera'
    if values.size != 16 or not np.isfinite(values).all():
        raise ParameterError(f'{where} needs 16 finite values (4x4 row-major), got {values.tolist()}')
    t = values.reshape(4, 4)
    rotation = t[:3, :3]
    rigid = np.allclose(rotation.T @ rotation, np.eye(3), atol=POSE_TOLERANCE) and np.linalg.det(rotation) > 0
    if not rigid or not np.allclose(t[3], [0.0, 0.0, 0.0, 1.0], atol=POSE_TOLERANCE):
        raise ParameterError(f'{where} is not a rigid transform (rotation and last row [0 0 0 1])')
    return as_pose7(pin.SE3(rotation.copy(), t[:3, 3].copy()))


class Camera(Node):
    """The camera node (see the module docstring)."""

    NAME = 'camera'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(CameraNodeConfig)
        self.client = CameraClient(cfg.camera, clock_ns=ctx.now_ns)
        self._image_pub = ctx.create_publisher('sensor_msgs/msg/Image', cfg.image_topic)
        self._info_pub = ctx.create_publisher('sensor_msgs/msg/CameraInfo', cfg.info_topic)
        self.pose = camera_pose(ctx.name, cfg.extrinsics)
        if self.pose is None:
            ctx.logger.info('no extrinsics.* given: the camera pose is not published')
        else:
            tf_pub = ctx.create_publisher('tf2_msgs/msg/TFMessage', cfg.tf_static_topic, 1, latched=True)
            tf_pub.publish(self._static_transform(self.pose))
        self.device = DeviceRunner(
            ctx,
            self.client,
            cfg,
            period_s=1.0 / cfg.camera.fps,
            read=self._grab,
            handle=self._publish,
            max_buffered=MAX_FRAMES_BUFFERED,
        )

    def _static_transform(self, pose: np.ndarray) -> Any:
        cfg = self.config
        header = self.ctx.msg(
            'std_msgs/msg/Header', stamp=ns_to_stamp(self.ctx.now_ns()), frame_id=cfg.extrinsics.base_frame
        )
        tf = self.ctx.msg('geometry_msgs/msg/TransformStamped', header=header, child_frame_id=cfg.frame_id)
        t, q = tf.transform.translation, tf.transform.rotation
        t.x, t.y, t.z = (float(v) for v in pose[:3])
        q.x, q.y, q.z, q.w = (float(v) for v in pose[3:])
        return self.ctx.msg('tf2_msgs/msg/TFMessage', transforms=[tf])

    def _grab(self) -> list[Frame]:
        """The next frame, if one came (the I/O side: a capture may wait for the camera)."""
        frame = self.client.grab()
        return [] if frame is None else [frame]

    def _publish(self, frames: Sequence[Frame]) -> None:
        for frame in frames:
            header = self.ctx.msg(
                'std_msgs/msg/Header', stamp=ns_to_stamp(frame.stamp_ns), frame_id=self.config.frame_id
            )
            self.device.publish(self._image_pub, self._image(frame, header))
            self.device.publish(self._info_pub, self._info(header))

    def _image(self, frame: Frame, header: Any) -> Any:
        height, width = frame.image.shape[:2]
        msg = self.ctx.msg(
            'sensor_msgs/msg/Image', header=header, height=height, width=width, encoding='rgb8'
        )
        msg.step = width * 3
        msg.data = np.ascontiguousarray(frame.image, dtype=np.uint8).reshape(-1)
        return msg

    def _info(self, header: Any) -> Any:
        i = self.client.intrinsics()
        msg = self.ctx.msg('sensor_msgs/msg/CameraInfo', header=header, height=i.height, width=i.width)
        msg.distortion_model = 'plumb_bob'
        msg.d = np.asarray(i.distortion, dtype=np.float64)
        msg.k = np.asarray(i.camera_matrix(), dtype=np.float64)
        msg.r = np.eye(3, dtype=np.float64).reshape(-1)
        msg.p = np.asarray(i.projection_matrix(), dtype=np.float64)
        return msg


main = ros_main(Camera)
