"""A simulated Touch X: connects to the bridge like the real sender and streams a motion script.

Two ways to run it. Deterministic stepping (:meth:`SimulatedTouchX.step`) advances the
script by one sample period of *script* time and sends one STATE; the sender's timeouts run
on the same script time, so an in-process host or a test can drive it sample by sample.
Wall-time mode (:meth:`start`/:meth:`stop`) streams at the configured rate in a thread,
which may ask for ``SCHED_FIFO`` (:mod:`~dafoes_ros.devices.sim_priority`): the simulated
device stands in for the haptic PC, whose rate a loaded robot PC does not slow.
Feedback received is recorded with the script time it arrived at. With a ``hand`` model
(:mod:`~dafoes_ros.devices.touch_x.hand`) the force the sender renders also acts on the
stylus: each sample sent is the script's (the operator's intent) displaced by the hand's
deflection under the rendered force. Without one (the default) the script is sent as is.
Faults for tests:
:meth:`pause` (stall: keep the connection, send nothing), :meth:`hang_up` (disconnect),
:meth:`restart` (a new sender process: new connection, sequence from 0), :meth:`send_raw`.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from dataclasses import dataclass
from functools import partial

from dafoes_ros.devices.link import Worker
from dafoes_ros.devices.sim_priority import request_thread_priority
from dafoes_ros.devices.touch_x.hand import HandConfig, OperatorHand
from dafoes_ros.devices.touch_x.motion import HapticSample, Motion, Vec3, demo_motion
from dafoes_ros.devices.touch_x.sender import SenderConfig, TouchXSender
from dafoes_ros.errors import DeviceError
from dafoes_ros.protocols import touch_x as proto


@dataclass(frozen=True)
class FeedbackRecord:
    """A FEEDBACK as the simulated device received it (before its own force limit)."""

    t_s: float
    force: Vec3
    state_seq: int


class SimulatedTouchX:
    """Streams ``motion`` to the bridge at ``config.rate_hz``; records the feedback.

    Args:
        config: Where the bridge is, the rate, timeouts.
        motion: The stylus trajectory (default: a looping 4 cm square).
        hand: The operator's hand model; None: the rendered force moves nothing.

    """

    def __init__(
        self,
        config: SenderConfig | None = None,
        motion: Motion | None = None,
        *,
        hand: HandConfig | None = None,
    ) -> None:
        self.config = config or SenderConfig(name='touch_x_sim')
        self._motion: Motion = motion or demo_motion()
        #: The hand on the stylus (None: no model).
        self.hand = OperatorHand(hand) if hand is not None else None
        self._hand_t_s: float | None = None
        self._lock = threading.Lock()
        self._t_s = 0.0
        self._wall_start: float | None = None
        self._paused = False
        self._offset_s = 0.0
        self.feedback: list[FeedbackRecord] = []
        self.sent: list[proto.State] = []
        self.sender = self._new_sender()
        self._worker: Worker | None = None

    def _new_sender(self) -> TouchXSender:
        return TouchXSender(
            self.config, self._sample, on_feedback=self._record, clock_ns=self._now_ns, stamp_ns=self._now_ns
        )

    # -- time and script ---------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Script time: stepped time, or wall time since :meth:`start` in wall-time mode."""
        if self._wall_start is not None:
            return time.monotonic() - self._wall_start
        return self._t_s

    def _now_ns(self) -> int:
        return round(self.time_s * 1e9)

    def set_motion(self, motion: Motion, *, restart_time: bool = True) -> None:
        """Replace the motion script; by default it starts from its own time 0 now."""
        with self._lock:
            self._motion = motion
            self._offset_s = self.time_s if restart_time else 0.0

    @property
    def rendered_force(self) -> Vec3:
        """The force the device renders now (N, device frame; zero when stale or disconnected)."""
        return self.sender.force

    def _sample(self) -> HapticSample:
        with self._lock:
            t = self.time_s
            sample = self._motion.sample(t - self._offset_s)
            if self.hand is None:
                return sample
            # the force rendered since the last sample acted on the hand until now
            dt = 0.0 if self._hand_t_s is None else t - self._hand_t_s
            self._hand_t_s = t
            d = self.hand.advance(dt, self.sender.force)
            p = sample.position
            return dataclasses.replace(sample, position=(p[0] + d[0], p[1] + d[1], p[2] + d[2]))

    def _record(self, fb: proto.Feedback) -> None:
        self.feedback.append(FeedbackRecord(self.time_s, fb.force, fb.state_seq))

    # -- deterministic stepping --------------------------------------------------------
    def step(self, dt_s: float | None = None) -> proto.State | None:
        """Advance script time by ``dt_s`` (default one sample period); send one STATE.

        Returns:
            The STATE sent (None while paused, not connected, or in wall-time mode).

        """
        if self._wall_start is not None:
            return None
        self._t_s += 1.0 / self.config.rate_hz if dt_s is None else dt_s
        if self._paused:
            return None
        state = self.sender.step()
        if state is not None:
            self.sent.append(state)
        return state

    def run_for(self, seconds: float) -> int:
        """Step for ``seconds`` of script time; return the number of STATEs sent."""
        n = round(seconds * self.config.rate_hz)
        return sum(self.step() is not None for _ in range(n))

    # -- wall-time mode ----------------------------------------------------------------
    def start(self, *, realtime_priority: int = 0, logger: logging.Logger | None = None) -> None:
        """Stream in a background thread at ``rate_hz`` of wall time.

        Args:
            realtime_priority: ``SCHED_FIFO`` priority the thread asks for (0: none).
            logger: Where the thread says whether it got it (default: the sender's logger).

        """
        self._wall_start = time.monotonic() - self._t_s
        self._worker = Worker('touch_x_sim', partial(self._stream, realtime_priority, logger))
        self._worker.start()

    def _stream(self, priority: int, logger: logging.Logger | None, stop: threading.Event) -> None:
        request_thread_priority(priority, logger or self.sender.logger)
        self.sender.run(stop)

    def stop(self) -> None:
        """Stop streaming and close the connection."""
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.stop()
        self.sender.stop()
        if self._wall_start is not None:
            self._t_s = self.time_s
            self._wall_start = None

    # -- faults ------------------------------------------------------------------------
    def pause(self, paused: bool = True) -> None:
        """Stall (keep the TCP connection open, send and read nothing) or resume."""
        self._paused = paused

    def hang_up(self) -> None:
        """Close the connection (reconnects on the next step unless paused)."""
        self.sender.close()

    def restart(self) -> None:
        """Behave like a restarted sender process: drop the link, start a fresh sequence."""
        self.sender.close()
        self.sender = self._new_sender()

    def send_raw(self, data: bytes) -> None:
        """Write raw bytes on the open link (garbage injection).

        Raises:
            DeviceError: Not connected.

        """
        link = self.sender.link
        if link is None:
            raise DeviceError('simulated touch_x: not connected, cannot send raw bytes')
        link.queue(data)
