"""Elfin3 and dVRK PSM models against independent matrix products of their published tables."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from dafoes_ros.core.kinematics import ELFIN3_HOME, KinematicsError, ToolConfig, elfin3_model, psm_model
from dafoes_ros.core.kinematics.elfin3 import ELFIN3_JOINTS, FLANGE_OFFSET_Z
from dafoes_ros.core.kinematics.psm import PSM_DH, PSM_TOOLTIP_ROTATION


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out = np.eye(4)
    out[i, i], out[i, j], out[j, i], out[j, j] = c, -s, s, c
    return out


def _trans(x: float, y: float, z: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def _elfin3_reference(q: np.ndarray, tip_z: float) -> np.ndarray:
    out = np.eye(4)
    for (xyz, rpy, *_), angle in zip(ELFIN3_JOINTS, q, strict=True):
        out = out @ _trans(*xyz) @ _rot(2, rpy[2]) @ _rot(1, rpy[1]) @ _rot(0, rpy[0]) @ _rot(2, angle)
    return out @ _trans(0, 0, FLANGE_OFFSET_Z + tip_z)


def _psm_reference(q: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    for (_, alpha, a, theta, d, prismatic, offset, *_), value in zip(PSM_DH, q, strict=True):
        theta_i = theta + (0.0 if prismatic else value + offset)
        d_i = d + (value + offset if prismatic else 0.0)
        out = out @ _rot(0, alpha) @ _trans(a, 0, 0) @ _rot(2, theta_i) @ _trans(0, 0, d_i)
    tip = np.eye(4)
    tip[:3, :3] = PSM_TOOLTIP_ROTATION
    return out @ tip


def test_elfin3_straight_up_at_zero() -> None:
    robot = elfin3_model(ToolConfig(tip_xyz=(0.0, 0.0, 0.3)))
    pose = robot.fk(np.zeros(6))
    assert pose.translation == pytest.approx([0.0, 0.0, 0.1925 + 0.266 + 0.324 + 0.155 + 0.3], abs=1e-4)
    assert np.allclose(pose.rotation, np.eye(3), atol=1e-4)


def test_elfin3_limits_from_table() -> None:
    robot = elfin3_model()
    assert robot.n_joints == 6
    assert robot.upper == pytest.approx([3.14, 2.35, 2.61, 3.14, 2.56, 3.14])
    assert robot.lower == pytest.approx(-robot.upper)
    assert robot.velocity_limit == pytest.approx([1.57, 1.27, 1.57, 1.57, 1.57, 1.57])


@pytest.mark.parametrize('seed', range(5))
def test_elfin3_fk_matches_table_product(seed: int) -> None:
    rng = np.random.default_rng(seed)
    robot = elfin3_model(ToolConfig(tip_xyz=(0.0, 0.0, 0.2)))
    q = rng.uniform(robot.lower, robot.upper)
    assert robot.fk(q).homogeneous == pytest.approx(_elfin3_reference(q, 0.2), abs=1e-9)


def test_elfin3_home_points_the_forceps_down() -> None:
    pose = elfin3_model().fk(ELFIN3_HOME)
    assert pose.rotation[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-3)
    assert pose.translation == pytest.approx([0.30, 0.0, 0.04], abs=2e-4)  # the workspace centre


def test_elfin3_sensor_and_flange_frames() -> None:
    robot = elfin3_model(ToolConfig(sensor_xyz=(0.0, 0.0, 0.02), tip_xyz=(0.01, 0.0, 0.25)))
    q = ELFIN3_HOME
    flange = robot.fk(q, 'flange')
    assert (flange.inverse() * robot.fk(q, 'ft_sensor')).translation == pytest.approx([0, 0, 0.02])
    assert (flange.inverse() * robot.fk(q)).translation == pytest.approx([0.01, 0, 0.25])
    with pytest.raises(KinematicsError, match='no frame'):
        robot.fk(q, 'camera')


@pytest.mark.parametrize('seed', range(5))
def test_psm_fk_matches_modified_dh_product(seed: int) -> None:
    rng = np.random.default_rng(seed)
    robot = psm_model()
    q = rng.uniform(robot.lower, robot.upper)
    assert robot.fk(q).homogeneous == pytest.approx(_psm_reference(q), abs=1e-9)


def test_psm_tip_along_minus_z_of_rcm_when_straight() -> None:
    pose = psm_model().fk(np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]))
    assert pose.translation == pytest.approx([0.0, 0.0, -(0.1 - 0.4318 + 0.4162 + 0.0091)], abs=1e-9)


def test_psm_shaft_passes_through_the_rcm() -> None:
    robot = psm_model()
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(robot.lower, robot.upper)
        pin.forwardKinematics(robot.model, robot.data, q)
        roll = robot.data.oMi[4].translation  # shaft end (roll joint)
        wrist = robot.data.oMi[5].translation  # wrist pitch joint, on the shaft axis
        assert np.linalg.norm(np.cross(roll, wrist)) < 1e-9
        assert robot.velocity_limit.shape == (6,)


def test_bad_joint_vectors_are_named() -> None:
    robot = elfin3_model()
    with pytest.raises(KinematicsError, match='seed must be 6 finite'):
        robot.check_joints([0.0] * 5, 'seed')
    with pytest.raises(KinematicsError, match='joints must be 6 finite'):
        robot.check_joints([0.0, 0.0, np.nan, 0.0, 0.0, 0.0])


def test_copy_shares_no_data() -> None:
    robot = elfin3_model()
    clone = robot.copy()
    clone.fk(np.ones(6))
    assert clone.data is not robot.data
    assert robot.fk(np.zeros(6)).translation[2] == pytest.approx(1.1875)
    assert clone.joint_names == robot.joint_names
