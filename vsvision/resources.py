"""Where the embedded defaults (``sim/``, ``calibration/``, ``data/``) are found.

In a wheel they are packaged as ``vsvision/_data/<name>``; in a source checkout (editable
install) they are the repository's top-level folders. Both work from any working directory.
"""

from __future__ import annotations

from pathlib import Path

from .errors import ConfigError

_PKG = Path(__file__).resolve().parent


def resource_dir(name: str) -> Path:
    """Folder of embedded data ``name`` (``"sim"``, ``"calibration"`` or ``"data"``)."""
    for cand in (_PKG / "_data" / name, _PKG.parent / name):
        if cand.is_dir():
            return cand
    raise ConfigError(f"embedded folder '{name}' not found beside the vsvision package ({_PKG})")


def resource(name: str, filename: str) -> Path:
    """Path of an embedded file, e.g. ``resource("calibration", "camera.toml")``."""
    path = resource_dir(name) / filename
    if not path.exists():
        raise ConfigError(f"embedded file '{name}/{filename}' not found ({path})")
    return path
