"""The OpenGL matrices that make PyBullet's TinyRenderer follow the pinhole camera of
:mod:`vsvision.camera` (no PyBullet here: the matrices are plain lists of 16 floats)."""

from __future__ import annotations

import numpy as np

from ..camera import CameraIntrinsics
from ..geometry import invert_pose

#: Near and far clipping planes of the rendered fields, m.
NEAR_M, FAR_M = 0.05, 5.0


def projection_matrix(cam: CameraIntrinsics, near: float = NEAR_M, far: float = FAR_M,
                      roi: tuple[int, int, int, int] | None = None) -> list:
    """OpenGL projection (column-major 16 floats) that makes TinyRenderer's pixels follow the
    pinhole model with integer pixel centres (measured: the offsets ``P02 = 1 - 2·u0/w``, ``P12 =
    2·(v0 + 1)/h - 1``); with ``roi = (x0, y0, w, h)`` (px), that of the region alone (principal
    point shifted)."""
    x0, y0, w, h = roi if roi is not None else (0, 0, cam.width, cam.height)
    # rows [2Fx/w, 0, P02, 0], [0, 2Fy/h, P12, 0], then the near/far rows; column-major
    p02 = 1 - 2 * (cam.u0 - x0) / w
    p12 = 2 * (cam.v0 - y0 + 1) / h - 1
    p22 = -(far + near) / (far - near)
    p23 = -2 * far * near / (far - near)
    return [2 * cam.fx / w, 0.0, 0.0, 0.0, 0.0, 2 * cam.fy / h, 0.0, 0.0,
            p02, p12, p22, -1.0, 0.0, 0.0, p23, 0.0]


def view_matrix(world_from_cam: np.ndarray) -> list:
    """OpenGL view matrix (column-major) of a camera pose: the eye frame has y up, z backwards."""
    world_from_gl = world_from_cam @ np.diag([1.0, -1.0, -1.0, 1.0])
    return invert_pose(world_from_gl).T.ravel().tolist()


__all__ = ["FAR_M", "NEAR_M", "projection_matrix", "view_matrix"]
