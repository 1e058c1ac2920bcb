"""Where frames are encoded: inline on the caller (deterministic), or on a worker thread.

Both (and :class:`~dafoes_ros.learning.inference.process_encoder.ProcessEncoder`, a worker
process) take ``submit(image, center, frame_ns, received_ns)`` and hand back the finished work
with ``take(now_ns)`` as :class:`EncodedFrame` records, so the state path only ever
collects what is done and never waits for the encoder:

- :class:`InlineEncoder` encodes in the caller and releases each result ``latency_ns``
  after the modelled worker started it, on the host's clock: with a simulated clock the
  encoder's cost is modelled and runs stay exact (tests, replay as fast as possible);
- :class:`ThreadedEncoder` encodes on one worker thread, newest frame wins: a frame that
  arrives while another waits replaces it (counted), so the encoder never falls behind the
  camera. Torch releases the GIL inside its kernels, so the state path runs while a frame
  is encoded. On CUDA the worker encodes on its own stream and waits for it before it
  hands the feature over.

``available`` says whether frames are being encoded at all: always, for these two; a worker
process may be down (:mod:`~dafoes_ros.learning.inference.process_encoder`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from dafoes_ros.errors import DafoesError, ModelError
from dafoes_ros.learning.constants import ENCODERS  # noqa: F401  (re-exported: the node's choices)

#: (image, zoom centre) -> feature.
EncodeFn = Callable[[np.ndarray, 'tuple[float, float] | None'], torch.Tensor]


@dataclass
class EncodedFrame:
    """One frame's encoding: its stamp, when it arrived, the feature or the error, the cost."""

    frame_ns: int
    received_ns: int
    feature: torch.Tensor | None
    error: DafoesError | None
    encode_ms: float
    #: How long the frame waited for the encoder to be free (wall ms; modelled ms, inline).
    wait_ms: float = 0.0


class InlineEncoder:
    """Models one worker on the host clock: each frame takes ``latency_ns`` to encode.

    A frame starts when the modelled worker is free (at once, or when the frame before it is
    done); one that arrives while another waits to start replaces it (``superseded``), as on
    :class:`ThreadedEncoder`. The encoding itself runs in the caller, when the frame starts.
    """

    #: Frames are always encoded (see the module docstring).
    available = True

    def __init__(self, encode: EncodeFn, latency_ns: int = 0) -> None:
        self.encode = encode
        self.latency_ns = int(latency_ns)
        self.superseded = 0
        self._free_ns: int | None = None
        self._waiting: tuple[np.ndarray, tuple[float, float] | None, int, int] | None = None
        self._done: list[tuple[int, EncodedFrame]] = []

    def submit(self, image: np.ndarray, center: tuple[float, float] | None, frame_ns: int,
               received_ns: int) -> None:
        """Start ``image`` if the modelled worker is free at ``received_ns``, else queue it."""
        self._advance(received_ns)
        if self._waiting is not None:
            self.superseded += 1
        self._waiting = (image, center, frame_ns, received_ns)
        self._advance(received_ns)

    def take(self, now_ns: int) -> list[EncodedFrame]:
        """The encodings finished by ``now_ns``, oldest first."""
        self._advance(now_ns)
        ready = [d for t, d in self._done if t <= now_ns]
        self._done = [(t, d) for t, d in self._done if t > now_ns]
        return ready

    def _advance(self, now_ns: int) -> None:
        """Start the waiting frame once the modelled worker is free (by ``now_ns``)."""
        if self._waiting is None:
            return
        start = max(self._waiting[3], self._free_ns or self._waiting[3])
        if start > now_ns:
            return
        job, self._waiting = self._waiting, None
        self._free_ns = start + self.latency_ns
        self._done.append((self._free_ns, encode_one(self.encode, *job, wait_ms=(start - job[3]) * 1e-6)))

    @property
    def busy(self) -> bool:
        """Whether a frame waits or is (in the model) being encoded."""
        return self._waiting is not None or bool(self._done)

    def close(self) -> None:
        """Nothing to stop."""


class ThreadedEncoder:
    """One worker thread; newest frame wins. ``threads`` (0: torch's default) sets the
    worker's own torch intra-op thread count."""

    #: Frames are always encoded (see the module docstring).
    available = True

    def __init__(self, encode: EncodeFn, device: torch.device | str = 'cpu',
                 name: str = 'frame-encoder', threads: int = 0) -> None:
        self.encode = encode
        #: The worker's torch intra-op threads (0: torch's default).
        self.threads = threads
        self.superseded = 0
        self._device = torch.device(device)
        self._lock = threading.Condition()
        self._job: tuple[np.ndarray, tuple[float, float] | None, int, int] | None = None
        self._submitted = 0.0
        self._done: list[EncodedFrame] = []
        self._working = False
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, image: np.ndarray, center: tuple[float, float] | None, frame_ns: int,
               received_ns: int) -> None:
        """Queue ``image``; a frame still waiting is replaced (counted in ``superseded``)."""
        with self._lock:
            if self._job is not None:
                self.superseded += 1
            self._job = (image, center, frame_ns, received_ns)
            self._submitted = time.perf_counter()
            self._lock.notify()

    def take(self, now_ns: int) -> list[EncodedFrame]:
        """The encodings finished so far, oldest first (``now_ns`` is not needed: real time)."""
        with self._lock:
            done, self._done = self._done, []
        return done

    @property
    def busy(self) -> bool:
        """Whether a frame is waiting or being encoded."""
        with self._lock:
            return self._working or self._job is not None

    def close(self) -> None:
        """Stop the worker after the frame it encodes; waits for it."""
        with self._lock:
            self._stop = True
            self._lock.notify()
        self._thread.join()

    def _run(self) -> None:
        if self.threads:  # torch's intra-op thread count is per calling thread (OpenMP)
            torch.set_num_threads(self.threads)
        stream = torch.cuda.Stream(self._device) if self._device.type == 'cuda' else None
        while True:
            with self._lock:
                while self._job is None and not self._stop:
                    self._lock.wait()
                if self._stop:
                    return
                job, self._job = self._job, None
                wait_ms = (time.perf_counter() - self._submitted) * 1e3
                self._working = True
            assert job is not None
            try:
                if stream is not None:
                    with torch.cuda.stream(stream):
                        result = encode_one(self.encode, *job, wait_ms=wait_ms)
                    stream.synchronize()
                else:
                    result = encode_one(self.encode, *job, wait_ms=wait_ms)
            except Exception as exc:  # handed to the state path: reported there, never lost
                result = failed(job[2], job[3], exc, wait_ms)
            with self._lock:
                self._done.append(result)
                self._working = False


def failed(frame_ns: int, received_ns: int, exc: Exception, wait_ms: float) -> EncodedFrame:
    """The record of a frame whose encoder raised something else than a DafoesError."""
    error = ModelError(f'frame encoder failed: {type(exc).__name__}: {exc}')
    return EncodedFrame(frame_ns, received_ns, None, error, 0.0, wait_ms)


def encode_one(encode: EncodeFn, image: np.ndarray, center: tuple[float, float] | None, frame_ns: int,
         received_ns: int, *, wait_ms: float = 0.0) -> EncodedFrame:
    """Encode one frame; a :class:`DafoesError` is returned with the record, never swallowed."""
    start = time.perf_counter()
    try:
        feature, error = encode(image, center), None
    except DafoesError as exc:
        feature, error = None, exc
    return EncodedFrame(frame_ns, received_ns, feature, error, (time.perf_counter() - start) * 1e3, wait_ms)
