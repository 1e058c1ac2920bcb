"""The camera node in the in-process host: Image (rgb8) + CameraInfo at 30 Hz, stamped at capture."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_camera_sources import H, W, write_video

from dafoes_ros.devices.common import Level
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.msgs import deserialize, stamp_to_ns
from dafoes_ros.nodes.camera import Camera
from dafoes_ros.nodes.host.inprocess import InProcessHost

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'camera.yaml'


def _graph(parameters: dict[str, Any]) -> tuple[InProcessHost, Camera, dict[str, list[Any]]]:
    host = InProcessHost(param_files=[CONFIG])
    node = host.add_node(Camera, parameters={'camera.width': W, 'camera.height': H, **parameters})
    got: dict[str, list[Any]] = {'image': [], 'info': [], 'diag': []}
    ctx = host.contexts['camera']
    ctx.create_subscription(
        'sensor_msgs/msg/Image', topics.CAMERA_IMAGE, got['image'].append, depth=100, raw=True
    )
    ctx.create_subscription('sensor_msgs/msg/CameraInfo', topics.CAMERA_INFO, got['info'].append, depth=100)
    ctx.create_subscription('diagnostic_msgs/msg/DiagnosticArray', topics.DIAGNOSTICS, got['diag'].append)
    return host, node, got


def test_a_video_file_is_published_at_30_hz_with_matching_info(tmp_path: Path) -> None:
    path = tmp_path / 'clip.avi'
    truth = write_video(path)
    host, node, got = _graph({'camera.source': 'opencv', 'camera.device': str(path), 'camera.fx': 50.0})
    host.run_for(1.0)
    host.shutdown()
    images = [deserialize(raw, 'sensor_msgs/msg/Image') for raw in got['image']]  # survives CDR
    assert len(images) == 30 and len(got['info']) == 30
    stamps = [stamp_to_ns(m.header.stamp) for m in images]
    assert np.allclose(np.diff(stamps), 1e9 / 30, atol=1)
    first = images[0]
    assert (first.width, first.height, first.encoding, first.step) == (W, H, 'rgb8', W * 3)
    pixels = np.asarray(first.data, dtype=np.uint8).reshape(H, W, 3)
    assert np.abs(pixels.astype(int) - truth[0]).mean() < 6
    info = got['info'][0]
    assert info.header.stamp == first.header.stamp and info.header.frame_id == 'camera_color_optical_frame'
    assert (info.width, info.height, info.distortion_model) == (W, H, 'plumb_bob')
    assert list(info.k) == [50.0, 0.0, 319.5, 0.0, 433.0, 239.5, 0.0, 0.0, 1.0]
    assert list(info.p)[:3] == [50.0, 0.0, 319.5]
    assert node.client.counters['frames'] == 30


def test_the_simulated_camera_drives_the_node_and_missed_frames_publish_nothing() -> None:
    host, node, got = _graph({'camera.source': 'sim', 'diagnostics_period_s': 0.5})
    node.client.source.drop_every = 5  # type: ignore[attr-defined]
    host.run_for(1.0)
    assert len(got['image']) == 24
    assert node.client.counters['missed_frames'] == 6
    assert got['diag'][-1].status[0].level in (Level.OK, Level.WARN)
    node.client.source.unplug()  # type: ignore[attr-defined]
    host.run_for(0.5)
    host.shutdown()
    assert len(got['image']) == 24
    assert got['diag'][-1].status[0].level == Level.ERROR


def test_an_unknown_source_is_refused_naming_the_parameter() -> None:
    with pytest.raises(ParameterError, match='source must be one of'):
        _graph({'camera.source': 'webcam'})


def _static_transforms(parameters: dict[str, Any]) -> list[Any]:
    host = InProcessHost(param_files=[CONFIG])
    small = {'camera.width': W, 'camera.height': H, 'camera.source': 'sim'}
    host.add_node(Camera, parameters={**small, **parameters})
    got: list[Any] = []
    ctx = host.contexts['camera']  # a late, latched subscriber gets the pose published at start
    ctx.create_subscription('tf2_msgs/msg/TFMessage', topics.TF_STATIC, got.append, latched=True)
    host.run_for(0.1)
    host.shutdown()
    return got


def test_the_calibrated_pose_is_published_latched_in_either_form() -> None:
    rotation = Rotation.from_euler('xyz', [-2.0, 0.1, 0.4])
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rotation.as_matrix(), [0.3, -0.2, 0.25]
    [matrix] = _static_transforms({'extrinsics.T_base_camera': [float(v) for v in t.reshape(-1)]})
    quat = [float(v) for v in rotation.as_quat() * 2.0]  # normalised by the node
    [vector] = _static_transforms({'extrinsics.xyz': [0.3, -0.2, 0.25], 'extrinsics.quaternion_xyzw': quat})
    for msg in (matrix, vector):
        [tf] = msg.transforms
        assert (tf.header.frame_id, tf.child_frame_id) == ('elfin_base_link', 'camera_color_optical_frame')
        tr, q = tf.transform.translation, tf.transform.rotation
        assert [tr.x, tr.y, tr.z] == pytest.approx([0.3, -0.2, 0.25])
        got = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        assert got == pytest.approx(rotation.as_matrix(), abs=1e-9)
    assert _static_transforms({}) == []  # no calibration: nothing published


@pytest.mark.parametrize(
    ('parameters', 'message'),
    [
        ({'extrinsics.T_base_camera': [1.0] * 12}, 'T_base_camera needs 16 finite values'),
        ({'extrinsics.T_base_camera': [2.0, *[0.0] * 4, 1.0, *[0.0] * 4, 1.0, *[0.0] * 4, 1.0]}, 'rigid'),
        ({'extrinsics.xyz': [0.0, 0.0, 0.0]}, 'quaternion_xyzw 4, got 3 and 0'),
        ({'extrinsics.xyz': [0.0] * 3, 'extrinsics.quaternion_xyzw': [0.0] * 4}, 'zero quaternion'),
        ({'extrinsics.xyz': [0.0] * 3, 'extrinsics.T_base_camera': [0.0] * 16}, 'not both'),
    ],
)
def test_a_malformed_pose_is_refused_naming_the_parameter(parameters: dict[str, Any], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        _graph(parameters)
