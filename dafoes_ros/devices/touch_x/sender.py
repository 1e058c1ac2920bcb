"""The haptic-PC side of the Touch X link: streams stylus samples, renders force feedback.

Standard library only (no ROS, no numpy): copy the ``dafoes_ros`` package to the PC the
Touch X is plugged into and run::

    python -m dafoes_ros.devices.touch_x.sender --host ROBOT_PC --hook mymodule:read_stylus \\
        --force-hook mymodule:set_force

``--hook`` names a function returning a :class:`HapticSample` (or a mapping of its fields)
read from the OpenHaptics wrapper (``hdGetDoublev(HD_CURRENT_TRANSFORM)`` and friends);
``--force-hook`` one taking the force ``(fx, fy, fz)`` in N for ``hdSetDoublev(HD_CURRENT_FORCE)``.
Without hooks a demo motion (or ``--csv`` replay) is streamed. The force handed to the hook
falls to zero whenever the last feedback arrived over ``feedback_timeout_s`` ago or the link is down; every
step it goes through the passivity controller (:mod:`dafoes_ros.core.passivity`, at the sample
rate, on the stylus velocity; ``--no-passivity`` turns it off) and the ``max_force_n`` clamp.
Each FEEDBACK's age, from the STATE it answers leaving to its arrival (on this side's clock,
:mod:`~dafoes_ros.devices.touch_x.feedback_age`), is kept: :meth:`TouchXSender.diagnostic_values`
reports its quantiles, the FEEDBACKs older than ``feedback_timeout_s`` on arrival
(``feedback_stale``; rendered all the same, the timeout runs from their arrival) and those
answering no STATE it still knows (``feedback_unmatched``), with the largest force commanded and
the force rendered, now and at most so far.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from dafoes_ros.core.passivity import PassivityConfig, PassivityController
from dafoes_ros.devices.link import Backoff, Counters, TcpLink, Worker, require_positive_fields
from dafoes_ros.devices.touch_x.feedback_age import FeedbackAges
from dafoes_ros.devices.touch_x.motion import HapticSample, Vec3, demo_motion, load_csv
from dafoes_ros.errors import DafoesError, DeviceError, ParameterError
from dafoes_ros.protocols import touch_x as proto

ZERO: Vec3 = (0.0, 0.0, 0.0)
SampleSource = Callable[[], HapticSample]
ForceSink = Callable[[Vec3], None]


class TouchXLinkError(DeviceError):
    """The robot side cannot be reached, refused the session, or went silent."""


@dataclass(frozen=True)
class SenderConfig:
    """Where the robot side is, the sample rate, and the sender's own safety limits."""

    host: str = '127.0.0.1'
    port: int = 5600
    rate_hz: float = 1000.0
    name: str = 'touch_x'
    connect_timeout_s: float = 1.0
    link_timeout_s: float = 1.0
    feedback_timeout_s: float = 0.1
    max_force_n: float = 3.0
    reconnect_initial_s: float = 0.1
    reconnect_max_s: float = 2.0
    #: Passivity controller on the rendered force (core/passivity.py): on, its energy bound, its
    #: damping, its reserve, the damping's rate limit.
    passivity: bool = True
    passivity_max_energy_j: float = PassivityConfig.max_energy_j
    passivity_damping_n_s_m: float = PassivityConfig.damping_n_s_m
    passivity_reserve_j: float = PassivityConfig.reserve_j
    passivity_damping_rate_n_per_s: float = PassivityConfig.damping_rate_n_per_s

    def __post_init__(self) -> None:
        positive = ('rate_hz', 'connect_timeout_s', 'link_timeout_s', 'feedback_timeout_s', 'max_force_n')
        require_positive_fields('touch_x sender', self, (*positive, 'reconnect_initial_s', 'reconnect_max_s'))


