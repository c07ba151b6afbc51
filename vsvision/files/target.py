"""Target files (``sim/cube.toml``): the LED cube's geometry, TOML.

``edge_m`` (the cube's edge), ``led_y_m`` (the LEDs' height above and below the centre),
``led_offset_m`` (pushed out along the edges' bisectors), ``led_radius_m``.
"""

from __future__ import annotations

from pathlib import Path

from ..config import Strict, validate
from ..errors import ConfigError
from ..io import read_toml
from ..target import LedCube


class CubeFile(Strict):
    """A cube file's schema (metres)."""

    edge_m: float
    led_y_m: float
    led_offset_m: float = 0.0
    led_radius_m: float = 0.004


def load_cube(path: str | Path | None = None) -> LedCube:
    """Read a cube TOML file (default: the embedded ``sim/cube.toml``)."""
    from ..resources import resource

    path = Path(path) if path is not None else resource("sim", "cube.toml")
    doc = validate(CubeFile, read_toml(path), str(path))
    try:
        return LedCube(**doc.model_dump())
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


__all__ = ["CubeFile", "load_cube"]
