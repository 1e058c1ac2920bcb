"""A threaded TCP server for simulated peers, with the faults the tests inject.

A simulated device subclasses :class:`LoopbackServer` and implements :meth:`handle`, which
serves one accepted connection until it closes or the server stops. The server binds
127.0.0.1 unless told otherwise; port 0 picks a free port (returned by :meth:`start`).
Faults: :meth:`drop_connections` (the peer disconnects), :attr:`stalled` (the peer stops
answering; handlers check it), :meth:`restart` (the peer goes away and comes back on the
same port). With ``realtime_priority`` every thread of the server asks for ``SCHED_FIFO``
(:mod:`~dafoes_ros.devices.sim_priority`), as a peer standing in for another machine should.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable

from dafoes_ros.devices.sim_priority import request_thread_priority
from dafoes_ros.errors import DeviceError

#: How often connection handlers wake up to check for stop (seconds).
POLL_S = 0.02


class LoopbackServer(ABC):
    """TCP server running :meth:`handle` in one thread per connection.

    Args:
        host: Address to bind (loopback by default).
        port: Port to bind (0: any free port).
        name: Name for logs and thread names.
        realtime_priority: ``SCHED_FIFO`` priority each thread asks for (0: none).

    """

    def __init__(
        self, *, host: str = '127.0.0.1', port: int = 0, name: str = 'sim', realtime_priority: int = 0
    ) -> None:
        self.host = host
        self.port = port
        self.name = name
        self.realtime_priority = realtime_priority
        self.logger = logging.getLogger(f'dafoes.sim.{name}')
        self.stalled = threading.Event()
        self.accepted = 0
        self._running = threading.Event()
        self._listener: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()

    @abstractmethod
    def handle(self, conn: socket.socket) -> None:
        """Serve ``conn`` (timeout :data:`POLL_S`) while :attr:`running`; return to close it.

        While :attr:`stalled` is set, send nothing and drop what arrives (check it again
        after every receive).
        """

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self._running.is_set()

    def start(self) -> int:
        """Bind, listen and accept in a thread; return the bound port.

        Raises:
            DeviceError: The address cannot be bound.

        """
        if self.running:
            return self.port
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.host, self.port))
        except OSError as exc:
            listener.close()
            raise DeviceError(f'{self.name}: cannot bind {self.host}:{self.port}: {exc.strerror}') from None
        listener.listen(4)
        listener.settimeout(POLL_S)
        self.port = listener.getsockname()[1]
        self._listener = listener
        self._running.set()
        self._spawn(self._accept_loop, 'accept')
        return self.port

    def stop(self) -> None:
        """Close the listener and every connection; join the threads."""
        self._running.clear()
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        self.drop_connections()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        self._threads.clear()

    def restart(self) -> int:
        """Stop, then start again on the same port (a device reboot); return the port."""
        self.stop()
        return self.start()

    def drop_connections(self) -> None:
        """Close every open connection (the peer hangs up); the listener stays."""
        with self._lock:
            conns, self._conns = self._conns, set()
        for conn in conns:
            with contextlib.suppress(OSError):
                conn.shutdown(socket.SHUT_RDWR)
            conn.close()

    @property
    def connections(self) -> int:
        """Number of open connections."""
        with self._lock:
            return len(self._conns)

    def _spawn(self, target: Callable[..., object], label: str, *args: object) -> None:
        def run() -> None:
            request_thread_priority(self.realtime_priority, self.logger)
            target(*args)

        thread = threading.Thread(target=run, name=f'{self.name}-{label}', daemon=True)
        self._threads.append(thread)
        thread.start()

    def _accept_loop(self) -> None:
        listener = self._listener
        while self.running and listener is not None:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.settimeout(POLL_S)
            with self._lock:
                self._conns.add(conn)
            self.accepted += 1
            self._spawn(self._serve, 'conn', conn)

    def _serve(self, conn: socket.socket) -> None:
        try:
            self.handle(conn)
        except OSError:
            pass  # the connection was dropped (fault injection or client gone)
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def __enter__(self) -> LoopbackServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
