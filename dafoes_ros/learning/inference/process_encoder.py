"""The frame encoder in a process of its own, so that it never holds the state path's GIL.

:class:`ProcessEncoder` has the interface of
:class:`~dafoes_ros.learning.inference.frame_encoder.ThreadedEncoder` (``submit``, ``take``,
``busy``, ``close``, :class:`~dafoes_ros.learning.inference.frame_encoder.EncodedFrame`
records, newest frame wins, ``superseded``); the preprocessing and the encoder run in a worker
process, whose interpreter, threads and (optionally) CPUs are its own:

- **Start.** The worker is a fresh interpreter (``spawn``; never a fork of the node, which holds
  DDS and torch threads). It loads the checkpoint itself and builds the encoder the node
  resolved (:class:`WorkerSpec`, from the node's
  :class:`~dafoes_ros.learning.inference.backend.Backend`: an ``auto`` decision is passed on,
  not measured again), with its own thread count and, optionally, niceness and CPU affinity,
  then reports ready, or its load error, which the constructor raises.
- **Frames** go through one shared-memory slot sized for the image, under a lock: a frame
  written while the one before still waits replaces it (``superseded``); a short message on
  a pipe wakes the worker when the slot fills. No image is pickled.
- **Features** (float32, a few hundred to a few thousand values) come back on a second pipe,
  with the encode and wait times; ``take`` collects what has arrived and never waits.
- **A worker that dies** is reported by ``take`` with an :class:`EncoderProcessError` record (``exits``,
  ``exit_code``) and started again with the next frame, at most ``restarts`` times without a
  frame encoded in between; then frames are no longer encoded (``state`` ``'stopped'``). While
  the worker is not running, ``available`` is False: the node gives no estimate rather than
  one from an old window of frames.
- **close** asks the worker to stop, terminates and at last kills it when it does not, reaps it
  and removes the slot. A worker whose node died sees its pipe close and exits.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing as mp
import os
import pickle
import signal
import threading
import time
from collections.abc import Sequence
from multiprocessing.shared_memory import SharedMemory
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from dafoes_ros.errors import DafoesError, ModelError
from dafoes_ros.learning.inference import export
from dafoes_ros.learning.inference.frame_encoder import EncodedFrame, EncodeFn, encode_one, failed
from dafoes_ros.learning.inference.live import LiveForceEstimator

if TYPE_CHECKING:
    from multiprocessing.connection import Connection
    from multiprocessing.process import BaseProcess
    from multiprocessing.synchronize import Lock

    from dafoes_ros.learning.inference.backend import Backend

#: How the worker starts: a fresh interpreter.
START_METHOD = 'spawn'
#: Seconds the worker may take to load (importing torch alone takes seconds).
START_TIMEOUT_S = 300.0
#: Seconds ``close`` waits for the worker to stop before it terminates it.
STOP_TIMEOUT_S = 5.0
#: The longest a frame waits for the slot (the worker holds it only to copy a frame out).
SLOT_TIMEOUT_S = 0.05
#: The slot: int64 [full, ndim, d0, d1, d2, frame_ns, received_ns, submitted_ns] at 0,
#: float64 [has_center, u, v] at 64, the pixels from HEADER_BYTES.
HEADER_BYTES = 128
_INTS, _FLOATS = 8, 3


class EncoderProcessError(ModelError):
    """The worker process exited, or could not start again."""


@dataclasses.dataclass(frozen=True)
class WorkerSpec:
    """What the worker builds: the checkpoint and the encoder the node resolved."""

    checkpoint: str
    device: str = 'cpu'
    backend: str = 'torch'
    precision: str = 'float32'
    channels_last: str = 'false'
    int8: bool = False
    #: torch intra-op threads and the engines' threads of the worker (0: their default).
    threads: int = 0
    #: Added to the worker's niceness (0: the node's).
    nice: int = 0
    #: The CPUs the worker may run on (empty: the node's).
    cpus: tuple[int, ...] = ()
    #: The export cache (``$DAFOES_ENCODER_CACHE``) the node used: its exports and decisions.
    cache_dir: str = ''

    @classmethod
    def resolved(cls, checkpoint: str | os.PathLike[str], backend: Backend, *, device: str = 'cpu',
                 threads: int = 0, nice: int = 0, cpus: Sequence[int] = ()) -> WorkerSpec:
        """The spec that builds ``backend`` again as chosen (an ``auto`` decision is not measured again)."""
        name, precision, channels_last, int8 = options_of(backend)
        return cls(os.fspath(checkpoint), str(device), name, precision, channels_last, int8, threads, nice,
                   tuple(int(c) for c in cpus), str(export.cache_dir()))

    @property
    def options(self) -> tuple[str, str, str, bool]:
        """(backend, precision, channels_last, int8), as :func:`options_of` gives them."""
        return self.backend, self.precision, self.channels_last, self.int8


def options_of(backend: Backend) -> tuple[str, str, str, bool]:
    """The ``backend``, ``precision``, ``channels_last`` and ``int8`` options that build ``backend``."""
    if backend.name == 'torch':
        p = backend.precision
        return 'torch', p.name, 'true' if p.channels_last else 'false', False
    int8 = backend.compute == 'int8'
    return backend.name, 'float32' if int8 else backend.compute, 'auto', int8


@dataclasses.dataclass
class _Worker:
    process: BaseProcess
    ctrl: Connection
    results: Connection
    lock: Lock
    eof: bool = False
    failed: bool = False


def _views(slot: SharedMemory) -> tuple[np.ndarray, np.ndarray]:
    ints = np.ndarray((_INTS,), np.int64, buffer=slot.buf)
    return ints, np.ndarray((_FLOATS,), np.float64, buffer=slot.buf, offset=_INTS * 8)


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        with contextlib.suppress(ValueError):
            return f'was killed by {signal.Signals(-code).name}'
    return f'exited with code {code}'


class ProcessEncoder:
    """The frame encoder in a worker process; newest frame wins (see the module docstring).

    Args:
        spec: What the worker builds (:meth:`WorkerSpec.resolved`).
        restarts: How many times a worker that died is started again without a frame encoded
            in between; then frames are no longer encoded.
        start_timeout_s: How long the worker may take to report ready.

    Raises:
        ModelError: The worker's load error (naming the checkpoint), its exit while loading, or
            no ready report within ``start_timeout_s``.

    """

    def __init__(self, spec: WorkerSpec, *, restarts: int = 3, start_timeout_s: float = START_TIMEOUT_S,
                 name: str = 'frame-encoder') -> None:
        self.spec = spec
        self.restarts = int(restarts)
        self.name = name
        self.superseded = 0
        #: Worker exits so far, and the last one's exit code (negative: the signal).
        self.exits = 0
        self.exit_code: int | None = None
        #: 'starting', 'running', 'restarting' (with the next frame), 'stopped' or 'closed'.
        self.state = 'starting'
        #: What the worker runs (its backend's description).
        self.description = ''
        self._ctx = mp.get_context(START_METHOD)
        self._mutex = threading.RLock()
        self._slot: SharedMemory | None = None
        self._worker: _Worker | None = None
        self._done: list[EncodedFrame] = []
        self._pending = 0  # frames in the slot or being encoded
        self._newest = (0, 0)  # stamps of the newest frame submitted
        self._failures = 0  # exits since a frame was last encoded
        self._start()
        self._wait_ready(start_timeout_s)

    # -- the interface of ThreadedEncoder ---------------------------------------------------
    def submit(self, image: np.ndarray, center: tuple[float, float] | None, frame_ns: int,
               received_ns: int) -> None:
        """Put ``image`` in the slot; a frame still waiting there is replaced (``superseded``).

        Starts a worker that died again (see ``restarts``); after that, a frame is dropped.
        """
        with self._mutex:
            self._poll()
            if self._worker is None and self.state == 'restarting':
                self._start()
            w = self._worker
            if w is None:
                return
            self._newest = (frame_ns, received_ns)
            pixels = np.asarray(image)
            if pixels.dtype != np.uint8 or not 1 <= pixels.ndim <= 3:
                error = ModelError(f'image: expected an HxWx3 uint8 RGB array, got {pixels.dtype} '
                                   f'{pixels.shape}')
                self._done.append(EncodedFrame(frame_ns, received_ns, None, error, 0.0))
                return
            if not w.lock.acquire(timeout=SLOT_TIMEOUT_S):
                error = ModelError('the frame encoder process held the frame slot over '
                                   f'{SLOT_TIMEOUT_S * 1e3:.0f} ms: frame dropped')
                self._done.append(EncodedFrame(frame_ns, received_ns, None, error, 0.0))
                return
            try:
                slot = self._fit_slot(w, pixels.nbytes)
                ints, floats = _views(slot)
                was_full = bool(ints[0])
                if was_full:
                    self.superseded += 1
                else:
                    self._pending += 1
                dims = [*pixels.shape, 0, 0][:3]
                ints[:] = (1, pixels.ndim, *dims, frame_ns, received_ns, time.monotonic_ns())
                floats[:] = (0.0, 0.0, 0.0) if center is None else (1.0, *center)
                np.ndarray(pixels.shape, np.uint8, buffer=slot.buf, offset=HEADER_BYTES)[...] = pixels
                del ints, floats
            finally:
                w.lock.release()
            if not was_full:  # a full slot has its wake-up on the way already
                self._send(w, ('frame',))

    def take(self, now_ns: int) -> list[EncodedFrame]:
        """The records that came back so far, oldest first (``now_ns`` is not needed: real time)."""
        with self._mutex:
            self._poll()
            done, self._done = self._done, []
            return done

    @property
    def busy(self) -> bool:
        """Whether a frame waits in the slot or is being encoded."""
        with self._mutex:
            self._poll()
            return self._pending > 0

    @property
    def available(self) -> bool:
        """Whether the worker runs and frames are encoded (False while it starts again, or stopped)."""
        with self._mutex:
            self._poll()
            return self.state == 'running'

    @property
    def pid(self) -> int | None:
        """The worker's process id (None when there is none)."""
        w = self._worker
        return None if w is None else w.process.pid

    @property
    def slot_name(self) -> str | None:
        """The shared-memory slot's name (None before the first frame, or after close)."""
        return None if self._slot is None else self._slot.name

    def report(self) -> dict[str, object]:
        """The worker's state, exits and last exit code, for ``/diagnostics``."""
        values: dict[str, object] = {'encoder_state': self.state, 'encoder_exits': self.exits}
        if self.exit_code is not None:
            values['encoder_exit_code'] = self.exit_code
        if self.pid is not None:
            values['encoder_pid'] = self.pid
        return values

    def close(self) -> None:
        """Stop the worker (after the frame it encodes), reap it and remove the slot."""
        with self._mutex:
            w, self._worker = self._worker, None
            self.state = 'closed'
            if w is not None:
                _stop(w)
            if self._slot is not None:
                self._slot.close()
                with contextlib.suppress(FileNotFoundError):
                    self._slot.unlink()
                self._slot = None

    # -- the worker's life ------------------------------------------------------------------
    def _start(self) -> None:
        ctrl_in, ctrl = self._ctx.Pipe(duplex=False)
        results, results_out = self._ctx.Pipe(duplex=False)
        lock = self._ctx.Lock()
        process = self._ctx.Process(target=serve, args=(self.spec, ctrl_in, results_out, lock),
                                    name=self.name, daemon=True)
        process.start()
        ctrl_in.close()
        results_out.close()  # the worker's end: its exit is then EOF here
        self._worker = w = _Worker(process, ctrl, results, lock)
        self._pending = 0
        self.state = 'starting'
        if self._slot is not None:  # a new lock: nothing else holds the slot now
            _views(self._slot)[0][0] = 0
            self._send(w, ('slot', self._slot.name))

    def _wait_ready(self, timeout_s: float) -> None:
        w = self._worker
        assert w is not None
        where = f'frame encoder process for {self.spec.checkpoint}'
        deadline = time.monotonic() + timeout_s
        while self.state == 'starting':
            try:
                message = w.results.recv() if w.results.poll(0.05) else None
            except (EOFError, OSError):  # it exited: its code comes with the join
                w.process.join(STOP_TIMEOUT_S)
                message = None
            if message is not None and message[0] != 'error':
                self._handle(message)
                continue
            if message is None and w.process.is_alive() and time.monotonic() <= deadline:
                continue
            code = w.process.exitcode
            self.close()
            if message is not None:
                raise ModelError(f'{where}: {message[1]}')
            if code is None:
                raise ModelError(f'{where}: not ready after {timeout_s:.0f} s')
            raise ModelError(f'{where}: {_exit_text(code)} while loading')

    def _poll(self) -> None:
        """Collect what the worker sent; notice its exit."""
        w = self._worker
        if w is None:
            return
        while not w.eof:
            try:
                if not w.results.poll():
                    break
                message = w.results.recv()
            except (EOFError, OSError):
                w.eof = True
                break
            self._handle(message)
        if not w.process.is_alive():
            self._exited(w)

    def _handle(self, message: tuple[Any, ...]) -> None:
        kind = message[0]
        if kind == 'ready':
            self.state, self.description = 'running', str(message[1])
        elif kind == 'error':  # a worker started again could not load
            assert self._worker is not None
            self._worker.failed = True
            self.state = 'stopped'
            error = EncoderProcessError(f'the frame encoder process could not start again: {message[1]}; '
                                        'frames are no longer encoded')
            self._done.append(EncodedFrame(*self._newest, None, error, 0.0))
        elif kind == 'frame':
            frame_ns, received_ns, shape, data, error, encode_ms, wait_ms = message[1:]
            self._pending = max(0, self._pending - 1)
            feature = None
            if data is not None:
                feature = torch.from_numpy(np.frombuffer(data, np.float32).reshape(shape).copy())
                self._failures = 0
            self._done.append(EncodedFrame(frame_ns, received_ns, feature, error, encode_ms, wait_ms))

    def _exited(self, w: _Worker) -> None:
        pid, code = w.process.pid, w.process.exitcode
        w.ctrl.close()
        w.results.close()
        w.process.close()  # reaped: its handles go
        self._worker = None
        if w.failed:  # reported when it could not load
            return
        self.exits += 1
        self._failures += 1
        self.exit_code = code
        lost, self._pending = self._pending, 0
        again = self._failures <= self.restarts
        self.state = 'restarting' if again else 'stopped'
        then = ('it starts again with the next frame' if again else
                f'{self._failures} exits without a frame encoded in between: frames are no longer encoded')
        error = EncoderProcessError(f'the frame encoder process {pid} {_exit_text(code)} '
                                    f'({self.exits} exits so far, {lost} frames lost); {then}')
        self._done.append(EncodedFrame(*self._newest, None, error, 0.0))

    def _fit_slot(self, w: _Worker, nbytes: int) -> SharedMemory:
        """The slot, made larger for ``nbytes`` of pixels when needed (called under the lock)."""
        old = self._slot
        if old is not None and old.size >= HEADER_BYTES + nbytes:
            return old
        self._slot = slot = SharedMemory(create=True, size=HEADER_BYTES + nbytes)
        self._send(w, ('slot', slot.name))
        if old is not None:
            if _views(old)[0][0]:  # a frame waited in the old slot: the new one replaces it
                self.superseded += 1
                self._pending -= 1
            old.close()
            old.unlink()
        return slot

    @staticmethod
    def _send(w: _Worker, message: tuple[Any, ...]) -> None:
        with contextlib.suppress(OSError):  # a worker that is gone: the next poll reports it
            w.ctrl.send(message)


