"""Hand-eye transform files (``calibration/hand_eye.toml``): the camera's pose in the effector
frame, ``effector_from_camera``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import Field

from ..config import Strict, validate
from ..errors import ConfigError
from ..io import read_toml, write_toml_atomic


class HandEyeFile(Strict):
    """A hand-eye file's schema: the camera's pose in the effector frame."""

    translation_m: list[float] = Field(min_length=3, max_length=3)
    quaternion_xyzw: list[float] = Field(min_length=4, max_length=4)
    provenance: dict | None = None


def load_hand_eye(path: str | Path | None = None) -> np.ndarray:
    """``effector_from_camera`` (4, 4) from a hand-eye TOML (default: the embedded one)."""
    from ..geometry import xyzquat_to_pose
    from ..resources import resource

    path = Path(path) if path is not None else resource("calibration", "hand_eye.toml")
    doc = validate(HandEyeFile, read_toml(path), str(path))
    q = np.array(doc.quaternion_xyzw)
    n = np.linalg.norm(q)
    if not 0.9 < n < 1.1:
        raise ConfigError(f"{path}: key 'quaternion_xyzw' must be a unit quaternion, got {q}")
    return xyzquat_to_pose(np.concatenate([doc.translation_m, q / n]))


def save_hand_eye(effector_from_camera: np.ndarray, path: str | Path,
                  provenance: dict | None = None) -> None:
    """Write ``effector_from_camera`` (4, 4) as a hand-eye TOML, atomically."""
    from ..geometry import pose_to_xyzquat

    a = pose_to_xyzquat(effector_from_camera)
    data: dict = {"translation_m": [float(v) for v in a[:3]],
                  "quaternion_xyzw": [float(v) for v in a[3:]]}
    if provenance:
        data["provenance"] = provenance
    write_toml_atomic(path, data)


__all__ = ["HandEyeFile", "load_hand_eye", "save_hand_eye"]
