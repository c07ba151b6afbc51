"""The package's one exception family.

Every failure a user can cause (a bad file, key, value or image) raises a subclass of
:class:`VsvisionError` with a one-line message naming what is at fault. The CLI catches
``VsvisionError`` and exits with :attr:`VsvisionError.exit_code`.
"""

from __future__ import annotations

#: CLI exit codes.
EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SAFE_STOP = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_INTERNAL = 1


class Terminated(KeyboardInterrupt):
    """SIGTERM, delivered as an interruption (outputs are written as on Ctrl-C; exit 143)."""


def interrupted_by(exc: BaseException) -> KeyboardInterrupt | None:
    """The interruption behind ``exc``: itself, or the one a compiled kernel turned into a
    ``SystemError`` ("returned a result with an exception set"); else None."""
    seen = 0
    while exc is not None and seen < 10:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return None


def die_with_parent() -> None:
    """In a child process: be killed when the parent dies (Linux: the parent-death signal),
    so that no helper outlives a killed command."""
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))          # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class VsvisionError(Exception):
    """Base class of every error vsvision raises on purpose (exit code 2)."""

    exit_code = EXIT_BAD_INPUT


class ConfigError(VsvisionError, ValueError):
    """A configuration or calibration file, key or value is invalid."""


class InputError(VsvisionError, ValueError):
    """An input image, video, stack or table cannot be used."""


def warn(message: str) -> None:
    """A warning for the user: one line on the standard error (``vsvision: warning: …``)."""
    import sys

    print(f"vsvision: warning: {message}", file=sys.stderr)


class SafeStop(VsvisionError):
    """The control loop stopped itself safely (e.g. before a singularity); exit code 3."""

    exit_code = EXIT_SAFE_STOP
