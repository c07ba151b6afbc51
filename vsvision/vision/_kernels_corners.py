"""Compiled kernels (numba) of a dense target's search by its four corners
(:mod:`.acquire_corners`): the candidates alike each corner quadrilateral's corners, those
inside it, and the points its homography places on their nearest candidates."""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def inside_counts(u, v, quads, alike, margin_px):
    """(M,) the candidates at ``u, v`` (K,) px inside each convex quadrilateral ``quads``
    (M, 4) (candidate indices in polygon order), or within ``margin_px`` of an edge, its
    corners not counted; ``alike`` (M, K) bool: only those."""
    m, k = quads.shape[0], len(u)
    out = np.empty(m, np.int64)
    ex, ey, length = np.empty(4), np.empty(4), np.empty(4)
    for i in range(m):
        turn = 0.0
        for j in range(4):
            p0, p1 = quads[i, j], quads[i, (j + 1) % 4]
            ex[j], ey[j] = u[p1] - u[p0], v[p1] - v[p0]
            length[j] = max(np.hypot(ex[j], ey[j]), 1e-9)
            turn += u[p0] * v[p1] - u[p1] * v[p0]
        orient = np.sign(turn)
        n_in = 0
        for c in range(k):
            if not alike[i, c]:
                continue
            inside = True
            for j in range(4):
                p0 = quads[i, j]
                cross = (ex[j] * (v[c] - v[p0]) - ey[j] * (u[c] - u[p0])) / length[j]
                if cross * orient < -margin_px:
                    inside = False
                    break
            n_in += inside
        out[i] = n_in - 4
    return out


@nb.njit(**_JIT)
def homography_places(q, hs, u, v, frac):
    """Each homography ``hs`` (M, 3, 3) (plane to image) places the target's points ``q``
    (N, 2), and each takes its nearest candidate (``u, v`` (K,) px) if it lies within
    ``frac`` of its distance to the nearest other placed point: (M, N) the candidates and
    (M,) whether every point took one of its own (all in front, all distinct)."""
    m, n, k = hs.shape[0], q.shape[0], len(u)
    near = np.full((m, n), -1, np.int64)
    ok = np.zeros(m, np.bool_)
    pu, pv = np.empty(n), np.empty(n)
    for i in range(m):
        h = hs[i]
        front = True
        for j in range(n):
            x, y = q[j, 0], q[j, 1]
            w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
            if w <= 1e-9:
                front = False
                break
            pu[j] = (h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w
            pv[j] = (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w
        if not front:
            continue
        good = True
        for j in range(n):
            dmin = np.inf
            for o in range(n):
                if o != j:
                    dmin = min(dmin, np.hypot(pu[j] - pu[o], pv[j] - pv[o]))
            best, arg = np.inf, -1
            for c in range(k):
                d = np.hypot(pu[j] - u[c], pv[j] - v[c])
                if d < best:
                    best, arg = d, c
            if best > frac * dmin:
                good = False
                break
            for o in range(j):
                if near[i, o] == arg:
                    good = False
            if not good:
                break
            near[i, j] = arg
        ok[i] = good
    return near, ok


@nb.njit(**_JIT)
def corner_alike(quads, area, app, w, area_ratio, app_ratio, mask):
    """The candidates alike the corners of each quadrilateral ``quads`` (M, 4): area (K,) px²
    within ``area_ratio`` of every corner's area over its weight ``w`` (4,), and appearance
    ``app`` (K,) within ``app_ratio`` of every corner's. Returns (M,) their counts and, with
    ``mask``, (M, K) bool which they are (else (0, K))."""
    m, k = quads.shape[0], len(area)
    counts = np.zeros(m, np.int64)
    out = np.zeros((m if mask else 0, k), np.bool_)
    for i in range(m):
        a_lo, a_hi, p_lo, p_hi = np.inf, -np.inf, np.inf, -np.inf
        for j in range(4):
            a = area[quads[i, j]] / w[j]
            p = app[quads[i, j]]
            a_lo, a_hi = min(a_lo, a), max(a_hi, a)
            p_lo, p_hi = min(p_lo, p), max(p_hi, p)
        for c in range(k):
            if area[c] * area_ratio >= a_hi and area[c] <= area_ratio * a_lo and \
                    app[c] * app_ratio >= p_hi and app[c] <= app_ratio * p_lo:
                counts[i] += 1
                if mask:
                    out[i, c] = True
    return counts, out
