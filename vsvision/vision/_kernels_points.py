"""Compiled kernel of the point tracker (numba): one spot measured in a window around each
prediction, with the window's own background and threshold. Definitions in :mod:`.points`."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels import find_regions_area  # noqa: F401 (used by .candidates)
from ._kernels_windows import sort_inplace

_JIT = {"cache": True, "nogil": True}

#: Flag bits of a measurement (column 9 of :func:`measure_points`' output).
NO_SIGNAL, TOUCHES_WINDOW, CLIPPED, SATURATED, OTHER_BLOB = 1, 2, 4, 8, 16
#: Output columns: u, v, area (px² above the half-contrast level), peak (grey levels, of the
#: input), contrast (peak over the background, grey levels), σuu, σvv, σuv (px²), flags,
#: background (grey levels), the seed's distance to the prediction (px).
N_OUT = 11


@nb.njit(**_JIT)
def _select(a, k):
    """The ``k``-th smallest of ``a`` (reordered in place): Hoare's quickselect."""
    lo, hi = 0, len(a) - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return a[k]


@nb.njit(**_JIT)
def _measure_one(image, pu, pv, hw, hh, sign, seed_r, ref_contrast, min_contrast, noise_sigma,
                 sat, out, k, mark, stack, ringbuf, attempts=4):
    """:func:`_measure_spot` with the ring's 20 % quantile as background and half the contrast
    as level; if the spot's region then runs out of its window, again with the 80 % quantile (a
    spot on the brighter side of a step, e.g. an LED at the cube's silhouette against a lit
    wall), then at 75 % and 90 % of the contrast (a spot on a thin bright line, e.g. a lit side
    seen edge-on or a window's frame behind the cube's edge; its weights then count from
    ``2·level - peak``, above the line), up to ``attempts`` of them. The first measurement that
    stays in its window is kept."""
    keep = ringbuf[-N_OUT:]                 # scratch: the first attempt's measurement
    for attempt in range(attempts):
        q = 0.8 if attempt == 1 else 0.2
        frac = 0.75 if attempt == 2 else (0.9 if attempt == 3 else 0.5)
        _measure_spot(image, pu, pv, hw, hh, sign, seed_r, ref_contrast, min_contrast,
                      noise_sigma, sat, out, k, mark, stack, q, frac, ringbuf[:-N_OUT])
        f = out[k, 8]
        if attempt == 0:
            keep[:] = out[k]
        if np.isfinite(out[k, 0]) and not (int(f) & TOUCHES_WINDOW):
            return
        if attempt == 0 and not (np.isfinite(f) and (int(f) & TOUCHES_WINDOW)):
            return                                  # no spot at all: no retry
    out[k] = keep


