"""Compiled kernels of the core geometry (numba): the SE(3) exponential (and the 4×4 helpers
the plant kernels build on) and the image of the LED cube from one pose.

The closed loop calls these once per step on a handful of numbers, where numpy's per-call
overhead would dominate. Imported by the functions that use them (``import vsvision`` does
not load numba); compiled on first use and cached on disk.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._facing import side_cos
from ._se3 import se3_entries

_JIT = {"cache": True, "nogil": True}


_entries = nb.njit(**_JIT)(se3_entries)
_side_cos = nb.njit(**_JIT)(side_cos)


@nb.njit(**_JIT)
def se3_into(vx, vy, vz, wx, wy, wz, fwd, inv):
    """``prev_from_next = exp([v, w])`` (the twist already multiplied by dt) into ``fwd`` and
    its inverse into ``inv``, both (4, 4) (:func:`vsvision._se3.se3_entries`; the series
    of A, B, C below θ = 1e-4)."""
    t2 = wx * wx + wy * wy + wz * wz
    theta = math.sqrt(t2)
    if theta < 1e-4:
        a, b, c = 1 - t2 / 6, 0.5 - t2 / 24, 1 / 6 - t2 / 120
    else:
        sn = math.sin(theta)
        a, b, c = sn / theta, (1 - math.cos(theta)) / t2, (theta - sn) / (t2 * theta)
    r0, r1, r2, r3, r4, r5, r6, r7, r8, tx, ty, tz = _entries(vx, vy, vz, wx, wy, wz, a, b, c)
    fwd[0, 0], fwd[0, 1], fwd[0, 2], fwd[0, 3] = r0, r1, r2, tx
    fwd[1, 0], fwd[1, 1], fwd[1, 2], fwd[1, 3] = r3, r4, r5, ty
    fwd[2, 0], fwd[2, 1], fwd[2, 2], fwd[2, 3] = r6, r7, r8, tz
    fwd[3, 0], fwd[3, 1], fwd[3, 2], fwd[3, 3] = 0.0, 0.0, 0.0, 1.0
    inv[0, 0], inv[0, 1], inv[0, 2] = r0, r3, r6
    inv[1, 0], inv[1, 1], inv[1, 2] = r1, r4, r7
    inv[2, 0], inv[2, 1], inv[2, 2] = r2, r5, r8
    inv[0, 3] = -(r0 * tx + r3 * ty + r6 * tz)
    inv[1, 3] = -(r1 * tx + r4 * ty + r7 * tz)
    inv[2, 3] = -(r2 * tx + r5 * ty + r8 * tz)
    inv[3, 0], inv[3, 1], inv[3, 2], inv[3, 3] = 0.0, 0.0, 0.0, 1.0


@nb.njit(**_JIT)
def se3_exp_pair(screw, dt):
    """``se3_exp`` of one screw (6,) held ``dt`` s and its inverse, both (4, 4)."""
    fwd = np.empty((4, 4))
    inv = np.empty((4, 4))
    se3_into(screw[0] * dt, screw[1] * dt, screw[2] * dt, screw[3] * dt, screw[4] * dt,
              screw[5] * dt, fwd, inv)
    return fwd, inv


@nb.njit(**_JIT)
def matmul4_into(a, b, out):
    for i in range(4):
        for j in range(4):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j] \
                + a[i, 3] * b[3, j]


@nb.njit(**_JIT)
def copy4(src, dst):
    for i in range(4):
        for j in range(4):
            dst[i, j] = src[i, j]


@nb.njit(**_JIT)
def led_image_one(cam_from_cube, cube_from_cam, points, edge_signs, half, fx, fy, u0, v0,
                  lo, hi_u, hi_v):
    """The LED images from one pose (see :meth:`vsvision.target.LedCube.image`): pixels
    (N, 2) and visibility (N,) — in front of the camera (z > 0), on a side facing it (the
    larger of the cosines of its two sides, ``edge_signs`` (N, 2) the ±1 of their x and z
    normals, is positive), and with both coordinates in ``[lo, hi_u]`` × ``[lo, hi_v]``."""
    n = points.shape[0]
    uv = np.empty((n, 2))
    vis = np.empty(n, np.bool_)
    cx, cy, cz = cube_from_cam[0, 3], cube_from_cam[1, 3], cube_from_cam[2, 3]
    r2h = cx * cx + cy * cy + cz * cz + half * half
    for i in range(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        x = cam_from_cube[0, 0] * px + cam_from_cube[0, 1] * py + cam_from_cube[0, 2] * pz \
            + cam_from_cube[0, 3]
        y = cam_from_cube[1, 0] * px + cam_from_cube[1, 1] * py + cam_from_cube[1, 2] * pz \
            + cam_from_cube[1, 3]
        z = cam_from_cube[2, 0] * px + cam_from_cube[2, 1] * py + cam_from_cube[2, 2] * pz \
            + cam_from_cube[2, 3]
        if z > 0:
            u = x / z * fx + u0
            v = y / z * fy + v0
        else:
            u = v = np.nan
        uv[i, 0], uv[i, 1] = u, v
        ncx = edge_signs[i, 0] * cx
        ncz = edge_signs[i, 1] * cz
        cos_x = _side_cos(ncx, r2h, half)
        cos_z = _side_cos(ncz, r2h, half)
        vis[i] = z > 0 and max(cos_z, cos_x) > 0.0 and u >= lo and v >= lo and u <= hi_u \
            and v <= hi_v
    return uv, vis
