"""Compiled window kernels of the vision pipeline (numba): the ring background, the step
background of an LED on a silhouette, and the background-subtracted centroid of one window
(or many). Definitions in :mod:`.detect`."""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def _ring_coords(wh, ww):
    """Rows and columns of a window's outer ring, clockwise from the top-left pixel."""
    n = 2 * (wh + ww) - 4
    ys = np.empty(n, np.int64)
    xs = np.empty(n, np.int64)
    i = 0
    for x in range(ww):
        ys[i], xs[i] = 0, x
        i += 1
    for y in range(1, wh):
        ys[i], xs[i] = y, ww - 1
        i += 1
    for x in range(ww - 2, -1, -1):
        ys[i], xs[i] = wh - 1, x
        i += 1
    for y in range(wh - 2, 0, -1):
        ys[i], xs[i] = y, 0
        i += 1
    return ys, xs


@nb.njit(**_JIT)
def _quantile_sorted(x, q):
    pos = q * (len(x) - 1)
    i = int(pos)
    j = min(i + 1, len(x) - 1)
    return x[i] + (pos - i) * (x[j] - x[i])


@nb.njit(**_JIT)
def sort_inplace(a):
    """Sort the 1-D array ``a`` in place (insertion sort: a window's ring, or a handful of
    areas; compiles far faster than ``np.sort``)."""
    for i in range(1, len(a)):
        v = a[i]
        j = i
        while j > 0 and a[j - 1] > v:
            a[j] = a[j - 1]
            j -= 1
        a[j] = v


@nb.njit(**_JIT)
def _step_weights(win, level, peak):
    """Centroid weights ``(wh, ww)`` of a spot lying over a straight step of the background.

    The step's line is found where the ring crosses from its low to its high level (two
    crossings); each pixel's background is the level of its side. A spot pixel covering a
    fraction ``c`` of the pixel over a background ``b`` reads ``b + c·(peak - b)``, so ``c`` is
    recovered on either side, and the weights are ``c`` over the spot's support (pixels above
    the high level, grown by one pixel). Without exactly two crossings, the weights are the
    excess over the high level.
    """
    wh, ww = win.shape
    ys, xs = _ring_coords(wh, ww)
    n = len(ys)
    r = np.empty(n)
    for i in range(n):
        r[i] = win[ys[i], xs[i]]
    rs = r.copy()
    sort_inplace(rs)
    lo_v, hi_v = _quantile_sorted(rs, 0.1), _quantile_sorted(rs, 0.9)
    mid = 0.5 * (lo_v + hi_v)
    out = np.zeros((wh, ww))
    n_high = 0
    hi_sum = 0.0
    r_sum = 0.0
    for i in range(n):
        r_sum += r[i]
        if r[i] > mid:
            n_high += 1
            hi_sum += r[i]
    t0, t1, nt = -1, -1, 0
    for i in range(n):
        if (r[i] > mid) != (r[(i + 1) % n] > mid):
            if nt == 0:
                t0 = i
            elif nt == 1:
                t1 = i
            nt += 1
    if nt != 2 or n_high == 0 or n_high == n:
        cut = hi_v + level
        for y in range(wh):
            for x in range(ww):
                out[y, x] = max(win[y, x] - cut, 0.0)
        return out
    # Support: pixels above the high level, grown to their 3×3 neighbourhood.
    cut = hi_v + level
    g2 = np.zeros((wh, ww), np.bool_)
    for y in range(wh):
        for x in range(ww):
            if win[y, x] > cut:
                for yy in range(max(y - 1, 0), min(y + 2, wh)):
                    for xx in range(max(x - 1, 0), min(x + 2, ww)):
                        g2[yy, xx] = True
    n0, n1 = (t0 + 1) % n, (t1 + 1) % n
    px0, py0 = 0.5 * (xs[t0] + xs[n0]), 0.5 * (ys[t0] + ys[n0])
    px1, py1 = 0.5 * (xs[t1] + xs[n1]), 0.5 * (ys[t1] + ys[n1])
    pos = 0
    for i in range(n):
        if r[i] > mid and (px1 - px0) * (ys[i] - py0) - (py1 - py0) * (xs[i] - px0) > 0:
            pos += 1
    hi_pos = 2 * pos > n_high
    lo_level = (r_sum - hi_sum) / (n - n_high)
    hi_level = hi_sum / n_high
    for y in range(wh):
        for x in range(ww):
            if g2[y, x]:
                side = (px1 - px0) * (y - py0) - (py1 - py0) * (x - px0)
                b = hi_level if (side > 0) == hi_pos else lo_level
                c = (win[y, x] - b) / max(peak - b, 1e-6)
                out[y, x] = min(max(c, 0.0), 1.0)
    return out