@nb.njit(**_JIT)
def _measure_spot(image, pu, pv, hw, hh, sign, seed_r, ref_contrast, min_contrast,
                  noise_sigma, sat, out, k, mark, stack, bg_q, frac, ringbuf):
    """Measure the spot nearest ``(pu, pv)`` in the window of half-sizes ``hw``, ``hh``.

    The signed intensity is ``sign·I`` (bright spots: +1, dark: -1). The background is the
    ``bg_q`` quantile of the window's outer ring (0.2: a spot next to a bright edge keeps its
    dark surround's level); the seed is found as the comments below say; the spot is the
    8-connected region above ``frac`` of the seed's contrast, grown by two pixels over its skirt
    (pixels below that level, never into another region above it); its centroid and second
    moments are weighted by the excess over the background above ``4·noise_sigma``.
    """
    h, w = image.shape
    for j in range(N_OUT):
        out[k, j] = np.nan
    flags = 0
    cu = int(np.floor(pu + 0.5))
    cv = int(np.floor(pv + 0.5))
    x0, x1 = max(cu - hw, 0), min(cu + hw + 1, w)
    y0, y1 = max(cv - hh, 0), min(cv + hh + 1, h)
    if x0 != cu - hw or x1 != cu + hw + 1 or y0 != cv - hh or y1 != cv + hh + 1:
        flags |= CLIPPED
    ww, wh = x1 - x0, y1 - y0
    if ww < 3 or wh < 3:
        out[k, 8] = NO_SIGNAL | CLIPPED
        return
    # background: 20 % quantile of the ring
    nr = 2 * (ww + wh) - 4
    ring = ringbuf[:nr]
    i = 0
    for x in range(x0, x1):
        ring[i] = sign * np.float64(image[y0, x])
        ring[i + 1] = sign * np.float64(image[y1 - 1, x])
        i += 2
    for y in range(y0 + 1, y1 - 1):
        ring[i] = sign * np.float64(image[y, x0])
        ring[i + 1] = sign * np.float64(image[y, x1 - 1])
        i += 2
    kq = int(bg_q * (nr - 1))
    bg = _select(ring, kq)
    # seed: the pixel nearest the prediction (within seed_r) above the seed level — half the
    # point's reference contrast, or half the brightest contrast in reach without one — then
    # climbed to its spot's brightest pixel
    r2 = seed_r * seed_r
    if ref_contrast > 0:
        t_seed = bg + max(min_contrast, 0.5 * ref_contrast)
    else:
        best = -np.inf
        for y in range(y0, y1):
            dy = y - pv
            if dy * dy > r2:
                continue
            for x in range(x0, x1):
                dx = x - pu
                if dx * dx + dy * dy <= r2:
                    val = sign * np.float64(image[y, x])
                    if val > best:
                        best = val
        t_seed = bg + max(min_contrast, 0.5 * (best - bg))
    sx, sy = -1, -1
    dbest = np.inf
    for y in range(y0, y1):
        dy = y - pv
        if dy * dy > r2:
            continue
        for x in range(x0, x1):
            dx = x - pu
            d2 = dx * dx + dy * dy
            if d2 <= r2 and d2 < dbest and sign * np.float64(image[y, x]) > t_seed:
                dbest, sx, sy = d2, x, y
    if sx < 0:
        out[k, 8] = flags | NO_SIGNAL
        return
    while True:                                   # climb to the local maximum
        cur = sign * np.float64(image[sy, sx])
        nx_, ny_ = sx, sy
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                yy, xx = sy + dy, sx + dx
                if y0 <= yy < y1 and x0 <= xx < x1:
                    val = sign * np.float64(image[yy, xx])
                    if val > cur:
                        cur, nx_, ny_ = val, xx, yy
        if nx_ == sx and ny_ == sy:
            break
        sx, sy = nx_, ny_
    best = sign * np.float64(image[sy, sx])
    if best - bg < min_contrast:
        out[k, 8] = flags | NO_SIGNAL
        return
    contrast = best - bg
    level = bg + frac * contrast
    # region above the level: flood fill from the seed (mark 1); other regions: mark 3
    mark[:wh, :ww] = 0
    n = 0
    stack[0, 0], stack[0, 1] = sy - y0, sx - x0
    mark[sy - y0, sx - x0] = 1
    top = 1
    touches = False
    bx0, bx1, by0, by1 = sx - x0, sx - x0, sy - y0, sy - y0
    while top > 0:
        top -= 1
        yy, xx = stack[top, 0], stack[top, 1]
        n += 1
        bx0, bx1 = min(bx0, xx), max(bx1, xx)
        by0, by1 = min(by0, yy), max(by1, yy)
        if (yy == 0 and y0 > 0) or (xx == 0 and x0 > 0) or (yy == wh - 1 and y1 < h) or \
                (xx == ww - 1 and x1 < w):
            touches = True                        # (the image's own edge is no window edge)
        for dy in range(-1, 2):
            ny = yy + dy
            if ny < 0 or ny >= wh:
                continue
            for dx in range(-1, 2):
                nx = xx + dx
                if nx < 0 or nx >= ww or mark[ny, nx] != 0:
                    continue
                if sign * np.float64(image[y0 + ny, x0 + nx]) > level:
                    mark[ny, nx] = 1
                    stack[top, 0], stack[top, 1] = ny, nx
                    top += 1
    if touches:
        flags |= TOUCHES_WINDOW
    # the work below is confined to the region's box grown by 3 px
    gx0, gx1 = max(bx0 - 3, 0), min(bx1 + 4, ww)
    gy0, gy1 = max(by0 - 3, 0), min(by1 + 4, wh)
    other = False
    for y in range(gy0, gy1):
        for x in range(gx0, gx1):
            if mark[y, x] == 0 and sign * np.float64(image[y0 + y, x0 + x]) > level:
                mark[y, x] = 3
                other = True
    if other:
        flags |= OTHER_BLOB
    # skirt: grow twice over pixels below the level (mark 2)
    for g in range(2):
        for y in range(gy0 + 1, gy1 - 1):
            for x in range(gx0 + 1, gx1 - 1):
                if mark[y, x] != 0:
                    continue
                grow = False
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        m = mark[y + dy, x + dx]
                        if m == 1 or (g == 1 and m == 2):
                            grow = True
                if grow:
                    mark[y, x] = 4
        for y in range(gy0, gy1):
            for x in range(gx0, gx1):
                if mark[y, x] == 4:
                    mark[y, x] = 2
    floor = 4.0 * noise_sigma
    if frac > 0.5:                                  # weights above whatever the spot sits on
        floor = max(floor, 2.0 * level - best - bg)
    sw = su = sv = suu = svv = suv = 0.0
    peak_raw = image[sy, sx]
    for y in range(gy0, gy1):
        for x in range(gx0, gx1):
            m = mark[y, x]
            if m == 1 or m == 2:
                e = sign * np.float64(image[y0 + y, x0 + x]) - bg
                if e > floor:
                    sw += e
                    su += e * x
                    sv += e * y
                    suu += e * x * x
                    svv += e * y * y
                    suv += e * x * y
    if sw <= 0:
        out[k, 8] = flags | NO_SIGNAL
        return
    mu, mv = su / sw, sv / sw
    if sign > 0 and np.float64(peak_raw) >= sat:
        flags |= SATURATED
    if sign < 0 and np.float64(peak_raw) <= 0.0:
        flags |= SATURATED
    out[k, 0] = x0 + mu
    out[k, 1] = y0 + mv
    out[k, 2] = n
    out[k, 3] = np.float64(peak_raw)
    out[k, 4] = contrast
    out[k, 5] = suu / sw - mu * mu
    out[k, 6] = svv / sw - mv * mv
    out[k, 7] = suv / sw - mu * mv
    out[k, 8] = flags
    out[k, 9] = sign * bg
    out[k, 10] = np.sqrt((sx - pu) ** 2 + (sy - pv) ** 2)


