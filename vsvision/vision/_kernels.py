"""Compiled kernels of the vision pipeline (numba): field statistics, connected regions and
window centroids, each one pass over the pixels it needs.

The LED images are a few hundred pixels of a 131 072-pixel field; numpy spends its time in the
per-call overhead of the dozens of small array operations a detection needs, OpenCV in scanning
the whole field. These kernels do the same arithmetic in one call each (compiled on first use
and cached on disk, ``cache=True``). The public functions of :mod:`.detect` and :mod:`.track`
wrap them; their docstrings give the definitions.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}

# Quality codes (as in :mod:`.detect`).
_OK, _MERGED, _BORDER, _SATURATED, _MISSING = 0, 1, 2, 3, 4


@nb.njit(**_JIT)
def _row_maxima(image):
    """Maximum of each row ``(H,)``, in the image's type (vectorised for integer types)."""
    h, w = image.shape
    rowmax = np.empty(h, image.dtype)
    for y in range(h):
        row = image[y]
        m = row[0]
        for x in range(1, w):
            v = row[x]
            m = v if v > m else m          # this form vectorises
        rowmax[y] = m
    return rowmax


@nb.njit(**_JIT)
def _kth_hist(hist, k):
    """The ``k``-th smallest (0-based) of the values counted in ``hist``."""
    c = 0
    for i in range(len(hist)):
        c += hist[i]
        if c > k:
            return np.float64(i)
    return np.float64(len(hist) - 1)