def _stop(w: _Worker) -> None:
    with contextlib.suppress(OSError):
        w.ctrl.send(('stop',))
    w.process.join(STOP_TIMEOUT_S)
    if w.process.is_alive():
        w.process.terminate()
        w.process.join(STOP_TIMEOUT_S)
    if w.process.is_alive():
        w.process.kill()
        w.process.join()
    w.ctrl.close()
    w.results.close()
    w.process.close()


# -- in the worker process ------------------------------------------------------------------
def serve(spec: WorkerSpec, ctrl: Connection, results: Connection, lock: Lock) -> None:
    """The worker: build the encoder, report, then encode the slot's frame each time it fills."""
    try:
        encode, description = _build(spec)
    except Exception as exc:  # the node raises it
        text = str(exc) if isinstance(exc, DafoesError) else f'{type(exc).__name__}: {exc}'
        with contextlib.suppress(OSError):
            results.send(('error', text))
        return
    slot: SharedMemory | None = None
    try:
        results.send(('ready', description))
        while True:
            messages = [ctrl.recv()]
            while ctrl.poll():
                messages.append(ctrl.recv())
            for message in messages:
                if message[0] == 'stop':
                    return
                if message[0] == 'slot':
                    if slot is not None:
                        slot.close()
                    slot = SharedMemory(name=message[1])
            job = None if slot is None else _take_slot(slot, lock)
            if job is not None:
                results.send(_encoded(encode, *job))
    except (EOFError, OSError):  # the node is gone
        return
    finally:
        if slot is not None:
            slot.close()


