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
