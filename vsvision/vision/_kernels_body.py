"""Compiled kernel (numba): what of an LED the cube's body hides from the camera (used by
:func:`vsvision.vision.cut_leds.visible_part`)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def led_shows(eye, centres, radius, half, n_rings, n_angles):
    """Per LED, the fraction of its image disc that shows past a box, and the centroid of that
    part.

    Each LED is a sphere of ``radius`` (m) at ``centres`` (M, 3) (box frame, m); its image, a
    disc across the line of sight from ``eye`` (3,) through its centre, is sampled at
    ``n_rings`` × ``n_angles`` points of equal area. A point shows when the segment from the
    eye to the sphere's near surface in front of it misses the box ``[-half, half]³``.

    Returns (M,) fractions and (M, 3) centroids on the disc (the centre where none shows).
    """
    m = centres.shape[0]
    frac = np.zeros(m)
    cen = centres.copy()
    n = n_rings * n_angles
    for i in range(m):
        r0 = centres[i, 0] - eye[0]
        r1 = centres[i, 1] - eye[1]
        r2 = centres[i, 2] - eye[2]
        nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        r0, r1, r2 = r0 / nr, r1 / nr, r2 / nr
        # two axes across the line of sight
        if abs(r1) < 0.9:
            h0, h1, h2 = 0.0, 1.0, 0.0
        else:
            h0, h1, h2 = 1.0, 0.0, 0.0
        a0, a1, a2 = r1 * h2 - r2 * h1, r2 * h0 - r0 * h2, r0 * h1 - r1 * h0
        na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 / na, a1 / na, a2 / na
        b0, b1, b2 = r1 * a2 - r2 * a1, r2 * a0 - r0 * a2, r0 * a1 - r1 * a0
        shown = 0
        s0 = s1 = s2 = 0.0
        for k in range(n_rings):
            rho = radius * math.sqrt((k + 0.5) / n_rings)
            dz = -math.sqrt(max(radius * radius - rho * rho, 0.0))
            for j in range(n_angles):
                ang = 2.0 * math.pi * (j + 0.5) / n_angles
                ca, sa = rho * math.cos(ang), rho * math.sin(ang)
                d0 = centres[i, 0] + ca * a0 + sa * b0
                d1 = centres[i, 1] + ca * a1 + sa * b1
                d2 = centres[i, 2] + ca * a2 + sa * b2
                # the segment from the eye to the sphere's near surface
                p = (d0 + dz * r0 - eye[0], d1 + dz * r1 - eye[1], d2 + dz * r2 - eye[2])
                lo, hi = -np.inf, np.inf
                for ax in range(3):
                    e = eye[ax]
                    if p[ax] != 0.0:
                        t1 = (-half - e) / p[ax]
                        t2 = (half - e) / p[ax]
                        if t1 > t2:
                            t1, t2 = t2, t1
                        lo, hi = max(lo, t1), min(hi, t2)
                    elif abs(e) > half:
                        lo, hi = 1.0, 0.0             # parallel to the slab, outside it
                if not (lo < hi and lo < 1.0 and hi > 0.0):
                    shown += 1
                    s0 += d0
                    s1 += d1
                    s2 += d2
        frac[i] = shown / n
        if shown:
            cen[i, 0], cen[i, 1], cen[i, 2] = s0 / shown, s1 / shown, s2 / shown
    return frac, cen