def _build(spec: WorkerSpec) -> tuple[EncodeFn, str]:
    """Apply the process settings and load the checkpoint: the frame encoding function, and what runs it."""
    try:
        if spec.nice:
            os.nice(spec.nice)
        if spec.cpus:
            os.sched_setaffinity(0, spec.cpus)
    except OSError as exc:
        raise ModelError(f'niceness {spec.nice:+d}, CPUs {list(spec.cpus) or "all"}: {exc}') from None
    if spec.threads:
        torch.set_num_threads(spec.threads)
    if spec.cache_dir:
        os.environ[export.CACHE_ENV] = spec.cache_dir
    live = LiveForceEstimator.from_file(spec.checkpoint, device=spec.device, precision=spec.precision,
                                        channels_last=spec.channels_last, backend=spec.backend,
                                        int8=spec.int8, threads=spec.threads)
    if options_of(live.backend) != spec.options:
        raise ModelError(f'the worker built {live.backend.describe()}, not the node\'s {spec.options}')
    return live.encode_frame, live.backend.describe()


def _take_slot(slot: SharedMemory, lock: Lock) -> tuple[np.ndarray, tuple[float, float] | None, int, int,
                                                         float] | None:
    """(image, centre, frame_ns, received_ns, wait_ms) of the slot's frame, emptying it (None: empty)."""
    with lock:
        ints, floats = _views(slot)
        if not ints[0]:
            return None
        ndim = int(ints[1])
        shape = tuple(int(d) for d in ints[2:2 + ndim])
        frame_ns, received_ns, submitted_ns = (int(v) for v in ints[5:8])
        center = (float(floats[1]), float(floats[2])) if floats[0] else None
        image = np.ndarray(shape, np.uint8, buffer=slot.buf, offset=HEADER_BYTES).copy()
        ints[0] = 0
        del ints, floats
    return image, center, frame_ns, received_ns, (time.monotonic_ns() - submitted_ns) * 1e-6


def _encoded(encode: EncodeFn, image: np.ndarray, center: tuple[float, float] | None, frame_ns: int,
             received_ns: int, wait_ms: float) -> tuple[Any, ...]:
    """Encode one frame; the message that carries its record back (the feature as float32 bytes)."""
    try:
        record = encode_one(encode, image, center, frame_ns, received_ns, wait_ms=wait_ms)
    except Exception as exc:  # handed to the node: reported there, never lost
        record = failed(frame_ns, received_ns, exc, wait_ms)
    error = record.error
    if error is not None:
        try:
            pickle.loads(pickle.dumps(error))
        except Exception:  # an error type that does not survive the pipe: its text does
            error = ModelError(str(error))
    shape, data = None, None
    if record.feature is not None:
        feature = record.feature.detach().float().cpu().contiguous()
        shape, data = tuple(feature.shape), feature.numpy().tobytes()
    return ('frame', frame_ns, received_ns, shape, data, error, record.encode_ms, record.wait_ms)