class TouchXSender:
    """Client of the robot-side bridge: HELLO, then one STATE per :meth:`step`.

    Args:
        config: Link settings.
        source: Returns the current stylus sample.
        apply_force: Receives the force to render after every step (zero when stale).
        on_feedback: Receives every FEEDBACK message as it arrives (recording, logging).
        clock_ns: Monotonic clock for timeouts and reconnect spacing (injectable).
        stamp_ns: Clock of the STATE timestamps (wall clock by default).

    """

    def __init__(
        self,
        config: SenderConfig,
        source: SampleSource,
        *,
        apply_force: ForceSink | None = None,
        on_feedback: Callable[[proto.Feedback], None] | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        stamp_ns: Callable[[], int] = time.time_ns,
        logger: logging.Logger | None = None,
    ) -> None:
        self.config = config
        self.source = source
        self.apply_force = apply_force
        self.on_feedback = on_feedback
        self.logger = logger or logging.getLogger('dafoes.devices.touch_x.sender')
        self._clock_ns = clock_ns
        self._stamp_ns = stamp_ns
        self._link: TcpLink | None = None
        self._backoff = Backoff(config.reconnect_initial_s, config.reconnect_max_s)
        self._decoder = proto.TouchXDecoder(proto.TO_HAPTIC)
        self._seq = 0
        self._failures = 0
        self._next_attempt_ns = 0
        self._session_ns = 0
        self._last_rx_ns = 0
        self._feedback: proto.Feedback | None = None
        self._feedback_ns = 0
        self._position: Vec3 | None = None
        #: When each recent STATE of this session was sent (clock_ns), and the ages of the feedback.
        self.sent_states = proto.SentStates()
        self.feedback_ages = FeedbackAges()
        self.passivity = PassivityController(
            PassivityConfig(
                enabled=config.passivity,
                max_force_n=config.max_force_n,
                max_energy_j=config.passivity_max_energy_j,
                damping_n_s_m=config.passivity_damping_n_s_m,
                reserve_j=config.passivity_reserve_j,
                damping_rate_n_per_s=config.passivity_damping_rate_n_per_s,
            )
        )
        self.version: int | None = None
        #: The force rendered after the last step, and the largest magnitude rendered so far (N).
        self.force: Vec3 = ZERO
        self.force_max_n = 0.0
        #: The largest force magnitude a FEEDBACK commanded so far (N, before the passivity controller).
        self.feedback_force_max_n = 0.0
        self.last_error = ''
        self.counters = Counters(
            ('connects', 'connect_failures', 'connection_losses', 'states_sent', 'invalid_samples',
             'feedback', 'feedback_stale', 'feedback_unmatched', 'bad_frames', 'force_clamped',
             'force_damped')
        )  # fmt: skip
        self._worker = Worker('touch_x-sender', self.run)

    @property
    def connected(self) -> bool:
        """True once the robot side has accepted the session (HELLO_ACK received)."""
        return self._link is not None and self.version is not None

    @property
    def link(self) -> TcpLink | None:
        """The open link, handshake done or not (None when closed)."""
        return self._link

    @property
    def last_feedback(self) -> proto.Feedback | None:
        """The last FEEDBACK received (whatever its age)."""
        return self._feedback

    # -- connection --------------------------------------------------------------------
    def connect(self) -> None:
        """Open the TCP connection and send HELLO; HELLO_ACK is awaited by the next steps.

        The handshake does not block, so a single-threaded host can run both ends.

        Raises:
            TouchXLinkError: The robot side cannot be reached.

        """
        self.close()
        cfg = self.config
        link = TcpLink(cfg.host, cfg.port, label='touch_x sender', connect_timeout_s=cfg.connect_timeout_s)
        try:
            link.open()
        except DeviceError as exc:
            raise TouchXLinkError(str(exc)) from None
        self._link = link
        self._decoder.reset()
        self.version = None
        self._feedback = None
        self._position = None
        self.sent_states.clear()
        self.passivity.reset()
        self._last_rx_ns = self._clock_ns()
        hello = proto.Hello(
            min(proto.SUPPORTED_VERSIONS), max(proto.SUPPORTED_VERSIONS), round(cfg.rate_hz), cfg.name
        )
        try:
            link.queue(proto.encode(hello))
        except DeviceError as exc:
            self.close()
            raise TouchXLinkError(f'touch_x sender: HELLO to {cfg.host}:{cfg.port} failed: {exc}') from None

    def close(self) -> None:
        """Close the session (no-op when closed)."""
        link, self._link = self._link, None
        self.version = None
        if link is not None:
            link.close()

    def _lost(self, reason: str) -> None:
        was_connected = self.connected
        self.close()
        self.last_error = reason
        if was_connected:
            self.counters.inc('connection_losses')
            now = self._clock_ns()
            self._failures, delay = self._backoff.after_loss(self._failures, (now - self._session_ns) * 1e-9)
            self._next_attempt_ns = now + round(delay * 1e9)
            self.logger.error('touch_x sender: link lost: %s', reason)
        else:
            self._failed(reason)

    def _failed(self, reason: str) -> None:
        self._failures += 1
        self.counters.inc('connect_failures')
        self._next_attempt_ns = self._clock_ns() + round(self._backoff.delay(self._failures) * 1e9)
        if reason != self.last_error or self._failures == 1:
            self.logger.error('%s (retrying, at most every %.1f s)', reason, self._backoff.max_s)
        self.last_error = reason

    # -- the loop ----------------------------------------------------------------------
    def step(self) -> proto.State | None:
        """One cycle: (re)connect if due, read feedback, send one STATE, render the force.

        Returns:
            The STATE sent, or None (no session yet, or an invalid sample, counted).

        """
        now = self._clock_ns()
        if self._link is None and now >= self._next_attempt_ns:
            try:
                self.connect()
            except TouchXLinkError as exc:
                self._failed(str(exc))
        sent: proto.State | None = None
        link = self._link
        if link is not None:
            try:
                self._receive(link, now)
                if self.version is not None:
                    sent = self._send_state(link, now)
            except DeviceError as exc:
                self._lost(str(exc))
        self._render(now)
        return sent

    def _receive(self, link: TcpLink, now_ns: int) -> None:
        while data := link.recv():
            self._decoder.feed(data)
            self._last_rx_ns = now_ns
        while True:
            try:
                msg = self._decoder.next_message()
            except proto.TouchXProtocolError as exc:
                self.counters.inc('bad_frames')
                self.logger.debug('touch_x sender: bad frame: %s', exc)
                continue
            if msg is None:
                break
            if isinstance(msg, proto.HelloAck):
                self._on_ack(msg)
            elif isinstance(msg, proto.Feedback):
                self.counters.inc('feedback')
                self._age(msg, now_ns)
                self.feedback_force_max_n = max(self.feedback_force_max_n, math.hypot(*msg.force))
                self._feedback = msg
                self._feedback_ns = now_ns
                if self.on_feedback is not None:
                    self.on_feedback(msg)
        silent_s = (now_ns - self._last_rx_ns) * 1e-9
        if self.version is None and silent_s > self.config.connect_timeout_s:
            where = f'{link.host}:{link.port}'
            raise TouchXLinkError(
                f'touch_x sender: no HELLO_ACK from {where} in {self.config.connect_timeout_s} s'
            )
        if silent_s > self.config.link_timeout_s:
            raise TouchXLinkError(
                f'touch_x sender: bridge silent for more than {self.config.link_timeout_s} s'
            )

    def _age(self, feedback: proto.Feedback, now_ns: int) -> None:
        age = self.sent_states.age_ns(feedback, now_ns)
        if age is None:
            self.counters.inc('feedback_unmatched')
            return
        self.feedback_ages.add(age)
        if age > self.config.feedback_timeout_s * 1e9:
            self.counters.inc('feedback_stale')

    def _on_ack(self, ack: proto.HelloAck) -> None:
        if ack.status != proto.ACK_ACCEPTED or ack.version not in proto.SUPPORTED_VERSIONS:
            raise TouchXLinkError(
                f'touch_x sender: bridge refused versions {proto.SUPPORTED_VERSIONS} (status {ack.status})'
            )
        self.version = ack.version
        self._decoder.version = ack.version
        self._session_ns = self._clock_ns()  # a session that lasts resets the backoff (see _lost)
        self.counters.inc('connects')
        where = f'{self.config.host}:{self.config.port}'
        self.logger.info('touch_x sender: session v%d with the bridge at %s', ack.version, where)

    def _send_state(self, link: TcpLink, now_ns: int) -> proto.State | None:
        sample = self.source()
        state = proto.State(
            self._seq, self._stamp_ns(), sample.buttons, sample.position, sample.orientation, sample.joints
        )
        try:
            frame = proto.encode(state, self.version or proto.PROTOCOL_VERSION)
        except proto.TouchXProtocolError as exc:
            self.counters.inc('invalid_samples')
            self.logger.error('touch_x sender: sample not sent: %s', exc)
            return None
        link.queue(frame)
        self.sent_states.record(state.seq, now_ns)
        self._position = sample.position
        self._seq = (self._seq + 1) % proto.SEQ_MODULO
        self.counters.inc('states_sent')
        return state

    def _render(self, now_ns: int) -> None:
        command = None
        fresh = (now_ns - self._feedback_ns) * 1e-9 <= self.config.feedback_timeout_s
        if self.connected and self._feedback is not None and fresh:
            command = self._feedback.force
        before = self.passivity.counts.copy()
        position = self._position if self.connected else None
        force = self.passivity.update(now_ns, position, command, command_ns=self._feedback_ns)
        for event in ('clamped', 'damped'):
            if self.passivity.counts[event] > before[event]:
                self.counters.inc(f'force_{event}')
        self.force = force
        self.force_max_n = max(self.force_max_n, math.hypot(*force))
        if self.apply_force is not None:
            self.apply_force(force)

    def diagnostic_values(self) -> dict[str, object]:
        """The counters, the feedback ages (:meth:`FeedbackAges.snapshot`), the largest force commanded
        and the force rendered now and at most (N)."""
        values: dict[str, object] = {'connected': self.connected, **self.counters.snapshot()}
        values.update(self.feedback_ages.snapshot())
        values['feedback_force_max_N'] = f'{self.feedback_force_max_n:.4f}'
        values['rendered_force_N'] = ' '.join(f'{v:.4f}' for v in self.force)
        values['rendered_force_max_N'] = f'{self.force_max_n:.4f}'
        return values

    def run(self, stop: threading.Event, *, duration_s: float = 0.0) -> None:
        """Step at ``rate_hz`` of wall time until ``stop`` is set (or ``duration_s`` passed).

        However it ends (an exception from a hook included), the link is closed and a zero
        force is rendered last.
        """
        period = 1.0 / self.config.rate_hz
        start = next_t = time.monotonic()
        try:
            while not stop.is_set() and (duration_s <= 0 or time.monotonic() - start < duration_s):
                self.step()
                next_t += period
                delay = next_t - time.monotonic()
                if delay > 0:
                    stop.wait(delay)
                elif delay < -10 * period:
                    next_t = time.monotonic()  # far behind: do not burst to catch up
        finally:
            self.close()
            self._render(self._clock_ns())

    def start(self) -> None:
        """Run :meth:`run` in a background thread."""
        self._worker.start()

    def stop(self) -> None:
        """Stop the background thread and close the session (force goes to zero)."""
        self._worker.stop()
        self.close()


