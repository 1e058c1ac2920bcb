"""DaFoEs 26-vector -> generalized 54-vector, offline (whole clips) and live (a stream).

Velocities are first-order backward differences at the state rate (paper, "Data
generalization"): ``v_k = (p_k - p_{k-1}) / dt`` and ``w_k = log(R_k R_{k-1}^T) / dt``, the
angular velocity in the base frame from the relative rotation of consecutive quaternions
(not a difference of quaternion components). The first sample of a clip or stream has zero
velocity, so offline and live values agree sample for sample. The same differences fill the
velocity slots of 54-slot sources (dVRK) by default (:func:`recompute_velocities`), so a mixed
set holds one definition; a row after a skipped one differences over the gap (its true ``dt``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dafoes_ros.formats.scene import ROBOT_ORIENTATION, ROBOT_POSITION
from dafoes_ros.learning.data.layout import (
    ANGULAR_VELOCITY,
    DAFOES_TO_STATE,
    LINEAR_VELOCITY,
    ORIENTATION,
    POSITION,
    STATE_SIZE,
)

DAFOES_SIZE = 26


def _check_rows(states: np.ndarray) -> np.ndarray:
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != DAFOES_SIZE:
        raise ValueError(f'expected an (N, {DAFOES_SIZE}) array of states, got shape {states.shape}')
    return states


def angular_velocity(q_prev: np.ndarray, q_next: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """Base-frame angular velocity taking quaternions (x, y, z, w) ``q_prev`` to ``q_next`` in ``dt``."""
    rel = Rotation.from_quat(q_next) * Rotation.from_quat(q_prev).inv()
    return rel.as_rotvec() / np.asarray(dt, dtype=np.float64).reshape(-1, 1)


def pose_velocities(positions: np.ndarray, quaternions: np.ndarray,
                    times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular velocity of a pose sequence for every row (first row zero).

    The one definition used for every source (DaFoEs rows, dVRK rows with
    ``velocities='recompute'``, the live stream).

    Args:
        positions: (N, 3) positions.
        quaternions: (N, 4) orientations (x, y, z, w).
        times_s: (N,) strictly increasing times in seconds.

    Raises:
        ValueError: times not strictly increasing (the message gives the first bad row).
    """
    positions = np.asarray(positions, dtype=np.float64)
    times_s = np.asarray(times_s, dtype=np.float64)
    lin = np.zeros((len(positions), 3))
    ang = np.zeros((len(positions), 3))
    if len(positions) < 2:
        return lin, ang
    dt = np.diff(times_s)
    if np.any(dt <= 0):
        row = int(np.argmax(dt <= 0)) + 1
        raise ValueError(f'timestamps not strictly increasing at row {row}')
    lin[1:] = np.diff(positions, axis=0) / dt[:, None]
    ang[1:] = angular_velocity(quaternions[:-1], quaternions[1:], dt)
    return lin, ang


def velocities(states: np.ndarray, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular velocity of the robot pose for every row (first row zero).

    Args:
        states: (N, 26) DaFoEs states.
        times_s: (N,) strictly increasing times in seconds.
    """
    states = _check_rows(states)
    return pose_velocities(states[:, ROBOT_POSITION], states[:, ROBOT_ORIENTATION], times_s)


def recompute_velocities(states: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """(N, 54) generalized states with the velocity slots recomputed from their pose slots.

    Gives a 54-slot source (dVRK) the velocities DaFoEs rows get (:func:`pose_velocities`).
    """
    out = np.array(states, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != STATE_SIZE:
        raise ValueError(f'expected an (N, {STATE_SIZE}) array of states, got shape {out.shape}')
    out[:, LINEAR_VELOCITY], out[:, ANGULAR_VELOCITY] = pose_velocities(
        out[:, POSITION], out[:, ORIENTATION], times_s)
    return out


def to_generalized(states: np.ndarray, lin: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Fill (N, 54) generalized states from (N, 26) states and their velocities."""
    states = _check_rows(states)
    out = np.zeros((len(states), STATE_SIZE), dtype=np.float64)
    for src, dst in DAFOES_TO_STATE:
        out[:, dst] = states[:, src]
    out[:, LINEAR_VELOCITY] = lin
    out[:, ANGULAR_VELOCITY] = ang
    return out


def generalize(states: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """(N, 26) DaFoEs states at ``times_s`` -> (N, 54) generalized states with velocities."""
    lin, ang = velocities(states, times_s)
    return to_generalized(states, lin, ang)


class StateStream:
    """Live 26 -> 54 conversion for streaming inference, one state at a time.

    Gives exactly the rows :func:`generalize` gives for the same sequence.
    """

    def __init__(self) -> None:
        self._last: tuple[int, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the previous state (next push has zero velocity)."""
        self._last = None

    def push(self, stamp_ns: int, state: np.ndarray) -> np.ndarray:
        """Generalize one 26-vector stamped ``stamp_ns``; returns the (54,) vector.

        Raises:
            ValueError: for a wrong size or a stamp not after the previous one.
        """
        row = _check_rows(np.asarray(state, dtype=np.float64).reshape(1, -1))
        lin = np.zeros((1, 3))
        ang = np.zeros((1, 3))
        if self._last is not None:
            last_ns, last = self._last
            if stamp_ns <= last_ns:
                raise ValueError(f'state stamp {stamp_ns} ns is not after the previous {last_ns} ns')
            dt = (stamp_ns - last_ns) * 1e-9
            lin[0] = (row[0, ROBOT_POSITION] - last[ROBOT_POSITION]) / dt
            ang[:] = angular_velocity(last[ROBOT_ORIENTATION], row[0, ROBOT_ORIENTATION], dt)
        self._last = (int(stamp_ns), row[0])
        return to_generalized(row, lin, ang)[0]
