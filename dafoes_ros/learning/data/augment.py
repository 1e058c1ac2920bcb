"""Augmentation: kinematic-aware (image + state + force + IK) and task-independent (image only).

Kinematic-aware transforms are linear maps ``A`` of the camera frame that keep the optical
axis: a rotation about it (``Rz(theta)``, ``|theta| <= rotation_deg``) or a mirror
(``diag(-1, 1, 1)`` horizontal flip, ``diag(1, -1, 1)`` vertical flip). For a pinhole camera
the image moves by the affine pixel map ``K A K^-1``, exactly. In the robot base frame
(``T_base_camera = [R | t]``) the map is ``M = R A R^T`` about the camera centre ``t``:

* position ``p' = M (p - t) + t``; linear velocity ``v' = M v``;
* orientation ``R_tool' = M R_tool`` for a rotation, ``M R_tool M`` for a mirror (conjugation:
  the mirror image of a frame, made right-handed again, so it stays a proper rotation);
* angular velocity ``w' = det(M) M w`` (a pseudo-vector);
* forces: base-frame vectors ``f' = M f``; tool-frame labels ``f_t' = R_tool'^T M R_tool f_t``;
  torques as pseudo-vectors;
* joints: re-solved by inverse kinematics for the new tool pose, seeded by the original
  joints (:mod:`.ik`). A failed IK leaves the sample un-augmented and is counted.

The leader's slots (desired joints/torques, i.e. the haptic device for DaFoEs) are left as
recorded, and so are joint velocities and torques: no model here maps them consistently.
Differences from the public reference, which are bugs there: the range is the paper's
+-20 deg (the reference uses +-10 and passes degrees to ``cos``/``sin``), a flip is conjugated
into a proper rotation (the reference composes a reflection, determinant -1), and joints are
re-solved (the reference negates two joint angles). Task-independent augmentations (random
zoom and crop, brightness, contrast, hue) change only the image. Every random draw comes
from the generator passed in, so a seed reproduces a sample.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from dafoes_ros.learning.data.ik import Solver
from dafoes_ros.learning.data.layout import (
    ANGULAR_VELOCITY,
    FORCE_SENSOR_FORCE,
    FORCE_SENSOR_TORQUE,
    JOINTS,
    LINEAR_VELOCITY,
    ORIENTATION,
    POSITION,
)
from dafoes_ros.learning.data.visual import to_chw

HFLIP = np.diag([-1.0, 1.0, 1.0])
VFLIP = np.diag([1.0, -1.0, 1.0])


@dataclass(frozen=True)
class AugmentConfig:
    """What training-time augmentation does (probabilities per sample)."""

    kinematic: bool = True
    rotation_deg: float = 20.0
    p_rotate: float = 0.5
    p_hflip: float = 0.5
    p_vflip: float = 0.2
    zoom_max: float = 1.15
    p_zoom: float = 0.5
    brightness: float = 0.2
    contrast: float = 0.2
    hue: float = 0.03

    def to_dict(self) -> dict[str, Any]:
        """Plain dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AugmentConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        unknown = set(data) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f'AugmentConfig: unknown keys {sorted(unknown)}')
        return cls(**data)


def rotation_z(deg: float) -> np.ndarray:
    """Rotation about the optical axis by ``deg`` degrees."""
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pixel_map(k: np.ndarray, a: np.ndarray) -> np.ndarray:
    """2x3 affine pixel map ``K A K^-1`` of a camera-frame map ``a`` that keeps the optical axis."""
    h = k @ a @ np.linalg.inv(k)
    return (h / h[2, 2])[:2]


