"""Kinematic-aware augmentation: consistency of image, pose, velocities, forces and IK joints."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from dafoes_ros.core.kinematics import as_se3, elfin3_model, pose_error, psm_model
from dafoes_ros.learning.data import (
    AugmentConfig,
    DatasetStats,
    ForceDataset,
    Solver,
    SourceInfo,
    VisualConfig,
    generalize,
    pinocchio_solver,
    project_point,
    read_dafoes_scene,
)
from dafoes_ros.learning.data.augment import (
    HFLIP,
    VFLIP,
    photometric,
    pixel_map,
    rotation_z,
    solve_joints,
    transform_state,
    warp_frame,
)
from dafoes_ros.learning.data.cache import cache_clip
from dafoes_ros.learning.data.layout import ANGULAR_VELOCITY, JOINTS, LINEAR_VELOCITY, ORIENTATION, POSITION
from dafoes_ros.learning.data.synthetic import SyntheticCamera, robot_states, write_dafoes_scene

DT = 0.005
STATES = generalize(robot_states(40, seed=3), np.arange(40) * DT)
T_BC = SyntheticCamera().t_base_camera()
SOLVE = pinocchio_solver('elfin3')
ROBOT = elfin3_model()
SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def camera_map(deg: float, h: bool, v: bool) -> np.ndarray:
    a = rotation_z(deg)
    if h:
        a = HFLIP @ a
    if v:
        a = VFLIP @ a
    return a


maps = st.builds(camera_map, st.floats(-20, 20), st.booleans(), st.booleans())


@SETTINGS
@given(a=maps, frame=st.integers(0, 39))
def test_fk_of_new_joints_is_the_transformed_pose(a: np.ndarray, frame: int) -> None:
    moved, _ = transform_state(STATES[frame : frame + 1], np.zeros(3), a, T_BC, 'tool')
    r = Rotation.from_quat(moved[0, ORIENTATION]).as_matrix()
    assert np.linalg.det(r) == pytest.approx(1.0) and np.allclose(r.T @ r, np.eye(3))
    solved = solve_joints(moved, STATES[frame : frame + 1], SOLVE)
    if solved is None:  # unreachable on this branch: reported by the caller (rate tested below)
        return
    q = solved[0, JOINTS][:6]
    assert ROBOT.within_limits(q)
    pos_err, rot_err = pose_error(ROBOT.fk(q), _se3(moved[0]))
    assert pos_err < 1e-4 and np.rad2deg(rot_err) < 0.1


def _se3(state: np.ndarray) -> pin.SE3:
    return as_se3(np.concatenate([state[POSITION], state[ORIENTATION]]))


@pytest.mark.parametrize('a', [HFLIP, VFLIP, rotation_z(20.0), rotation_z(-20.0)])
def test_ik_solves_most_frames_of_a_clip(a: np.ndarray) -> None:
    moved, _ = transform_state(STATES, np.zeros(3), a, T_BC, 'tool')
    solved = [
        solve_joints(moved[i : i + 1], STATES[i : i + 1], SOLVE) is not None for i in range(len(STATES))
    ]
    assert np.mean(solved) >= 0.75


@SETTINGS
@given(a=maps, frame=st.integers(0, 30), base=st.booleans())
def test_transform_then_inverse_returns_original(a: np.ndarray, frame: int, base: bool) -> None:
    window = STATES[frame : frame + 5].copy()
    window[:, 0:6] = np.random.default_rng(frame).normal(size=(5, 6))
    force = np.array([0.3, -1.2, 2.0])
    frame_name = 'base' if base else 'tool'
    moved, f = transform_state(window, force, a, T_BC, frame_name)
    back, f_back = transform_state(moved, f, np.linalg.inv(a), T_BC, frame_name)
    np.testing.assert_allclose(back[:, :19], window[:, :19], atol=1e-9)
    np.testing.assert_allclose(f_back, force, atol=1e-9)
    k = SyntheticCamera().k
    there, back_again = (np.vstack([pixel_map(k, m), [0, 0, 1]]) for m in (a, np.linalg.inv(a)))
    np.testing.assert_allclose(back_again @ there, np.eye(3), atol=1e-9)


@SETTINGS
@given(a=maps)
def test_velocities_and_forces_follow_the_transformed_motion(a: np.ndarray) -> None:
    moved, f_tool = transform_state(STATES, np.array([0.5, -0.2, 1.0]), a, T_BC, 'tool')
    recomputed = generalize(_as26(moved), np.arange(40) * DT)
    np.testing.assert_allclose(moved[1:, LINEAR_VELOCITY], recomputed[1:, LINEAR_VELOCITY], atol=1e-7)
    np.testing.assert_allclose(moved[1:, ANGULAR_VELOCITY], recomputed[1:, ANGULAR_VELOCITY], atol=1e-7)
    m = T_BC[:3, :3] @ a @ T_BC[:3, :3].T
    r, r_new = (Rotation.from_quat(s[-1, ORIENTATION]).as_matrix() for s in (STATES, moved))
    np.testing.assert_allclose(r_new @ f_tool, m @ r @ np.array([0.5, -0.2, 1.0]), atol=1e-9)


def _as26(states54: np.ndarray) -> np.ndarray:
    out = np.zeros((len(states54), 26))
    out[:, 0:7] = states54[:, 6:13]
    return out


def _dot_centroid(image: np.ndarray) -> np.ndarray:
    weight = np.clip(image.min(axis=2).astype(float) - 150.0, 0.0, None)  # the texture stays below 150
    ys, xs = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    return np.array([(xs * weight).sum(), (ys * weight).sum()]) / weight.sum()


@pytest.mark.parametrize('a', [rotation_z(17.0), rotation_z(-20.0), HFLIP, VFLIP, HFLIP @ rotation_z(8.0)])
def test_projected_tool_tip_lands_on_the_tool_in_the_transformed_image(tmp_path: Path, a: np.ndarray) -> None:
    camera = SyntheticCamera(width=160, height=120, focal=150.0)
    clip = read_dafoes_scene(write_dafoes_scene(tmp_path / 's', 2, camera=camera, width=160, height=120), 's')
    cached = cache_clip(clip, VisualConfig(size=120), tmp_path / 'cache')
    k_out = cached.windows[1].intrinsics(clip.camera_k)
    image = np.array(cached.array[1])
    tip = project_point(k_out, clip.t_base_camera, clip.states[1, POSITION])
    assert np.linalg.norm(_dot_centroid(image) - tip) < 0.3
    moved, _ = transform_state(clip.states[1:2], np.zeros(3), a, clip.t_base_camera, 'tool')
    warped = warp_frame(image, pixel_map(k_out, a))
    new_tip = project_point(k_out, clip.t_base_camera, moved[0, POSITION])
    assert np.linalg.norm(new_tip - tip) > 1.0
    assert np.linalg.norm(_dot_centroid(warped) - new_tip) < 0.3


def _dataset(tmp_path: Path, solver: Solver, config: AugmentConfig) -> ForceDataset:
    camera = SyntheticCamera()
    clip = read_dafoes_scene(write_dafoes_scene(tmp_path / 's', 8, camera=camera), 's')
    stats = DatasetStats.compute([clip.states], [clip.forces])
    visual = VisualConfig(size=24)
    frames = {clip.key: cache_clip(clip, visual, tmp_path / 'cache')}
    return ForceDataset(
        [clip],
        stats,
        window=3,
        frames=frames,
        visual=visual,
        augment=config,
        sources={'s': SourceInfo(solver=solver)},
        seed=7,
    )


def test_failed_ik_keeps_the_sample_unaugmented(tmp_path: Path) -> None:
    only_kinematic = AugmentConfig(
        p_rotate=1.0, p_hflip=1.0, p_vflip=0.0, p_zoom=0.0, brightness=0.0, contrast=0.0, hue=0.0
    )
    failing = _dataset(tmp_path, lambda seed, target: None, only_kinematic)
    plain = ForceDataset(failing.clips, failing.stats, window=3, frames=failing.frames, visual=failing.visual)
    for i in range(len(failing)):
        got, ref = failing[i], plain[i]
        assert got['meta']['augmented'] == 'ik_failed'
        for key in ('state', 'force', 'image'):
            assert np.array_equal(got[key].numpy(), ref[key].numpy())
    assert failing.ik_failures == len(failing)
    working = _dataset(tmp_path, SOLVE, only_kinematic)
    sample = working[0]
    assert sample['meta']['augmented'].startswith('rot') and 'hflip' in sample['meta']['augmented']
    assert not np.allclose(sample['state'].numpy(), plain[0]['state'].numpy())


def test_augmentation_is_seeded_and_reproducible(tmp_path: Path) -> None:
    ds = _dataset(tmp_path, SOLVE, AugmentConfig())
    first = [ds[i] for i in range(len(ds))]
    again = [ds[i] for i in range(len(ds))]
    for x, y in zip(first, again, strict=True):
        assert np.array_equal(x['image'].numpy(), y['image'].numpy()) and x['meta'] == y['meta']
    ds.set_epoch(1)
    changed = [not np.array_equal(ds[i]['image'].numpy(), first[i]['image'].numpy()) for i in range(len(ds))]
    assert any(changed)
    frames = np.random.default_rng(0).integers(0, 255, (2, 8, 8, 3), dtype=np.uint8)
    a = photometric(frames, np.random.default_rng(5), AugmentConfig())
    b = photometric(frames, np.random.default_rng(5), AugmentConfig())
    assert a.shape == (2, 3, 8, 8) and np.array_equal(a, b)
    assert not np.array_equal(a, frames.transpose(0, 3, 1, 2))


def test_psm_solver_re_solves_a_rotated_pose() -> None:
    robot = psm_model()
    q = np.array([0.1, -0.2, 0.12, 0.3, 0.2, -0.1])
    pose = robot.fk(q)
    state = np.zeros((1, 54))
    state[0, POSITION] = pose.translation
    state[0, ORIENTATION] = Rotation.from_matrix(pose.rotation).as_quat()
    state[0, 19:25] = q
    t_bc = np.eye(4)
    t_bc[:3, 3] = pose.translation + np.array([0.01, 0.0, -0.08])
    moved, _ = transform_state(state, np.zeros(3), rotation_z(15.0), t_bc, 'base')
    solved = solve_joints(moved, state, pinocchio_solver('psm'))
    assert solved is not None
    pos_err, rot_err = pose_error(robot.fk(solved[0, 19:25]), _se3(moved[0]))
    assert pos_err < 1e-4 and np.rad2deg(rot_err) < 0.1


def test_datasets_pickle_for_spawned_workers(tmp_path: Path) -> None:
    ds = _dataset(tmp_path, SOLVE, AugmentConfig())
    clone = pickle.loads(pickle.dumps(ds))
    assert np.array_equal(clone[3]['image'].numpy(), ds[3]['image'].numpy())
    assert np.array_equal(clone[3]['state'].numpy(), ds[3]['state'].numpy())


def _camera_pose(deg_x: float, deg_roll: float) -> np.ndarray:
    """A camera above the workspace looking down (z down), tilted by ``deg_x`` and rolled."""
    down = Rotation.from_euler('x', 180.0, degrees=True)
    tilt = Rotation.from_euler('x', deg_x, degrees=True)
    roll = Rotation.from_euler('z', deg_roll, degrees=True)
    t = np.eye(4)
    t[:3, :3] = (tilt * down * roll).as_matrix()
    t[:3, 3] = [0.30, -0.25 * np.sin(np.radians(deg_x)), 0.35]
    return t


#: Points of the forceps in the tool frame: the two jaw tips, their hinge, a point up the shaft.
TOOL_POINTS = np.array([[0.004, 0.0, 0.0], [-0.004, 0.0, 0.0], [0.0, 0.0, -0.015], [0.0, 0.0, -0.06]])


@pytest.mark.parametrize('camera', [(0.0, 0.0), (40.0, 0.0), (25.0, 30.0)], ids=['down', 'oblique', 'rolled'])
@pytest.mark.parametrize('a', [HFLIP, VFLIP, HFLIP @ rotation_z(8.0), rotation_z(-15.0) @ VFLIP,
                               rotation_z(12.0) @ HFLIP @ VFLIP, rotation_z(17.0)],
                         ids=['h', 'v', 'h.rot', 'rot.v', 'rot.h.v', 'rot'])
def test_the_new_tool_pose_is_the_tool_the_warped_image_shows(
    camera: tuple[float, float], a: np.ndarray
) -> None:
    """Every point of the tool in its new pose projects where the image warp puts that point."""
    t_bc = _camera_pose(*camera)
    k = SyntheticCamera().k
    state = STATES[5:6].copy()
    state[0, POSITION] = [0.31, 0.02, 0.03]
    state[0, ORIENTATION] = Rotation.from_euler('xyz', [170.0, 12.0, 35.0], degrees=True).as_quat()
    moved, _ = transform_state(state, np.zeros(3), a, t_bc, 'tool')
    r, r_new = (Rotation.from_quat(s[0, ORIENTATION]).as_matrix() for s in (state, moved))
    assert np.linalg.det(r_new) == pytest.approx(1.0)
    warp = pixel_map(k, a)
    before = project_point(k, t_bc, state[0, POSITION] + TOOL_POINTS @ r.T)
    after = project_point(k, t_bc, moved[0, POSITION] + TOOL_POINTS @ r_new.T)
    np.testing.assert_allclose(after, before @ warp[:, :2].T + warp[:, 2], atol=1e-6)