# -- command line ----------------------------------------------------------------------
def _import_hook(spec: str) -> Callable[..., Any]:
    module_name, _, attr = spec.partition(':')
    if not module_name or not attr:
        raise ParameterError(f'hook {spec!r} must be MODULE:FUNCTION')
    try:
        return getattr(importlib.import_module(module_name), attr)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as exc:
        raise ParameterError(f'hook {spec!r}: {exc}') from None


def _as_sample(value: HapticSample | Mapping[str, Any]) -> HapticSample:
    if isinstance(value, HapticSample):
        return value
    return HapticSample(**value)


def _source(args: argparse.Namespace) -> SampleSource:
    if args.hook:
        hook = _import_hook(args.hook)
        return lambda: _as_sample(hook())
    motion = load_csv(args.csv, loop=True) if args.csv else demo_motion()
    start = time.monotonic()
    return lambda: motion.sample(time.monotonic() - start)


def build_parser() -> argparse.ArgumentParser:
    """The sender's command-line options."""
    d = SenderConfig()
    p = argparse.ArgumentParser(
        prog='python -m dafoes_ros.devices.touch_x.sender',
        description='Stream Touch X samples to the robot-side touch_x_bridge and render its force feedback.',
    )
    p.add_argument('--host', default=d.host, help='robot-side bridge address (default %(default)s)')
    p.add_argument('--port', type=int, default=d.port, help='bridge port (default %(default)s)')
    p.add_argument('--rate', type=float, default=d.rate_hz, help='samples per second (default %(default)s)')
    p.add_argument('--name', default=d.name, help='device name sent in HELLO')
    p.add_argument(
        '--max-force', type=float, default=d.max_force_n, help='force limit, N (default %(default)s)'
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument('--hook', help='MODULE:FUNCTION returning the stylus sample (OpenHaptics wrapper)')
    src.add_argument('--csv', help='replay a motion CSV (columns t,px..pz,qx..qw,j1..j6,buttons)')
    p.add_argument(
        '--no-passivity', action='store_true', help='render the feedback without the passivity controller'
    )
    p.add_argument('--force-hook', help='MODULE:FUNCTION receiving the force (fx, fy, fz) in N')
    p.add_argument(
        '--duration', type=float, default=0.0, help='stop after this many seconds (0: run until ^C)'
    )
    p.add_argument('-v', '--verbose', action='store_true', help='debug logging')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sender until interrupted; return the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format='%(levelname)s %(message)s'
    )
    try:
        config = SenderConfig(
            host=args.host,
            port=args.port,
            rate_hz=args.rate,
            name=args.name,
            max_force_n=args.max_force,
            passivity=not args.no_passivity,
        )
        sink = _import_hook(args.force_hook) if args.force_hook else None
        sender = TouchXSender(config, _source(args), apply_force=sink)
    except DafoesError as exc:
        sys.stderr.write(f'error: {exc}\n')
        return 2
    stop = threading.Event()
    try:
        sender.run(stop, duration_s=args.duration)
    except KeyboardInterrupt:
        stop.set()
    sender.close()
    sys.stdout.write(f'{sender.counters.snapshot()}\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
