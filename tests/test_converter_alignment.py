"""The alignment core: cleaning streams, resampling by stamps, matching frames to rows."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dafoes_ros.core.alignment import (
    classify_unmatched,
    clean_stream,
    count_out_of_order,
    interpolate_at,
    next_indices,
)

MS = 1_000_000


def test_clean_stream_sorts_counts_duplicates_and_gaps() -> None:
    period = 5 * MS
    stamps = [i * period for i in range(20) if i not in (7, 8, 9)]  # 3 missing
    stamps.insert(4, stamps[3])  # duplicate
    stamps[10], stamps[11] = stamps[11], stamps[10]  # one out of order
    clean = clean_stream(stamps, rate_hz=200)
    assert clean.stats.received == 18
    assert clean.stats.duplicates == 1
    assert clean.stats.out_of_order == 1
    assert clean.stats.kept == 17
    assert np.all(np.diff(clean.stamps) > 0)
    assert [(g.start_ns, g.end_ns, g.missing) for g in clean.stats.gaps] == [(6 * period, 10 * period, 3)]
    assert clean.stats.dropped == 3
    assert np.array_equal(np.asarray(stamps)[clean.order], clean.stamps)


def test_clean_stream_estimates_period_from_median() -> None:
    stamps = np.arange(0, 100) * 33_333_333
    stamps = np.delete(stamps, [50])
    stats = clean_stream(stamps).stats
    assert stats.period_ns == 33_333_333
    assert stats.dropped == 1
    assert abs(stats.measured_rate_hz - 30.0) < 0.5


def test_count_out_of_order_uses_running_maximum() -> None:
    assert count_out_of_order([1, 2, 3]) == 0
    assert count_out_of_order([1, 5, 2, 3, 6]) == 2
    assert count_out_of_order([]) == 0


def test_interpolate_linear_exact_and_no_extrapolation() -> None:
    stamps = np.array([0, 10, 20, 60]) * MS
    values = np.array([[0.0], [10.0], [20.0], [60.0]])
    query = np.array([-1, 0, 5, 10, 15, 40, 61]) * MS
    out, valid = interpolate_at(query, stamps, values, tolerance_ns=10 * MS)
    assert valid.tolist() == [False, True, True, True, True, False, False]
    assert np.allclose(out[valid, 0], [0.0, 5.0, 10.0, 15.0])
    assert np.isnan(out[~valid]).all()


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(0, 10**9), min_size=2, max_size=40, unique=True),
    st.lists(st.integers(-(10**8), 11 * 10**8), min_size=1, max_size=30),
)
def test_interpolate_recovers_linear_signal(ref: list[int], query: list[int]) -> None:
    stamps = np.sort(np.asarray(ref, dtype=np.int64))
    values = 3.0 * stamps[:, None] * 1e-9 - 1.0
    out, valid = interpolate_at(query, stamps, values, tolerance_ns=10**9)
    q = np.asarray(query)
    inside = (q >= stamps[0]) & (q <= stamps[-1])
    assert np.array_equal(valid, inside)
    assert np.allclose(out[valid, 0], 3.0 * q[valid] * 1e-9 - 1.0)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(0, 10**6), min_size=0, max_size=40, unique=True),
    st.lists(st.integers(-(10**5), 11 * 10**5), min_size=1, max_size=30),
    st.integers(0, 10**5),
)
def test_next_matches_brute_force(ref: list[int], query: list[int], tol: int) -> None:
    stamps = np.sort(np.asarray(ref, dtype=np.int64))
    got = next_indices(query, stamps, tol)
    for q, idx in zip(query, got, strict=True):
        after = np.flatnonzero((stamps >= q) & (stamps - q <= tol))
        assert idx == (after[0] if after.size else -1)


def test_classify_unmatched() -> None:
    m = classify_unmatched(np.array([0, 0, 1, 0, 1, 1, 0, 0, 0], dtype=bool))
    assert (m.leading, m.trailing, m.interior, m.total) == (2, 3, 1, 6)
    none = classify_unmatched(np.zeros(4, dtype=bool))
    assert none.leading == 4 and none.total == 4
