"""Target files (TOML): the points a camera sees, e.g. ``sim/cube.toml`` (the LED cube).

A target file::

    name = "dot_plate"
    polarity = "bright"            # or "dark"; a point may override it
    [body]                         # optional: rendering; a plate is plain between points
    kind = "plate"                 # "box", "plate" or "none"
    size_m = [0.2, 0.2, 0.005]
    albedo = 0.05
    [[points]]
    id = 0                         # unique, >= 0: the extraction's led_id
    xyz_m = [-0.05, -0.05, 0.0]    # target frame, m
    normals = [[0.0, 0.0, -1.0]]   # 1 or 2 outward unit normals (visible when one faces the camera)
    radius_m = 0.008               # optional
    kind = "painted"               # or "emitter" (default)

At least 4 points. The LED cube's file is one such target (8 LEDs on its vertical edges, two
normals each); the older cube form (``edge_m``, ``led_y_m``, ``led_offset_m``, ``led_radius_m``)
is read too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from ..config import Strict, Vec3, validate
from ..errors import ConfigError
from ..io import read_toml
from ..target import LedCube, PointTarget, cube_from_target, cube_target


class CubeFile(Strict):
    """The older cube form (metres)."""

    edge_m: float
    led_y_m: float
    led_offset_m: float = 0.0
    led_radius_m: float = 0.004


class BodySection(Strict):
    """The body carrying the points: ``kind``, ``size_m`` (x, y, z extent, m), ``albedo``."""

    kind: Literal["box", "plate", "none"] = "none"
    size_m: Annotated[list[Annotated[float, Field(gt=0)]],
                      Field(min_length=3, max_length=3)] = [0.2, 0.2, 0.005]
    albedo: float = Field(default=0.2, ge=0, le=1)


class PointEntry(Strict):
    """One ``[[points]]`` table."""

    id: int = Field(ge=0)
    xyz_m: Vec3
    normals: Annotated[list[Vec3], Field(min_length=1, max_length=2)]
    radius_m: float | None = Field(default=None, gt=0, le=1)
    kind: Literal["emitter", "painted"] = "emitter"
    polarity: Literal["bright", "dark"] | None = None


class TargetFile(Strict):
    """A target file's schema."""

    name: str = Field(min_length=1)
    polarity: Literal["bright", "dark"] = "bright"
    body: BodySection = BodySection()
    points: list[PointEntry]


def _default_path() -> Path:
    from ..resources import resource

    return resource("sim", "cube.toml")


def parse_target(doc: dict, source: str) -> PointTarget:
    """A :class:`PointTarget` from a parsed target file ``doc`` (``source`` named in errors)."""
    if "points" not in doc and "edge_m" in doc:
        return cube_target(_legacy_cube(doc, source), Path(source).stem)
    t = validate(TargetFile, doc, source)
    if len(t.points) < 4:
        raise ConfigError(f"{source}: key 'points': a target needs at least 4 points, "
                          f"got {len(t.points)}")
    ids = [p.id for p in t.points]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ConfigError(f"{source}: key 'points': duplicate id(s) {dup}")
    normals = np.full((len(ids), 2, 3), np.nan)
    for k, p in enumerate(t.points):
        for j, n in enumerate(p.normals):
            norm = float(np.linalg.norm(n))
            if abs(norm - 1.0) > 1e-3:
                raise ConfigError(f"{source}: key 'points[{k}].normals[{j}]': not a unit "
                                  f"vector (length {norm:.4g})")
            normals[k, j] = n
    body = t.body.model_dump()
    body["size_m"] = tuple(body["size_m"])
    return PointTarget(
        t.name, np.array(ids, dtype=int), np.array([p.xyz_m for p in t.points], dtype=float),
        normals, np.array([np.nan if p.radius_m is None else p.radius_m for p in t.points]),
        tuple(p.kind for p in t.points), tuple(p.polarity or t.polarity for p in t.points),
        body)


def _legacy_cube(doc: dict, source: str) -> LedCube:
    d = validate(CubeFile, doc, source)
    try:
        return LedCube(**d.model_dump())
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_target(path: str | Path | None = None) -> PointTarget:
    """Read a target file (default: the embedded ``sim/cube.toml``, the LED cube)."""
    path = Path(path) if path is not None else _default_path()
    try:
        return parse_target(read_toml(path), str(path))
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None


def load_cube(path: str | Path | None = None) -> LedCube:
    """Read the LED cube the simulator renders from a target file (default: the embedded
    ``sim/cube.toml``); a target of another layout is a :class:`ConfigError`."""
    path = Path(path) if path is not None else _default_path()
    doc = read_toml(path)
    if "points" not in doc and "edge_m" in doc:
        return _legacy_cube(doc, str(path))
    cube = cube_from_target(load_target(path))
    if cube is None:
        raise ConfigError(f"{path}: not an LED cube (a box with LEDs 0-7 at (±h, ±y, ±h)); "
                          f"the simulator renders the LED cube only")
    return cube


__all__ = ["CubeFile", "TargetFile", "load_cube", "load_target", "parse_target"]
