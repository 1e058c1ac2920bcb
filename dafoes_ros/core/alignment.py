"""Timestamp alignment of sampled streams (no I/O; integer nanoseconds throughout).

A recorded stream is cleaned before it is aligned: samples are sorted by stamp (the ones
that arrived after a later stamp are counted as out of order), repeated stamps are dropped
(counted as duplicates) and holes longer than ``gap_factor`` nominal periods are reported
as gaps with the number of samples they miss. Alignment never relies on sample counts:

- a value stream (the force) is resampled onto the stamps of a clock stream (the state) by
  linear interpolation between the two samples that bracket each stamp when both lie within
  the tolerance, and not at all otherwise (no extrapolation: the caller drops and counts
  those rows, which lie at the edges or in holes of the value stream);
- an event stream (the camera frames) is matched to the first clock stamp at or after each
  event within the tolerance: a sample (frame + state + force label) is then stamped with a
  state that comes after everything it holds, so the label at stamp ``t`` is predicted from
  inputs stamped at or before ``t``, exactly as the live estimator sees them (it estimates
  at every state update from the frames already received); unmatched events are counted by
  where they lie.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: A step longer than this many nominal periods is a gap.
DEFAULT_GAP_FACTOR = 1.5


@dataclass(frozen=True)
class Gap:
    """A hole in a stream: the stamps either side and how many samples it misses."""

    start_ns: int
    end_ns: int
    missing: int


@dataclass(frozen=True)
class StreamStats:
    """What cleaning found in one stream."""

    received: int
    kept: int
    out_of_order: int
    duplicates: int
    period_ns: int
    measured_rate_hz: float
    gaps: tuple[Gap, ...]

    @property
    def dropped(self) -> int:
        """Samples missing in the gaps, estimated from the nominal period."""
        return sum(g.missing for g in self.gaps)

    def as_dict(self) -> dict[str, Any]:
        """Plain-type summary for reports (YAML/JSON)."""
        return {
            'received': self.received,
            'kept': self.kept,
            'out_of_order': self.out_of_order,
            'duplicates': self.duplicates,
            'nominal_rate_hz': round(1e9 / self.period_ns, 3) if self.period_ns else None,
            'measured_rate_hz': round(self.measured_rate_hz, 3),
            'dropped': self.dropped,
            'gaps': [
                {'start_ns': g.start_ns, 'end_ns': g.end_ns, 'missing': g.missing} for g in self.gaps
            ],
        }


@dataclass(frozen=True)
class CleanStream:
    """A cleaned stream: ``order`` indexes the input samples, ``stamps`` are theirs, sorted."""

    order: np.ndarray
    stamps: np.ndarray
    stats: StreamStats


@dataclass(frozen=True)
class Unmatched:
    """Samples without a partner, by position: before the first match, after the last, inside."""

    leading: int
    trailing: int
    interior: int

    @property
    def total(self) -> int:
        """All unmatched samples."""
        return self.leading + self.trailing + self.interior

    def as_dict(self) -> dict[str, int]:
        """Plain-type summary for reports."""
        return {'leading': self.leading, 'trailing': self.trailing, 'interior': self.interior}


def _as_stamps(stamps: Any) -> np.ndarray:
    return np.asarray(stamps, dtype=np.int64).reshape(-1)


def count_out_of_order(stamps: Any) -> int:
    """Count samples whose stamp is earlier than one that arrived before them."""
    s = _as_stamps(stamps)
    if s.size < 2:
        return 0
    return int(np.count_nonzero(s[1:] < np.maximum.accumulate(s)[:-1]))


def find_gaps(stamps: np.ndarray, period_ns: int, gap_factor: float = DEFAULT_GAP_FACTOR) -> tuple[Gap, ...]:
    """Report steps of sorted ``stamps`` longer than ``gap_factor`` periods."""
    if period_ns <= 0 or stamps.size < 2:
        return ()
    steps = np.diff(stamps)
    where = np.flatnonzero(steps > gap_factor * period_ns)
    return tuple(
        Gap(
            start_ns=int(stamps[i]),
            end_ns=int(stamps[i + 1]),
            missing=max(1, round(int(steps[i]) / period_ns) - 1),
        )
        for i in where
    )


def clean_stream(
    stamps: Any, *, rate_hz: float | None = None, gap_factor: float = DEFAULT_GAP_FACTOR
) -> CleanStream:
    """Sort ``stamps``, drop repeated ones and find the gaps.

    Args:
        stamps: Stamps in arrival order (ns).
        rate_hz: Nominal rate; the median step of the stream when not given.
        gap_factor: A step longer than this many nominal periods is a gap.

    Returns:
        The kept samples (indices into ``stamps`` and their sorted stamps) and the stats.

    """
    s = _as_stamps(stamps)
    order = np.argsort(s, kind='stable')
    sorted_stamps = s[order]
    keep = np.ones(sorted_stamps.size, dtype=bool)
    keep[1:] = np.diff(sorted_stamps) != 0
    order, sorted_stamps = order[keep], sorted_stamps[keep]
    steps = np.diff(sorted_stamps)
    median = int(np.median(steps)) if steps.size else 0
    period = round(1e9 / rate_hz) if rate_hz else median
    span = int(sorted_stamps[-1] - sorted_stamps[0]) if sorted_stamps.size > 1 else 0
    stats = StreamStats(
        received=int(s.size),
        kept=int(sorted_stamps.size),
        out_of_order=count_out_of_order(s),
        duplicates=int(s.size - sorted_stamps.size),
        period_ns=period,
        measured_rate_hz=(sorted_stamps.size - 1) * 1e9 / span if span else 0.0,
        gaps=find_gaps(sorted_stamps, period, gap_factor),
    )
    return CleanStream(order=order, stamps=sorted_stamps, stats=stats)


def interpolate_at(
    query: Any, stamps: np.ndarray, values: np.ndarray, tolerance_ns: int
) -> tuple[np.ndarray, np.ndarray]:
    """Resample ``values`` (one row per sorted stamp) at the ``query`` stamps.

    A query stamp equal to a sample stamp takes that sample; one between two samples that
    both lie within ``tolerance_ns`` of it takes the linear interpolation; any other (outside
    the stream, or in a hole of it) has no value: this never extrapolates.

    Returns:
        ``(resampled, valid)``: rows for every query (NaN where not valid) and the mask.

    """
    q = _as_stamps(query)
    v = np.asarray(values, dtype=np.float64).reshape(len(stamps), -1)
    out = np.full((q.size, v.shape[1]), np.nan)
    if not len(stamps):
        return out, np.zeros(q.size, dtype=bool)
    last = len(stamps) - 1
    right = np.searchsorted(stamps, q, side='left')
    rc, lc = np.minimum(right, last), np.clip(right - 1, 0, last)
    exact = (right <= last) & (stamps[rc] == q)
    both = (
        ~exact
        & (right >= 1)
        & (right <= last)
        & (q - stamps[lc] <= tolerance_ns)
        & (stamps[rc] - q <= tolerance_ns)
    )
    out[exact] = v[rc][exact]
    span = np.where(both, stamps[rc] - stamps[lc], 1).astype(np.float64)
    w = ((q - stamps[lc]) / span)[:, None]
    out[both] = ((1.0 - w) * v[lc] + w * v[rc])[both]
    return out, exact | both


def next_indices(query: Any, stamps: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """Index of the first sorted stamp at or after each query, within ``tolerance_ns``; -1 if none."""
    q = _as_stamps(query)
    idx = np.searchsorted(stamps, q, side='left')
    ok = idx < len(stamps)
    ok[ok] = stamps[idx[ok]] - q[ok] <= tolerance_ns
    return np.where(ok, idx, -1).astype(np.int64)


def classify_unmatched(matched: np.ndarray) -> Unmatched:
    """Count the ``False`` entries of ``matched`` before, after and between the ``True`` ones."""
    m = np.asarray(matched, dtype=bool)
    hits = np.flatnonzero(m)
    if not hits.size:
        return Unmatched(leading=int(m.size), trailing=0, interior=0)
    leading, trailing = int(hits[0]), int(m.size - 1 - hits[-1])
    interior = int(m.size - hits.size - leading - trailing)
    return Unmatched(leading=leading, trailing=trailing, interior=interior)
