"""Client of the Elfin3 controller's TCP remote-command interface (port 10003).

One request at a time: a command is sent, then its reply awaited within ``reply_timeout_s``. A
``Fail`` reply raises :class:`ElfinCommandError` with the controller's error code (the link
stays up); no reply in time or a broken link marks the client ``LOST`` (reconnect with
:meth:`reconnect_if_due`). A request of a real-time cycle waits less (``timeout_s``) and may
give up without losing the link (``late_ok``): its reply, when it comes, is recognised and
skipped (counted in ``late_replies``), so replies never shift by a cycle; only
:data:`LATE_LIMIT` requests unanswered at once mark the client lost. Joint values are radians
at this API and degrees on the wire; every motion command checks its target (finite, within
the joint limits) and returns the joints actually sent, in radians.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

from dafoes_ros.devices.common import (
    Backoff,
    DeviceClient,
    DeviceConnectionError,
    DeviceTimeoutError,
    TcpLink,
)
from dafoes_ros.devices.elfin.spec import JOINT_LIMITS_RAD, JOINT_NAMES
from dafoes_ros.devices.link import require_positive_fields
from dafoes_ros.errors import DeviceError, SafetyError
from dafoes_ros.protocols import elfin as hans

T = TypeVar('T')

#: Requests given up in a row (``late_ok``) before the controller counts as not answering.
LATE_LIMIT = 4


class ElfinError(DeviceError):
    """The Elfin controller was used wrongly or answered unexpectedly."""


class ElfinCommandError(ElfinError):
    """The controller answered ``Fail`` with an error code."""

    def __init__(self, message: str, command: str, error_code: int) -> None:
        super().__init__(message)
        self.command = command
        self.error_code = error_code


class ServoPeriodError(ElfinCommandError):
    """The controller refused the servo period (or lookahead) of ``StartServo``."""


class LateReplyError(DeviceTimeoutError):
    """A motion command went out but its reply did not come in time (the link stays up)."""

    def __init__(self, message: str, sent: tuple[float, ...]) -> None:
        super().__init__(message)
        #: The joints that went on the wire (rad).
        self.sent = sent


class ElfinTargetError(SafetyError):
    """A joint target is not finite or lies outside the joint limits; nothing was sent."""


@dataclass
class ElfinConfig:
    """Connection and servo settings of the Elfin3 controller."""

    host: str = '127.0.0.1'
    port: int = hans.COMMAND_PORT
    robot_id: int = 0
    connect_timeout_s: float = 1.0
    reply_timeout_s: float = 0.1
    #: StartServo servoTime: the PushServoJ period (the paper's 200 Hz loop).
    servo_period_s: float = 0.005
    #: StartServo lookaheadTime.
    lookahead_s: float = 0.05
    joint_limits_rad: tuple[float, ...] = JOINT_LIMITS_RAD
    reconnect_initial_s: float = 0.1
    reconnect_max_s: float = 2.0

    def __post_init__(self) -> None:
        # servo_period_s and lookahead_s are the controller's to accept or refuse (StartServo).
        require_positive_fields(
            'elfin3', self, ('connect_timeout_s', 'reply_timeout_s', 'reconnect_initial_s', 'reconnect_max_s')
        )


class ElfinClient(DeviceClient):
    """The Elfin3 remote-command client (see the module docstring for its contract)."""

    def __init__(
        self,
        config: ElfinConfig | None = None,
        *,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = cfg = config or ElfinConfig()
        if len(cfg.joint_limits_rad) != len(JOINT_NAMES):
            raise ElfinError(
                f'joint_limits_rad needs {len(JOINT_NAMES)} values, got {len(cfg.joint_limits_rad)}'
            )
        super().__init__(
            'elfin3',
            f'{cfg.host}:{cfg.port}',
            backoff=Backoff(cfg.reconnect_initial_s, cfg.reconnect_max_s),
            logger=logger,
            clock=clock,
        )
        for name in ('requests', 'fail_replies', 'bad_messages', 'refused_targets', 'servo_pushes'):
            self.counters.inc(name, 0)
        self._link = TcpLink(cfg.host, cfg.port, label='elfin3', connect_timeout_s=cfg.connect_timeout_s)
        self._splitter = hans.MessageSplitter()
        self._segments: deque[bytes] = deque()  # received, not read yet
        self._unanswered: dict[str, int] = {}  # requests given up, whose replies are still due
        self._late: dict[str, hans.Reply] = {}  # the last late OK reply of each command
        for name in ('late_replies', 'given_up'):
            self.counters.inc(name, 0)
        self.servo_active = False
        self.last_fail: tuple[str, int] | None = None

    # -- link --------------------------------------------------------------------------
    def _open(self) -> None:
        self._link.open()
        self._splitter.clear()
        self._segments.clear()
        self._unanswered.clear()
        self.servo_active = False
        self.read_robot_state()  # handshake: the peer must speak the Hans protocol

    def _close(self) -> None:
        self._link.close()
        self.servo_active = False

    def request(
        self,
        name: str,
        params: Sequence[float | int | str] = (),
        *,
        timeout_s: float | None = None,
        late_ok: bool = False,
    ) -> hans.Reply:
        """Send one command and return its OK reply, awaited ``timeout_s`` (default ``reply_timeout_s``).

        Raises:
            ElfinCommandError: The controller answered ``Fail`` (carries the error code).
            DeviceConnectionError: The link is down or broke (client marked lost).
            DeviceTimeoutError: No reply in time (client marked lost, unless ``late_ok`` and
                fewer than :data:`LATE_LIMIT` requests in a row were given up).

        """
        data = hans.encode_request(name, params, robot_id=self.config.robot_id)
        timeout = self.config.reply_timeout_s if timeout_s is None else timeout_s
        with self._lock:
            self.counters.inc('requests')
            try:
                self._link.send(data, timeout_s=timeout)
                reply = self._await(name, timeout)
            except DeviceTimeoutError as exc:
                self._unanswered[name] = self._unanswered.get(name, 0) + 1
                self.counters.inc('given_up')
                if not late_ok or sum(self._unanswered.values()) >= LATE_LIMIT:
                    self.mark_lost(str(exc))
                raise
            except DeviceConnectionError as exc:
                self.mark_lost(str(exc))
                raise
        if not reply.ok:
            code = int(reply.error_code or 0)
            self.counters.inc('fail_replies')
            self.last_fail = (name, code)
            self.logger.warning('elfin3 %s: Fail, error code %d', name, code)
            raise ElfinCommandError(f'elfin3 {name}: controller replied Fail, error code {code}', name, code)
        return reply

    def _await(self, name: str, timeout: float) -> hans.Reply:
        deadline = time.monotonic() + timeout
        while True:
            while self._segments:
                reply = self._reply_to(name, self._segments.popleft())
                if reply is not None:
                    return reply
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DeviceTimeoutError(f'elfin3 at {self.address}: no {name} reply within {timeout} s')
            self._segments.extend(self._splitter.feed(self._link.recv(remaining)))

    def _reply_to(self, name: str, segment: bytes) -> hans.Reply | None:
        """The reply to ``name`` in ``segment``, or None for a late reply (skipped) or garbage (dropped)."""
        try:
            reply = hans.parse_reply(segment)
        except hans.HansProtocolError:
            reply = None
        if reply is not None and self._unanswered.get(reply.name, 0) > 0:
            self._unanswered[reply.name] -= 1  # the reply to a request given up
            self.counters.inc('late_replies')
            if not reply.ok:  # a refusal is never lost, late or not
                self.counters.inc('fail_replies')
                self.last_fail = (reply.name, int(reply.error_code or 0))
                if reply.name in ('PushServoJ', 'StartServo'):
                    self.servo_active = False  # the next push starts servo again
            else:
                self._late[reply.name] = reply
            return None
        try:
            return hans.parse_reply(segment, expect=name)
        except hans.HansProtocolError as exc:
            self.counters.inc('bad_messages')
            self.logger.warning('elfin3: dropped invalid message while awaiting %s: %s', name, exc)
            return None

    # -- commands ----------------------------------------------------------------------
    def check_target(self, joints_rad: Sequence[float]) -> tuple[float, ...]:
        """Return ``joints_rad`` as a tuple if 6 finite values within the limits.

        Raises:
            ElfinTargetError: Otherwise (counted in ``refused_targets``).

        """
        limits = self.config.joint_limits_rad
        problem = ''
        if len(joints_rad) != len(limits):
            problem = f'needs {len(limits)} joints, got {len(joints_rad)}'
        else:
            for i, (q, lim) in enumerate(zip(joints_rad, limits, strict=True)):
                if not math.isfinite(q):
                    problem = f'{JOINT_NAMES[i]} is {q}'
                    break
                if abs(q) > lim:
                    problem = f'{JOINT_NAMES[i]} = {q:.4f} rad outside +-{lim} rad'
                    break
        if problem:
            self.counters.inc('refused_targets')
            raise ElfinTargetError(f'elfin3 target refused: {problem}')
        return tuple(float(q) for q in joints_rad)

    def _joint_command(
        self, name: str, joints_rad: Sequence[float], timeout_s: float | None = None
    ) -> tuple[float, ...]:
        target = self.check_target(joints_rad)
        wire_deg = [round(math.degrees(q), hans.DECIMALS) for q in target]
        sent = tuple(math.radians(d) for d in wire_deg)
        try:
            self.request(name, wire_deg, timeout_s=timeout_s, late_ok=timeout_s is not None)
        except DeviceTimeoutError as exc:
            if self.connected:  # given up on the reply, not on the link: the command went out
                raise LateReplyError(str(exc), sent) from None
            raise
        return sent

    def _read(self, name: str, decode: Callable[[hans.Reply], T], timeout_s: float | None = None) -> T:
        reply = self.request(name, timeout_s=timeout_s, late_ok=timeout_s is not None)
        try:
            return decode(reply)
        except hans.HansProtocolError as exc:
            self.counters.inc('bad_messages')
            raise ElfinError(f'elfin3 at {self.address}: malformed {name} reply: {exc}') from None

    def read_robot_state(self) -> hans.RobotState:
        """``ReadRobotState``: motion, power, error flags and error code.

        Raises:
            ElfinError: The reply is malformed (counted in ``bad_messages``).

        """
        return self._read('ReadRobotState', hans.robot_state)

    def read_position(self, *, timeout_s: float | None = None) -> hans.ActualPosition:
        """``ReadActPos``: joints (deg) and flange pose (mm, deg).

        Raises:
            ElfinError: The reply is malformed (counted in ``bad_messages``).

        """
        return self._read('ReadActPos', hans.actual_position, timeout_s)

    def read_joints_rad(self, *, timeout_s: float | None = None) -> tuple[float, ...]:
        """The measured joints in radians."""
        return tuple(math.radians(d) for d in self.read_position(timeout_s=timeout_s).joints_deg)

    def late_joints_rad(self) -> tuple[float, ...] | None:
        """The joints of the last ``ReadActPos`` reply that came after its request was given up (once).

        Valid data, older than a reply in time: a real-time cycle uses it rather than nothing.
        """
        reply = self._late.pop('ReadActPos', None)
        if reply is None:
            return None
        try:
            return tuple(math.radians(d) for d in hans.actual_position(reply).joints_deg)
        except hans.HansProtocolError:
            self.counters.inc('bad_messages')
            return None

    def move_j(self, joints_rad: Sequence[float]) -> tuple[float, ...]:
        """``MoveJ`` to ``joints_rad`` (leaves servo mode); return the joints sent (rad)."""
        sent = self._joint_command('MoveJ', joints_rad)
        self.servo_active = False
        return sent

    def start_servo(self, *, timeout_s: float | None = None) -> None:
        """``StartServo`` with the configured period and lookahead.

        Raises:
            ServoPeriodError: The controller refused the period or lookahead.

        """
        cfg = self.config
        if not (math.isfinite(cfg.servo_period_s) and cfg.servo_period_s > 0):
            raise ServoPeriodError(f'servo_period_s must be > 0, got {cfg.servo_period_s}', 'StartServo', 0)
        try:
            self.request(
                'StartServo',
                [cfg.servo_period_s, cfg.lookahead_s],
                timeout_s=timeout_s,
                late_ok=timeout_s is not None,
            )
        except ElfinCommandError as exc:
            raise ServoPeriodError(
                f'elfin3 refused servo_period_s={cfg.servo_period_s} s with lookahead_s={cfg.lookahead_s} s '
                f'(StartServo Fail, error code {exc.error_code}); set a period this controller accepts',
                exc.command,
                exc.error_code,
            ) from None
        self.servo_active = True

    def push_servo_j(
        self, joints_rad: Sequence[float], *, timeout_s: float | None = None
    ) -> tuple[float, ...]:
        """``PushServoJ`` one target; return the joints sent (rad).

        Raises:
            ElfinTargetError: Target not finite or outside the limits (nothing sent).
            ElfinError: Servo not started; ElfinCommandError if the controller has left
                online control (e.g. after its 2-cycle timeout): call :meth:`start_servo`.

        """
        if not self.servo_active:
            raise ElfinError('elfin3: PushServoJ before StartServo')
        try:
            sent = self._joint_command('PushServoJ', joints_rad, timeout_s)
        except ElfinCommandError:
            self.servo_active = False
            raise
        self.counters.inc('servo_pushes')
        return sent

    def abandon_servo(self) -> None:
        """Stop pushing on purpose; the controller leaves online control and holds position.

        The next :meth:`push_servo_j` needs :meth:`start_servo` first.
        """
        self.servo_active = False

    def diagnostic_values(self) -> dict[str, object]:
        """Connection values plus servo state and the last Fail reply."""
        values = super().diagnostic_values()
        values['servo_active'] = self.servo_active
        values['last_fail'] = (
            '' if self.last_fail is None else f'{self.last_fail[0]} code {self.last_fail[1]}'
        )
        return values
