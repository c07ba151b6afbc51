"""The vision latency line: measurements become usable ``latency_s`` after their exposure.

NOTES.md timing: a field's timestamp is its mid-exposure; it is usable ``latency_s`` after it.
"""

from __future__ import annotations

from collections import deque
from typing import Any

#: Slack for float round-off when comparing times, s.
TIME_EPS_S = 1e-9


class DelayLine:
    """A FIFO of timestamped measurements released after ``latency_s``.

    Parameters
    ----------
    latency_s : delay between a field's mid-exposure and its availability, s (>= 0).
    """

    def __init__(self, latency_s: float) -> None:
        if not latency_s >= 0:
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        self.latency_s = float(latency_s)
        self._queue: deque[tuple[float, Any]] = deque()
        self._last_t = -float("inf")
        self.latest: tuple[float, Any] | None = None

    def push(self, t_exposed_s: float, item: Any) -> None:
        """Queue ``item`` exposed at ``t_exposed_s`` (times must not decrease)."""
        if t_exposed_s < self._last_t:
            raise ValueError(f"exposure times must not decrease: {t_exposed_s} after "
                             f"{self._last_t}")
        self._last_t = float(t_exposed_s)
        self._queue.append((float(t_exposed_s), item))

    def ready(self, t_now_s: float) -> tuple[float, Any] | None:
        """The newest measurement usable at ``t_now_s`` as ``(t_exposed_s, item)`` (older
        ones are dropped), or None before the first one is."""
        while self._queue and self._queue[0][0] + self.latency_s <= t_now_s + TIME_EPS_S:
            self.latest = self._queue.popleft()
        return self.latest


__all__ = ["DelayLine"]
