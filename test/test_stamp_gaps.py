"""StampGaps: the samples of a periodic stream never seen, counted from its stamps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.stamp_gaps import LEARN, StampGaps

pytestmark = pytest.mark.core


def feed(gaps: StampGaps, stamps) -> int:
    return sum(gaps.note(float(t)) for t in stamps)


@settings(max_examples=60, deadline=None)
@given(
    rate=st.sampled_from([100.0, 200.0, 360.0, 500.0, 2000.0]),
    drop=st.lists(st.booleans(), min_size=20, max_size=400),
)
def test_with_the_nominal_period_every_dropped_sample_is_counted(rate, drop):
    k = np.arange(len(drop))
    kept = [int(i) for i, d in zip(k, drop) if not d]
    gaps = StampGaps(1.0 / rate)
    feed(gaps, (i / rate for i in kept))
    expected = (kept[-1] - kept[0] + 1 - len(kept)) if kept else 0
    assert gaps.total == expected


def test_the_period_is_learned_and_later_losses_are_counted_exactly():
    rate = 360.0
    gaps = StampGaps()
    stamps = list(np.arange(2 * LEARN) / rate)  # learning: nothing lost
    assert feed(gaps, stamps) == 0 and gaps.period == pytest.approx(1 / rate)
    t0 = stamps[-1]
    later = [t0 + k / rate for k in range(1, 1001) if k % 3 != 0]  # every third lost
    assert feed(gaps, later) == 333 and gaps.total == 333


def test_a_stream_losing_most_of_its_samples_still_reads_the_right_period():
    """Half of the samples lost from the start: the 25th percentile of the intervals is
    still one period."""
    rng = np.random.default_rng(1)
    rate = 200.0
    keep = np.flatnonzero(rng.random(4000) > 0.5)
    gaps = StampGaps()
    feed(gaps, keep / rate)
    assert gaps.period == pytest.approx(1 / rate)


def test_jittered_stamps_count_no_loss():
    rng = np.random.default_rng(2)
    rate = 100.0
    t = np.arange(3000) / rate + rng.uniform(-0.15, 0.15, 3000) / rate  # ±15 % of a period
    gaps = StampGaps()
    assert feed(gaps, np.sort(t)) == 0


def test_refused_messages_between_two_accepted_are_not_lost():
    gaps = StampGaps(0.01)
    gaps.note(0.0)
    assert gaps.note(0.05, seen_between=2) == 2  # 4 missing, 2 of them seen and refused
    assert gaps.total == 2


def test_a_restart_compares_nothing_across_it():
    gaps = StampGaps(0.01)
    gaps.note(0.0)
    gaps.restart()
    assert gaps.note(5.0) == 0 and gaps.total == 0


def test_a_bad_nominal_period_is_refused_naming_it():
    with pytest.raises(ValueError, match="nominal_period"):
        StampGaps(float("nan"))
