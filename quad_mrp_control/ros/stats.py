"""Running latency statistics with constant cost per sample and per report.

The simulator reports the percentiles of every odometry → command latency of
a run on ``/diagnostics`` once a second, from the simulator's only thread: sorting
the whole run each time would grow with the run. A histogram of 10 µs bins answers
the same percentiles to within a bin (nearest rank, reported at the bin's centre)
at a cost that does not grow (figures: docs/performance.md).
"""

from __future__ import annotations

import numpy as np


class LatencyHistogram:
    """Latencies in s, binned at ``resolution`` s up to ``limit`` s (larger ones in the
    last bin; the maximum is kept exactly)."""

    def __init__(self, resolution: float = 1e-5, limit: float = 0.5):
        self.resolution = float(resolution)
        self.counts = np.zeros(int(round(limit / resolution)) + 1, dtype=np.int64)
        self.n = 0
        self.max = float("-inf")

    def add(self, x: float) -> None:
        i = int(x / self.resolution)
        self.counts[min(max(i, 0), self.counts.size - 1)] += 1
        self.n += 1
        if x > self.max:
            self.max = x

    def percentiles(self, qs) -> list[float]:
        """The ``q``-th percentiles (0..100): the centre of the bin holding each, at most
        the maximum; NaN when empty."""
        if not self.n:
            return [float("nan") for _ in qs]
        cum = np.cumsum(self.counts)
        out = []
        for q in qs:
            rank = max(1, int(np.ceil(q / 100.0 * self.n)))
            i = int(np.searchsorted(cum, rank))
            out.append(min((i + 0.5) * self.resolution, self.max))
        return out
