"""The teleoperation controller: one joint command per servo cycle, every limit enforced.

Inputs arrive as they come (:meth:`TeleopController.on_leader`, :meth:`~TeleopController.on_joints`,
:meth:`~TeleopController.on_force`, :meth:`~TeleopController.on_driver_refusal`); each
:meth:`~TeleopController.step` returns the command to send and the names of every clamp or
refusal of that cycle, which are also counted in :attr:`TeleopController.counts`.

Modes: ``waiting`` (no valid measured joints yet: nothing is sent), ``following``,
``clutched`` (clutch button held: hold, re-reference on release), ``stale`` (leader silent
longer than ``safety.leader_timeout_s``: hold, counted once per outage as ``leader_lost``),
``stopped`` (force above ``safety.force_limit_n`` or an invalid force: hold until
:meth:`~TeleopController.reengage`). Holding repeats the last command, which is always
inside every limit.

The leader reference (stylus and tip poses the relative mapping starts from) survives a
short ``stale`` hold: when samples resume, the target continues from it, rate limited, so
the arm catches up with the motion the stylus made meanwhile instead of losing it. It is
dropped, and taken afresh where stylus and arm then are, by a clutch, a force stop, a
re-engage, a refusal reported by the robot controller (commands then restart from the
measured joints, where the arm really is) and a leader outage longer than
``safety.rereference_timeout_s`` (counted as ``leader_rereferenced``); nothing jumps.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pinocchio as pin

from dafoes_ros.core.kinematics import DiffIK, RobotModel, as_pose7, elfin3_model
from dafoes_ros.core.teleop.config import TeleopConfig
from dafoes_ros.core.teleop.guard import CommandGuard
from dafoes_ros.core.teleop.mapping import LeaderMapping
from dafoes_ros.core.teleop.workspace import Workspace

#: A stylus farther than this from the device origin (m) is not a Touch X sample.
LEADER_POSITION_BOUND = 10.0
#: Smaller steps tried, as fractions of the IK step, before a refused command becomes a hold.
BACKOFF = (0.5, 0.25)


class Mode(StrEnum):
    """What the controller is doing this cycle."""

    WAITING = 'waiting'
    FOLLOWING = 'following'
    CLUTCHED = 'clutched'
    STALE = 'stale'
    STOPPED = 'stopped'


@dataclass(frozen=True)
class TeleopCommand:
    """What a cycle commands: the joints actually sent and why anything was limited.

    Attributes:
        joints: Joint command (rad), inside every limit.
        tip_pose: Commanded forceps-tip pose ``[x y z qx qy qz qw]`` in the base frame.
        mode: The controller's mode this cycle.
        events: Names of this cycle's clamps and refusals (also counted).

    """

    joints: np.ndarray
    tip_pose: np.ndarray
    mode: Mode
    events: tuple[str, ...]


def leader_pose(position: np.ndarray, orientation_xyzw: np.ndarray) -> pin.SE3 | None:
    """Return the stylus pose, or None when it is not finite, too far or a zero quaternion."""
    p = np.asarray(position, dtype=float)
    q = np.asarray(orientation_xyzw, dtype=float)
    if p.shape != (3,) or q.shape != (4,) or not (np.isfinite(p).all() and np.isfinite(q).all()):
        return None
    norm = float(np.linalg.norm(q))
    if norm < 1e-6 or float(np.max(np.abs(p))) > LEADER_POSITION_BOUND:
        return None
    q = q / norm
    return pin.SE3(pin.Quaternion(q[3], q[0], q[1], q[2]).matrix(), p.copy())


class TeleopController:
    """Haptic leader -> Elfin3 joint commands, with clutch, workspace, rate and safety limits."""

    def __init__(self, config: TeleopConfig | None = None, robot: RobotModel | None = None) -> None:
        self.config = config = config or TeleopConfig()
        self.robot = robot or elfin3_model(config.tool)
        self.workspace = Workspace(config.workspace)
        self.mapping = LeaderMapping(config.mapping, self.workspace, config.period_s)
        self.ik = DiffIK(self.robot, config.period_s, config.ik)
        self.guard = CommandGuard(self.robot, self.workspace, config.period_s)
        self.counts: Counter[str] = Counter()
        self._timeout_ns = round(config.safety.leader_timeout_s * 1e9)
        self._rereference_ns = round(config.safety.rereference_timeout_s * 1e9)
        self._leader: pin.SE3 | None = None
        self._leader_ns: int | None = None
        self._clutch = False
        self._measured: np.ndarray | None = None
        self._force = 0.0
        self._stopped = False
        self._resync = True
        self._rereference = False
        self._q: np.ndarray | None = None
        self._tip = pin.SE3.Identity()
        self.mode = Mode.WAITING

    # -- inputs --------------------------------------------------------------------------
    def on_leader(
        self, position: np.ndarray, orientation_xyzw: np.ndarray, clutch: bool, now_ns: int
    ) -> bool:
        """Take a stylus sample; an invalid one is counted (``leader_invalid``) and ignored.

        ``clutch`` is the button state; with ``mapping.deadman`` a released button clutches.
        """
        pose = leader_pose(position, orientation_xyzw)
        if pose is None:
            self.counts['leader_invalid'] += 1
            return False
        if self._leader_ns is not None and now_ns - self._leader_ns > self._rereference_ns:
            self._rereference = True  # a long outage, even if no cycle ran to see it
        self._leader, self._leader_ns = pose, now_ns
        self._clutch = bool(clutch) != self.config.mapping.deadman
        return True

    def on_joints(self, joints: np.ndarray, now_ns: int) -> bool:
        """Take the measured joints; invalid or out-of-limit ones are counted and ignored."""
        q = np.asarray(joints, dtype=float).reshape(-1)
        if q.shape != (self.robot.n_joints,) or not np.isfinite(q).all() or not self.robot.within_limits(q):
            self.counts['joints_invalid'] += 1
            return False
        self._measured = q
        return True

    def on_force(self, force_xyz: np.ndarray, now_ns: int) -> bool:
        """Take the compensated force; above the limit or not finite -> ``stopped``."""
        f = np.asarray(force_xyz, dtype=float)
        self._force = float(np.linalg.norm(f)) if np.isfinite(f).all() else float('inf')
        over = not self._force <= self.config.safety.force_limit_n
        if over and not self._stopped:
            self._stopped = True
            self.counts['force_invalid' if self._force == float('inf') else 'force_stop'] += 1
        return not over

    def on_driver_refusal(self, reason: str) -> None:
        """Record that the robot controller refused a command; resynchronise on measured joints."""
        self.counts['driver_refused'] += 1
        self._resync = True

    def resync(self) -> None:
        """Start the next command from the measured joints (nothing was sent this cycle)."""
        self._resync = True

    def reengage(self) -> bool:
        """Leave ``stopped``; refused (``reengage_refused``) while the force is still over the limit."""
        if not self._force <= self.config.safety.force_limit_n:
            self.counts['reengage_refused'] += 1
            return False
        if self._stopped:
            self._stopped = False
            self._resync = True
        return True

    # -- cycle ---------------------------------------------------------------------------
    def step(self, now_ns: int) -> TeleopCommand | None:
        """Return this cycle's command, or None while no valid measured joints arrived."""
        if self._resync and self._measured is not None:
            self._q = self._measured.copy()
            self._tip = self.robot.fk(self._q)
            self.mapping.reset()
            self._resync = False
        if self._q is None:
            self.mode = Mode.WAITING
            return None
        self.mode = self._mode(now_ns)
        if self.mode is Mode.STALE and self._leader_ns is not None:
            self._rereference |= now_ns - self._leader_ns > self._rereference_ns
        if self._rereference:
            self._rereference = False
            if self.mapping.engaged:
                self.mapping.reset()
                self.counts['leader_rereferenced'] += 1
        leader = self._leader
        if self.mode is not Mode.FOLLOWING or leader is None:
            if self.mode is not Mode.STALE:
                self.mapping.reset()  # clutch or stop: re-reference when following again
            return self._command(self._q, ())
        target, events = self.mapping.target(leader, self._tip)
        ik = self.ik.step(self._q, target)
        limits = (('velocity_clamped', ik.velocity_clamped), ('joint_clamped', ik.position_clamped))
        events += [name for name, hit in (*limits, ('singular', ik.singular)) if hit]
        refusal = None
        for fraction in (1.0, *BACKOFF):
            q_new = self._q + fraction * (ik.joints - self._q)
            reason, tip = self.guard.check(self._q, self._tip, q_new)
            if reason is None:
                self._q, self._tip = q_new, tip
                break
            refusal = refusal or reason
        if refusal is not None:
            events.append(refusal)
        return self._command(self._q, tuple(events))

    def _mode(self, now_ns: int) -> Mode:
        if self._stopped:
            return Mode.STOPPED
        if self._leader_ns is None or now_ns - self._leader_ns > self._timeout_ns:
            if self.mode not in (Mode.STALE, Mode.WAITING):
                self.counts['leader_lost'] += 1
            return Mode.STALE
        return Mode.CLUTCHED if self._clutch else Mode.FOLLOWING

    def _command(self, q: np.ndarray, events: tuple[str, ...]) -> TeleopCommand:
        self.counts.update(events)
        return TeleopCommand(q.copy(), as_pose7(self._tip), self.mode, events)

    @property
    def force(self) -> float:
        """Magnitude of the last compensated force (N; inf if it was not finite)."""
        return self._force

    @property
    def stopped(self) -> bool:
        """True while a force stop holds the robot."""
        return self._stopped
