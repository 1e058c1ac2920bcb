"""The scripted operator: palpation and pushing sessions as Touch X stylus motions.

An action is planned in the robot base frame, for the forceps tip: move above a point,
approach it along the (tilted) tool axis, press to the depth at which the phantom model
gives the drawn peak force, then hold (``palpate``) or drag (``push``), and lift off.
The tip path becomes stylus waypoints through the inverse of the teleop mapping (relative
motion, ``scale``, ``leader_to_follower_rpy``; the teleop node engages on the first
sample), so the stylus drives the real teleop chain. Stylus joints come from an
approximate Touch X arm model (:func:`stylus_joints`), for a plausible rig state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from dafoes_ros.devices.touch_x.motion import HapticSample, Waypoint, WaypointMotion
from dafoes_ros.sim.physics import PhantomModel
from dafoes_ros.sim.scene import OperatorScene

#: Height of the transit moves above the phantom surface (m).
HOVER_M = 0.005
#: Approach and lift speed as a fraction of the transit speed.
PRESS_SPEED_FACTOR = 0.35
#: Shortest move (s).
MIN_MOVE_S = 0.2
#: Mean tool turning speed (rad/s); the minimum-jerk peak, 1.875 times more, stays under the
#: teleop's 1 rad/s rate limit.
TURN_SPEED_RAD_S = 0.4
#: Idle time at the start, while the graph connects and teleop engages (s).
SETTLE_S = 0.6
#: Directions the tool is tilted towards (deg, about the base z axis from +x): leaning back
#: towards the robot. From the home pose (ELFIN3_HOME, the phantom under its tip) the Elfin3
#: reaches 20 deg tilts over the phantom in these directions (Jacobian smallest singular value
#: > 0.07) and in the others too (> 0.09); tests/test_teleop_workspace_reach.py checks the
#: whole workspace box.
TILT_AZIMUTH_DEG = (90.0, 270.0)
#: Approximate Touch X arm: shoulder position in the stylus frame (m), link lengths (m).
_SHOULDER = np.array([0.0, 0.0, -0.11])
_LINKS = (0.133, 0.133)


@dataclass(frozen=True)
class Action:
    """One planned action: kind, contact point (base frame, m), depth (m), force aimed at (N)."""

    kind: str
    start_s: float
    end_s: float
    point: tuple[float, float, float]
    depth_m: float
    force_n: float
    approach_deg: float


@dataclass(frozen=True)
class TeleopFrame:
    """What the script needs of the teleop mapping and the robot at engagement."""

    tip_position: np.ndarray
    tip_rotation: np.ndarray
    scale: float
    leader_to_follower: np.ndarray


@dataclass(frozen=True)
class OperatorScript:
    """The stylus motion and the actions it performs."""

    motion: WaypointMotion
    actions: tuple[Action, ...]
    duration_s: float


def stylus_joints(position: np.ndarray, rotation: Rotation) -> tuple[float, ...]:
    """Approximate Touch X joints (rad): base yaw, two arm links (planar IK), gimbal XYZ angles."""
    rel = np.asarray(position) - _SHOULDER
    yaw = math.atan2(rel[0], rel[2])
    reach = math.hypot(rel[0], rel[2])
    l1, l2 = _LINKS
    dist = min(math.hypot(reach, rel[1]), l1 + l2 - 1e-6)
    elbow = math.acos(max(-1.0, min(1.0, (l1 * l1 + l2 * l2 - dist * dist) / (2 * l1 * l2))))
    shoulder = math.atan2(rel[1], reach) + math.asin(l2 * math.sin(elbow) / dist)
    gimbal = rotation.as_euler('xyz')
    return (yaw, shoulder, elbow, *(float(g) for g in gimbal))


class _Planner:
    """Accumulates tip waypoints (position, rotation) at increasing times."""

    def __init__(self, start: np.ndarray, rotation: Rotation, speed: float) -> None:
        self.t = 0.0
        self.speed = speed
        self.position = np.asarray(start, dtype=float)
        self.rotation = rotation
        self.points: list[tuple[float, np.ndarray, Rotation]] = [(0.0, self.position.copy(), rotation)]

    def hold(self, seconds: float) -> None:
        self.t += seconds
        self.points.append((self.t, self.position.copy(), self.rotation))

    def move(self, target: np.ndarray, rotation: Rotation | None = None, speed: float | None = None) -> None:
        target = np.asarray(target, dtype=float)
        rotation = rotation or self.rotation
        distance = float(np.linalg.norm(target - self.position))
        turn = float((rotation * self.rotation.inv()).magnitude())
        self.t += max(MIN_MOVE_S, distance / (speed or self.speed), turn / TURN_SPEED_RAD_S)
        self.position = target
        self.rotation = rotation
        self.points.append((self.t, target.copy(), self.rotation))


def plan_session(
    scene: OperatorScene, model: PhantomModel, frame: TeleopFrame, rng: np.random.Generator
) -> OperatorScript:
    """Plan actions until ``scene.duration_s`` and return the stylus motion performing them."""
    top = model.config.geometry.top_centre
    speed = scene.speed_mm_s * 1e-3
    base_rotation = Rotation.from_matrix(frame.tip_rotation)
    planner = _Planner(frame.tip_position, base_rotation, speed)
    planner.hold(SETTLE_S)
    hover_z = top[2] + HOVER_M
    actions: list[Action] = []
    kinds = scene.actions
    while True:
        kind = kinds[len(actions) % len(kinds)]
        force = float(rng.uniform(*scene.force_n))
        depth = model.depth_for_force(force)
        angle = float(rng.uniform(*scene.approach_deg))
        azimuth = math.radians(float(rng.uniform(*TILT_AZIMUTH_DEG)))
        dwell = float(rng.uniform(*scene.dwell_s))
        drag = float(rng.uniform(*scene.drag_mm)) * 1e-3 if kind == 'push' else 0.0
        heading = float(rng.uniform(0.0, 2.0 * math.pi))
        direction = np.array([math.cos(heading), math.sin(heading), 0.0])
        half = np.array(scene.area_mm) * 0.5e-3
        point = top[:2] + rng.uniform(-half, half)
        point = np.clip(point + direction[:2] * drag, top[:2] - half, top[:2] + half) - direction[:2] * drag
        contact = np.array([point[0], point[1], top[2]])
        tilt = Rotation.from_rotvec(
            math.radians(angle) * np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
        )
        rotation = tilt * base_rotation
        axis = rotation.as_matrix()[:, 2]  # flange -> tip
        slant = 1.0 / max(abs(axis[2]), 0.5)
        approach = contact - axis * HOVER_M * slant  # at hover height, up the tool axis
        press = contact + axis * depth * slant
        estimate = (
            planner.t
            + np.linalg.norm(approach[:2] - planner.position[:2]) / speed
            + 2 * (HOVER_M + depth) / (speed * PRESS_SPEED_FACTOR)
            + dwell
            + drag / (speed * PRESS_SPEED_FACTOR)
            + 1.0
        )
        if estimate > scene.duration_s:
            break
        start = planner.t
        planner.move(approach, rotation)
        planner.move(press, speed=speed * PRESS_SPEED_FACTOR)
        planner.hold(dwell)
        if drag:
            planner.move(press + direction * drag, speed=speed * PRESS_SPEED_FACTOR)
        planner.move(planner.position - axis * (depth + HOVER_M) * slant, speed=speed * PRESS_SPEED_FACTOR)
        actions.append(
            Action(kind, start, planner.t, (contact[0], contact[1], contact[2]), depth, force, angle)
        )
    planner.move(np.array([planner.position[0], planner.position[1], hover_z]), base_rotation)
    planner.hold(max(0.0, scene.duration_s - planner.t))
    return OperatorScript(_stylus_motion(planner.points, frame), tuple(actions), planner.t)


def _stylus_motion(points: list[tuple[float, np.ndarray, Rotation]], frame: TeleopFrame) -> WaypointMotion:
    """Invert the teleop mapping: tip displacement -> stylus displacement, tip turn -> stylus turn."""
    lf = Rotation.from_matrix(frame.leader_to_follower)
    base = Rotation.from_matrix(frame.tip_rotation)
    waypoints = []
    for t, position, rotation in points:
        stylus = lf.inv().apply(position - frame.tip_position) / frame.scale
        turn = lf.inv() * (rotation * base.inv()) * lf
        q = turn.as_quat()  # x y z w
        if q[3] < 0:
            q = -q
        sample = HapticSample(
            position=(float(stylus[0]), float(stylus[1]), float(stylus[2])),
            orientation=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
            joints=stylus_joints(stylus, turn),  # type: ignore[arg-type]
            buttons=0,
        )
        waypoints.append(Waypoint(t, sample))
    return WaypointMotion(waypoints)
