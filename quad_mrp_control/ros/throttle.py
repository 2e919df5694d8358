"""A per-key throttle for a node's warnings (bad input, recorder problems)."""

from __future__ import annotations

import time


class WarnThrottle:
    """At most one warning per key per ``period`` s (wall time), with the count in between."""

    def __init__(self, logger, period: float = 1.0, prefix: str = ""):
        self.logger, self.period, self.prefix = logger, period, prefix
        self._last: dict = {}
        self._n: dict = {}

    def warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        self._n[key] = self._n.get(key, 0) + 1
        if now - self._last.get(key, -1e9) >= self.period:
            extra = f" ({self._n[key]} times since the last warning)" if self._n[key] > 1 else ""
            self.logger.warning(f"{self.prefix}{text}{extra}")
            self._last[key], self._n[key] = now, 0
