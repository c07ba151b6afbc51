"""Compiled kernel (numba): what of an LED the cube's body hides from the camera (used by
:func:`vsvision.vision.cut_leds.visible_part`)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._facing import side_cos
from .._jit import se3_into

_JIT = {"cache": True, "nogil": True}

_side_cos = nb.njit(**_JIT)(side_cos)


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


@nb.njit(**_JIT)
def refine_pose(cam_from_obj, obj, uv, use, fx, fy, u0, v0, iters):
    """Gauss-Newton on the reprojection error of the points ``obj[use]`` (M, 3) m seen at
    ``uv[use]`` (M, 2) px through a pinhole camera (``fx, fy, u0, v0`` px), from the pose
    ``cam_from_obj`` (4, 4), ``iters`` steps (each a twist applied on the left, by the SE(3)
    exponential :func:`vsvision._jit.se3_into`). Returns the pose and its largest residual
    over those points, px (inf if a point falls behind the camera)."""
    pose = cam_from_obj.copy()
    m = obj.shape[0]
    step, back = np.empty((4, 4)), np.empty((4, 4))
    for it in range(iters + 1):
        h = np.zeros((6, 6))
        g = np.zeros(6)
        worst = 0.0
        for i in range(m):
            if not use[i]:
                continue
            px = pose[0, 0] * obj[i, 0] + pose[0, 1] * obj[i, 1] + \
                pose[0, 2] * obj[i, 2] + pose[0, 3]
            py = pose[1, 0] * obj[i, 0] + pose[1, 1] * obj[i, 1] + \
                pose[1, 2] * obj[i, 2] + pose[1, 3]
            pz = pose[2, 0] * obj[i, 0] + pose[2, 1] * obj[i, 1] + \
                pose[2, 2] * obj[i, 2] + pose[2, 3]
            if pz <= 1e-6:
                return pose, np.inf
            iz = 1.0 / pz
            eu = fx * px * iz + u0 - uv[i, 0]
            ev = fy * py * iz + v0 - uv[i, 1]
            worst = max(worst, math.sqrt(eu * eu + ev * ev))
            # d(u, v)/d(twist): d(u, v)/dp · [I, -[p]x]
            ju = (fx * iz, 0.0, -fx * px * iz * iz,
                  -fx * px * py * iz * iz, fx * (1.0 + px * px * iz * iz), -fx * py * iz)
            jv = (0.0, fy * iz, -fy * py * iz * iz,
                  -fy * (1.0 + py * py * iz * iz), fy * px * py * iz * iz, fy * px * iz)
            for a in range(6):
                g[a] += ju[a] * eu + jv[a] * ev
                for b in range(6):
                    h[a, b] += ju[a] * ju[b] + jv[a] * jv[b]
        if it == iters:
            return pose, worst
        d = -np.linalg.solve(h + 1e-12 * np.eye(6), g)
        se3_into(d[0], d[1], d[2], d[3], d[4], d[5], step, back)   # the twist, on the left
        pose = step @ pose
    return pose, np.inf


@nb.njit(**_JIT)
def project(cam_from_obj, obj, fx, fy, u0, v0):
    """(M, 2) px: the points ``obj`` (M, 3) m seen from the pose ``cam_from_obj`` (4, 4)
    through a pinhole camera (``fx, fy, u0, v0`` px)."""
    out = np.empty((obj.shape[0], 2))
    for i in range(obj.shape[0]):
        q = np.zeros(3)
        for a in range(3):
            q[a] = cam_from_obj[a, 0] * obj[i, 0] + cam_from_obj[a, 1] * obj[i, 1] + \
                cam_from_obj[a, 2] * obj[i, 2] + cam_from_obj[a, 3]
        out[i, 0] = fx * q[0] / q[2] + u0
        out[i, 1] = fy * q[1] / q[2] + v0
    return out


@nb.njit(**_JIT)
def needs_look(ids, quality, area, cam_from_cube, faces, half, limit, by_area, merged, ok,
               occluded_fraction):
    """The cheap test before a cut LED is looked for: ``(area, body)``, whether an LED's area
    is under ``occluded_fraction`` of the largest of the ``ok`` ones (``by_area``: three or
    more of those), and whether one of them faces the camera at ``cam_from_cube`` under
    ``limit`` (its sides' normals ``faces`` (8, 2, 3)); the LEDs: those labelled (``ids`` ≥ 0)
    and not ``merged``, four or more (else neither)."""
    n = 0
    n_ok = 0
    lo = np.inf
    hi_ok = 0.0
    for k in range(ids.shape[0]):
        if ids[k] >= 0 and quality[k] != merged:
            n += 1
            lo = min(lo, area[k])
            if quality[k] == ok:
                n_ok += 1
                hi_ok = max(hi_ok, area[k])
    if n < 4:
        return False, False
    need_area = by_area and n_ok >= 3 and lo < occluded_fraction * hi_ok
    e = np.zeros(3)
    for j in range(3):
        e[j] = -(cam_from_cube[0, j] * cam_from_cube[0, 3] + cam_from_cube[1, j] *
                 cam_from_cube[1, 3] + cam_from_cube[2, j] * cam_from_cube[2, 3])
    r2h = e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + half * half
    for k in range(ids.shape[0]):
        if ids[k] >= 0 and quality[k] != merged:
            best = -2.0
            for s in range(2):
                f = faces[ids[k], s]
                best = max(best, _side_cos(f[0] * e[0] + f[1] * e[1] + f[2] * e[2], r2h, half))
            if best < limit:
                return need_area, True
    return need_area, False