@nb.njit(**_JIT)
def measure_window(image, x0, y0, wh, ww, threshold, noise_sigma, out, k, win, scratch):
    """Background-subtracted intensity centroid of one window (see
    :func:`vsvision.vision.detect.measure_windows`); writes row ``k`` of ``out`` (K, 8):
    ``u, v, area, peak, contrast, σuu, σvv, σuv``. ``win``, ``scratch``: (wh, ww) buffers."""
    peak = -np.inf
    for y in range(wh):
        row = image[y0 + y]
        wrow = win[y]
        for x in range(ww):
            p = np.float64(row[x0 + x])
            wrow[x] = p
            peak = p if p > peak else peak
    # the outer ring: top and bottom rows, then the columns between them
    s = 0.0
    s2 = 0.0
    for x in range(ww):
        a, b = win[0, x], win[wh - 1, x]
        s += a + b
        s2 += a * a + b * b
    for y in range(1, wh - 1):
        a, b = win[y, 0], win[y, ww - 1]
        s += a + b
        s2 += a * a + b * b
    nring = 2 * (wh + ww) - 4
    bg = s / nring
    var = max(s2 / nring - bg * bg, 0.0)
    flat = np.sqrt(var) <= 2.0 * noise_sigma + 1.0
    contrast = peak - bg
    lev = bg + 0.5 * contrast if np.isnan(threshold) else threshold
    level = max(0.015 * contrast, 4.0 * noise_sigma)
    area = 0
    if flat:
        # weights: the excess over the ring's mean, where it is above the support level
        wts = scratch
        for y in range(wh):
            wrow, trow = win[y], wts[y]
            for x in range(ww):
                p = wrow[x]
                if p > lev:
                    area += 1
                d = p - bg
                trow[x] = d if d > level else 0.0
    else:
        for y in range(wh):
            for x in range(ww):
                if win[y, x] > lev:
                    area += 1
        wts = _step_weights(win, level, peak)
    m0 = m1 = m2 = m3 = m4 = m5 = 0.0
    for y in range(wh):
        trow = wts[y]
        for x in range(ww):
            wgt = trow[x]
            if wgt != 0.0:
                m0 += wgt
                m1 += wgt * x
                m2 += wgt * y
                m3 += wgt * x * x
                m4 += wgt * y * y
                m5 += wgt * x * y
    if m0 > 0:
        cu, cv = m1 / m0, m2 / m0
        out[k, 0] = x0 + cu
        out[k, 1] = y0 + cv
        out[k, 5] = m3 / m0 - cu * cu
        out[k, 6] = m4 / m0 - cv * cv
        out[k, 7] = m5 / m0 - cu * cv
    else:
        for j in (0, 1, 5, 6, 7):
            out[k, j] = np.nan
    out[k, 2] = area
    out[k, 3] = peak
    out[k, 4] = contrast


@nb.njit(**_JIT)
def measure_windows(image, origins, wh, ww, threshold, noise_sigma):
    """:func:`measure_window` over ``origins`` (K, 2) → (K, 8)."""
    k = origins.shape[0]
    out = np.empty((k, 8))
    win = np.empty((wh, ww))
    scratch = np.empty((wh, ww))
    for i in range(k):
        measure_window(image, origins[i, 0], origins[i, 1], wh, ww, threshold, noise_sigma,
                       out, i, win, scratch)
    return out