@nb.njit(**_JIT)
def field_stats_u8(image):
    """Per-row maxima ``(H,)``, the field's maximum, background and the median absolute
    difference of horizontal neighbours, of a uint8 image, from histograms (see
    :func:`vsvision.vision.detect.auto_threshold` for the samples)."""
    h, w = image.shape
    rowmax = _row_maxima(image)
    hs = np.zeros(256, np.int64)
    ns = 0
    for y in range(0, h, 8):
        for x in range(0, w, 16):
            hs[image[y, x]] += 1
            ns += 1
    # four interleaved histograms: consecutive increments do not wait on each other
    h4 = np.zeros((4, 256), np.int64)
    nd = 0
    cw = min(w, 256)
    for y in range(4, h, 16):
        row = image[y]
        for x in range(cw - 1):
            h4[x & 3, abs(np.int64(row[x + 1]) - np.int64(row[x]))] += 1
        nd += cw - 1
    hd = np.empty(256, np.int64)
    for i in range(256):
        hd[i] = h4[0, i] + h4[1, i] + h4[2, i] + h4[3, i]
    med = _kth_hist(hd, nd // 2) if nd else 0.0
    vmax = np.float64(rowmax[0])
    for y in range(1, h):
        vmax = max(vmax, np.float64(rowmax[y]))
    return rowmax, vmax, _kth_hist(hs, ns // 2), med


@nb.njit(**_JIT)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(**_JIT)
def find_regions(image, t, rowmax):
    """Bounding boxes ``(K, 4)`` ``(x, y, w, h)`` of the 8-connected regions of pixels above
    ``t``: runs of each row linked to the overlapping runs of the row above (union-find); rows
    whose maximum is not above ``t`` are skipped without a scan."""
    h, w = image.shape
    cap = 0                        # the most runs the candidate rows can hold
    for y in range(h):
        if rowmax[y] > t:
            cap += w // 2 + 1
    rx0 = np.empty(cap, np.int64)
    rx1 = np.empty(cap, np.int64)
    ry = np.empty(cap, np.int64)
    parent = np.empty(cap, np.int64)
    n = 0
    prev_a, prev_b = 0, 0          # runs of the previous row: [prev_a, prev_b)
    prev_y = -2
    for y in range(h):
        if rowmax[y] <= t:
            continue
        a = n
        x = 0
        row = image[y]
        while x < w:
            if x % 32 == 0 and x + 32 <= w:
                # skip a block of 32 pixels at once when none is above the threshold
                m = row[x]
                for j in range(x + 1, x + 32):
                    v = row[j]
                    m = v if v > m else m
                if not m > t:
                    x += 32
                    continue
            if row[x] > t:
                x0 = x
                while x < w and row[x] > t:
                    x += 1
                rx0[n] = x0
                rx1[n] = x - 1
                ry[n] = y
                parent[n] = n
                if prev_y == y - 1:
                    for j in range(prev_a, prev_b):
                        if rx0[j] <= x and rx1[j] >= x0 - 1:
                            ri, rj = _find(parent, n), _find(parent, j)
                            if ri != rj:
                                parent[max(ri, rj)] = min(ri, rj)
                n += 1
            else:
                x += 1
        prev_a, prev_b, prev_y = a, n, y
    # One box per root, in order of first pixel (row-major).
    box_of = np.empty(n, np.int64)
    for i in range(n):
        box_of[i] = -1
    boxes = np.empty((n, 4), np.int64)
    k = 0
    for i in range(n):
        r = _find(parent, i)
        b = box_of[r]
        if b < 0:
            b = box_of[r] = k
            boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3] = rx0[i], ry[i], rx1[i], ry[i]
            k += 1
        else:
            boxes[b, 0] = min(boxes[b, 0], rx0[i])
            boxes[b, 2] = max(boxes[b, 2], rx1[i])
            boxes[b, 3] = max(boxes[b, 3], ry[i])
    out = np.empty((k, 4), np.int64)
    for i in range(k):
        out[i, 0], out[i, 1] = boxes[i, 0], boxes[i, 1]
        out[i, 2], out[i, 3] = boxes[i, 2] - boxes[i, 0] + 1, boxes[i, 3] - boxes[i, 1] + 1
    return out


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
def _sort(a):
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
    _sort(rs)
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


@nb.njit(**_JIT)
def _elongation(suu, svv, suv):
    tr = suu + svv
    disc = np.sqrt((suu - svv) ** 2 + 4 * suv ** 2)
    return np.sqrt(max(tr + disc, 0.0) / max(tr - disc, 1e-9))


@nb.njit(**_JIT)
def detect_kernel(image, rowmax, t, sigma, min_area, max_area, max_el, merge_factor,
                  margin, maxw, sat):
    """Whole-field detection after the threshold ``t`` is chosen (see
    :func:`vsvision.vision.detect.detect`): regions, one window size for all, centroids,
    classification and the order by ``v`` then ``u``. Returns ``uv (K, 2), area, peak,
    quality``."""
    h, w = image.shape
    found = find_regions(image, t, rowmax)
    boxes = np.empty_like(found)
    n = 0
    bh_max, bw_max = 0, 0
    for i in range(len(found)):
        bw, bh = found[i, 2], found[i, 3]
        if bw * bh >= min_area and bw <= maxw and bh <= maxw:
            for j in range(4):
                boxes[n, j] = found[i, j]
            n += 1
            bw_max, bh_max = max(bw_max, bw), max(bh_max, bh)
    if n == 0:
        return np.empty((0, 2)), np.empty(0), np.empty(0), np.empty(0, np.int8)
    wh = min(bh_max + 2 * margin, maxw, h)
    ww = min(bw_max + 2 * margin, maxw, w)
    origins = np.empty((n, 2), np.int64)
    edge = np.zeros(n, np.bool_)
    for i in range(n):
        x, y, bw, bh = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3]
        x0 = x + (bw - ww) // 2
        y0 = y + (bh - wh) // 2
        cx, cy = min(max(x0, 0), w - ww), min(max(y0, 0), h - wh)
        origins[i, 0], origins[i, 1] = cx, cy
        edge[i] = cx != x0 or cy != y0 or x == 0 or y == 0 or x + bw >= w or y + bh >= h
    m = measure_windows(image, origins, wh, ww, t, sigma)
    area = np.empty(n)
    for i in range(n):
        area[i] = m[i, 2]
    sorted_area = area.copy()
    _sort(sorted_area)
    med = sorted_area[n // 2]
    ok = np.zeros(n, np.bool_)
    quality = np.empty(n, np.int8)
    for i in range(n):
        el = _elongation(m[i, 5], m[i, 6], m[i, 7])
        big = n >= 3 and area[i] > merge_factor * med
        merged = (el > max_el or big) and area[i] <= 2 * max_area and area[i] >= 2 * min_area
        ok[i] = area[i] >= min_area and ((area[i] <= max_area and el <= 2 * max_el) or merged) \
            and m[i, 0] == m[i, 0]
        if merged:
            quality[i] = _MERGED
        elif edge[i]:
            quality[i] = _BORDER
        elif m[i, 3] >= sat:
            quality[i] = _SATURATED
        else:
            quality[i] = _OK
    idx = np.empty(n, np.int64)
    nk = 0
    for i in range(n):
        if ok[i]:
            idx[nk] = i
            nk += 1
    idx = idx[:nk]
    # Order by v, then u (insertion sort: a handful of blobs).
    for a in range(1, len(idx)):
        j = a
        cur = idx[a]
        while j > 0 and (m[idx[j - 1], 1] > m[cur, 1] or (m[idx[j - 1], 1] == m[cur, 1]
                                                          and m[idx[j - 1], 0] > m[cur, 0])):
            idx[j] = idx[j - 1]
            j -= 1
        idx[j] = cur
    uv = np.empty((nk, 2))
    area_k, peak_k = np.empty(nk), np.empty(nk)
    quality_k = np.empty(nk, np.int8)
    for a in range(nk):
        i = idx[a]
        uv[a, 0], uv[a, 1] = m[i, 0], m[i, 1]
        area_k[a], peak_k[a], quality_k[a] = area[i], m[i, 3], quality[i]
    return uv, area_k, peak_k, quality_k


@nb.njit(**_JIT)
def track_kernel(image, predicted, wh, ww, noise_sigma, min_contrast, max_offset, sat):
    """Window tracking (see :func:`vsvision.vision.track.track_windows`): one window per
    prediction, re-centred once on a far centroid; returns ``uv (M, 2), area, peak, quality``
    with lost LEDs NaN and ``MISSING``."""
    h, w = image.shape
    mm = predicted.shape[0]
    out = np.empty((mm, 8))
    uv = np.empty((mm, 2))
    quality = np.empty(mm, np.int8)
    cx, cy = (ww - 1) / 2, (wh - 1) / 2
    win = np.empty((wh, ww))
    scratch = np.empty((wh, ww))
    for i in range(mm):
        pu, pv = predicted[i, 0], predicted[i, 1]
        valid = np.isfinite(pu) and np.isfinite(pv)
        if not valid:
            pu = pv = 0.0
        shifted = False
        off = 0.0
        for attempt in range(2):
            wx, wy = np.int64(np.rint(pu - cx)), np.int64(np.rint(pv - cy))
            ox, oy = min(max(wx, 0), w - ww), min(max(wy, 0), h - wh)
            measure_window(image, ox, oy, wh, ww, np.nan, noise_sigma, out, i, win, scratch)
            shifted = ox != wx or oy != wy
            du, dv = abs(out[i, 0] - (ox + cx)), abs(out[i, 1] - (oy + cy))
            off = np.nan if np.isnan(du) or np.isnan(dv) else max(du, dv)
            if attempt == 0 and valid and off > max_offset and out[i, 4] >= min_contrast:
                pu, pv = out[i, 0], out[i, 1]
            else:
                break
        lost = not valid or not out[i, 4] >= min_contrast or off > max_offset + 1.5
        quality[i] = _OK
        if out[i, 3] >= sat:
            quality[i] = _SATURATED
        if shifted:
            quality[i] = _BORDER
        if lost:
            quality[i] = _MISSING
            uv[i, 0] = uv[i, 1] = np.nan
        else:
            uv[i, 0], uv[i, 1] = out[i, 0], out[i, 1]
    area, peak = np.empty(mm), np.empty(mm)
    for i in range(mm):
        area[i], peak[i] = out[i, 2], out[i, 3]
    return uv, area, peak, quality


@nb.njit(**_JIT)
def _hungarian(cost):
    """Minimum-cost assignment of the rows of ``cost`` (n, m), n <= m, to distinct columns
    (the Hungarian method with potentials, O(n²m)); returns the column of each row (n,)."""
    n, m = cost.shape
    u = np.zeros(n + 1)
    v = np.zeros(m + 1)
    p = np.zeros(m + 1, np.int64)
    way = np.zeros(m + 1, np.int64)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.empty(m + 1)
        used = np.zeros(m + 1, np.bool_)
        for j in range(m + 1):
            minv[j] = np.inf
        while True:
            used[j0] = True
            i0 = p[j0]
            delta = np.inf
            j1 = 0
            for j in range(1, m + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j] = cur
                        way[j] = j0
                    if minv[j] < delta:
                        delta = minv[j]
                        j1 = j
            for j in range(m + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0 != 0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    col_of = np.empty(n, np.int64)
    for i in range(n):
        col_of[i] = -1
    for j in range(1, m + 1):
        if p[j] != 0:
            col_of[p[j] - 1] = j - 1
    return col_of


@nb.njit(**_JIT)
def assign(predicted, uv, gate_px):
    """One-to-one gated nearest assignment (see :func:`vsvision.vision.label.assign`):
    the blob index ``(M,)`` of each prediction, -1 where none within ``gate_px``."""
    out = np.empty(predicted.shape[0], np.int64)
    rows = np.empty(predicted.shape[0], np.int64)
    cols = np.empty(uv.shape[0], np.int64)
    n = m = 0
    for i in range(predicted.shape[0]):
        out[i] = -1
        if np.isfinite(predicted[i, 0]) and np.isfinite(predicted[i, 1]):
            rows[n] = i
            n += 1
    for j in range(uv.shape[0]):
        if np.isfinite(uv[j, 0]) and np.isfinite(uv[j, 1]):
            cols[m] = j
            m += 1
    if n == 0 or m == 0:
        return out
    big = 1e12
    g2 = gate_px * gate_px
    tr = n > m
    cost = np.empty((m, n) if tr else (n, m))
    for a in range(n):
        for b in range(m):
            du = predicted[rows[a], 0] - uv[cols[b], 0]
            dv = predicted[rows[a], 1] - uv[cols[b], 1]
            d2 = du * du + dv * dv
            c = d2 if d2 <= g2 else big
            if tr:
                cost[b, a] = c
            else:
                cost[a, b] = c
    if tr:
        row_of = _hungarian(cost)
        for b in range(m):
            a = row_of[b]
            if cost[b, a] < big:
                out[rows[a]] = cols[b]
    else:
        col_of = _hungarian(cost)
        for a in range(n):
            b = col_of[a]
            if cost[a, b] < big:
                out[rows[a]] = cols[b]
    return out


@nb.njit(**_JIT)
def label_tracked(predicted, uv, usable, gate_px, expected):
    """One frame of :meth:`vsvision.vision.label.LedLabeller.update` from a prediction: the
    LED id ``(K,)`` of each blob (-1: none), the labelled positions ``(8, 2)`` (NaN: not
    seen), the number of usable blobs left unlabelled and whether an expected LED is missing."""
    k = uv.shape[0]
    ids = np.empty(k, np.int64)
    cand = np.empty(k, np.int64)
    nc = 0
    for b in range(k):
        ids[b] = -1
        if usable[b]:
            cand[nc] = b
            nc += 1
    cand = cand[:nc]
    sub = np.empty((nc, 2))
    for a in range(nc):
        sub[a, 0], sub[a, 1] = uv[cand[a], 0], uv[cand[a], 1]
    blob_of = assign(predicted, sub, gate_px)
    led_uv = np.empty((predicted.shape[0], 2))
    for led in range(predicted.shape[0]):
        led_uv[led, 0] = led_uv[led, 1] = np.nan
    for led in range(len(blob_of)):
        b = blob_of[led]
        if b >= 0:
            ids[cand[b]] = led
            led_uv[led, 0], led_uv[led, 1] = uv[cand[b], 0], uv[cand[b], 1]
    left = 0
    for b in cand:
        if ids[b] < 0:
            left += 1
    lost = False
    for led in range(len(expected)):
        if expected[led] and np.isnan(led_uv[led, 0]):
            lost = True
    return ids, led_uv, left, lost


@nb.njit(**_JIT)
def predict_next(led_uv, prev, predicted, vel, age, coast_frames):
    """Positions ``(8, 2)`` predicted for the next frame (see
    :meth:`vsvision.vision.label.LedLabeller._predict`) and the LEDs coasting ``(8,)``;
    updates the image velocities ``vel`` (8, 2) and the frames since each LED was seen ``age``
    (8,) in place."""
    n = led_uv.shape[0]
    pred = np.empty((n, 2))
    coast = np.zeros(n, np.bool_)
    for i in range(n):
        pred[i, 0] = pred[i, 1] = np.nan
        seen = not np.isnan(led_uv[i, 0])
        had = not np.isnan(predicted[i, 0])
        if seen and not np.isnan(prev[i, 0]):
            vel[i, 0], vel[i, 1] = led_uv[i, 0] - prev[i, 0], led_uv[i, 1] - prev[i, 1]
        if not seen and not had:
            vel[i, 0] = vel[i, 1] = 0.0
        age[i] = 0 if seen else age[i] + 1
        if seen:
            pred[i, 0], pred[i, 1] = led_uv[i, 0] + vel[i, 0], led_uv[i, 1] + vel[i, 1]
        elif age[i] <= coast_frames and had:
            coast[i] = True
            pred[i, 0], pred[i, 1] = predicted[i, 0] + vel[i, 0], predicted[i, 1] + vel[i, 1]
    return pred, coast
