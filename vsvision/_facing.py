"""The facing cosine of one side of the LED cube, one arithmetic source for Python floats and
numba (a leaf module: math only).

A side of the cube with outward normal ``n`` lies in the plane ``n·p = half`` (cube frame);
the cosine between ``n`` and the direction from the side's centre ``half·n`` to the camera at
``c`` is ``(n·c - half) / |c - half·n|``, with ``|c - half·n|² = |c|² + half² - 2·half·n·c``.
"""

from __future__ import annotations

import math


def side_cos(nc: float, r2h: float, half: float) -> float:
    """The facing cosine from ``nc = n·c`` (m), ``r2h = |c|² + half²`` (m²) and ``half``
    (m, half the cube's edge): positive when the side faces the camera."""
    return (nc - half) / math.sqrt(max(r2h - 2.0 * half * nc, 1e-24))


__all__ = ["side_cos"]
