"""A cycle on an absolute deadline, in a thread of its own or stepped by a simulated clock.

As ros2_control's controller manager runs read -> update -> write: :class:`PeriodicLoop`
sleeps to ``start + k * period`` (absolute deadlines: a late cycle does not shift the ones
after it), runs the cycle, and keeps its statistics (:class:`LoopStats`) without allocating.
A cycle that starts a whole period late re-anchors the deadlines (counted in ``overruns``)
instead of firing the missed cycles back to back. The same cycle runs deterministically on a
simulated clock through :meth:`PeriodicLoop.run_cycle` (the in-process host's timer calls it).
An exception escaping the cycle stops the loop and is handed to ``on_error``; it is never
swallowed.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from dafoes_ros.realtime.process import SchedulingReport, realtime_thread

#: Width of a bin of the period histogram (ns) and the number of bins (the last one: above).
HIST_BIN_NS = 250_000
HIST_BINS = 80


@dataclass
class LoopStats:
    """Period, lateness and work time of the cycles so far (ns), and a period histogram."""

    period_ns: int
    cycles: int = 0
    overruns: int = 0
    period_max_ns: int = 0
    lateness_max_ns: int = 0
    work_max_ns: int = 0
    histogram: list[int] = field(default_factory=lambda: [0] * HIST_BINS)
    _last_start: int | None = None

    def record(self, start_ns: int, deadline_ns: int, end_ns: int) -> None:
        """Record one cycle that was due at ``deadline_ns`` and ran from ``start_ns`` to ``end_ns``."""
        self.cycles += 1
        self.lateness_max_ns = max(self.lateness_max_ns, start_ns - deadline_ns)
        self.work_max_ns = max(self.work_max_ns, end_ns - start_ns)
        if self._last_start is not None:
            period = start_ns - self._last_start
            self.period_max_ns = max(self.period_max_ns, period)
            self.histogram[min(period // HIST_BIN_NS, HIST_BINS - 1)] += 1
        self._last_start = start_ns

    def period_quantile_ns(self, q: float) -> int:
        """Upper edge of the histogram bin holding quantile ``q`` of the periods (0 if none)."""
        total = sum(self.histogram)
        if total == 0:
            return 0
        rank, seen = q * total, 0
        for i, n in enumerate(self.histogram):
            seen += n
            if seen >= rank:
                return (i + 1) * HIST_BIN_NS
        return HIST_BINS * HIST_BIN_NS

    def snapshot(self) -> dict[str, object]:
        """Key/values for ``/diagnostics``: counts, quantiles and the histogram (``ms:count``)."""
        bins = ' '.join(f'{i * HIST_BIN_NS / 1e6:g}:{n}' for i, n in enumerate(self.histogram) if n)
        return {
            'loop_cycles': self.cycles,
            'loop_overruns': self.overruns,
            'loop_period_p99_ms': f'{self.period_quantile_ns(0.99) / 1e6:.2f}',
            'loop_period_max_ms': f'{self.period_max_ns / 1e6:.3f}',
            'loop_lateness_max_ms': f'{self.lateness_max_ns / 1e6:.3f}',
            'loop_work_max_ms': f'{self.work_max_ns / 1e6:.3f}',
            'loop_period_histogram_ms': bins,
        }


class PeriodicLoop:
    """Runs ``cycle(stamp_ns)`` every ``period_s`` (see the module docstring).

    Args:
        name: Thread name (also in messages).
        period_s: The period.
        cycle: The work of one cycle; receives the stamp of the cycle (``stamp_clock``).
        priority: ``SCHED_FIFO`` priority the thread asks for (0: none); see
            :func:`~dafoes_ros.realtime.process.realtime_thread`.
        stamp_clock: The clock of the stamps the cycle receives (the host's ROS time).
        on_error: Called with an exception that escaped the cycle (the loop has stopped).

    """

    def __init__(
        self,
        name: str,
        period_s: float,
        cycle: Callable[[int], None],
        *,
        priority: int = 0,
        stamp_clock: Callable[[], int] = time.time_ns,
        on_error: Callable[[BaseException], None] | None = None,
    ) -> None:
        if not period_s > 0:
            raise ValueError(f'{name}: period must be > 0 s, got {period_s}')
        self.name = name
        self.period_ns = round(period_s * 1e9)
        self.stats = LoopStats(self.period_ns)
        self.scheduling: SchedulingReport | None = None
        self.error: BaseException | None = None
        self._cycle = cycle
        self._priority = priority
        self._stamp = stamp_clock
        self._on_error = on_error
        self._stop = threading.Event()
        self._started = threading.Event()
        self._thread: threading.Thread | None = None

    # -- stepped by a simulated clock ---------------------------------------------------
    def run_cycle(self, now_ns: int) -> None:
        """Run one cycle at ``now_ns`` of a simulated clock (deterministic: no sleep, no thread)."""
        self._cycle(now_ns)
        self.stats.record(now_ns, now_ns, now_ns)

    # -- a thread of its own ------------------------------------------------------------
    def start(self) -> SchedulingReport:
        """Start the thread; return what the OS granted it (after the thread asked)."""
        if self._thread is not None:
            raise RuntimeError(f'{self.name}: already started')
        self._thread = threading.Thread(target=self.run, name=self.name, daemon=True)
        self._thread.start()
        self._started.wait()
        return self.scheduling or SchedulingReport(False, 'not started')

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop after the current cycle and join the thread."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
            self._thread = None

    @property
    def running(self) -> bool:
        """True while the thread runs cycles."""
        return self._thread is not None and self._thread.is_alive() and not self._stop.is_set()

    def run(self) -> None:
        """Run cycles in the calling thread until :meth:`stop` (what :meth:`start`'s thread does)."""
        self.scheduling = realtime_thread(self._priority)
        self._started.set()
        clock, period, stats = time.monotonic_ns, self.period_ns, self.stats
        deadline = clock() + period
        try:
            while not self._stop.is_set():
                delay = deadline - clock()
                if delay > 0:
                    time.sleep(delay * 1e-9)
                start = clock()
                self._cycle(self._stamp())
                end = clock()
                stats.record(start, deadline, end)
                deadline += period
                if end - deadline >= period:  # a whole period lost: re-anchor, do not catch up
                    stats.overruns += 1
                    deadline = end + period
        except BaseException as exc:  # handed on, never swallowed
            self.error = exc
            if self._on_error is not None:
                self._on_error(exc)


class SteppedLoop:
    """A :class:`PeriodicLoop` whose cycles a simulated clock's timer runs (no thread).

    Args:
        loop: The loop (its period and cycle).
        create_timer: The host's ``create_timer(period_s, callback)``; the timer has ``cancel()``.
        now_ns: The host clock.

    """

    def __init__(
        self,
        loop: PeriodicLoop,
        create_timer: Callable[[float, Callable[[], None]], _Cancellable],
        now_ns: Callable[[], int],
    ) -> None:
        self.loop = loop
        self.stats = loop.stats
        self._create_timer = create_timer
        self._now = now_ns
        self._timer: _Cancellable | None = None

    def start(self) -> SchedulingReport:
        """Run a cycle on every period of the host clock from now on."""
        if self._timer is None:
            self._timer = self._create_timer(self.loop.period_ns * 1e-9, self._tick)
        return SchedulingReport(True, 'stepped by the simulated clock')

    def stop(self) -> None:
        """Run no more cycles."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _tick(self) -> None:
        self.loop.run_cycle(self._now())


class _Cancellable(Protocol):
    def cancel(self) -> None: ...
