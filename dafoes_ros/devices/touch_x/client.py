"""The robot side of the Touch X link: a TCP server for one configured haptic PC.

Single-threaded and polled: :meth:`TouchXServer.poll` accepts, reads, answers HELLO,
sends heartbeats and returns the new STATE samples; the caller (the bridge node's timer)
owns the rhythm. Connections from any other address than ``peer_host`` are refused and
counted. A new connection from the peer replaces the old one (a sender restart). A leader
silent for ``stale_timeout_s`` is *stale*: nothing is returned, the diagnostics say ERROR,
and the last sample is never handed out again. A peer silent for ``link_timeout_s`` or not
reading what it is sent is dropped, so it can reconnect. Each FEEDBACK names the STATE it
answers: the newest one received by the feedback's stamp (see :meth:`TouchXServer.send_feedback`),
from which the haptic PC measures the feedback's age on its own clock.
"""

from __future__ import annotations

import select
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from dafoes_ros.devices.common import (
    Backoff,
    DeviceClient,
    DeviceConnectionError,
    DeviceTimeoutError,
    Level,
    TcpLink,
)
from dafoes_ros.devices.link import require_positive_fields
from dafoes_ros.devices.touch_x.motion import clamp_force
from dafoes_ros.errors import ParameterError
from dafoes_ros.protocols import touch_x as proto
from dafoes_ros.protocols.framing import seq_gap

#: Log one bad frame in this many (all are counted).
LOG_EVERY = 1000
#: STATEs of a session whose receive time is kept, to name the one a FEEDBACK answers (1 s at 1 kHz).
RECEIVED_KEPT = 1024


@dataclass(frozen=True)
class TouchXServerConfig:
    """Where the robot side listens and whom it accepts."""

    bind_host: str = '127.0.0.1'
    port: int = 5600
    peer_host: str = '127.0.0.1'
    stale_timeout_s: float = 0.1
    link_timeout_s: float = 1.0
    heartbeat_period_s: float = 0.2
    max_force_n: float = 3.0
    reconnect_initial_s: float = 0.1
    reconnect_max_s: float = 2.0

    def __post_init__(self) -> None:
        require_positive_fields(
            'touch_x',
            self,
            (
                'stale_timeout_s',
                'link_timeout_s',
                'heartbeat_period_s',
                'max_force_n',
                'reconnect_initial_s',
                'reconnect_max_s',
            ),
        )
        if not 0 <= self.port < 65536:
            raise ParameterError(f'touch_x: port must be 0..65535, got {self.port}')


class _Session:
    """One accepted connection from the haptic PC."""

    def __init__(self, sock: socket.socket, address: str, now_ns: int) -> None:
        self.link = TcpLink.accepted(sock, label=f'touch_x peer {address}')
        self.address = address
        self.decoder = proto.TouchXDecoder(proto.FROM_HAPTIC)
        self.version: int | None = None
        self.name = ''
        self.last_rx_ns = now_ns
        self.last_seq: int | None = None
        self.bad_frames = 0
        #: (receive time, seq) of the recent STATEs, oldest first.
        self.received: deque[tuple[int, int]] = deque(maxlen=RECEIVED_KEPT)

    def answered_seq(self, stamp_ns: int | None) -> int:
        """The STATE a FEEDBACK stamped ``stamp_ns`` answers: the newest received by then.

        None: the newest received. A stamp older than every STATE kept names the oldest (the
        feedback is at least that old); no STATE yet: 0.
        """
        received = self.received
        if not received:
            return 0
        if stamp_ns is not None:
            for received_ns, seq in reversed(received):
                if received_ns <= stamp_ns:
                    return seq
            return received[0][1]
        return received[-1][1]


