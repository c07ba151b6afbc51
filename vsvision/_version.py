"""The package version (one source: the wheel's metadata reads it from here)."""

__version__ = "0.2.1"
