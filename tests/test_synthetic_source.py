"""The synthetic source: state, force and image agree with each other and with the contact model."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from dafoes_ros.core.synthetic import SyntheticConfig, SyntheticSession
from dafoes_ros.core.synthetic_camera import TIP_COLOR, CameraModel, SyntheticCamera
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.formats.scene import rig_state_vector
from dafoes_ros.msgs import stamp_to_ns
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.synthetic_source import SyntheticSourceNode

CFG = SyntheticConfig()
TIMES = np.arange(0.0, 30.0, 0.005)
ELFIN_LIMITS = np.array([3.14, 2.35, 2.61, 3.14, 2.56, 3.14])


@pytest.fixture(scope='module')
def samples() -> list[Any]:
    session = SyntheticSession(CFG)
    return [session.sample(float(t)) for t in TIMES]


def test_force_is_zero_out_of_contact_and_follows_depth_in_contact(samples: list[Any]) -> None:
    contact = [s for s in samples if s.in_contact]
    free = [s for s in samples if not s.in_contact]
    assert 0.2 * len(samples) < len(contact) < 0.8 * len(samples)
    assert all(np.array_equal(s.force, np.zeros(3)) for s in free)
    noise = 5 * CFG.force_noise_n
    for s in contact:
        assert s.force[2] == pytest.approx(CFG.stiffness_n_per_m * s.depth, abs=noise)
        assert s.position[2] == pytest.approx(CFG.surface_center[2] - s.depth)
        drag = s.force[:2]
        speed = np.linalg.norm(s.velocity[:2])
        expected = -CFG.friction * CFG.stiffness_n_per_m * s.depth * s.velocity[:2] / speed
        assert drag == pytest.approx(expected, abs=noise)  # friction opposes the motion
    peak = max(s.force[2] for s in contact)
    assert peak == pytest.approx(CFG.stiffness_n_per_m * CFG.press_depth_m, abs=noise)


def test_path_stays_in_the_workspace_and_joints_in_limits(samples: list[Any]) -> None:
    offsets = np.array([s.position for s in samples]) - np.asarray(CFG.surface_center)
    assert np.all(np.abs(offsets[:, 0]) <= 0.075) and np.all(np.abs(offsets[:, 1]) <= 0.050)
    assert np.all(offsets[:, 2] <= CFG.hover_m + 1e-12) and np.all(
        offsets[:, 2] >= -CFG.press_depth_m - 1e-12
    )
    joints = np.array([s.robot_joints for s in samples])
    assert np.all(np.abs(joints) < ELFIN_LIMITS) and np.all(np.isfinite(joints))
    assert np.ptp(joints, axis=0)[:3].min() > 0.01  # the arm moves with the tip


def test_haptic_pose_is_the_scaled_robot_pose(samples: list[Any]) -> None:
    for s in samples[::50]:
        offset = (s.position - np.asarray(CFG.surface_center)) / CFG.motion_scale
        assert s.haptic_pose[:3] == pytest.approx(np.asarray(CFG.haptic_origin) + offset)
        assert s.haptic_pose[3:] == pytest.approx(s.robot_pose[3:])


def test_velocity_is_the_derivative_of_position() -> None:
    session = SyntheticSession(CFG)
    for t in (0.3, 1.1, 5.7):
        numeric = (session.sample(t + 1e-6).position - session.sample(t - 1e-6).position) / 2e-6
        assert session.sample(t).velocity == pytest.approx(numeric, rel=1e-4, abs=1e-6)


def test_deterministic_for_a_seed() -> None:
    a, b, c = (SyntheticSession(SyntheticConfig(seed=s)) for s in (3, 3, 4))
    for t in (0.0, 1.234, 2.5):
        assert np.array_equal(a.sample(t).robot_pose, b.sample(t).robot_pose)
        assert np.array_equal(a.sample(t).force, b.sample(t).force)
        assert not np.array_equal(a.sample(t).robot_pose, c.sample(t).robot_pose)
    cam = CameraModel(width=96, height=64)
    frame_a = SyntheticCamera(cam, CFG.surface_center, seed=3).render(a.sample(1.0))
    frame_b = SyntheticCamera(cam, CFG.surface_center, seed=3).render(b.sample(1.0))
    assert np.array_equal(frame_a, frame_b)


def _tip_mask(frame: np.ndarray) -> np.ndarray:
    return np.all(frame == np.asarray(TIP_COLOR, dtype=np.uint8), axis=-1)


def test_tool_is_drawn_where_the_state_says(samples: list[Any]) -> None:
    model = CameraModel(width=212, height=120)
    camera = SyntheticCamera(model, CFG.surface_center)
    k = model.k
    for s in samples[::401]:
        frame = camera.render(s)
        assert frame.shape == (120, 212, 3) and frame.dtype == np.uint8
        rel = s.position - np.asarray(CFG.surface_center)
        z = model.height_m - rel[2]  # pinhole with K, optical axis down, v along -y
        u, v = k[0, 0] * rel[0] / z + k[0, 2], k[1, 1] * -rel[1] / z + k[1, 2]
        ys, xs = np.nonzero(_tip_mask(frame))
        assert len(xs) > 3
        assert xs.mean() == pytest.approx(u, abs=1.0) and ys.mean() == pytest.approx(v, abs=1.0)


def test_indentation_darkens_with_force(samples: list[Any]) -> None:
    camera = SyntheticCamera(CameraModel(), CFG.surface_center)
    pressing = max(samples, key=lambda s: s.force[2])
    free = pressing.__class__(**{**pressing.__dict__, 'force': np.zeros(3), 'depth': 0.0})
    u, v = camera.tip_pixel(pressing)
    ring = np.zeros(camera.render(free).shape[:2], dtype=bool)
    yy, xx = np.mgrid[: ring.shape[0], : ring.shape[1]]
    ring[((xx - u) ** 2 + (yy - v) ** 2 > 8**2) & ((xx - u) ** 2 + (yy - v) ** 2 < 25**2) & (yy > v)] = True
    assert camera.render(pressing)[ring].mean() < camera.render(free)[ring].mean() - 10


class Collector(Node):
    NAME = 'collector'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.got: dict[str, list[Any]] = {}
        for topic, msgtype in (
            (topics.RIG_STATE, 'dafoes_msgs/msg/RigState'),
            (topics.FORCE_COMPENSATED, 'geometry_msgs/msg/WrenchStamped'),
            (topics.CAMERA_IMAGE, 'sensor_msgs/msg/Image'),
            (topics.CAMERA_INFO, 'sensor_msgs/msg/CameraInfo'),
        ):
            ctx.create_subscription(msgtype, topic, lambda m, t=topic: self.got.setdefault(t, []).append(m))


def test_node_publishes_consistent_messages_at_rate() -> None:
    host = InProcessHost()
    source = host.add_node(SyntheticSourceNode, parameters={'camera.width': 96, 'camera.height': 64})
    sink = host.add_node(Collector)
    host.run_for(1.0)
    got = sink.got
    assert {t: len(v) for t, v in got.items()} == {
        topics.RIG_STATE: 200,
        topics.FORCE_COMPENSATED: 200,
        topics.CAMERA_IMAGE: 30,
        topics.CAMERA_INFO: 30,
    }
    t0 = host.start_ns
    for state, wrench in zip(got[topics.RIG_STATE], got[topics.FORCE_COMPENSATED], strict=True):
        stamp = stamp_to_ns(state.header.stamp)
        assert stamp == stamp_to_ns(wrench.header.stamp) and wrench.header.frame_id == 'forceps_tip'
        sample = source.session.sample((stamp - t0) * 1e-9)
        vector = rig_state_vector(state)
        assert vector[:7] == pytest.approx(sample.robot_pose) and vector[13:20] == pytest.approx(
            sample.haptic_pose
        )
        force = wrench.wrench.force
        assert [force.x, force.y, force.z] == pytest.approx(sample.force)
    for image, info in zip(got[topics.CAMERA_IMAGE], got[topics.CAMERA_INFO], strict=True):
        assert (image.width, image.height, image.encoding, image.step) == (96, 64, 'rgb8', 288)
        assert info.header.stamp == image.header.stamp and info.k[0] == pytest.approx(0.51 * 96)
        frame = np.asarray(image.data, dtype=np.uint8).reshape(64, 96, 3)
        sample = source.session.sample((stamp_to_ns(image.header.stamp) - t0) * 1e-9)
        u, v = source.camera.tip_pixel(sample)
        assert _tip_mask(frame)[v, u]


def test_rates_must_be_positive() -> None:
    with pytest.raises(ParameterError, match="'state_rate_hz' must be > 0"):
        InProcessHost().add_node(SyntheticSourceNode, parameters={'state_rate_hz': 0.0})