@nb.njit(**_JIT)
def measure_points(image, pred, half, sign, seed_r, ref_contrast, min_contrast, noise_sigma, sat,
                   attempts=4):
    """Measure one spot per prediction.

    Parameters
    ----------
    image : (H, W) grey array.
    pred : (M, 2) predicted positions, px (NaN rows are skipped: flag NO_SIGNAL).
    half : (M, 2) int window half-sizes (x, y), px.
    sign : (M,) +1.0 for bright spots, -1.0 for dark ones.
    seed_r : (M,) search radius of each spot's seed around its prediction, px.
    ref_contrast : (M,) each spot's expected contrast, grey levels (0: unknown).
    attempts : how many of :func:`_measure_one`'s measurements may be tried (1–4).
    min_contrast, noise_sigma, sat : grey levels.

    Returns
    -------
    (M, N_OUT) float array (columns as :data:`N_OUT` describes).
    """
    m = len(pred)
    out = np.empty((m, N_OUT))
    hmax = 3
    wmax = 3
    for k in range(m):
        hmax = max(hmax, 2 * half[k, 1] + 1)
        wmax = max(wmax, 2 * half[k, 0] + 1)
    mark = np.empty((hmax, wmax), np.int8)
    stack = np.empty((hmax * wmax, 2), np.int64)
    ringbuf = np.empty(2 * (hmax + wmax) + N_OUT)
    for k in range(m):
        if not (np.isfinite(pred[k, 0]) and np.isfinite(pred[k, 1])):
            for j in range(N_OUT):
                out[k, j] = np.nan
            out[k, 8] = NO_SIGNAL
            continue
        _measure_one(image, pred[k, 0], pred[k, 1], half[k, 0], half[k, 1], sign[k],
                     seed_r[k], ref_contrast[k], min_contrast, noise_sigma, sat, out, k,
                     mark, stack, ringbuf, attempts)
    return out


