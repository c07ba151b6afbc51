"""Compiled second look of the point tracker (numba): a point missed while others are measured
is searched for again where the others' common motion since the last image puts it
(:func:`._kernels_track.track_points`; definitions in :meth:`.points.PointTracker.step`), and
the test of a spot partly merged with a blob alike."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels import _elongation
from ._kernels_motion import _moved, _similarity
from ._kernels_points import CLIPPED, N_OUT, TOUCHES_WINDOW, _measure_one

_JIT = {"cache": True, "nogil": True}


#: A spot this many times the point's reference area and this many times more elongated is
#: the point partly merged with another (a blob alike passing by).
PARTLY_MERGED_AREA = 1.5
PARTLY_MERGED_ELONG = 1.3
#: A spot found by the second look has this fraction of the point's reference area at
#: least, and this fraction of its contrast (a dot entering a shadow keeps a quarter of it).
SECOND_LOOK_MIN_FRACTION = 0.5
SECOND_LOOK_MIN_CONTRAST = 0.25


@nb.njit(**_JIT)
def _partly_merged(m, i, ref_i, ref_elong_i):
    """Whether measurement row ``m[i]`` is :data:`PARTLY_MERGED_AREA` times the reference
    area ``ref_i`` and :data:`PARTLY_MERGED_ELONG` times the reference elongation."""
    return m[i, 2] > PARTLY_MERGED_AREA * ref_i and \
        _elongation(m[i, 5], m[i, 6], m[i, 7]) > PARTLY_MERGED_ELONG * ref_elong_i


@nb.njit(**_JIT)
def _second_look(image, pred, prev, m, good, merged, found, d, ref, r_px, ref_area,
                 ref_contrast, ref_elong, sign, search, area_f, min_c, sigma, sat, mark, stack,
                 ringbuf, ref_med):
    """The second look of :func:`track_points` (in place on its arrays); whether some point
    was found by it. ``ref_med``: the points' median reference area, the reference of a
    point without one (NaN: its spot's own area)."""
    n = len(good)
    keep = np.zeros(n, np.bool_)
    nk = 0
    for i in range(n):
        keep[i] = good[i] and np.isfinite(prev[i, 0])
        nk += keep[i]
    if nk < 1 or nk == n:
        return False
    ax, ay, bx, by, zr, zi, den = _similarity(prev, m[:, :2], keep)
    if nk == 1:
        zr, zi, den = 1.0, 0.0, 1.0             # one point measured: its translation
    if den < 1e-9:
        return False
    zr /= den
    zi /= den
    h, w = image.shape
    row = np.empty((1, N_OUT))
    any_ = False
    for i in range(n):
        if good[i] or merged[i] or not np.isfinite(prev[i, 0]) or \
                not np.isfinite(pred[i, 0]):
            continue
        px, py = _moved(prev[i, 0], prev[i, 1], ax, ay, bx, by, zr, zi)
        if (px - pred[i, 0]) ** 2 + (py - pred[i, 1]) ** 2 < 1.0:
            continue                                    # where it was looked for already
        if px < -0.5 or py < -0.5 or px > w - 0.5 or py > h - 0.5:
            continue
        sr = search + 0.5 * r_px[i] + 2.0
        hw = int(np.ceil(r_px[i] + sr + 2))
        rc = ref_contrast[i] if np.isfinite(ref_contrast[i]) else 0.0
        _measure_one(image, px, py, hw, hw, sign[i], sr, rc, min_c, sigma, sat, row, 0, mark,
                     stack, ringbuf)
        if not np.isfinite(row[0, 0]) or (int(row[0, 8]) & TOUCHES_WINDOW):
            continue
        di = np.sqrt((row[0, 0] - px) ** 2 + (row[0, 1] - py) ** 2)
        ri = ref_area[i] if np.isfinite(ref_area[i]) else \
            (ref_med if np.isfinite(ref_med) else row[0, 2])
        if di > sr + r_px[i] or row[0, 2] > area_f * ri or \
                (np.isfinite(ref_area[i]) and _partly_merged(row, 0, ri, ref_elong[i])):
            continue
        # a guess's spot must look like the point: half its area at least (unless the image's
        # edge cuts it) and a quarter of its contrast (a faint bump of the clutter where a
        # motion extrapolated from points on one side of the target puts it is no dot)
        if np.isfinite(ref_area[i]) and row[0, 2] < SECOND_LOOK_MIN_FRACTION * ref_area[i] \
                and not (int(row[0, 8]) & CLIPPED):
            continue
        if np.isfinite(ref_contrast[i]) and \
                row[0, 4] < SECOND_LOOK_MIN_CONTRAST * ref_contrast[i]:
            continue
        taken = False
        for j in range(n):
            if j != i and good[j] and \
                    (row[0, 0] - m[j, 0]) ** 2 + (row[0, 1] - m[j, 1]) ** 2 < 1.0:
                taken = True
        if taken:
            continue
        m[i] = row[0]
        pred[i, 0], pred[i, 1] = px, py
        d[i] = di
        ref[i] = ri
        good[i] = found[i] = True
        any_ = True
    return any_
