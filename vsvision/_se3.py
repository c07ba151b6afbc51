"""The arithmetic of the SE(3) exponential, one source for numpy and numba.

A leaf module (imports numpy only): :func:`se3_entries` is evaluated by
:func:`vsvision.geometry.se3_exp` on arrays and compiled by numba in ``vsvision._jit`` for one
screw, so both give the same numbers from one formula.
"""

from __future__ import annotations

import numpy as np

Scalar = float | np.ndarray


def se3_entries(vx: Scalar, vy: Scalar, vz: Scalar, wx: Scalar, wy: Scalar, wz: Scalar,
                a: Scalar, b: Scalar, c: Scalar) -> tuple:
    """The 12 entries of ``se3_exp`` (rotation rows, then translation) from the twist already
    multiplied by dt and ``A = sin θ/θ``, ``B = (1 - cos θ)/θ²``, ``C = (θ - sin θ)/θ³``:
    ``R = I + A·K + B·K²``, ``t = (I + B·K + C·K²)·v`` with K = [w]x, K² = w wᵀ - |w|² I.
    Arithmetic only: on floats, arrays, and compiled by numba (``vsvision._jit``)."""
    t2 = wx * wx + wy * wy + wz * wz
    xy, xz, yz = wx * wy, wx * wz, wy * wz
    d0, d1, d2 = wx * wx - t2, wy * wy - t2, wz * wz - t2
    j0, j1, j2 = 1 + c * d0, c * xy - b * wz, c * xz + b * wy
    j3, j4, j5 = c * xy + b * wz, 1 + c * d1, c * yz - b * wx
    j6, j7, j8 = c * xz - b * wy, c * yz + b * wx, 1 + c * d2
    return (1 + b * d0, b * xy - a * wz, b * xz + a * wy,
            b * xy + a * wz, 1 + b * d1, b * yz - a * wx,
            b * xz - a * wy, b * yz + a * wx, 1 + b * d2,
            j0 * vx + j1 * vy + j2 * vz, j3 * vx + j4 * vy + j5 * vz, j6 * vx + j7 * vy + j8 * vz)


__all__ = ["Scalar", "se3_entries"]