# Quality codes (as in :mod:`.detect`).
_OK, _MERGED, _BORDER, _SATURATED, _MISSING, _OCCLUDED, _BLURRED = 0, 1, 2, 3, 4, 5, 6
#: Order of the settings vector of :func:`track_points` (:class:`.points.PointTrackerParams`).
PARAM_NAMES = ("search_px", "max_speed_px", "max_area_factor", "occluded_fraction",
               "blur_factor", "min_contrast", "noise_sigma", "saturation", "coherence",
               "fit_tol_px")


@nb.njit(**_JIT)
def _elong(suu, svv, suv):
    tr = suu + svv
    disc = np.sqrt((suu - svv) ** 2 + 4 * suv * suv)
    return np.sqrt(max(tr + disc, 0.0) / max(tr - disc, 1e-9))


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
        ax = ay = bx = by = 0.0
        for i in range(n):
            if keep[i]:
                ax += prev[i, 0]
                ay += prev[i, 1]
                bx += uv[i, 0]
                by += uv[i, 1]
        ax /= nk
        ay /= nk
        bx /= nk
        by /= nk
        # least-squares similarity z = conj(a)·b / |a|² on centred coordinates
        zr = zi = den = 0.0
        sp = np.empty(nk)
        j = 0
        for i in range(n):
            if keep[i]:
                pa, pb = prev[i, 0] - ax, prev[i, 1] - ay
                qa, qb = uv[i, 0] - bx, uv[i, 1] - by
                zr += pa * qa + pb * qb
                zi += pa * qb - pb * qa
                den += pa * pa + pb * pb
                sp[j] = np.sqrt(pa * pa + pb * pb)
                j += 1
        den = max(den, 1e-12)
        zr /= den
        zi /= den
        sort_inplace(sp)
        spacing = sp[nk // 2] if nk % 2 else 0.5 * (sp[nk // 2 - 1] + sp[nk // 2])
        tol = max(fit_tol + 1.0, coherence * spacing)
        worst, wres = -1, -1.0
        for i in range(n):
            if keep[i]:
                pa, pb = prev[i, 0] - ax, prev[i, 1] - ay
                fx = pa * zr - pb * zi + bx
                fy = pa * zi + pb * zr + by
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


@nb.njit(**_JIT)
def track_points(image, pred, prev, vel, vel_known, from_model, lost_age, ref_area,
                 ref_contrast, ref_elong, sign, prm):
    """One image of point tracking: measure each predicted point, accept or reject it, and
    grade it (:meth:`.points.PointTracker.step` describes the rules).

    Returns
    -------
    m : (N, N_OUT) the raw measurements.
    found : (N,) bool, a spot reported for the point (its own or a merged one).
    good : (N,) bool, the point's own spot, accepted.
    quality : (N,) int8 codes.
    suspicious : bool, some innovation is large (the caller checks the geometry).
    """
    n = len(pred)
    search, vmax, area_f, occl_f, blur_f = prm[0], prm[1], prm[2], prm[3], prm[4]
    min_c, sigma, sat, coh, ftol = prm[5], prm[6], prm[7], prm[8], prm[9]
    h, w = image.shape
    seed_r = np.empty(n)
    r_px = np.empty(n)
    half = np.empty((n, 2), np.int64)
    hmax = wmax = 3
    for i in range(n):
        a = ref_area[i] if np.isfinite(ref_area[i]) else 12.0
        r_px[i] = np.sqrt(a / np.pi)
        speed = np.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2)
        seed_r[i] = search + 0.5 * speed + 0.5 * r_px[i] + (2.0 if from_model[i] else 0.0) \
            + 2.0 * min(lost_age[i], 3) + (0.0 if vel_known[i] else vmax)
        hw = int(np.ceil(r_px[i] + seed_r[i] + 2))         # the spot, and a ring beyond
        half[i, 0] = hw
        half[i, 1] = hw
        hmax = max(hmax, 2 * hw + 1)
        wmax = max(wmax, 2 * hw + 1)
    m = np.empty((n, N_OUT))
    mark = np.empty((hmax, wmax), np.int8)
    stack = np.empty((hmax * wmax, 2), np.int64)
    ringbuf = np.empty(2 * (hmax + wmax) + N_OUT)
    has = np.zeros(n, np.bool_)
    for i in range(n):
        has[i] = np.isfinite(pred[i, 0]) and np.isfinite(pred[i, 1])
        if not has[i]:
            for j in range(N_OUT):
                m[i, j] = np.nan
            m[i, 8] = NO_SIGNAL
            continue
        rc = ref_contrast[i] if np.isfinite(ref_contrast[i]) else 0.0
        _measure_one(image, pred[i, 0], pred[i, 1], half[i, 0], half[i, 1], sign[i],
                     seed_r[i], rc, min_c, sigma, sat, m, i, mark, stack, ringbuf)
    found = np.zeros(n, np.bool_)
    big = np.zeros(n, np.bool_)
    merged = np.zeros(n, np.bool_)
    d = np.full(n, np.inf)
    ref = np.empty(n)
    suspicious = False
    for i in range(n):
        if not has[i] or not np.isfinite(m[i, 0]):
            continue
        d[i] = np.sqrt((m[i, 0] - pred[i, 0]) ** 2 + (m[i, 1] - pred[i, 1]) ** 2)
        if d[i] > seed_r[i] + r_px[i]:
            continue                                    # a jump: not this point
        found[i] = True
        if d[i] > 0.5 * seed_r[i] or from_model[i] or lost_age[i] > 0:
            suspicious = True
        ref[i] = ref_area[i] if np.isfinite(ref_area[i]) else m[i, 2]
        touches = (int(m[i, 8]) & TOUCHES_WINDOW) > 0
        big[i] = m[i, 2] > area_f * ref[i] or touches
    for i in range(n):
        if not big[i]:
            continue
        touches = (int(m[i, 8]) & TOUCHES_WINDOW) > 0
        rad = np.sqrt(m[i, 2] / np.pi) + 1.0
        for j in range(n):
            if j != i and has[j] and not touches and \
                    (pred[j, 0] - m[i, 0]) ** 2 + (pred[j, 1] - m[i, 1]) ** 2 <= rad * rad:
                merged[i] = True
        if not merged[i]:
            found[i] = False                            # merged with clutter: missing
    for i in range(n):                                  # two points on one spot
        if not found[i] or merged[i]:
            continue
        for j in range(i + 1, n):
            if found[j] and not merged[j] and \
                    (m[i, 0] - m[j, 0]) ** 2 + (m[i, 1] - m[j, 1]) ** 2 < 1.0:
                if d[j] > d[i]:
                    found[j] = False
                else:
                    found[i] = False
    good = np.zeros(n, np.bool_)
    for i in range(n):
        good[i] = found[i] and not merged[i]
    _coherent(prev, m[:, :2], good, coh, ftol)
    quality = np.full(n, _MISSING, np.int8)
    for i in range(n):
        if merged[i]:
            quality[i] = _MERGED
            continue
        if not good[i]:
            found[i] = False
            continue
        f = int(m[i, 8])
        el = _elong(m[i, 5], m[i, 6], m[i, 7])
        edge = min(m[i, 0] + 0.5, m[i, 1] + 0.5, w - 0.5 - m[i, 0], h - 0.5 - m[i, 1])
        at_edge = (f & CLIPPED) and edge < r_px[i] + 1.5
        if m[i, 2] < occl_f * ref[i] and at_edge:
            good[i] = False                             # leaving the image: missing
            found[i] = False
            continue
        if m[i, 2] < occl_f * ref[i]:
            quality[i] = _OCCLUDED
        elif f & SATURATED:
            quality[i] = _SATURATED
        elif el > blur_f * ref_elong[i]:
            quality[i] = _BLURRED
        elif at_edge:
            quality[i] = _BORDER
        else:
            quality[i] = _OK
    return m, found, good, quality, suspicious


