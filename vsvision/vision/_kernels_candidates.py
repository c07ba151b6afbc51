"""Compiled candidate search of a dark, flat field (numba): the field's regions found on the
image itself, each measured in a window of its own, the spots kept ranked and one per place —
:func:`.candidates.find_candidates` on such a field in one call, without numpy's per-call cost
on a few spots' arrays."""

from __future__ import annotations

import numba as nb
import numpy as np

from . import _kernels as _k
from . import _kernels_points as _kp

_JIT = {"cache": True, "nogil": True}

#: Output columns of :func:`flat_candidates`: u, v (px), area (px²), peak, contrast (grey
#: levels), elongation, background (grey levels), saturated, clipped (0 or 1).
N_COLS = 9


@nb.njit(**_JIT)
def flat_candidates(image, t, rowmax, med, min_area, max_area, min_fill, min_contrast,
                    max_candidates, noise_sigma, sat, attempts, by_peak):
    """The bright candidate spots of a dark, flat field, or none if it is not one.

    Parameters
    ----------
    image : (H, W) grey array.
    t, rowmax, med, min_area, max_area, min_fill, min_contrast, max_candidates : as
        :func:`._kernels.flat_regions` takes them (``t``: the field's median plus the level).
    noise_sigma, sat, attempts : as :func:`._kernels_points.measure_points` takes them.
    by_peak : rank by peak (else by contrast).

    Returns
    -------
    (whether the field is flat, (K, :data:`N_COLS`) the candidates ranked, the first of any
    two within a pixel of each other kept, at most ``max_candidates``).
    """
    st, flat = _k.flat_regions(image, t, rowmax, med, min_area, max_area, min_fill,
                               min_contrast, max_candidates)
    if not flat:
        return False, np.empty((0, N_COLS))
    k = st.shape[0]
    # each region's box centre seeds its measurement, searched over the whole box
    pred = np.empty((k, 2))
    half = np.empty((k, 2), np.int64)
    seed_r = np.empty(k)
    for i in range(k):
        w, h = st[i, 2], st[i, 3]
        pred[i, 0] = st[i, 0] + (w - 1) / 2.0
        pred[i, 1] = st[i, 1] + (h - 1) / 2.0
        m = max(w, h)
        half[i, 0] = m // 2 + 4
        half[i, 1] = m // 2 + 4
        seed_r[i] = m / 2.0 + 0.5
    out = _kp.measure_points(image, pred, half, np.ones(k), seed_r, np.zeros(k), min_contrast,
                             noise_sigma, sat, attempts)
    # a spot is whole: its region must fit its window and its size
    ok = np.empty(k, np.int64)
    n = 0
    for i in range(k):
        f = out[i, 8]
        touches = np.isfinite(f) and (int(f) & _kp.TOUCHES_WINDOW) != 0
        if np.isfinite(out[i, 0]) and not touches and out[i, 2] <= max_area:
            ok[n] = i
            n += 1
    ok = ok[:n]
    key = np.empty(n)
    for j in range(n):
        v = out[ok[j], 3] if by_peak else out[ok[j], 4]
        key[j] = -v if np.isfinite(v) else np.inf
    order = ok[np.argsort(key, kind="mergesort")]          # (stable: ties in region order)
    if n > 1:                              # one candidate per spot
        uv = np.empty((n, 2))
        for j in range(n):
            uv[j, 0], uv[j, 1] = out[order[j], 0], out[order[j], 1]
        order = order[~_k.later_duplicates(uv, 1.0)]
    order = order[:max_candidates]
    res = np.empty((len(order), N_COLS))
    for j in range(len(order)):
        i = order[j]
        f = int(out[i, 8]) if np.isfinite(out[i, 8]) else 0
        res[j, 0], res[j, 1], res[j, 2] = out[i, 0], out[i, 1], out[i, 2]
        res[j, 3], res[j, 4] = out[i, 3], out[i, 4]
        res[j, 5] = _k._elongation(out[i, 5], out[i, 6], out[i, 7])
        res[j, 6] = out[i, 9]
        res[j, 7] = 1.0 if f & _kp.SATURATED else 0.0
        res[j, 8] = 1.0 if f & _kp.CLIPPED else 0.0
    return True, res
