"""The analytic plant's step, compiled (numba): the screw scaled to the robot's limits and
held for one step, the camera's poses updated in place (one call per step, where numpy's
per-call overhead would dominate). Compiled on first use and cached on disk."""

from __future__ import annotations

import numba as nb
import numpy as np

from .._jit import copy4, matmul4_into, se3_into

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def analytic_step(pose, cube_from_cam, cam_from_cube, screw, dt, inv_linear, inv_angular):
    """One step of the analytic plant (see :meth:`vsvision.plant.analytic.AnalyticPlant.step`):
    the screw (6,) scaled down to the robot's limits (world-frame linear components and
    angular components, ``inv_*`` their inverses in s/m and s/rad), held ``dt`` s; updates
    ``pose`` (world_from_cam), ``cube_from_cam`` and ``cam_from_cube`` (4, 4) in place.
    Returns the scale applied (1: not saturated)."""
    vx, vy, vz, wx, wy, wz = screw[0], screw[1], screw[2], screw[3], screw[4], screw[5]
    lin = max(abs(pose[0, 0] * vx + pose[0, 1] * vy + pose[0, 2] * vz),
              abs(pose[1, 0] * vx + pose[1, 1] * vy + pose[1, 2] * vz),
              abs(pose[2, 0] * vx + pose[2, 1] * vy + pose[2, 2] * vz))
    ratio = max(lin * inv_linear, max(abs(wx), abs(wy), abs(wz)) * inv_angular)
    scale = 1.0
    if ratio > 1.0:
        scale = 1.0 / ratio
        vx, vy, vz, wx, wy, wz = vx / ratio, vy / ratio, vz / ratio, wx / ratio, wy / ratio, \
            wz / ratio
    fwd = np.empty((4, 4))
    inv = np.empty((4, 4))
    tmp = np.empty((4, 4))
    se3_into(vx * dt, vy * dt, vz * dt, wx * dt, wy * dt, wz * dt, fwd, inv)
    matmul4_into(pose, fwd, tmp)
    copy4(tmp, pose)
    matmul4_into(cube_from_cam, fwd, tmp)
    copy4(tmp, cube_from_cam)
    matmul4_into(inv, cam_from_cube, tmp)
    copy4(tmp, cam_from_cube)
    return scale


__all__ = ["analytic_step"]
