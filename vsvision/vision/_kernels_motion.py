"""Compiled kernels (numba) of the tracker's motion checks: the similarity a set of points moved
by, and the points whose motion departs from the one the others share
(:mod:`._kernels_track`)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels_windows import sort_inplace

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def _similarity(prev, uv, keep):
    """The least-squares similarity from the points ``keep`` (N,) at ``prev`` (N, 2) to their
    images ``uv`` (N, 2), on centred coordinates: the centroids (ax, ay), (bx, by), and
    ``z = conj(a)·b`` as (zr, zi) with its normaliser ``den = |a|²`` (z / den maps
    ``p - a`` to ``q - b``)."""
    n = len(keep)
    nk = 0
    ax = ay = bx = by = 0.0
    for i in range(n):
        if keep[i]:
            nk += 1
            ax += prev[i, 0]
            ay += prev[i, 1]
            bx += uv[i, 0]
            by += uv[i, 1]
    ax /= max(nk, 1)
    ay /= max(nk, 1)
    bx /= max(nk, 1)
    by /= max(nk, 1)
    zr = zi = den = 0.0
    for i in range(n):
        if keep[i]:
            pa, pb = prev[i, 0] - ax, prev[i, 1] - ay
            qa, qb = uv[i, 0] - bx, uv[i, 1] - by
            zr += pa * qa + pb * qb
            zi += pa * qb - pb * qa
            den += pa * pa + pb * pb
    return ax, ay, bx, by, zr, zi, den


@nb.njit(**_JIT)
def _moved(x, y, ax, ay, bx, by, zr, zi):
    """The image of (x, y) under the similarity of :func:`_similarity` (centroids (ax, ay),
    (bx, by); ``z = (zr, zi)`` already divided by its normaliser)."""
    pa, pb = x - ax, y - ay
    return pa * zr - pb * zi + bx, pa * zi + pb * zr + by


@nb.njit(**_JIT)
def affine3(q, uv, keep, out):
    """The images ``out`` (N, 2) of points ``q`` (N, 2) (NaN rows give NaN) under the affine
    map that takes the three points ``keep`` (N,) bool to ``uv`` (N, 2), through each
    point's barycentric coordinates in their triangle; False (``out`` untouched) when they
    are (nearly) on a line. The three-point case of :func:`vsvision.geometry.plane_image`,
    compiled."""
    k = np.empty(3, np.int64)
    j = 0
    for i in range(len(keep)):
        if keep[i]:
            if j < 3:
                k[j] = i
            j += 1
    if j != 3:
        return False
    e1x, e1y = q[k[1], 0] - q[k[0], 0], q[k[1], 1] - q[k[0], 1]
    e2x, e2y = q[k[2], 0] - q[k[0], 0], q[k[2], 1] - q[k[0], 1]
    det = e1x * e2y - e1y * e2x
    if not abs(det) > 1e-12 * np.sqrt((e1x * e1x + e1y * e1y) * (e2x * e2x + e2y * e2y)):
        return False
    for i in range(len(q)):
        dx, dy = q[i, 0] - q[k[0], 0], q[i, 1] - q[k[0], 1]
        b1 = (dx * e2y - dy * e2x) / det
        b2 = (e1x * dy - e1y * dx) / det
        for c in range(2):
            out[i, c] = uv[k[0], c] + b1 * (uv[k[1], c] - uv[k[0], c]) + \
                b2 * (uv[k[2], c] - uv[k[0], c])
    return True


@nb.njit(**_JIT)
def _spacing(prev, keep, ax, ay):
    """The median distance of the points ``keep`` (N,) at ``prev`` (N, 2) px from their
    centroid (ax, ay), px (one or more kept)."""
    nk = 0
    for i in range(len(keep)):
        nk += keep[i]
    sp = np.empty(nk)
    j = 0
    for i in range(len(keep)):
        if keep[i]:
            sp[j] = np.sqrt((prev[i, 0] - ax) ** 2 + (prev[i, 1] - ay) ** 2)
            j += 1
    sort_inplace(sp)
    return sp[nk // 2] if nk % 2 else 0.5 * (sp[nk // 2 - 1] + sp[nk // 2])


@nb.njit(**_JIT)
def _coherent(prev, uv, ok, coherence, fit_tol):
    """Drop, worst first, the points whose motion from ``prev`` departs from the similarity
    the others moved by (see :meth:`.points.PointTracker._coherent`); in place on ``ok``."""
    n = len(ok)
    k = np.zeros(n, np.bool_)
    for i in range(n):
        k[i] = ok[i] and np.isfinite(prev[i, 0])
    keep = k.copy()
    nk0 = 0
    for i in range(n):
        nk0 += k[i]
    while True:
        nk = 0
        for i in range(n):
            nk += keep[i]
        if nk < 3:
            break
        ax, ay, bx, by, zr, zi, den = _similarity(prev, uv, keep)
        den = max(den, 1e-12)
        zr /= den
        zi /= den
        tol = max(fit_tol + 1.0, coherence * _spacing(prev, keep, ax, ay))
        worst, wres = -1, -1.0
        for i in range(n):
            if keep[i]:
                fx, fy = _moved(prev[i, 0], prev[i, 1], ax, ay, bx, by, zr, zi)
                r = np.sqrt((fx - uv[i, 0]) ** 2 + (fy - uv[i, 1]) ** 2)
                if r > wres:
                    worst, wres = i, r
        if wres <= tol:
            break
        keep[worst] = False
    nk = 0
    for i in range(n):
        nk += keep[i]
    for i in range(n):
        if k[i]:
            ok[i] = keep[i] if (nk >= 3 or nk0 < 3) else False


#: A spot smaller than half its point's reference (``occluded``) stands only if its motion
#: departs from the similarity the others moved by (three or more, fitted without it) by at
#: most this fraction of their spacing: a part of something else near a point that jumped
#: (the point's own spot beyond its search) takes its track off otherwise.
SMALL_COHERENCE = 0.1


@nb.njit(**_JIT)
def _small_coherent(prev, uv, ok, small, fit_tol):
    """Drop the points ``small`` (N,) bool (spots under half their reference area) whose
    motion from ``prev`` departs from the similarity of the other ``ok`` points by more than
    :data:`SMALL_COHERENCE` of their spacing (``fit_tol`` + 1 px at least); in place on
    ``ok``."""
    n = len(ok)
    for i in range(n):
        if not (ok[i] and small[i] and np.isfinite(prev[i, 0])):
            continue
        keep = np.zeros(n, np.bool_)
        nk = 0
        for j in range(n):
            keep[j] = j != i and ok[j] and np.isfinite(prev[j, 0])
            nk += keep[j]
        if nk < 3:
            continue
        ax, ay, bx, by, zr, zi, den = _similarity(prev, uv, keep)
        den = max(den, 1e-12)
        fx, fy = _moved(prev[i, 0], prev[i, 1], ax, ay, bx, by, zr / den, zi / den)
        if np.sqrt((fx - uv[i, 0]) ** 2 + (fy - uv[i, 1]) ** 2) > \
                max(fit_tol + 1.0, SMALL_COHERENCE * _spacing(prev, keep, ax, ay)):
            ok[i] = False
