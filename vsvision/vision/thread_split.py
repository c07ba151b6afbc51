"""The second thread of a large measurement (:func:`.spot_measure.measure_at`): the point kernel
releases the GIL, so half of a whole image's candidates is measured beside the caller."""

from __future__ import annotations

_POOL_STATE: list = []


class ThreadSplit:
    """Whether measuring half of a large set in the second thread pays here and now.

    It pays when that thread runs beside the caller: the caller's wait for it, after measuring
    its own half, is short against that half's time. On a machine whose second core is taken
    (a shared virtual machine's) the thread runs after the caller, and the split costs its
    hand-over (up to 20 % of a whole image's candidates). After ``losses`` such calls in a
    row, ``rest`` calls run in one thread, then the split is tried again. Either way the
    numbers are the same; only the time differs.
    """

    def __init__(self, losses: int = 3, rest: int = 64, max_wait: float = 0.8) -> None:
        self.losses, self.rest, self.max_wait = losses, rest, max_wait
        self._lost = self._skip = 0

    def use(self) -> bool:
        """Whether the next large measurement is split."""
        if self._skip > 0:
            self._skip -= 1
            return False
        return True

    def record(self, own_s: float, wait_s: float) -> None:
        """A split call: the caller's half took ``own_s``, then it waited ``wait_s`` (s)."""
        self._lost = self._lost + 1 if wait_s > self.max_wait * own_s else 0
        if self._lost >= self.losses:
            self._lost, self._skip = 0, self.rest


#: The process's record (its second thread's).
SPLIT = ThreadSplit()


def pool():
    """A one-thread executor for the second half of a large measurement, made on first use in
    each process; None on a one-core machine."""
    import os

    if not _POOL_STATE or _POOL_STATE[0] != os.getpid():   # (a forked process: no thread)
        from concurrent.futures import ThreadPoolExecutor

        helper = ThreadPoolExecutor(1, thread_name_prefix="vsvision-measure") \
            if (os.cpu_count() or 1) > 1 else None
        _POOL_STATE[:] = [os.getpid(), helper]
    return _POOL_STATE[1]


__all__ = ["SPLIT", "ThreadSplit", "pool"]