class TouchXServer(DeviceClient):
    """TCP server of the Touch X bridge (robot side).

    Args:
        config: Addresses, timeouts and the force limit.
        clock_ns: Clock for staleness and heartbeats (the node passes its host clock).

    """

    def __init__(
        self, config: TouchXServerConfig, *, clock_ns: Callable[[], int] = time.monotonic_ns
    ) -> None:
        super().__init__(
            'touch_x',
            f'{config.bind_host}:{config.port}',
            backoff=Backoff(config.reconnect_initial_s, config.reconnect_max_s),
            clock=lambda: clock_ns() * 1e-9,
        )
        self.config = config
        self._clock_ns = clock_ns
        self._listener: socket.socket | None = None
        self._peer_ip = ''
        self._session: _Session | None = None
        self._last_state: proto.State | None = None
        self._last_state_ns: int | None = None
        self._last_heartbeat_ns = 0
        self._tx_seq = 0
        self._ever_connected = False
        for name in (
            'states',
            'seq_gaps',
            'lost_samples',
            'out_of_order',
            'bad_frames',
            'rejected_peers',
            'peer_disconnects',
            'peer_replaced',
            'peer_stalls',
            'force_clamped',
            'feedback_sent',
            'feedback_unsent',
            'stale_events',
        ):
            self.counters.inc(name, 0)
        self._stale_reported = False

    # -- listener ----------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The bound port (the configured one, or the one picked for port 0)."""
        return self._listener.getsockname()[1] if self._listener else self.config.port

    def _open(self) -> None:
        try:
            self._peer_ip = socket.gethostbyname(self.config.peer_host)
        except OSError as exc:
            raise DeviceConnectionError(
                f'touch_x: cannot resolve peer_host {self.config.peer_host!r}: {exc}'
            ) from None
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.config.bind_host, self.config.port))
        except OSError:
            listener.close()
            raise
        listener.listen(2)
        listener.setblocking(False)
        self._listener = listener
        self.address = f'{self.config.bind_host}:{self.port}'

    def _close(self) -> None:
        self._drop_session('server closed', count=None)
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    # -- state -------------------------------------------------------------------------
    @property
    def peer_connected(self) -> bool:
        """True while a haptic PC has completed the HELLO handshake."""
        return self._session is not None and self._session.version is not None

    @property
    def last_state(self) -> proto.State | None:
        """The last sample received while fresh; None once the leader is stale."""
        return self._last_state if self.leader_fresh else None

    def leader_age_s(self) -> float | None:
        """Seconds since the last STATE (None if none was ever received)."""
        if self._last_state_ns is None:
            return None
        return (self._clock_ns() - self._last_state_ns) * 1e-9

    @property
    def leader_fresh(self) -> bool:
        """True if a STATE arrived within ``stale_timeout_s``."""
        age = self.leader_age_s()
        return age is not None and age <= self.config.stale_timeout_s

    # -- polling -----------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0) -> list[proto.State]:
        """Accept, read and answer; return the new STATE samples in order.

        Waits up to ``timeout_s`` for the first readable socket (0 polls). Link faults are
        logged, counted and reflected in :meth:`health`; they are never raised.
        """
        if self._listener is None:
            self.reconnect_if_due()
        listener = self._listener
        if listener is None:
            return []
        session = self._session
        sockets: list[socket.socket | TcpLink] = [listener] + ([session.link] if session else [])
        try:
            readable, _, _ = select.select(sockets, [], [], max(0.0, timeout_s))
        except OSError as exc:
            self.mark_lost(f'select failed: {exc}')
            return []
        states: list[proto.State] = []
        if listener in readable:
            self._accept(listener)
        session = self._session
        if session is not None and session.link in readable:
            states = self._read(session)
        self._housekeeping()
        return states

    def _accept(self, listener: socket.socket) -> None:
        try:
            sock, (ip, port) = listener.accept()
        except BlockingIOError:
            return
        except OSError as exc:
            self.mark_lost(f'accept failed: {exc}')
            return
        if ip != self._peer_ip:
            self.counters.inc('rejected_peers')
            self.logger.warning(
                'touch_x: refused connection from %s:%d (accepting only %s)', ip, port, self._peer_ip
            )
            sock.close()
            return
        if self._session is not None:
            self._drop_session('replaced by a new connection from the peer', count='peer_replaced')
        self._session = _Session(sock, f'{ip}:{port}', self._clock_ns())
        self.logger.info('touch_x: peer connected from %s:%d', ip, port)

    def _read(self, session: _Session) -> list[proto.State]:
        try:
            data = session.link.recv()
        except DeviceConnectionError as exc:
            self._drop_session(str(exc), count='peer_disconnects')
            return []
        session.last_rx_ns = self._clock_ns()
        session.decoder.feed(data)
        states: list[proto.State] = []
        while self._session is session:
            try:
                msg = session.decoder.next_message()
            except proto.TouchXProtocolError as exc:
                self._bad_frame(session, str(exc))
                continue
            if msg is None:
                break
            state = self._handle(session, msg)
            if state is not None:
                states.append(state)
        return states

    def _bad_frame(self, session: _Session, reason: str) -> None:
        self.counters.inc('bad_frames')
        session.bad_frames += 1
        if session.bad_frames % LOG_EVERY == 1:
            self.logger.warning(
                'touch_x: bad frame from %s (%d so far): %s', session.address, session.bad_frames, reason
            )

    def _handle(self, session: _Session, msg: proto.Message) -> proto.State | None:
        if isinstance(msg, proto.Hello):
            self._on_hello(session, msg)
            return None
        if session.version is None:
            self._drop_session(f'{type(msg).__name__} before HELLO', count='bad_frames')
            return None
        if isinstance(msg, proto.State):
            return self._on_state(session, msg)
        if isinstance(msg, proto.Heartbeat):
            return None
        self._bad_frame(session, f'unexpected {type(msg).__name__}')
        return None

    def _on_hello(self, session: _Session, hello: proto.Hello) -> None:
        version = proto.negotiate(hello)
        if version is None:
            self._send(
                session, proto.encode(proto.HelloAck(0, proto.ACK_UNSUPPORTED_VERSION), hello.max_version)
            )
            self._drop_session(
                f'peer speaks versions {hello.min_version}..{hello.max_version}, '
                f'this side {proto.SUPPORTED_VERSIONS}',
                count='bad_frames',
            )
            return
        session.version = version
        session.decoder.version = version
        session.name = hello.name
        session.last_seq = None
        session.received.clear()
        self._ever_connected = True
        self._send(session, proto.encode(proto.HelloAck(version), version))
        self.logger.info('touch_x: session v%d with %r at %d Hz', version, hello.name, hello.rate_hz)

    def _on_state(self, session: _Session, state: proto.State) -> proto.State | None:
        gap = seq_gap(session.last_seq, state.seq, proto.SEQ_MODULO)
        if gap < 0:
            self.counters.inc('out_of_order')
            return None
        if gap:
            self.counters.inc('seq_gaps')
            self.counters.inc('lost_samples', gap)
        session.last_seq = state.seq
        self.counters.inc('states')
        self._last_state = state
        self._last_state_ns = self._clock_ns()
        session.received.append((self._last_state_ns, state.seq))
        if self._stale_reported:
            self.logger.info('touch_x: leader fresh again')
            self._stale_reported = False
        return state

    def _housekeeping(self) -> None:
        now = self._clock_ns()
        if self._last_state_ns is not None and not self.leader_fresh and not self._stale_reported:
            self._stale_reported = True
            self.counters.inc('stale_events')
            self.logger.error('touch_x: leader stale, no state for %.3f s', self.leader_age_s() or 0.0)
        session = self._session
        if session is None:
            return
        if (now - session.last_rx_ns) * 1e-9 > self.config.link_timeout_s:
            self._drop_session(
                f'peer silent for more than {self.config.link_timeout_s} s', count='peer_stalls'
            )
            return
        if (
            session.version is not None
            and (now - self._last_heartbeat_ns) * 1e-9 >= self.config.heartbeat_period_s
        ):
            self._last_heartbeat_ns = now
            self._send(
                session, proto.encode(proto.Heartbeat(self._next_seq(), time.time_ns()), session.version)
            )
        else:
            self._send(session)

    def _next_seq(self) -> int:
        self._tx_seq = (self._tx_seq + 1) % proto.SEQ_MODULO
        return self._tx_seq

    # -- sending -----------------------------------------------------------------------
    def send_feedback(
        self, force: tuple[float, float, float], *, stamp_ns: int | None = None
    ) -> tuple[float, float, float] | None:
        """Queue force feedback (N) for the stylus, clamped to ``max_force_n``.

        Args:
            force: The force to render (N, haptic device frame).
            stamp_ns: When the input this force was computed from was taken, on this server's
                clock (the stamp of the estimate); the FEEDBACK names the newest STATE received
                by then. None: the newest STATE received.

        Returns:
            The force actually sent, or None when no peer session is open (counted).

        """
        session = self._session
        if session is None or session.version is None:
            self.counters.inc('feedback_unsent')
            return None
        sent, clamped = clamp_force(force, self.config.max_force_n)
        if clamped:
            self.counters.inc('force_clamped')
            self.logger.debug('touch_x: feedback %s clamped to %s', force, sent)
        state_seq = session.answered_seq(stamp_ns)
        frame = proto.encode(proto.Feedback(self._next_seq(), state_seq, sent), session.version)
        if not self._send(session, frame):
            self.counters.inc('feedback_unsent')
            return None
        self.counters.inc('feedback_sent')
        return sent

    def _send(self, session: _Session, frame: bytes | None = None) -> bool:
        """Queue ``frame`` (if any) and flush; False if the session had to be dropped."""
        if self._session is not session:
            return False
        try:
            if frame is None:
                session.link.flush()
            else:
                session.link.queue(frame)
        except DeviceConnectionError as exc:
            self._drop_session(str(exc), count='peer_disconnects')
            return False
        except DeviceTimeoutError as exc:
            self._drop_session(str(exc), count='peer_stalls')
            return False
        return True

    def _drop_session(self, reason: str, *, count: str | None) -> None:
        session, self._session = self._session, None
        if session is None:
            return
        session.link.close()
        if count is not None:
            self.counters.inc(count)
            self.logger.error('touch_x: dropped peer %s: %s', session.address, reason)
            self._last_error = f'peer {session.address}: {reason}'

    # -- diagnostics -------------------------------------------------------------------
    def health(self) -> tuple[Level, str]:
        """ERROR for a stale leader or a lost peer; WARN while waiting for the first peer."""
        level, message = super().health()
        if level is not Level.OK:
            return level, message
        if self._session is None or self._session.version is None:
            if self._ever_connected:
                return Level.ERROR, f'haptic peer gone: {self._last_error}'
            return Level.WARN, f'waiting for the haptic PC at {self._peer_ip}'
        age = self.leader_age_s()
        if age is None:
            return Level.WARN, 'peer connected, no state yet'
        if age > self.config.stale_timeout_s:
            return Level.ERROR, f'leader stale: no state for {age:.3f} s'
        return Level.OK, f'streaming from {self._session.name or self._session.address}'

    def diagnostic_values(self) -> dict[str, object]:
        """Base values plus peer, protocol version, leader age and the last sequence number."""
        values = super().diagnostic_values()
        session = self._session
        values['peer'] = session.address if session else ''
        values['protocol_version'] = session.version if session and session.version else ''
        age = self.leader_age_s()
        values['leader_age_s'] = f'{age:.3f}' if age is not None else ''
        values['last_seq'] = session.last_seq if session and session.last_seq is not None else ''
        return values
