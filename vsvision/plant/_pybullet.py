"""PyBullet, imported and connected quietly: the only module of the package importing it.

PyBullet prints a build-time banner when it connects (from C, on the standard error, so
``sys.stderr`` cannot catch it). :func:`connect_direct` connects with file descriptors 1 and 2
pointed at the null device, C's buffers flushed before they are restored (an error still
raises); :data:`pb` is the module.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from contextlib import contextmanager


@contextmanager
def _quiet_stdout():
    """File descriptors 1 and 2 on the null device (C's output buffers flushed first and
    last), restored after."""
    try:
        import ctypes

        flush = ctypes.CDLL(None).fflush
    except (OSError, AttributeError):           # no C library: nothing buffered by C
        def flush(_):
            return 0
    sys.stdout.flush()
    sys.stderr.flush()
    flush(None)
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
        flush(None)
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


with _quiet_stdout():
    import pybullet as pb


def quietly(call: Callable, *args, **kwargs):
    """``call(*args, **kwargs)`` with C's standard output and error silenced."""
    with _quiet_stdout():
        return call(*args, **kwargs)


def connect_direct() -> int:
    """A new PyBullet client in DIRECT mode (no GUI), its banner silenced; the client id."""
    return quietly(pb.connect, pb.DIRECT)


__all__ = ["connect_direct", "pb", "quietly"]
