"""The vision latency line: measurements become usable ``latency_s`` after their exposure.

Timing (README): a field's timestamp is its mid-exposure; it is usable ``latency_s`` after it.
"""

from __future__ import annotations

from typing import Any

#: Slack for float round-off when comparing times, s.
TIME_EPS_S = 1e-9


class DelayLine:
    """Timestamped measurements released after ``latency_s`` (plus a per-item extra delay).

    Parameters
    ----------
    latency_s : delay between a field's mid-exposure and its availability, s (>= 0).
    """

    def __init__(self, latency_s: float) -> None:
        if not latency_s >= 0:
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        self.latency_s = float(latency_s)
        self._queue: list[tuple[float, float, Any]] = []      # (t_exposed, t_available, item)
        self._last_t = -float("inf")
        self.latest: tuple[float, Any] | None = None

    def push(self, t_exposed_s: float, item: Any, extra_delay_s: float = 0.0) -> None:
        """Queue ``item`` exposed at ``t_exposed_s`` (times must not decrease), usable
        ``latency_s + extra_delay_s`` later."""
        if t_exposed_s < self._last_t:
            raise ValueError(f"exposure times must not decrease: {t_exposed_s} after "
                             f"{self._last_t}")
        self._last_t = float(t_exposed_s)
        self._queue.append((float(t_exposed_s),
                            float(t_exposed_s) + self.latency_s + float(extra_delay_s), item))

    def ready(self, t_now_s: float) -> tuple[float, Any] | None:
        """The newest-exposed measurement usable at ``t_now_s`` as ``(t_exposed_s, item)``
        (it and older ones leave the queue), or the last one returned, or None before any."""
        usable = [q for q in self._queue if q[1] <= t_now_s + TIME_EPS_S]
        if usable:
            newest = max(usable, key=lambda q: q[0])
            if self.latest is None or newest[0] >= self.latest[0]:
                self.latest = (newest[0], newest[2])
            self._queue = [q for q in self._queue if q[0] > newest[0]]
        return self.latest


__all__ = ["DelayLine"]