def warp_frame(frame: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """Apply a 2x3 pixel map to an (H, W, 3) uint8 frame, bilinear (outside: black)."""
    return cv2.warpAffine(frame, affine, (frame.shape[1], frame.shape[0]), flags=cv2.INTER_LINEAR)


#: The forceps' own symmetry: the reflection about the plane of their jaws (the tool frame's
#: x-z plane, the shaft along z). A mirror of the camera image maps the tool onto the tool
#: mirrored about that plane, i.e. the pose ``m R TOOL_MIRROR``: a proper rotation.
TOOL_MIRROR = np.diag([1.0, -1.0, 1.0])


def transform_state(states: np.ndarray, forces: np.ndarray, a: np.ndarray, t_base_camera: np.ndarray,
                    label_frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Apply the camera-frame map ``a`` to (T, 54) states and a (3,) force label (joints untouched).

    ``label_frame`` ('tool' or 'base') is the frame of the force label and force-sensor slots.
    With ``m`` the map in the base frame, a tool point ``q`` (tool frame) at ``p + R q`` goes to
    ``m (p + R q)``: the new pose is ``(m p, m R)`` for a rotation, and ``(m p, m R S)`` for a
    mirror, with ``S`` = :data:`TOOL_MIRROR` (the tool is symmetric under ``S``, so the same
    points), whatever the camera's pose and in whichever order rotation and flips compose.
    """
    t = np.asarray(t_base_camera, dtype=np.float64).reshape(4, 4)
    m = t[:3, :3] @ a @ t[:3, :3].T
    det = float(np.sign(np.linalg.det(m)))
    out = np.array(states, dtype=np.float64)
    out[:, POSITION] = (out[:, POSITION] - t[:3, 3]) @ m.T + t[:3, 3]
    r = Rotation.from_quat(out[:, ORIENTATION]).as_matrix()
    r_new = m @ r @ TOOL_MIRROR if det < 0 else m @ r  # (T, 3, 3), broadcast over the window
    out[:, ORIENTATION] = _positive_w(Rotation.from_matrix(r_new).as_quat())
    out[:, LINEAR_VELOCITY] = out[:, LINEAR_VELOCITY] @ m.T
    out[:, ANGULAR_VELOCITY] = det * out[:, ANGULAR_VELOCITY] @ m.T
    force = np.asarray(forces, dtype=np.float64)
    if label_frame == 'base':
        out[:, FORCE_SENSOR_FORCE] = out[:, FORCE_SENSOR_FORCE] @ m.T
        out[:, FORCE_SENSOR_TORQUE] = det * out[:, FORCE_SENSOR_TORQUE] @ m.T
        return out, m @ force
    # Tool frame: the last frame's rotation carries the label; force-sensor slots follow it too.
    to_new = np.einsum('tji,jk,tkl->til', r_new, m, r)
    out[:, FORCE_SENSOR_FORCE] = np.einsum('tij,tj->ti', to_new, out[:, FORCE_SENSOR_FORCE])
    out[:, FORCE_SENSOR_TORQUE] = det * np.einsum('tij,tj->ti', to_new, out[:, FORCE_SENSOR_TORQUE])
    return out, to_new[-1] @ force


def _positive_w(q: np.ndarray) -> np.ndarray:
    return np.where(q[..., 3:4] < 0, -q, q)


def solve_joints(states: np.ndarray, original: np.ndarray, solver: Solver) -> np.ndarray | None:
    """Re-solve the joint slots of transformed ``states`` seeded by ``original``; None if any fails.

    The first frame is seeded by its original joints; each later frame by the previous
    solution moved by the original joint step between the two frames (same branch, few
    iterations).
    """
    out = states.copy()
    previous: np.ndarray | None = None
    for i in range(len(states)):
        target = np.concatenate([states[i, POSITION], states[i, ORIENTATION]])
        seed = original[i, JOINTS]
        if previous is not None:
            seed = seed.copy()
            seed[:len(previous)] = previous + (original[i, JOINTS] - original[i - 1, JOINTS])[:len(previous)]
        joints = solver(seed, target)
        if joints is None:
            return None
        out[i, JOINTS.start:JOINTS.start + len(joints)] = joints
        previous = joints
    return out


def draw_camera_map(rng: np.random.Generator, config: AugmentConfig) -> tuple[np.ndarray, str]:
    """A random camera-frame map (rotation, flips) and a tag naming it ('' = identity)."""
    a = np.eye(3)
    tags: list[str] = []
    if rng.random() < config.p_rotate:
        deg = float(rng.uniform(-config.rotation_deg, config.rotation_deg))
        a = rotation_z(deg) @ a
        tags.append(f'rot{deg:+.1f}')
    if rng.random() < config.p_hflip:
        a = HFLIP @ a
        tags.append('hflip')
    if rng.random() < config.p_vflip:
        a = VFLIP @ a
        tags.append('vflip')
    return a, ','.join(tags)


def zoom_crop_map(rng: np.random.Generator, config: AugmentConfig, size: int) -> np.ndarray | None:
    """A random zoom-and-crop pixel map (2x3), or None when not drawn."""
    if config.zoom_max <= 1.0 or rng.random() >= config.p_zoom:
        return None
    s = float(rng.uniform(1.0, config.zoom_max))
    margin = size * (1.0 - 1.0 / s)
    x0, y0 = rng.uniform(0.0, margin, size=2)
    return np.array([[s, 0.0, -s * x0], [0.0, s, -s * y0]])


def hue_rotation(angle: float) -> np.ndarray:
    """3x3 RGB rotation by ``angle`` (rad) about the grey axis: a hue shift keeping grey grey."""
    u = np.full(3, 1.0 / np.sqrt(3.0))
    cross = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.cos(angle) * np.eye(3) + (1 - np.cos(angle)) * np.outer(u, u) + np.sin(angle) * cross


def photometric(frames: np.ndarray, rng: np.random.Generator, config: AugmentConfig,
                affine: np.ndarray | None = None) -> np.ndarray:
    """Brightness, contrast (about the mean grey) and hue jitter as one affine colour map.

    One draw for all frames of a window; uint8 (T, H, W, 3) in, uint8 (T, 3, H, W) out
    (channel planes, as the models take them), saturated. With ``affine`` each frame is first
    warped by that 2x3 pixel map (:func:`warp_frame`), in the same pass; the mean grey is the
    source frames'.
    """
    b = rng.uniform(1 - config.brightness, 1 + config.brightness)
    c = rng.uniform(1 - config.contrast, 1 + config.contrast)
    angle = rng.uniform(-config.hue, config.hue) * 2 * np.pi
    grey = b * float(np.mean(frames[:, ::4, ::4]))  # the mean grey, from a 1/16 subsample
    colour = np.hstack([c * b * hue_rotation(angle), np.full((3, 1), (1 - c) * grey)]).astype(np.float32)
    if affine is None:
        return to_chw(frames, lambda f: cv2.transform(f, colour))
    return to_chw(frames, lambda f: cv2.transform(warp_frame(f, affine), colour))


def compose(first: np.ndarray, then: np.ndarray) -> np.ndarray:
    """2x3 affine ``then o first``."""
    a = np.vstack([first, [0.0, 0.0, 1.0]])
    b = np.vstack([then, [0.0, 0.0, 1.0]])
    return (b @ a)[:2]
