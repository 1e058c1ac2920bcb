"""The default workspace box is reachable with margin from the home pose.

A grid over the whole default box (corners, edges and faces included) is solved by
``solve_ik`` from ``ELFIN3_HOME`` with the forceps vertical and tilted 10 and 20 deg in
twelve directions: every point is reached, in the home's arm branch, with every joint at
least ``JOINT_MARGIN`` inside its limits and the tool Jacobian's smallest singular value
above ``SIGMA_MIN`` (what DiffIK sees: it damps below ``singular_sigma`` = 0.03). The
per-cycle DiffIK, started at home, tracks straight paths from the centre to every corner at
``mapping.max_speed``. Measured with the defaults (tip at (0.30, 0, 0.04)): smallest singular
value 0.137 vertical, 0.099 at 10 deg, 0.055 at 20 deg; smallest joint margin 0.63, 0.43 and
0.25 rad. With the former home (tip at (0.45, 0, 0.10)) 22 of these 105 points were out of
reach with the forceps vertical and DiffIK stalled centimetres short of the far corners.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from dafoes_ros.core.kinematics import ELFIN3_HOME, DiffIK, elfin3_model, solve_ik
from dafoes_ros.core.teleop import TeleopConfig, TeleopController, WorkspaceConfig
from dafoes_ros.sim.physics import PhantomGeometry

ROOT = Path(__file__).resolve().parents[1]
#: Grid points along x, y, z (ends included: corners, edges and faces are on the grid).
GRID = (7, 5, 3)
#: Smallest singular value of the 6 x 6 tool Jacobian allowed anywhere in the box, per tilt.
SIGMA_MIN = {0: 0.10, 10: 0.08, 20: 0.05}
#: Distance every joint keeps from its limits anywhere in the box (rad), per tilt.
JOINT_MARGIN = {0: 0.5, 10: 0.3, 20: 0.2}
#: Tilt directions: azimuth about the base z axis from +x (deg).
AZIMUTHS = tuple(range(0, 360, 30))
#: Tracking error allowed along a straight path and at its end (m).
TRACKING_TOL = 0.0005


def _down() -> np.ndarray:
    return elfin3_model().fk(ELFIN3_HOME).rotation


def _tilted(azimuth_deg: float, tilt_deg: float) -> np.ndarray:
    """The home orientation tilted ``tilt_deg`` (about the tip) towards ``azimuth_deg``."""
    a = np.radians(azimuth_deg)
    axis = np.array([-np.sin(a), np.cos(a), 0.0])
    return pin.exp3(axis * np.radians(tilt_deg)) @ _down()


def _grid(config: WorkspaceConfig) -> list[np.ndarray]:
    centre, size = np.array(config.centre), np.array(config.size)
    axes = [np.linspace(-s / 2, s / 2, n) for s, n in zip(size, GRID, strict=True)]
    return [centre + np.array(d) for d in itertools.product(*axes)]


def _corners(config: WorkspaceConfig) -> list[np.ndarray]:
    centre, size = np.array(config.centre), np.array(config.size)
    return [centre + np.array(d) for d in itertools.product(*[(-s / 2, s / 2) for s in size])]


def test_the_workspace_is_centred_on_the_home_tip_and_the_rig_follows_it() -> None:
    home = elfin3_model().fk(ELFIN3_HOME)
    centre = np.array(WorkspaceConfig().centre)
    assert home.translation == pytest.approx(centre, abs=1e-4)
    assert home.rotation[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-4)  # forceps down
    assert TeleopConfig().workspace.centre == WorkspaceConfig().centre
    text = (ROOT / 'config' / 'teleop.yaml').read_text(encoding='utf-8')
    workspace = yaml.safe_load(text)['teleop']['ros__parameters']['workspace']
    assert workspace['centre'] == pytest.approx(centre, abs=1e-12)
    phantom = np.array(PhantomGeometry().centre)  # the simulated phantom lies under the home tip
    assert phantom == pytest.approx(centre - np.array([0.0, 0.0, 0.005]), abs=1e-4)


@pytest.mark.parametrize('tilt', sorted(SIGMA_MIN))
def test_every_grid_point_is_solved_within_limits_away_from_singularities(tilt: int) -> None:
    robot = elfin3_model()
    rotations = [_down()] if tilt == 0 else [_tilted(a, tilt) for a in AZIMUTHS]
    sigmas, margins, failed = [], [], []
    for point in _grid(WorkspaceConfig()):
        for rotation in rotations:
            result = solve_ik(robot, pin.SE3(rotation, point), ELFIN3_HOME)
            if not result.success:
                failed.append(point.round(3).tolist())
                continue
            q = result.joints
            assert q[2] > 0.1 and q[4] > 0.1, q  # the home's branch: elbow up, wrist not flipped
            _, jacobian = robot.tool_pose_and_jacobian(q)
            sigmas.append(float(np.linalg.svd(jacobian, compute_uv=False)[-1]))
            margins.append(float(np.min(np.minimum(q - robot.lower, robot.upper - q))))
    assert not failed, f'{len(failed)} points out of reach at {tilt} deg: {failed[:5]}'
    assert len(sigmas) == np.prod(GRID) * len(rotations)
    print(f'\n{tilt} deg: smallest singular value {min(sigmas):.3f}, joint margin {min(margins):.3f} rad')
    assert min(sigmas) >= SIGMA_MIN[tilt]
    assert min(margins) >= JOINT_MARGIN[tilt]


@pytest.mark.parametrize('tilt', [0, 20])
def test_diffik_tracks_straight_paths_from_the_centre_to_every_corner(tilt: int) -> None:
    """At ``max_speed``, without velocity clamps, damping or lag: the tip stays on the path."""
    config = TeleopConfig()
    robot = elfin3_model()
    ik = DiffIK(robot, config.period_s, config.ik)
    centre = np.array(config.workspace.centre)
    step = config.mapping.max_speed * config.period_s
    rotations = [_down()] if tilt == 0 else [_tilted(a, tilt) for a in AZIMUTHS]
    for rotation, corner in itertools.product(rotations, _corners(config.workspace)):
        # start at home, or with the tool already tilted there (solved from home)
        q = ELFIN3_HOME.copy()
        if tilt:
            q = solve_ik(robot, pin.SE3(rotation, centre), ELFIN3_HOME).joints
        cycles = int(np.ceil(np.linalg.norm(corner - centre) / step))
        worst = 0.0
        for k in range(1, cycles + 1):
            target = pin.SE3(rotation, centre + (corner - centre) * k / cycles)
            result = ik.step(q, target)
            assert not (result.velocity_clamped or result.position_clamped or result.singular), (corner, k)
            q = result.joints
            worst = max(worst, float(np.linalg.norm(robot.fk(q).translation - target.translation)))
        assert worst < TRACKING_TOL, (corner, worst)
        assert np.linalg.norm(robot.fk(q).translation - corner) < TRACKING_TOL


def test_the_controller_drives_the_tip_into_every_corner() -> None:
    """The whole chain: a stylus pushed past each corner brings the tip to the clamped corner."""
    config = TeleopConfig()
    margin = config.workspace.target_margin
    centre, half = np.array(config.workspace.centre), np.array(config.workspace.size) / 2
    for sign in itertools.product((-1.0, 1.0), repeat=3):
        controller = TeleopController(config)
        controller.on_joints(ELFIN3_HOME, 0)
        now = 0
        for cycle in range(250):  # 1.25 s: the 91 mm diagonal takes 0.92 s at 0.1 m/s
            now += 5_000_000
            stylus = np.zeros(3) if cycle < 2 else 1.2 * np.array(sign) * half / config.mapping.scale
            controller.on_leader(stylus, np.array([0.0, 0.0, 0.0, 1.0]), False, now)
            command = controller.step(now)
            assert command is not None
            assert not any(e == 'singular' or e.startswith('refused') for e in command.events), command
        goal = centre + np.array(sign) * (half - margin)
        assert np.linalg.norm(controller.robot.fk(command.joints).translation - goal) < TRACKING_TOL, sign
