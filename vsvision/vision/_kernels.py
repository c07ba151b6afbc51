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

from ._kernels_assign import assign, columns, label_tracked, predict_next  # noqa: F401 (the API)
from ._kernels_windows import measure_window, measure_windows, sort_inplace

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
    vmax = np.float64(rowmax[0])
    for y in range(1, h):
        vmax = max(vmax, np.float64(rowmax[y]))
    return rowmax, vmax, _kth_hist(hs, ns // 2), neighbour_mad_u8(image)


@nb.njit(**_JIT)
def neighbour_mad_u8(image):
    """The median absolute difference of horizontal neighbours of a uint8 image over rows
    4, 20, 36 … and their first 256 columns, from a histogram (0 without any)."""
    h, w = image.shape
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
    return _kth_hist(hd, nd // 2) if nd else 0.0


@nb.njit(**_JIT)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(**_JIT)
def find_regions_area(image, t, rowmax):
    """Bounding boxes, areas and peaks ``(K, 6)`` ``(x, y, w, h, area, peak)`` of the
    8-connected regions of pixels above ``t``: runs of each row linked to the overlapping runs
    of the row above (union-find); rows whose maximum (``rowmax`` (H,)) is not above ``t`` are
    skipped without a scan, and blocks of 32 pixels below it too. Boxes in order of their
    first pixel (row-major)."""
    h, w = image.shape
    cap = 0                        # the most runs the candidate rows can hold: one per
    for y in range(h):             # pixel above t (a vectorised count), at most w // 2 + 1
        if rowmax[y] > t:
            row = image[y]
            c = 0
            for x in range(w):
                c += row[x] > t
            cap += min(c, w // 2 + 1)
    rx0 = np.empty(cap, np.int64)
    rx1 = np.empty(cap, np.int64)
    ry = np.empty(cap, np.int64)
    rmax = np.empty(cap, np.float64)
    parent = np.empty(cap, np.int64)
    n = 0
    prev_a, prev_b = 0, 0          # runs of the previous row: [prev_a, prev_b)
    prev_y = -2
    for y in range(h):
        if rowmax[y] <= t:
            continue
        a = n
        x = 0
        jstart = prev_a
        row = image[y]
        while x < w:
            if x % 32 == 0 and x + 32 <= w:
                # skip a block of 32 pixels at once when none is above the threshold
                # (unsigned indices: no negative-index wraparound, so the loop vectorises)
                ux = np.uint64(x)
                m = row[ux]
                for j in range(np.uint64(1), np.uint64(32)):
                    v = row[ux + j]
                    m = v if v > m else m
                if not m > t:
                    x += 32
                    continue
            if row[x] > t:
                x0 = x
                pk = np.float64(row[x])
                while x < w and row[x] > t:
                    pk = max(pk, np.float64(row[x]))
                    x += 1
                rmax[n] = pk
                rx0[n] = x0
                rx1[n] = x - 1
                ry[n] = y
                parent[n] = n
                if prev_y == y - 1:
                    # the previous row's runs are sorted: skip those ending left of this one
                    while jstart < prev_b and rx1[jstart] < x0 - 1:
                        jstart += 1
                    j = jstart
                    while j < prev_b and rx0[j] <= x:
                        ri, rj = _find(parent, n), _find(parent, j)
                        if ri != rj:
                            parent[max(ri, rj)] = min(ri, rj)
                        j += 1
                n += 1
            else:
                x += 1
        prev_a, prev_b, prev_y = a, n, y
    # One box per root, in order of first pixel (row-major).
    box_of = np.empty(n, np.int64)
    for i in range(n):
        box_of[i] = -1
    boxes = np.empty((n, 6), np.int64)
    k = 0
    for i in range(n):
        r = _find(parent, i)
        b = box_of[r]
        if b < 0:
            b = box_of[r] = k
            boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3] = rx0[i], ry[i], rx1[i], ry[i]
            boxes[k, 4] = rx1[i] - rx0[i] + 1
            boxes[k, 5] = np.int64(rmax[i])
            k += 1
        else:
            boxes[b, 0] = min(boxes[b, 0], rx0[i])
            boxes[b, 2] = max(boxes[b, 2], rx1[i])
            boxes[b, 3] = max(boxes[b, 3], ry[i])
            boxes[b, 4] += rx1[i] - rx0[i] + 1
            boxes[b, 5] = max(boxes[b, 5], np.int64(rmax[i]))
    out = np.empty((k, 6), np.int64)
    for i in range(k):
        out[i, 0], out[i, 1] = boxes[i, 0], boxes[i, 1]
        out[i, 2], out[i, 3] = boxes[i, 2] - boxes[i, 0] + 1, boxes[i, 3] - boxes[i, 1] + 1
        out[i, 4] = boxes[i, 4]
        out[i, 5] = boxes[i, 5]
    return out


@nb.njit(**_JIT)
def find_regions(image, t, rowmax):
    """Bounding boxes ``(K, 4)`` ``(x, y, w, h)`` of the 8-connected regions of pixels above
    ``t`` (:func:`find_regions_area` without the areas and peaks)."""
    return find_regions_area(image, t, rowmax)[:, :4].copy()


@nb.njit(**_JIT)
def spot_like(st, min_area, max_area, min_fill, min_contrast):
    """(K,) bool: the regions ``st`` (K, 6) (:func:`find_regions_area`) of a spot's area
    (``min_area``–``max_area`` px², at least ``min_fill`` of its box), compactness (its box's
    sides within 3× + 2 px of each other) and contrast (its peak ``min_contrast`` at least)."""
    k = st.shape[0]
    ok = np.empty(k, np.bool_)
    for i in range(k):
        area = np.float64(st[i, 4])
        bw, bh = st[i, 2], st[i, 3]
        ok[i] = area >= min_area and area <= max_area and area >= min_fill * bw * bh and \
            max(bw, bh) <= 3 * min(bw, bh) + 2 and st[i, 5] >= min_contrast
    return ok


@nb.njit(**_JIT)
def flat_regions(image, t, rowmax, med, min_area, max_area, min_fill, min_contrast,
                 max_candidates):
    """The regions ``(K, 6)`` of :func:`find_regions_area` above ``t``, their peaks taken
    over ``med`` (truncated to integers), and whether they are the spots of a dark, flat
    field: at most ``max_candidates``, each :func:`spot_like`, and no two boxes closer than a
    pixel's gap (:func:`vsvision.vision.candidates._flat_regions`)."""
    st = find_regions_area(image, t, rowmax)
    k = st.shape[0]
    if k > max_candidates:
        return st, False
    for i in range(k):
        st[i, 5] = np.int64(st[i, 5] - med)
    if not spot_like(st, min_area, max_area, min_fill, min_contrast).all():
        return st, False
    for i in range(k):
        x0, y0 = st[i, 0], st[i, 1]
        x1, y1 = x0 + st[i, 2], y0 + st[i, 3]
        for j in range(i + 1, k):
            if x0 <= st[j, 0] + st[j, 2] + 1 and x1 + 1 >= st[j, 0] and \
                    y0 <= st[j, 1] + st[j, 3] + 1 and y1 + 1 >= st[j, 1]:
                return st, False
    return st, True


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
    sort_inplace(sorted_area)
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
def later_duplicates(uv, radius):
    """(K,) bool: the points of ``uv`` (K, 2) px within ``radius`` px of an earlier one."""
    k = uv.shape[0]
    dup = np.zeros(k, np.bool_)
    r2 = radius * radius
    for j in range(k):
        for i in range(j):
            du, dv = uv[j, 0] - uv[i, 0], uv[j, 1] - uv[i, 1]
            if du * du + dv * dv < r2:
                dup[j] = True
                break
    return dup