@nb.njit(**_JIT)
def update_tracks(m, good, quality, pred, uv, vel, vel_known, from_model, lost_age,
                  ref_area, ref_contrast, ref_elong, gain, coast_frames, nxt, h, w):
    """The tracks after one image (in place): accepted positions, velocities, reference
    appearance (from ``ok`` measurements only), coasting of points just lost; ``nxt`` (N, 2)
    gets the next image's predictions (position + velocity; NaN where the centre leaves an
    ``h`` × ``w`` image). Returns whether some point lacks a measurement of its own now while
    two or more have one (the caller then predicts it from the others' geometry)."""
    n = len(good)
    for i in range(n):
        has = np.isfinite(pred[i, 0])
        if good[i]:
            px = uv[i, 0] if np.isfinite(uv[i, 0]) else pred[i, 0]
            py = uv[i, 1] if np.isfinite(uv[i, 1]) else pred[i, 1]
            sx, sy = m[i, 0] - px, m[i, 1] - py
            if np.isfinite(sx) and not from_model[i]:
                if vel_known[i]:
                    vel[i, 0] = gain * sx + (1 - gain) * vel[i, 0]
                    vel[i, 1] = gain * sy + (1 - gain) * vel[i, 1]
                else:
                    vel[i, 0], vel[i, 1] = sx, sy
                vel_known[i] = True
            if quality[i] == _OK:
                if np.isfinite(ref_area[i]):
                    ref_area[i] = 0.8 * ref_area[i] + 0.2 * m[i, 2]
                else:
                    ref_area[i] = m[i, 2]
                if np.isfinite(ref_contrast[i]):
                    ref_contrast[i] = 0.8 * ref_contrast[i] + 0.2 * m[i, 4]
                else:
                    ref_contrast[i] = m[i, 4]
                ref_elong[i] = 0.8 * ref_elong[i] + 0.2 * max(
                    _elong(m[i, 5], m[i, 6], m[i, 7]), 1.0)
            uv[i, 0], uv[i, 1] = m[i, 0], m[i, 1]
            lost_age[i] = 0
        else:
            coast = quality[i] == _MERGED or (has and lost_age[i] < coast_frames)
            if coast:
                uv[i, 0], uv[i, 1] = pred[i, 0], pred[i, 1]
            else:
                uv[i, 0] = uv[i, 1] = np.nan
            lost_age[i] += 1
    n_real = 0
    for i in range(n):
        from_model[i] = False
        nxt[i, 0] = uv[i, 0] + vel[i, 0]
        nxt[i, 1] = uv[i, 1] + vel[i, 1]
        if np.isfinite(uv[i, 0]) and lost_age[i] == 0:
            n_real += 1
    for i in range(n):
        x, y = nxt[i, 0], nxt[i, 1]
        if x < -0.5 or y < -0.5 or x > w - 0.5 or y > h - 0.5:
            nxt[i, 0] = nxt[i, 1] = np.nan              # its centre left the image
    return n_real < n and n_real >= 2
