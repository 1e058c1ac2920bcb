"""The Elfin3 as a hardware component of a real-time loop (as ros2_control's
``SystemInterface``).

:meth:`ElfinHardware.configure` connects and self-checks (``ReadRobotState``, ``ReadActPos``)
before any loop runs; from then on the loop calls :meth:`~ElfinHardware.read` (``ReadActPos``)
and :meth:`~ElfinHardware.write` (``StartServo`` when needed, then ``PushServoJ``) once per
cycle, each reply awaited at most ``exchange_timeout_s`` (a fraction of the period): a late
reply costs that cycle its exchange, not the link (the client recognises the reply when it
comes: a pushed command still counts as sent, and a late ``ReadActPos`` gives the next read
that finds no reply in time its joints, a cycle older, rather than none); a controller that
stops answering for several requests marks the link lost, and the loop then skips the arm
without waiting while this component's I/O thread reconnects it with the client's backoff.
Nothing else blocks the loop: no connect, no DNS, no handshake, and never the lock of a
reconnect in progress (the loop skips the arm that cycle instead). ``write`` returns what was
sent or why nothing was; the controller's refusals come back as values, never swallowed, and
are counted. Its log lines are written by another thread
(:class:`~dafoes_ros.realtime.logs.DeferredLogger`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

from dafoes_ros.devices.elfin.client import (
    ElfinClient,
    ElfinCommandError,
    ElfinTargetError,
    LateReplyError,
    ServoPeriodError,
)
from dafoes_ros.devices.link import DeviceConnectionError, DeviceTimeoutError
from dafoes_ros.errors import DeviceError
from dafoes_ros.realtime.logs import DeferredLogger

#: Fraction of the servo period one reply may take inside the loop (two exchanges a cycle).
EXCHANGE_FRACTION = 0.35
#: Seconds between two reconnect checks of the I/O thread.
RECONNECT_POLL_S = 0.05


class Refusal(StrEnum):
    """Why a :meth:`ElfinHardware.write` sent nothing."""

    NOT_CONNECTED = 'not_connected'
    TARGET_REFUSED = 'target_refused'  # outside the joint limits or not finite
    LEFT_ONLINE_CONTROL = 'left_online_control'  # the controller answered PushServoJ with Fail
    SERVO_REFUSED = 'servo_refused'  # StartServo refused: the period or lookahead (fatal)
    TIMEOUT = 'timeout'  # the link was lost in the exchange


@dataclass(frozen=True)
class WriteResult:
    """What one :meth:`ElfinHardware.write` did: the joints sent (rad), or the refusal."""

    sent: tuple[float, ...] | None
    refusal: Refusal | None = None
    #: Why the result is not plain (``late reply``: sent, its reply given up; or the refusal's text).
    detail: str = ''


class ElfinHardware:
    """The Elfin3 hardware component (see the module docstring).

    Args:
        client: The remote-command client (its logger is replaced by a deferred one).
        logger: Where the client's log lines finally go (the node's logger).
        exchange_timeout_s: Longest wait for one reply in a cycle (0: :data:`EXCHANGE_FRACTION`
            of the servo period).

    """

    def __init__(
        self, client: ElfinClient, logger: logging.Logger, *, exchange_timeout_s: float = 0.0
    ) -> None:
        self.client = client
        self.exchange_timeout_s = exchange_timeout_s or EXCHANGE_FRACTION * client.config.servo_period_s
        self._deferred = DeferredLogger(logger)
        self._deferred.start()
        client.logger = self._deferred.logger
        client.counters.inc('reconnect_attempts', 0)  # every key exists: read from another thread
        self._servo_wanted = False
        self._io_lock = threading.Lock()  # held by a reconnect or by one cycle's exchange
        #: Cycles that found a reconnect in progress and skipped the arm.
        self.busy_cycles = 0
        self._stop = threading.Event()
        self._io: threading.Thread | None = None
        #: A fault reconnecting cannot fix (the servo period refused); empty if none.
        self.fatal = ''

    # -- lifecycle (executor thread) ---------------------------------------------------------
    def configure(self) -> tuple[float, ...]:
        """Connect, self-check and return the measured joints (rad); then keep the link up.

        Raises:
            DeviceError: The controller cannot be reached or does not answer as an Elfin3.

        """
        self.client.connect()
        joints = self.client.read_joints_rad()
        if self._io is None:
            self._stop.clear()
            self._io = threading.Thread(target=self._reconnect_loop, name='elfin3-io', daemon=True)
            self._io.start()
        return joints

    def activate(self) -> None:
        """Servo from the next :meth:`write` on (StartServo first)."""
        self._servo_wanted = True

    def deactivate(self) -> None:
        """Stop servoing: the controller leaves online control and holds the arm where it is."""
        self._servo_wanted = False
        self.client.abandon_servo()

    def cleanup(self) -> None:
        """Stop the I/O thread and close the link."""
        self._servo_wanted = False
        self._stop.set()
        if self._io is not None:
            self._io.join(2.0)
            self._io = None
        self.client.disconnect()

    def close(self) -> None:
        """:meth:`cleanup`, then write the last queued log lines."""
        self.cleanup()
        self._deferred.stop()

    def _reconnect_loop(self) -> None:
        client = self.client
        while not self._stop.wait(RECONNECT_POLL_S):
            if not client.connected and not self.fatal:
                with self._io_lock:
                    client.reconnect_if_due()  # logged and counted by the client, never raised

    # -- the loop's side ---------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """True while the link is up and no fatal fault happened."""
        return self.client.connected and not self.fatal

    def read(self, timeout_s: float | None = None) -> tuple[float, ...] | None:
        """The measured joints (rad), or None when the link is down or the reply did not come in time.

        ``timeout_s``: how long the reply may take (default ``exchange_timeout_s``).
        """
        if not self.connected:
            return None
        if not self._io_lock.acquire(blocking=False):
            self.busy_cycles += 1
            return None
        try:
            return self.client.read_joints_rad(timeout_s=timeout_s or self.exchange_timeout_s)
        except DeviceTimeoutError:
            return self.client.late_joints_rad()  # the last late reply, if one came meanwhile
        except DeviceConnectionError:
            return None  # the link is lost and reconnects
        except DeviceError:
            return None  # a malformed reply: counted in bad_messages and logged by the client
        finally:
            self._io_lock.release()

    def write(self, joints_rad: Sequence[float]) -> WriteResult:
        """Push ``joints_rad`` (starting servo first when needed); return what was sent or why not."""
        if not self.connected or not self._servo_wanted:
            return WriteResult(None, Refusal.NOT_CONNECTED)
        if not self._io_lock.acquire(blocking=False):
            self.busy_cycles += 1
            return WriteResult(None, Refusal.NOT_CONNECTED, 'a reconnect is in progress')
        try:
            return self._write(joints_rad)
        finally:
            self._io_lock.release()

    def _write(self, joints_rad: Sequence[float]) -> WriteResult:
        client = self.client
        timeout = self.exchange_timeout_s
        try:
            if not client.servo_active:
                client.start_servo(timeout_s=timeout)
            return WriteResult(client.push_servo_j(joints_rad, timeout_s=timeout))
        except LateReplyError as exc:
            return WriteResult(exc.sent, None, 'late reply')
        except ElfinTargetError as exc:
            return WriteResult(None, Refusal.TARGET_REFUSED, str(exc))
        except ServoPeriodError as exc:
            self.fatal = str(exc)
            client.mark_failed(str(exc))
            return WriteResult(None, Refusal.SERVO_REFUSED, str(exc))
        except ElfinCommandError as exc:
            return WriteResult(None, Refusal.LEFT_ONLINE_CONTROL, str(exc))
        except (DeviceConnectionError, DeviceTimeoutError) as exc:
            return WriteResult(None, Refusal.TIMEOUT, str(exc))
