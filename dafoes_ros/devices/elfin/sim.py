"""A simulated Elfin3 controller speaking the Hans remote-command protocol on loopback.

It integrates the commanded joints under the joint velocity limits, reports its state,
leaves online control when no ``PushServoJ`` arrives for more than 2 servo cycles,
refuses servo periods outside its accepted range, and answers ``Fail`` with the error
codes below. Like the real controller it processes only the first valid message of each
packet it receives.

Two ways to run its motion:

* ``start(realtime=True)``: a thread integrates on wall time (``ros2 run``, manual use),
  and the servo timeout is measured on the wall clock (``time.monotonic``) between the
  commands received, as a real controller measures it: however late this process runs,
  a gap of more than 2 cycles ends online control.
* ``start()`` then :meth:`ElfinSimController.step`: nothing moves until ``step(dt)`` is
  called; time is the sum of the steps. The in-process host uses this mode: a timer of
  the simulated graph calls ``step(period)``, so runs are deterministic and the 2-cycle
  servo timeout is measured on the host's simulated clock.

A ``clock`` given to the controller times the servo timeout in either mode. Every gap
between the ``PushServoJ`` seen (from the ``StartServo`` or ``PushServoJ`` before it) is
measured: the longest (:attr:`ElfinSimController.max_push_gap_s`) and the gaps longer than
1, 1.5 and 2 cycles are counted with the timeouts (:meth:`ElfinSimController.diagnostic_values`).
The simulated controller stands in for a separate machine: with ``realtime_priority`` its
threads ask for ``SCHED_FIFO`` (:mod:`~dafoes_ros.devices.sim_priority`).

The error codes are this simulator's own (the real controller's are in its manual).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dafoes_ros.devices.common import Counters
from dafoes_ros.devices.elfin.spec import (
    ELFIN3_JOINTS,
    FLANGE_OFFSET_Z,
    JOINT_LIMITS_RAD,
    MAX_VELOCITY_RAD_S,
)
from dafoes_ros.devices.loopback import POLL_S, LoopbackServer
from dafoes_ros.protocols import elfin as hans

ERROR_UNKNOWN_COMMAND = 20000
ERROR_BAD_PARAMETERS = 20001
ERROR_SERVO_TIME = 20002
ERROR_NOT_IN_SERVO = 20003
ERROR_JOINT_LIMIT = 20004
ERROR_INJECTED = 29999

#: Wall-clock integration step of the realtime thread (s).
REALTIME_STEP_S = 0.001

#: Gaps between pushes counted, in servo cycles (``push_gaps_over_<n>_cycles``).
GAP_CYCLES = (1.0, 1.5, 2.0)


def gap_counter(cycles: float) -> str:
    """Name of the counter of push gaps longer than ``cycles`` servo cycles."""
    return f'push_gaps_over_{cycles:g}_cycles'





@dataclass
class ElfinSimConfig:
    """Behaviour of the simulated controller."""

    #: Shortest servo period accepted (the vendor document says > 0.015 s for old firmware).
    min_servo_time_s: float = 0.001
    max_servo_time_s: float = 1.0
    min_lookahead_s: float = 0.05
    max_lookahead_s: float = 0.2
    #: Online control ends after this many servo periods without PushServoJ.
    servo_timeout_cycles: float = 2.0
    joint_limits_rad: tuple[float, ...] = JOINT_LIMITS_RAD
    max_velocity_rad_s: tuple[float, ...] = MAX_VELOCITY_RAD_S
    initial_joints_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    robot_id: int = 0


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


#: The Elfin3 chain (:mod:`dafoes_ros.devices.elfin.spec`): each joint's origin (m) and rotation,
#: computed once, as nested tuples: every ReadActPos reply computes the flange pose, and plain
#: floats multiply 3 x 3 matrices several times faster than numpy does at this size.
_ORIGINS = tuple(
    (xyz, tuple(tuple(float(v) for v in row) for row in _rpy_matrix(*rpy))) for xyz, rpy, *_ in ELFIN3_JOINTS
)
_FLANGE = (0.0, 0.0, FLANGE_OFFSET_Z)
Matrix = tuple[tuple[float, float, float], ...]


def _mul(a: Matrix, b: Matrix) -> Matrix:
    return tuple(
        (
            row[0] * b[0][0] + row[1] * b[1][0] + row[2] * b[2][0],
            row[0] * b[0][1] + row[1] * b[1][1] + row[2] * b[2][1],
            row[0] * b[0][2] + row[1] * b[1][2] + row[2] * b[2][2],
        )
        for row in a
    )


def _apply(r: Matrix, v: Sequence[float]) -> tuple[float, float, float]:
    return (
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    )


def flange_pose(joints_rad: Sequence[float]) -> tuple[float, ...]:
    """Flange pose in the base frame: x y z (mm), rx ry rz (deg, fixed-axis XYZ)."""
    rot: Matrix = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    pos = (0.0, 0.0, 0.0)
    for (xyz, origin), q in zip(_ORIGINS, joints_rad, strict=True):
        step = _apply(rot, xyz)
        pos = (pos[0] + step[0], pos[1] + step[1], pos[2] + step[2])
        c, s = math.cos(q), math.sin(q)
        rot = _mul(_mul(rot, origin), ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))
    step = _apply(rot, _FLANGE)
    pos = (pos[0] + step[0], pos[1] + step[1], pos[2] + step[2])
    rx = math.atan2(rot[2][1], rot[2][2])
    ry = math.atan2(-rot[2][0], math.hypot(rot[2][1], rot[2][2]))
    rz = math.atan2(rot[1][0], rot[0][0])
    return (*(p * 1000.0 for p in pos), *(math.degrees(a) for a in (rx, ry, rz)))


class ElfinSimController(LoopbackServer):
    """The simulated controller (see the module docstring).

    Args:
        config: Behaviour; defaults accept the 5 ms servo period.
        host: Address to bind (loopback by default).
        port: Port to bind (0: a free one, returned by :meth:`start`).
        clock: Seconds, for the servo timeout; default: the wall clock (``time.monotonic``)
            with ``start(realtime=True)``, the sum of the steps otherwise.
        realtime_priority: ``SCHED_FIFO`` priority its threads ask for (0: none).

    """

    def __init__(
        self,
        config: ElfinSimConfig | None = None,
        *,
        host: str = '127.0.0.1',
        port: int = 0,
        clock: Callable[[], float] | None = None,
        realtime_priority: int = 0,
    ) -> None:
        super().__init__(host=host, port=port, name='elfin_sim', realtime_priority=realtime_priority)
        self.config = cfg = config or ElfinSimConfig()
        self.counters = Counters(
            (
                'commands',
                'fail_replies',
                'ignored_messages',
                'servo_timeouts',
                'pushes',
                *(gap_counter(c) for c in GAP_CYCLES),
            )
        )
        self._state_lock = threading.Lock()
        self._q = np.array(cfg.initial_joints_rad, dtype=float)
        self._target = self._q.copy()
        self._vmax = np.array(cfg.max_velocity_rad_s, dtype=float)
        self._mode = 'idle'
        self._time = 0.0
        self._servo_time = 0.0
        self._clock = clock
        self._servo_clock: Callable[[], float] = clock or self._stepped_time
        #: Which clock times the servo timeout: ``given``, ``simulated`` (the steps) or ``wall``.
        self.servo_clock = 'given' if clock else 'simulated'
        #: When the last StartServo or accepted PushServoJ arrived (servo clock; times the timeout).
        self._last_servo: float | None = None
        #: When the last StartServo or PushServoJ, accepted or not, arrived (the gaps).
        self._last_seen: float | None = None
        self._step_s = REALTIME_STEP_S
        #: Longest gap between a PushServoJ and the servo command before it (s).
        self.max_push_gap_s = 0.0
        self._fail_next: dict[str, tuple[int, int]] = {}
        self._garbage = b''
        self._realtime = threading.Event()

    # -- the Python API ----------------------------------------------------------------
    def start(self, *, realtime: bool = False, step_s: float = REALTIME_STEP_S) -> int:
        """Listen on loopback and return the port.

        ``realtime``: a thread integrates every ``step_s`` of wall time, and the servo
        timeout runs on the wall clock (unless a ``clock`` was given).
        """
        port = super().start()
        if realtime and not self._realtime.is_set():
            if self._clock is None:
                self._servo_clock, self.servo_clock = time.monotonic, 'wall'
            self._step_s = step_s
            self._realtime.set()
            self._spawn(self._realtime_loop, 'motion')
        return port

    def stop(self) -> None:
        """Stop serving and the realtime thread."""
        self._realtime.clear()
        super().stop()

    def restart(self) -> int:
        """Reboot: connections drop, online control ends, the port stays; return the port."""
        realtime = self._realtime.is_set()
        self.stop()
        with self._state_lock:
            self._mode = 'idle'
            self._target = self._q.copy()
            self._last_servo = self._last_seen = None
        return self.start(realtime=realtime, step_s=self._step_s)

    @property
    def mode(self) -> str:
        """``idle``, ``move`` (MoveJ in progress) or ``servo`` (online control)."""
        return self._mode

    @property
    def time_s(self) -> float:
        """Simulated seconds integrated so far."""
        return self._time

    def joints_rad(self) -> tuple[float, ...]:
        """Current joint positions (rad)."""
        with self._state_lock:
            return tuple(self._q.tolist())

    def target_rad(self) -> tuple[float, ...]:
        """Joint target being tracked (rad)."""
        with self._state_lock:
            return tuple(self._target.tolist())

    def diagnostic_values(self) -> dict[str, object]:
        """Mode, servo period and timing, the longest push gap, the simulated time, the joints and
        their target (rad, space-separated), connections and every counter."""
        with self._state_lock:
            values: dict[str, object] = {
                'mode': self._mode,
                'servo_time_s': self._servo_time,
                'servo_clock': self.servo_clock,
                'max_push_gap_s': f'{self.max_push_gap_s:.4f}',
                'time_s': f'{self._time:.4f}',
                'joints_rad': ' '.join(f'{q:.6f}' for q in self._q),
                'target_rad': ' '.join(f'{q:.6f}' for q in self._target),
            }
        values['connections'] = self.connections
        values.update(self.counters.snapshot())
        return values

    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` seconds: servo timeout check, then motion."""
        if dt <= 0:
            return
        with self._state_lock:
            self._time += dt
            self._check_servo_timeout(self._servo_clock())
            move = np.clip(self._target - self._q, -self._vmax * dt, self._vmax * dt)
            self._q = self._q + move
            if self._mode == 'move' and np.allclose(self._q, self._target, atol=1e-9):
                self._mode = 'idle'

    def fail_next(self, command: str, error_code: int = ERROR_INJECTED, times: int = 1) -> None:
        """Answer the next ``times`` ``command`` requests with ``Fail`` and ``error_code``."""
        with self._state_lock:
            self._fail_next[command] = (error_code, times)

    def send_garbage(self, data: bytes) -> None:
        """Send ``data`` just before the next reply (a corrupt link)."""
        with self._state_lock:
            self._garbage = data

    # -- servo timing ------------------------------------------------------------------
    def _stepped_time(self) -> float:
        return self._time

    def _check_servo_timeout(self, now: float) -> None:
        """Leave online control if the last servo command is more than the timeout old at ``now``."""
        if self._mode != 'servo' or self._last_servo is None:
            return
        gap = now - self._last_servo
        if gap > self.config.servo_timeout_cycles * self._servo_time:
            self._mode = 'idle'
            self._target = self._q.copy()
            self.counters.inc('servo_timeouts')
            self.logger.info('no PushServoJ for %.4f s: online control ended', gap)

    def _measure_gap(self, now: float) -> None:
        """Record the gap between this PushServoJ and the servo command seen before it."""
        if self._last_seen is not None and self._servo_time > 0:
            gap = now - self._last_seen
            self.max_push_gap_s = max(self.max_push_gap_s, gap)
            for cycles in GAP_CYCLES:
                if gap > cycles * self._servo_time:
                    self.counters.inc(gap_counter(cycles))
        self._last_seen = now

    # -- serving -----------------------------------------------------------------------
    def _realtime_loop(self) -> None:
        last = time.monotonic()
        while self._realtime.is_set() and self.running:
            time.sleep(self._step_s)
            now = time.monotonic()
            self.step(now - last)
            last = now

    def handle(self, conn: socket.socket) -> None:
        """Answer the first valid request of every packet received."""
        splitter = hans.MessageSplitter()
        while self.running:
            if self.stalled.is_set():
                time.sleep(POLL_S)
                continue
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            if not data:
                return
            if self.stalled.is_set():
                continue  # stalled: what arrived is never answered
            reply = None
            for segment in splitter.feed(data):
                if reply is not None:
                    self.counters.inc('ignored_messages')
                    continue
                try:
                    request = hans.parse_request(segment)
                except hans.HansProtocolError:
                    self.counters.inc('ignored_messages')
                    continue
                reply = self._dispatch(request)
            if reply is not None:
                with self._state_lock:
                    garbage, self._garbage = self._garbage, b''
                conn.sendall(garbage + reply)

    def _dispatch(self, req: hans.Request) -> bytes:
        self.counters.inc('commands')
        with self._state_lock:
            code = self._injected(req.name)
            if code is None and req.robot_id != self.config.robot_id:
                code = ERROR_BAD_PARAMETERS
            if code is None:
                handler = _HANDLERS.get(req.name)
                if handler is None:
                    code = ERROR_UNKNOWN_COMMAND
                else:
                    try:
                        result = handler(self, req)
                    except hans.HansProtocolError:
                        result = ERROR_BAD_PARAMETERS
                    if not isinstance(result, int):
                        return hans.encode_ok(req.name, result)
                    code = result
        self.counters.inc('fail_replies')
        return hans.encode_fail(req.name, code)

    def _injected(self, name: str) -> int | None:
        code, times = self._fail_next.get(name, (0, 0))
        if times <= 0:
            return None
        self._fail_next[name] = (code, times - 1)
        return code

    def _joints(self, req: hans.Request) -> np.ndarray | int:
        q = np.radians(req.floats(6))
        if np.any(np.abs(q) > np.array(self.config.joint_limits_rad)):
            return ERROR_JOINT_LIMIT
        return q

    def _read_robot_state(self, req: hans.Request) -> Sequence[float | int] | int:
        moving = int(not np.allclose(self._q, self._target, atol=1e-9))
        return [moving, 1, 0, 0, 0, 0]

    def _read_act_pos(self, req: hans.Request) -> Sequence[float | int] | int:
        joints = [math.degrees(q) for q in self._q]
        pose = list(flange_pose(self._q.tolist()))
        return [*joints, *pose, *pose, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    def _move_j(self, req: hans.Request) -> Sequence[float | int] | int:
        q = self._joints(req)
        if isinstance(q, int):
            return q
        self._target = q
        self._mode = 'move'
        return []

    def _start_servo(self, req: hans.Request) -> Sequence[float | int] | int:
        cfg = self.config
        servo_time, lookahead = req.floats(2)
        if not cfg.min_servo_time_s <= servo_time <= cfg.max_servo_time_s:
            return ERROR_SERVO_TIME
        if not cfg.min_lookahead_s <= lookahead <= cfg.max_lookahead_s:
            return ERROR_SERVO_TIME
        self._servo_time = servo_time
        self._last_servo = self._last_seen = self._servo_clock()
        self._target = self._q.copy()
        self._mode = 'servo'
        return []

    def _push_servo_j(self, req: hans.Request) -> Sequence[float | int] | int:
        now = self._servo_clock()
        self._check_servo_timeout(now)  # a late push finds online control ended, whenever step last ran
        self._measure_gap(now)
        if self._mode != 'servo':
            return ERROR_NOT_IN_SERVO
        q = self._joints(req)
        if isinstance(q, int):
            return q
        self._target = q
        self._last_servo = now
        self.counters.inc('pushes')
        return []


_HANDLERS = {
    'ReadRobotState': ElfinSimController._read_robot_state,
    'ReadActPos': ElfinSimController._read_act_pos,
    'MoveJ': ElfinSimController._move_j,
    'StartServo': ElfinSimController._start_servo,
    'PushServoJ': ElfinSimController._push_servo_j,
}
