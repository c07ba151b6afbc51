"""The interaction matrix (image Jacobian) of image points, ``ds/dt = L·T`` (eq. 2).

Rows for x then y of each point (x1, y1, x2, y2, …), columns (vx, vy, vz, ωx, ωy, ωz), with
the camera screw ``T`` in the camera frame (README, Conventions). Vectorised over points and
over leading batch dimensions (runs).
"""

from __future__ import annotations

import numpy as np

from ..camera import CameraIntrinsics


def interaction_matrix(xy: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
    """Interaction matrix of points in normalised coordinates.

    Parameters
    ----------
    xy : (..., N, 2) normalised coordinates ``(x/z, y/z)``.
    depth_m : (..., N) depths Z, m (> 0).

    Returns
    -------
    (..., 2N, 6) array: for each point the rows
    ``[-1/Z, 0, x/Z, x·y, -(1+x²), y]`` and ``[0, -1/Z, y/Z, 1+y², -x·y, -x]``.
    """
    xy = np.asarray(xy, dtype=float)
    z = np.asarray(depth_m, dtype=float)
    if xy.shape[-1] != 2 or z.shape != xy.shape[:-1]:
        raise ValueError(f"interaction_matrix: xy must be (..., N, 2) and depth (..., N), got "
                         f"{xy.shape} and {z.shape}")
    x, y = xy[..., 0], xy[..., 1]
    iz = 1.0 / z
    zero = np.zeros_like(x)
    row_x = np.stack([-iz, zero, x * iz, x * y, -(1 + x * x), y], -1)
    row_y = np.stack([zero, -iz, y * iz, 1 + y * y, -x * y, -x], -1)
    out = np.stack([row_x, row_y], -2)                    # (..., N, 2, 6)
    return out.reshape(*xy.shape[:-2], 2 * xy.shape[-2], 6)


def interaction_matrix_px(uv: np.ndarray, depth_m: np.ndarray,
                          cam: CameraIntrinsics) -> np.ndarray:
    """Interaction matrix of points in pixels: the x rows times ``fx``, the y rows times ``fy``.

    Parameters
    ----------
    uv : (..., N, 2) pixels.  depth_m : (..., N) depths, m.  cam : intrinsics.

    Returns
    -------
    (..., 2N, 6) array, px per unit of screw.
    """
    lx = interaction_matrix(cam.pixels_to_normalized(uv), depth_m)
    scale = np.tile([cam.fx, cam.fy], lx.shape[-2] // 2)
    return lx * scale[:, None]
