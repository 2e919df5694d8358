"""Messages of a periodic stream that never arrived, counted from the gaps in its stamps.

A motion-capture rig (and the simulator) stamps odometry on a fixed period. A reader that
falls behind loses samples in its middleware history (a KEEP_LAST reader keeps the newest
``depth``), and Fast DDS reports none of them as a "message lost" event (measured here:
5000 samples to a depth-5 reader busy 2 ms per sample, 773 taken, 0 lost reported), so the
one witness of a loss is the stamps themselves: an interval of ``k`` periods between two
accepted stamps means ``k − 1`` samples the reader never saw.

The period is the rig's nominal one when it is given, else it is learned once from the
first :data:`LEARN` positive intervals: the median of those shorter than 1.5 times their
25th percentile, i.e. of the single-period intervals (jittered stamps read their mean
period; a stream that loses up to three samples in four from the start still reads its
period, not a multiple). Until a period is known, nothing is counted; a stream that loses
more from its first sample needs the nominal period. Times in seconds of the stamps' clock.
"""

from __future__ import annotations

import math

import numpy as np

LEARN = 50  # intervals in one estimate of the period


class StampGaps:
    """Counts the samples missing between consecutive accepted stamps of one stream."""

    def __init__(self, nominal_period: float = 0.0):
        """``nominal_period``: the stream's period in s (0: learned from the stamps)."""
        if not (math.isfinite(nominal_period) and nominal_period >= 0.0):
            raise ValueError(f"nominal_period must be finite and >= 0, got {nominal_period!r}")
        self.nominal = float(nominal_period)
        self.period: float | None = self.nominal or None
        self.total = 0  # samples missing since construction
        self.received = 0  # stamps noted since construction
        self._intervals: list[float] = []
        self._last: float | None = None

    def note(self, t: float, seen_between: int = 0) -> int:
        """Stamp ``t`` was accepted (later than the one before, by the caller's checks), and
        ``seen_between`` messages arrived since the last accepted one but were refused (they
        were seen, not lost): the number of samples missing before ``t`` (0 while the period
        is being learned)."""
        self.received += 1
        last, self._last = self._last, t
        if last is None or t <= last:
            return 0
        dt = t - last
        if self.period is None:
            self._learn(dt)
        if self.period is None:
            return 0
        missing = max(0, int(round(dt / self.period)) - 1 - seen_between)
        self.total += missing
        return missing

    def restart(self) -> None:
        """The stamp history starts again (a reset or a re-synced source): the next stamp
        is not compared with the last one. The period is kept."""
        self._last = None

    def _learn(self, dt: float) -> None:
        self._intervals.append(dt)
        if len(self._intervals) < LEARN:
            return
        if self.period is not None:
            return
        dts = np.asarray(self._intervals)
        self._intervals = []
        self.period = float(np.median(dts[dts < 1.5 * np.percentile(dts, 25)]))
