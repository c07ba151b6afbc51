"""Camera files (``calibration/camera.toml``): one field's intrinsics, TOML.

Top level ``fx, fy, u0, v0`` (px) and ``width, height`` (px); optional ``[distortion]``
(``k1, k2, p1, p2, k3``, dimensionless, OpenCV's model on normalised coordinates: the simulator
renders it, the pipeline and the loop undo it on measured points) and ``[provenance]``.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from ..camera import CameraIntrinsics, LensDistortion
from ..config import Strict, validate
from ..errors import ConfigError
from ..io import read_toml, write_toml_atomic

#: The largest focal length a camera file may give, px (beyond: not a camera).
MAX_FOCAL_PX = 1e6


class DistortionTable(Strict):
    """``[distortion]``: OpenCV's radial and tangential coefficients."""

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0


class CameraFile(Strict):
    """A camera file's schema."""

    fx: float = Field(gt=0, le=MAX_FOCAL_PX)
    fy: float = Field(gt=0, le=MAX_FOCAL_PX)
    u0: float
    v0: float
    width: int = Field(ge=1, le=1 << 16)
    height: int = Field(ge=1, le=1 << 16)
    distortion: DistortionTable | None = None
    provenance: dict | None = None


def load_camera(path: str | Path) -> CameraIntrinsics:
    """Read a camera TOML file (see the module docstring)."""
    path = Path(path)
    doc = validate(CameraFile, read_toml(path), str(path))
    try:
        lens = None if doc.distortion is None else LensDistortion(**doc.distortion.model_dump())
        return CameraIntrinsics(doc.fx, doc.fy, doc.u0, doc.v0, doc.width, doc.height, lens)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def save_camera(cam: CameraIntrinsics, path: str | Path, *, distortion: dict | None = None,
                provenance: dict | None = None) -> None:
    """Write ``cam`` as a camera TOML file (atomically); ``distortion`` (coefficients by
    name) replaces the camera's own."""
    data: dict = cam.to_dict()
    if distortion:
        data["distortion"] = {k: float(v) for k, v in distortion.items()}
    if provenance:
        data["provenance"] = provenance
    write_toml_atomic(path, data)


def default_camera() -> CameraIntrinsics:
    """The simulated camera: the even field's intrinsics from ``calibration/camera.toml``."""
    from ..resources import resource

    return load_camera(resource("calibration", "camera.toml"))


__all__ = ["MAX_FOCAL_PX", "CameraFile", "DistortionTable", "default_camera", "load_camera",
           "save_camera"]
