"""The age of the force feedback where it is rendered, and its statistics (standard library only).

A FEEDBACK's age is the time from the STATE it answers leaving the haptic PC to the FEEDBACK
arriving there (:class:`~dafoes_ros.protocols.touch_x.SentStates`): the whole loop as the
operator feels it, over the TCP link both ways and whatever the robot side does in between
(on the rig: the bridge, teleop, the estimator and DDS). :class:`FeedbackAges` keeps the most
recent ages in slots allocated once (the sender adds one per FEEDBACK in its 1 kHz loop) and
reports their quantiles on demand.
"""

from __future__ import annotations

import math

#: Ages the quantiles are taken over: the most recent, about 20 s of feedback at 200 Hz.
AGES_KEPT = 4096


class FeedbackAges:
    """The most recent ``kept`` feedback ages (ns) and the largest one seen.

    One thread adds, another may report: a report copies the slots first, so it never sees
    a list that changes under it (at worst it misses the age being added).
    """

    def __init__(self, kept: int = AGES_KEPT) -> None:
        if kept < 1:
            raise ValueError(f'touch_x: FeedbackAges kept must be >= 1, got {kept}')
        self._ages = [0] * kept
        self._count = 0
        #: The largest age since the start (ns; 0 before the first).
        self.max_ns = 0

    @property
    def count(self) -> int:
        """Ages added since the start."""
        return self._count

    def add(self, age_ns: int) -> None:
        """One FEEDBACK's age (ns)."""
        self._ages[self._count % len(self._ages)] = age_ns
        self._count += 1
        self.max_ns = max(self.max_ns, age_ns)

    def recent(self) -> list[int]:
        """The kept ages, sorted (empty before the first)."""
        ages, count = self._ages[:], self._count
        return sorted(ages[: min(count, len(ages))])

    @staticmethod
    def quantile(ordered: list[int], q: float) -> int:
        """The nearest-rank quantile ``q`` (0 < q <= 1) of sorted ``ordered`` (not empty)."""
        return ordered[max(0, math.ceil(q * len(ordered)) - 1)]

    def snapshot(self) -> dict[str, object]:
        """Key/values for ``/diagnostics``: p50, p99 and max of the kept ages (ms), how many they
        are, and the largest age since the start (ms); only the count before the first age."""
        ordered = self.recent()
        values: dict[str, object] = {'feedback_age_samples': len(ordered)}
        if ordered:
            values.update(
                feedback_age_p50_ms=f'{self.quantile(ordered, 0.5) / 1e6:.3f}',
                feedback_age_p99_ms=f'{self.quantile(ordered, 0.99) / 1e6:.3f}',
                feedback_age_max_ms=f'{ordered[-1] / 1e6:.3f}',
                feedback_age_max_ever_ms=f'{self.max_ns / 1e6:.3f}',
            )
        return values
