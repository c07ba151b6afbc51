"""Compiled geometry of a spot cut by the image's edge (numba): the centre of a disc from the
centroid of its part inside the image. Used by the point tracker (:mod:`._kernels_track`,
:meth:`.points.PointTracker.start`)."""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def uncut(s, r):
    """The distance ``d`` (px) inside the image's edge of the centre of a disc of radius ``r``
    whose part inside the image has its centroid ``s`` (px) inside the edge: the root of
    ``d + x̄(d) = s``, ``x̄(d) = (2/3)(r² - d²)^{3/2} / A(d)`` the centroid of the part of
    the disc beyond a chord at ``d`` (from the centre), ``A(d)`` its area (bisection;
    ``s`` itself for a disc not cut, ``s ≥ r``)."""
    if s >= r or r <= 0.0:
        return s
    if s <= 0.0:
        return -r
    lo, hi = -r, r
    for _ in range(40):
        d = 0.5 * (lo + hi)
        c = r * r - d * d
        area = 0.5 * np.pi * r * r + d * np.sqrt(c) + r * r * np.arcsin(d / r)
        if d + (2.0 / 3.0) * c * np.sqrt(c) / area > s:
            hi = d
        else:
            lo = d
    return 0.5 * (lo + hi)


@nb.njit(**_JIT)
def edge_distance(m, i, w, h):
    """How far (px) the point ``m[i, :2]`` lies inside the nearest edge of a ``w`` × ``h``
    image (its pixels' outer border, half a pixel beyond the outer pixels' centres)."""
    return min(m[i, 0] + 0.5, m[i, 1] + 0.5, w - 0.5 - m[i, 0], h - 0.5 - m[i, 1])


@nb.njit(**_JIT)
def uncut_centre(m, i, r, w, h):
    """A spot cut by the image's edge (``m[i]``, its centroid that of its part inside the
    image, an image of ``w`` × ``h`` px): its centre as that of a disc of radius ``r`` px
    (:func:`uncut` across each edge it is cut by, in place); whether it was cut."""
    cut = False
    for c, size in ((0, w), (1, h)):
        lo = m[i, c] + 0.5                          # inside the low edge (-0.5 px)
        hi = size - 0.5 - m[i, c]                   # inside the high edge
        if lo < r:
            m[i, c] = uncut(lo, r) - 0.5
            cut = True
        elif hi < r:
            m[i, c] = size - 0.5 - uncut(hi, r)
            cut = True
    return cut


@nb.njit(**_JIT)
def uncut_spots(uv, area, clipped, ok, h, w):
    """(N,) bool: the spots measured when tracks start (centroids ``uv`` (N, 2) px, areas
    (N,) px², windows ``clipped`` by the image's edge, ``ok`` measured) that the image's edge
    cuts, each placed (in place on ``uv``) at the centre of the disc of the whole spots' median
    area whose part in the ``h`` × ``w`` image has its centroid (:func:`uncut_centre`). Such a
    spot's area and shape are no reference: a point seen first as a sliver at the edge would
    be taken for clutter once in view."""
    n = uv.shape[0]
    cut = np.zeros(n, np.bool_)
    whole = np.empty(n)
    k = 0
    for i in range(n):
        if ok[i] and not clipped[i]:
            whole[k] = area[i]
            k += 1
    if k == 0:
        return cut
    med = np.median(whole[:k])
    r = np.sqrt(med / np.pi)
    for i in range(n):
        if not (ok[i] and clipped[i]) or area[i] >= med:
            continue
        if edge_distance(uv, i, w, h) < r:
            cut[i] = uncut_centre(uv, i, r, w, h)
    return cut
