"""A simulated SRI F/T box: AT commands and SUM-mode frames over loopback TCP.

The streamed wrench is ``source(t) + bias + noise - zero offset``, where ``source`` is a
function of the seconds since start (default: no load), ``bias`` the sensor's offset,
``noise`` Gaussian, and the zero offset what ``AT+ADJZF`` captured. Frames leave at the
configured sample rate on wall time. Faults: random dropouts (``drop_probability``: the
package number still advances, so the client sees the gap), :meth:`FtSimBox.drop_next`,
:meth:`FtSimBox.corrupt_next` (bad checksums), :meth:`FtSimBox.send_garbage`, ``stalled``
(nothing sent, nothing answered), ``drop_connections`` and ``restart`` (package numbers
start again at 0). The box stands in for a separate device: with ``realtime_priority`` its
threads ask for ``SCHED_FIFO`` (:mod:`~dafoes_ros.devices.sim_priority`), so that its frames
keep their rate on a loaded machine.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dafoes_ros.devices.common import Counters
from dafoes_ros.devices.loopback import POLL_S, LoopbackServer
from dafoes_ros.protocols import sri_ft

WrenchSource = Callable[[float], Sequence[float]]


@dataclass
class FtSimConfig:
    """Signal and fault settings of the simulated box."""

    bias: tuple[float, ...] = (0.8, -0.5, 2.0, 0.02, -0.03, 0.01)
    force_noise_std: float = 0.02
    torque_noise_std: float = 0.0005
    drop_probability: float = 0.0
    sample_rate_hz: int = 200
    #: Highest AT+SMPR the box accepts (a higher one is answered $ERROR).
    max_sample_rate_hz: int = sri_ft.SAMPLE_RATE_RANGE[1]
    seed: int = 0


class FtSimBox(LoopbackServer):
    """The simulated box (see the module docstring).

    Args:
        config: Signal and faults.
        source: Applied wrench as a function of time (s); default zero.
        host: Address to bind (loopback by default).
        port: Port (0: a free one, returned by :meth:`start`).
        realtime_priority: ``SCHED_FIFO`` priority its threads ask for (0: none).

    """

    def __init__(
        self,
        config: FtSimConfig | None = None,
        *,
        source: WrenchSource | None = None,
        host: str = '127.0.0.1',
        port: int = 0,
        realtime_priority: int = 0,
    ) -> None:
        super().__init__(host=host, port=port, name='sri_ft_sim', realtime_priority=realtime_priority)
        self.config = cfg = config or FtSimConfig()
        self.source = source or (lambda t: (0.0,) * 6)
        self.counters = Counters(('commands', 'refused', 'frames_sent', 'frames_dropped', 'frames_corrupted'))
        self.sample_rate_hz = cfg.sample_rate_hz
        self.checksum_mode = ''
        self._rng = np.random.default_rng(cfg.seed)
        self._noise = np.array([cfg.force_noise_std] * 3 + [cfg.torque_noise_std] * 3)
        self._zero = np.zeros(6)
        self._package = 0
        self._t0 = time.monotonic()
        self._lock_state = threading.Lock()
        self._drop = 0
        self._corrupt = 0
        self._garbage = b''

    # -- faults and signal -------------------------------------------------------------
    def drop_next(self, count: int) -> None:
        """Skip the next ``count`` frames (package numbers still advance)."""
        with self._lock_state:
            self._drop += count

    def corrupt_next(self, count: int) -> None:
        """Send the next ``count`` frames with a wrong checksum."""
        with self._lock_state:
            self._corrupt += count

    def send_garbage(self, data: bytes) -> None:
        """Send ``data`` before the next frame."""
        with self._lock_state:
            self._garbage += data

    def restart(self) -> int:
        """Reboot: connections drop, package numbers and zero offset reset; return the port."""
        self.stop()
        with self._lock_state:
            self._package = 0
            self._zero = np.zeros(6)
        return self.start()

    def _loaded(self) -> np.ndarray:
        applied = np.asarray(self.source(time.monotonic() - self._t0), dtype=float)
        loaded: np.ndarray = applied + np.array(self.config.bias)
        return loaded

    def wrench(self) -> np.ndarray:
        """The wrench the sensor measures now (noise included, zero offset removed)."""
        measured: np.ndarray = self._loaded() + self._rng.normal(0.0, 1.0, 6) * self._noise - self._zero
        return measured

    # -- serving -----------------------------------------------------------------------
    def handle(self, conn: socket.socket) -> None:
        """Answer commands; stream frames at the sample rate while ``AT+GSD`` is on."""
        buffer = bytearray()
        streaming = False
        next_due = 0.0
        while self.running:
            if self.stalled.is_set():
                time.sleep(POLL_S)
                next_due = time.monotonic()
                continue
            period = 1.0 / self.sample_rate_hz
            wait = max(0.0, min(POLL_S, next_due - time.monotonic())) if streaming else POLL_S
            conn.settimeout(wait or 1e-4)
            try:
                data = conn.recv(4096)
            except TimeoutError:
                data = None
            if data == b'':
                return
            if self.stalled.is_set():
                continue  # stalled: what arrived is never answered
            if data:
                buffer += data
                streaming, out = self._commands(buffer, streaming)
                if out:
                    conn.sendall(out)
                if streaming and next_due == 0.0:
                    next_due = time.monotonic()
            if not streaming:
                next_due = 0.0
                continue
            now = time.monotonic()
            frames = []
            while next_due <= now:
                frames.append(self._frame())
                next_due += period
            if frames:
                conn.sendall(b''.join(frames))

    def _commands(self, buffer: bytearray, streaming: bool) -> tuple[bool, bytes]:
        out = bytearray()
        while (end := buffer.find(b'\r\n')) >= 0:
            line = bytes(buffer[: end + 2])
            del buffer[: end + 2]
            self.counters.inc('commands')
            try:
                name, value = sri_ft.parse_command(line)
            except sri_ft.SriProtocolError:
                self.counters.inc('refused')
                continue
            if name == 'GSD' and value is None:
                streaming = True
                continue
            if name == 'GSD' and value == 'STOP':
                streaming = False
            elif name == 'GOD':
                out += self._frame()
                continue
            ok = self._setting(name, value)
            out += sri_ft.encode_ack(name, value or '', ok)
        if len(buffer) > sri_ft.MAX_LINE:
            buffer.clear()
        return streaming, bytes(out)

    def _setting(self, name: str, value: str | None) -> bool:
        if name == 'GSD':
            return True
        if name == 'SMPR' and value is not None and value.isdigit():
            rate = int(value)
            if sri_ft.SAMPLE_RATE_RANGE[0] <= rate <= self.config.max_sample_rate_hz:
                self.sample_rate_hz = rate
                return True
        elif name == 'DCKMD' and value == 'SUM':
            self.checksum_mode = value
            return True
        elif name == 'ADJZF' and value is not None:
            flags = value.split(';')
            if len(flags) == 6 and set(flags) <= {'0', '1'}:
                mask = np.array([f == '1' for f in flags])
                with self._lock_state:
                    self._zero = np.where(mask, self._loaded(), self._zero)
                return True
        self.counters.inc('refused')
        return False

    def _frame(self) -> bytes:
        with self._lock_state:
            package = self._package
            self._package = (self._package + 1) % 65536
            drop = self._drop > 0 or self._rng.random() < self.config.drop_probability
            self._drop = max(0, self._drop - 1)
            corrupt = not drop and self._corrupt > 0
            self._corrupt -= int(corrupt)
            garbage, self._garbage = self._garbage, b''
        if drop:
            self.counters.inc('frames_dropped')
            return garbage
        frame = sri_ft.encode_frame(package, self.wrench().tolist())
        if corrupt:
            self.counters.inc('frames_corrupted')
            frame = frame[:-1] + bytes(((frame[-1] + 1) & 0xFF,))
        self.counters.inc('frames_sent')
        return garbage + frame
