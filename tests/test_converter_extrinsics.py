"""bag -> scene camera_extrinsics: the camera pose from the bag's static transforms (/tf_static)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from bagfactory import INFO, T0, Record, session, write_bag
from scipy.spatial.transform import Rotation

from dafoes_ros.formats import topics
from dafoes_ros.learning.data.readers import read_dafoes_scene
from dafoes_ros.msgs import new_message
from dafoes_ros.recording.converter import ConversionError, ConvertConfig, convert_bag

CFG = ConvertConfig(progress=False)
TF = (topics.TF_STATIC, 'tf2_msgs/msg/TFMessage')
OPTICAL = 'camera_color_optical_frame'
#: The camera link in the base frame, and the optical frame in the camera link (REP 103).
LINK_XYZ, LINK_RPY = (0.4, -0.1, 0.3), (0.1, 0.6, -0.2)
OPTICAL_RPY = (-np.pi / 2, 0.0, -np.pi / 2)


def matrix(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler('xyz', rpy).as_matrix()
    t[:3, 3] = xyz
    return t


def tf_message(*transforms: tuple[str, str, np.ndarray]) -> object:
    msg = new_message('tf2_msgs/msg/TFMessage')
    for parent, child, t in transforms:
        tf = new_message('geometry_msgs/msg/TransformStamped', child_frame_id=child)
        tf.header.frame_id = parent
        tr, q = tf.transform.translation, tf.transform.rotation
        tr.x, tr.y, tr.z = t[:3, 3]
        q.x, q.y, q.z, q.w = Rotation.from_matrix(t[:3, :3]).as_quat()
        msg.transforms.append(tf)
    return msg


def records(*tf_messages: object) -> list[Record]:
    out = session(0.3)
    for rec in out:
        if rec.topic == INFO[0]:
            rec.msg.header.frame_id = OPTICAL
    return [Record(*TF, T0 - 1000, m) for m in tf_messages] + out


def convert(tmp_path: Path, recs: list[Record], config: ConvertConfig = CFG) -> tuple[dict, list[str]]:
    result = convert_bag(write_bag(tmp_path / 'bag', recs), tmp_path / 'out', config)
    return yaml.safe_load((result.scene_dir / 'scene.yaml').read_text()), result.warnings


def test_the_camera_pose_is_composed_along_the_static_tree(tmp_path: Path) -> None:
    link, optical = matrix(LINK_XYZ, LINK_RPY), matrix((0.0, 0.015, 0.0), OPTICAL_RPY)
    unrelated = ('elfin_base_link', 'ft_sensor', matrix((0, 0, 0.2), (0, 0, 1)))
    # two publishers, as two static_transform_publisher nodes would be
    doc, warnings = convert(
        tmp_path,
        records(
            tf_message(('elfin_base_link', 'camera_link', link), unrelated),
            tf_message(('camera_link', OPTICAL, optical)),
        ),
    )
    extrinsics = doc['camera_extrinsics']
    assert (extrinsics['base_frame'], extrinsics['camera_frame']) == ('elfin_base_link', OPTICAL)
    expected = link @ optical
    assert np.asarray(extrinsics['T_base_camera']).reshape(4, 4) == pytest.approx(expected, abs=1e-9)
    assert not any('extrinsics' in w for w in warnings)
    clip = read_dafoes_scene(tmp_path / 'out' / 'bag', 'test')  # the learning reader takes it
    assert clip.t_base_camera == pytest.approx(expected, abs=1e-9)


def test_base_and_camera_below_a_common_root(tmp_path: Path) -> None:
    world_base, world_camera = matrix((1, 2, 0), (0, 0, 0.5)), matrix((1.3, 2.1, 0.4), (2.5, 0.1, 0.3))
    doc, _ = convert(
        tmp_path,
        records(tf_message(('world', 'elfin_base_link', world_base), ('world', OPTICAL, world_camera))),
    )
    t = np.asarray(doc['camera_extrinsics']['T_base_camera']).reshape(4, 4)
    assert t == pytest.approx(np.linalg.inv(world_base) @ world_camera, abs=1e-9)


def test_a_bag_without_the_pose_converts_with_a_warning(tmp_path: Path) -> None:
    doc, warnings = convert(tmp_path, records())
    assert doc['camera_extrinsics'] is None
    assert any('no static transforms on /tf_static' in w for w in warnings)
    unlinked = tf_message(('elfin_base_link', 'ft_sensor', np.eye(4)))
    doc, warnings = convert(tmp_path / 'b', records(unlinked))
    assert doc['camera_extrinsics'] is None
    assert any(f'do not link elfin_base_link to {OPTICAL}' in w and 'ft_sensor' in w for w in warnings)
    assert doc['conversion']['warnings'] == warnings


def test_a_broken_transform_on_the_path_names_the_topic_and_frames(tmp_path: Path) -> None:
    broken = tf_message(('elfin_base_link', OPTICAL, np.eye(4)))
    broken.transforms[0].transform.rotation.w = 0.0  # type: ignore[attr-defined]
    with pytest.raises(ConversionError, match=f'/tf_static: transform elfin_base_link -> {OPTICAL}: zero'):
        convert(tmp_path, records(broken))
    assert not (tmp_path / 'out' / 'bag').exists()
