"""A simulated ESP32 forceps controller on a pseudo-terminal, speaking the real frames.

The client opens :attr:`SimulatedEsp32.port` (the pty's slave side) exactly as it opens
``/dev/rfcomm0``. The board reads a scripted handle pressure, maps it to grasp and motor
with :mod:`dafoes_ros.core.forceps_map` (as the firmware does), or follows a PC COMMAND for
``command_hold_s`` after it arrives; it sends STATE at ``state_rate_hz`` and HEARTBEAT every
``heartbeat_period_s``, and boots with a HEARTBEAT. Deterministic :meth:`step` or a
wall-time thread (:meth:`start`, which may ask for ``SCHED_FIFO``: the board is another
machine, :mod:`~dafoes_ros.devices.sim_priority`). Faults: :meth:`pause` (stall), :meth:`send_raw`
(garbage), :meth:`restart` (reboot: uptime and sequence from 0), :meth:`unplug` (the pty
goes away).
"""

from __future__ import annotations

import logging
import math
import os
import select
import threading
import time
import tty
from collections.abc import Callable

from dafoes_ros.core.forceps_map import ForcepsMapConfig, grasp_to_motor, pressure_to_grasp
from dafoes_ros.devices.link import Worker
from dafoes_ros.devices.sim_priority import request_thread_priority
from dafoes_ros.errors import DeviceError
from dafoes_ros.protocols import forceps as proto

_LOG = logging.getLogger('dafoes.sim.esp32')


def squeeze(period_s: float = 2.0) -> Callable[[float], float]:
    """A handle pressure that rises from 0 to 1 and back every ``period_s``."""
    return lambda t: 0.5 - 0.5 * math.cos(2.0 * math.pi * t / period_s)


class SimulatedEsp32:
    """The control-box ESP32 on a pty.

    Args:
        pressure: Handle pressure in [0, 1] as a function of board time (s).
        map_config: The pressure -> grasp -> motor map of the firmware.
        state_rate_hz: STATE frames per second.
        heartbeat_period_s: Seconds between HEARTBEATs.
        command_hold_s: How long a PC COMMAND overrides the handle.

    """

    def __init__(
        self,
        *,
        pressure: Callable[[float], float] | None = None,
        map_config: ForcepsMapConfig | None = None,
        state_rate_hz: float = 100.0,
        heartbeat_period_s: float = 0.2,
        command_hold_s: float = 0.5,
    ) -> None:
        self.pressure = pressure or squeeze()
        self.map_config = map_config or ForcepsMapConfig()
        self.state_rate_hz = state_rate_hz
        self.heartbeat_period_s = heartbeat_period_s
        self.command_hold_s = command_hold_s
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._decoder = proto.ForcepsDecoder(proto.TO_ESP32)
        self._lock = threading.RLock()
        self._paused = False
        self._worker: Worker | None = None
        #: Commands and heartbeats received from the PC; bad frames counted.
        self.commands: list[proto.Command] = []
        self.pc_heartbeats = 0
        self.bad_frames = 0
        self.sent: list[proto.Reading] = []
        self._boot()

    def _boot(self) -> None:
        self._t_s = 0.0
        self._seq = 0
        self._next_state_s = 0.0
        self._next_hb_s = 0.0
        self._command: tuple[float, proto.Command] | None = None

    # -- the board ---------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Board uptime (s)."""
        return self._t_s

    def step(self, dt_s: float = 0.01) -> int:
        """Advance board time by ``dt_s``: read PC frames, send the frames now due.

        Returns:
            The number of frames sent.

        """
        with self._lock:
            self._t_s += dt_s
            if self._paused or self._master < 0:
                return 0
            self._read_pc()
            sent = 0
            if self._t_s >= self._next_hb_s:
                self._next_hb_s = self._t_s + self.heartbeat_period_s
                self._write(proto.Heartbeat(self._next_seq(), round(self._t_s * 1000) & 0xFFFFFFFF))
                sent += 1
            if self._t_s >= self._next_state_s:
                self._next_state_s += 1.0 / self.state_rate_hz
                if self._next_state_s < self._t_s:
                    self._next_state_s = self._t_s
                reading = self._reading()
                self.sent.append(reading)
                self._write(reading)
                sent += 1
            return sent

    def _reading(self) -> proto.Reading:
        pressure = min(1.0, max(0.0, float(self.pressure(self._t_s))))
        if self._command is not None and self._t_s - self._command[0] <= self.command_hold_s:
            cmd = self._command[1]
            return proto.Reading(self._next_seq(), pressure, cmd.grasp, cmd.motor, proto.FLAG_COMMANDED)
        grasp = pressure_to_grasp(pressure, self.map_config)
        return proto.Reading(self._next_seq(), pressure, grasp, grasp_to_motor(grasp, self.map_config))

    def _next_seq(self) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) % proto.SEQ_MODULO
        return seq

    def _read_pc(self) -> None:
        while select.select([self._master], [], [], 0)[0]:
            try:
                data = os.read(self._master, 4096)
            except (BlockingIOError, OSError):
                return  # nothing, or the client side closed: keep serving
            if not data:
                return
            self._decoder.feed(data)
        while True:
            try:
                msg = self._decoder.next_message()
            except proto.ForcepsProtocolError:
                self.bad_frames += 1
                continue
            if msg is None:
                return
            if isinstance(msg, proto.Command):
                self.commands.append(msg)
                self._command = (self._t_s, msg)
            else:
                self.pc_heartbeats += 1

    def _write(self, msg: proto.Message) -> None:
        self.send_raw(proto.encode(msg))

    # -- wall-time mode ----------------------------------------------------------------
    def start(
        self, period_s: float = 0.005, *, realtime_priority: int = 0, logger: logging.Logger | None = None
    ) -> None:
        """Step in a background thread every ``period_s`` of wall time.

        Args:
            period_s: Wall time between steps.
            realtime_priority: ``SCHED_FIFO`` priority the thread asks for (0: none).
            logger: Where the thread says whether it got it.

        """
        if self._worker is not None:
            return

        def loop(stop: threading.Event) -> None:
            request_thread_priority(realtime_priority, logger or _LOG)
            last = time.monotonic()
            while not stop.wait(period_s):
                now = time.monotonic()
                self.step(now - last)
                last = now

        self._worker = Worker('esp32-sim', loop)
        self._worker.start()

    def stop(self) -> None:
        """Stop the background thread."""
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.stop()

    def close(self) -> None:
        """Stop and close the pty."""
        self.stop()
        self.unplug()
        if self._slave >= 0:
            os.close(self._slave)
            self._slave = -1

    def __enter__(self) -> SimulatedEsp32:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- faults ------------------------------------------------------------------------
    def pause(self, paused: bool = True) -> None:
        """Stall (send and read nothing, the port stays open) or resume."""
        self._paused = paused

    def send_raw(self, data: bytes) -> None:
        """Write raw bytes to the PC (garbage injection; also used for every frame).

        Raises:
            DeviceError: The pty is unplugged.

        """
        if self._master < 0:
            raise DeviceError('simulated esp32: unplugged')
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self._master, view) :]
            except BlockingIOError:
                select.select([], [self._master], [], 0.05)

    def restart(self) -> None:
        """Reboot the board: uptime and sequence numbers start from 0, commands forgotten."""
        with self._lock:
            self._boot()

    def unplug(self) -> None:
        """Close the pty's master side: the client's reads fail as on a lost SPP link."""
        with self._lock:
            if self._master >= 0:
                os.close(self._master)
                self._master = -1
