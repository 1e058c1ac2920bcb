"""The light pieces of every device link, standard library only: errors, backoff, counters, TCP.

Kept free of ROS, numpy and the message types so that the Touch X sender, which runs on
the haptic PC with nothing but Python, shares them with the robot-side clients
(:mod:`dafoes_ros.devices.common` builds the state machine and diagnostics on top).
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from dafoes_ros.errors import DeviceError, ParameterError

#: Unsent bytes a peer may leave queued before it counts as stalled (:meth:`TcpLink.queue`).
MAX_PENDING_BYTES = 1 << 16


class DeviceConnectionError(DeviceError):
    """A device cannot be reached, or its link broke (closed, reset, unreachable)."""


class DeviceTimeoutError(DeviceError):
    """A device did not answer within its timeout, or stopped reading (a stalled peer)."""


@dataclass(frozen=True)
class Backoff:
    """Exponential spacing of reconnect attempts: ``initial_s * factor**k``, capped at ``max_s``.

    A lost link is retried at once. A link that fails again within ``stable_s`` of its
    connect counts as another failed attempt, so a peer that keeps accepting and then
    dropping (or never delivering) is retried at growing intervals, not in a tight loop;
    a link that stayed up for ``stable_s`` resets the count.
    """

    initial_s: float = 0.1
    max_s: float = 5.0
    factor: float = 2.0
    stable_s: float = 1.0

    def delay(self, failures: int) -> float:
        """Seconds to wait after ``failures`` consecutive failed attempts (0 before the first)."""
        if failures <= 0:
            return 0.0
        return min(self.max_s, self.initial_s * self.factor ** (failures - 1))

    def after_loss(self, failures: int, up_s: float) -> tuple[int, float]:
        """Failed attempts in a row and seconds to wait after losing a link that was up ``up_s``.

        ``failures`` counts the failed attempts before the loss (connects that failed, links
        that did not last). The first short-lived link is retried at once, like a stable one.
        """
        if up_s >= self.stable_s:
            return 0, 0.0
        return failures + 1, self.delay(failures)


class Counters:
    """Named event counters, safe to increment from several threads."""

    def __init__(self, names: Iterable[str] = ()) -> None:
        self._lock = threading.Lock()
        self._values: dict[str, int] = dict.fromkeys(names, 0)

    def inc(self, name: str, n: int = 1) -> None:
        """Add ``n`` to counter ``name`` (created at 0 if new)."""
        with self._lock:
            self._values[name] = self._values.get(name, 0) + n

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._values.get(name, 0)

    def snapshot(self) -> dict[str, int]:
        """A copy of every counter."""
        with self._lock:
            return dict(self._values)


class Worker:
    """A daemon thread running ``target(stop)`` until :meth:`stop` sets the ``stop`` event.

    Args:
        name: Thread name.
        target: The loop; it must return soon after ``stop`` is set.

    """

    def __init__(self, name: str, target: Callable[[threading.Event], None]) -> None:
        self.name = name
        self._target = target
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self._thread is not None

    def start(self) -> None:
        """Start the thread (no-op while running)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._target, args=(self._stop,), name=self.name, daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Set the stop event and join the thread (no-op when stopped).

        Returns:
            False if the thread was still running after ``timeout_s``.

        """
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=timeout_s)
            return not thread.is_alive()
        return True


def require_positive_fields(device: str, config: object, names: Iterable[str]) -> None:
    """Raise a :class:`ParameterError` naming ``device`` and the field unless each is > 0.

    For a device config's ``__post_init__``: ``names`` are its timeouts, periods and rates.
    """
    for name in names:
        value = getattr(config, name)
        if not value > 0:
            raise ParameterError(f'{device}: {name} must be positive, got {value!r}')


def describe(exc: BaseException) -> str:
    """A short text for an exception (``ConnectionRefusedError: Connection refused``)."""
    if isinstance(exc, OSError) and exc.strerror:
        return f'{type(exc).__name__}: {exc.strerror}'
    return str(exc) or type(exc).__name__


class TcpLink:
    """A non-blocking TCP connection that reports a closed, reset or stalled peer as an error.

    Either end: :meth:`open` connects to ``host:port``; :meth:`accepted` wraps a socket a
    server accepted. Two ways to send: :meth:`send` waits until all is sent (request and
    reply links), :meth:`queue` never blocks and keeps what the socket did not take for
    :meth:`flush` (streaming links whose loop must not wait on the peer).

    Args:
        host: Peer address.
        port: Peer port.
        label: Name for error messages (the device or peer).
        connect_timeout_s: Seconds to wait for the TCP handshake.
        max_pending: Unsent bytes :meth:`queue` tolerates before the peer counts as stalled.

    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        label: str,
        connect_timeout_s: float = 1.0,
        max_pending: int = MAX_PENDING_BYTES,
    ) -> None:
        self.host = host
        self.port = port
        self.label = label
        self.connect_timeout_s = connect_timeout_s
        self.max_pending = max_pending
        self._sock: socket.socket | None = None
        self._outbox = bytearray()

    @classmethod
    def accepted(cls, sock: socket.socket, *, label: str, max_pending: int = MAX_PENDING_BYTES) -> TcpLink:
        """Wrap a socket a listener accepted (its peer address becomes host and port)."""
        host, port = sock.getpeername()[:2]
        link = cls(host, port, label=label, max_pending=max_pending)
        link._adopt(sock)
        return link

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` (or :meth:`accepted`) and :meth:`close`."""
        return self._sock is not None

    @property
    def pending(self) -> int:
        """Bytes queued by :meth:`queue` and not yet taken by the socket."""
        return len(self._outbox)

    def fileno(self) -> int:
        """The socket's file descriptor (for ``select``); -1 when closed."""
        return self._sock.fileno() if self._sock is not None else -1

    def open(self) -> None:
        """Connect; raise :class:`DeviceConnectionError` naming the peer on failure."""
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
        except OSError as exc:
            raise DeviceConnectionError(
                f'{self.label}: cannot connect to {self.host}:{self.port}: {describe(exc)}'
            ) from None
        self._adopt(sock)

    def _adopt(self, sock: socket.socket) -> None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        self._sock = sock
        self._outbox.clear()

    def close(self) -> None:
        """Close the socket and forget what was queued (no-op when closed)."""
        sock, self._sock = self._sock, None
        self._outbox.clear()
        if sock is not None:
            sock.close()

    def _require(self) -> socket.socket:
        if self._sock is None:
            raise DeviceConnectionError(f'{self.label}: not connected to {self.host}:{self.port}')
        return self._sock

    def send(self, data: bytes, *, timeout_s: float = 1.0) -> None:
        """Send all of ``data``, waiting up to ``timeout_s`` for the peer to take it.

        Raises:
            DeviceConnectionError: The peer closed or reset the link.
            DeviceTimeoutError: The peer stopped reading for ``timeout_s``.

        """
        sock = self._require()
        view = memoryview(data)
        deadline = time.monotonic() + timeout_s
        while view:
            _, writable, _ = select.select([], [sock], [], max(0.0, deadline - time.monotonic()))
            if not writable:
                raise DeviceTimeoutError(
                    f'{self.label}: {self.host}:{self.port} not accepting data for {timeout_s} s'
                )
            view = view[self._send_some(sock, view) :]

    def queue(self, data: bytes) -> None:
        """Append ``data`` to the outgoing queue and :meth:`flush` (never waits)."""
        self._require()
        self._outbox += data
        self.flush()

    def flush(self) -> None:
        """Send as much of the queue as the socket takes now.

        Raises:
            DeviceConnectionError: The peer closed or reset the link.
            DeviceTimeoutError: The peer left more than ``max_pending`` bytes unread.

        """
        sock = self._require()
        if self._outbox:
            del self._outbox[: self._send_some(sock, self._outbox)]
        if len(self._outbox) > self.max_pending:
            raise DeviceTimeoutError(f'{self.label}: peer left {len(self._outbox)} bytes unread')

    def _send_some(self, sock: socket.socket, data: bytes | bytearray | memoryview) -> int:
        try:
            return sock.send(data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            raise DeviceConnectionError(f'{self.label}: send failed: {describe(exc)}') from None

    def recv(self, timeout_s: float = 0.0, max_bytes: int = 65536) -> bytes:
        """Return the bytes available within ``timeout_s`` (``b''`` if none; 0 polls).

        Raises:
            DeviceConnectionError: The peer closed or reset the link.

        """
        sock = self._require()
        if timeout_s > 0 and not select.select([sock], [], [], timeout_s)[0]:
            return b''
        try:
            data = sock.recv(max_bytes)
        except BlockingIOError:
            return b''
        except OSError as exc:
            raise DeviceConnectionError(f'{self.label}: receive failed: {describe(exc)}') from None
        if not data:
            raise DeviceConnectionError(f'{self.label}: {self.host}:{self.port} closed the connection')
        return data
