"""Compiled spot measurement of the point tracker (numba): one spot measured in a window around
each prediction, with the window's own background and threshold. Definitions in :mod:`.points`;
the tracking step that uses it is :mod:`._kernels_track`."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels_skirt import SKIRT_BITS_MAX_WIDTH, skirt_bits, skirt_raster

_JIT = {"cache": True, "nogil": True}

#: Flag bits of a measurement (column 9 of :func:`measure_points`' output); ``COVERED`` and
#: ``PLAIN`` are set by the tracker: a disc partly covered, placed at its centre
#: (:func:`._kernels_cut.uncover`); a saturated spot that is otherwise ``ok`` (its appearance
#: a reference, as an ``ok`` one's).
NO_SIGNAL, TOUCHES_WINDOW, CLIPPED, SATURATED, OTHER_BLOB, COVERED = 1, 2, 4, 8, 16, 32
PLAIN = 64
#: ... unless it is this many times the reference area (an LED's core joined by a lamp's alike
#: as it passes: left to the merge checks, not learnt).
PLAIN_MAX_GROWTH = 1.25
#: Output columns: u, v, area (px² above the half-contrast level), peak (grey levels, of the
#: input), contrast (peak over the background, grey levels), σuu, σvv, σuv (px²), flags,
#: background (grey levels), the seed's distance to the prediction (px), the third central
#: moments μuuu, μuuv, μuvv, μvvv (px³, same weights as the second).
N_OUT = 15
#: A spot with this many pixels above its level or more has a plateau: its inner pixels at
#: this fraction of its contrast or more give the light's plane over it.
PLATEAU_AREA_PX, PLATEAU_FRACTION = 40, 0.8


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
def _brightest_within(image, pu, pv, r2, x0, x1, y0, y1, sign):
    """The largest signed grey level ``sign·I`` within ``sqrt(r2)`` px of (pu, pv), in the
    window ``[x0, x1) × [y0, y1)`` (-inf where none)."""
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
    return best


@nb.njit(**_JIT)
def _nearest_above(image, pu, pv, r2, x0, x1, y0, y1, sign, level):
    """The pixel (x, y) nearest (pu, pv), within ``sqrt(r2)`` px and the window
    ``[x0, x1) × [y0, y1)``, whose signed grey level is above ``level``; (-1, -1) if none."""
    sx, sy = -1, -1
    dbest = np.inf
    for y in range(y0, y1):
        dy = y - pv
        if dy * dy > r2:
            continue
        for x in range(x0, x1):
            dx = x - pu
            d2 = dx * dx + dy * dy
            if d2 <= r2 and d2 < dbest and sign * np.float64(image[y, x]) > level:
                dbest, sx, sy = d2, x, y
    return sx, sy


@nb.njit(**_JIT)
def _measure_spot(image, pu, pv, hw, hh, sign, seed_r, ref_contrast, min_contrast,
                  noise_sigma, sat, out, k, mark, stack, bg_q, frac, ringbuf):
    """Measure the spot nearest ``(pu, pv)`` in the window of half-sizes ``hw``, ``hh``.

    The signed intensity is ``sign·I`` (bright spots: +1, dark: -1). The background is the
    ``bg_q`` quantile of the window's outer ring (0.2: a spot next to a bright edge keeps its
    dark surround's level); the seed is found as the comments below say; the spot is the
    8-connected region above ``frac`` of the seed's contrast, grown by two pixels over its skirt
    (pixels below that level, never into another region above it); its centroid and second
    moments are weighted by the excess over the background above ``4·noise_sigma`` (the
    centroid of a spot with a plateau by that excess over the plateau's plane of light: its
    coverage). ``mark`` (≥ 2·hh+1, ≥ 2·hw+1) int8 and ``stack`` (≥ (2·hh+1)·(2·hw+3), 2)
    int64 are scratch (``stack``: the region's pixels, then its box's rows as bit masks).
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
    sx, sy = -1, -1
    if ref_contrast > 0:
        sx, sy = _nearest_above(image, pu, pv, r2, x0, x1, y0, y1, sign,
                                bg + max(min_contrast, 0.5 * ref_contrast))
    if sx < 0:
        # without a reference contrast, or with none reaching half of it (the spot in a
        # shadow, dimmer light): half the brightest contrast within reach, if that is a
        # quarter of the reference at least
        best = _brightest_within(image, pu, pv, r2, x0, x1, y0, y1, sign)
        if best - bg >= 0.25 * ref_contrast:
            sx, sy = _nearest_above(image, pu, pv, r2, x0, x1, y0, y1, sign,
                                    bg + max(min_contrast, 0.5 * (best - bg)))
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
    while n < top:                                # (a queue: stack[:n] ends as the region)
        yy, xx = stack[n, 0], stack[n, 1]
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
    # (a box narrow enough: its rows as bit masks, after the region in ``stack``: marks 1
    # and 3, then the skirt's two rings)
    bits = gx1 - gx0 <= SKIRT_BITS_MAX_WIDTH
    gh = gy1 - gy0
    rows = stack[n:n + 2 * gh]
    if bits:
        rows[:] = 0
        for q in range(n):
            rows[stack[q, 0] - gy0, 0] |= np.int64(1) << (stack[q, 1] - gx0)
    other = False
    for y in range(gy0, gy1):
        for x in range(gx0, gx1):
            if mark[y, x] == 0 and sign * np.float64(image[y0 + y, x0 + x]) > level:
                mark[y, x] = 3
                other = True
                if bits:
                    rows[y - gy0, 1] |= np.int64(1) << (x - gx0)
    if other:
        flags |= OTHER_BLOB
    # skirt: grow twice over pixels below the level (mark 2), never beside another region
    # (its own skirt) nor, on the second ring, up from the first (the rise of something else:
    # the bright edge of a plate two pixels from a dot)
    rise = 2.0 * noise_sigma + 1.0
    floor = 4.0 * noise_sigma
    if bits:
        skirt_bits(image, rows, gx0, gx1, gy0, gy1, x0, y0, sign, bg, floor, rise, other)
    else:
        skirt_raster(image, mark, gx0, gx1, gy0, gy1, x0, y0, sign, bg, floor, rise, other)
    if frac > 0.5:                                  # weights above whatever the spot sits on
        floor = max(floor, 2.0 * level - best - bg)
    # a spot with a plateau (PLATEAU_AREA_PX pixels above the level or more): the plateau's
    # light as a plane over its inner pixels (near its peak, their four neighbours in the
    # region); each pixel's excess over it is the spot's coverage, whose centroid is the centre
    # — the light varying across the spot (vignetting, a lamp's gradient) does not pull it.
    # The second moments keep the excess as weight.
    ga = gb = gc = 0.0
    xc, yc = sx - x0, sy - y0                       # the plane's origin: the seed's pixel
    if n >= PLATEAU_AREA_PX:
        s0 = s1 = s2 = s11 = s12 = s22 = t0 = t1 = t2 = t00 = 0.0
        for y in range(max(gy0, 1), min(gy1, wh - 1)):
            for x in range(max(gx0, 1), min(gx1, ww - 1)):
                if mark[y, x] != 1 or mark[y - 1, x] != 1 or mark[y + 1, x] != 1 or \
                        mark[y, x - 1] != 1 or mark[y, x + 1] != 1:
                    continue
                e = sign * np.float64(image[y0 + y, x0 + x]) - bg
                if e < PLATEAU_FRACTION * contrast:
                    continue
                dx, dy = x - xc, y - yc
                s0 += 1.0
                s1 += dx
                s2 += dy
                s11 += dx * dx
                s12 += dx * dy
                s22 += dy * dy
                t0 += e
                t00 += e * e
                t1 += e * dx
                t2 += e * dy
        if s0 >= 12:
            # normal equations of e = ga + gb·dx + gc·dy (Cramer's rule)
            det = s0 * (s11 * s22 - s12 * s12) - s1 * (s1 * s22 - s12 * s2) + \
                s2 * (s1 * s12 - s11 * s2)
            if abs(det) > 1e-9 * s0 * s11 * s22:
                ga = (t0 * (s11 * s22 - s12 * s12) - s1 * (t1 * s22 - s12 * t2) +
                      s2 * (t1 * s12 - s11 * t2)) / det
                gb = (s0 * (t1 * s22 - s12 * t2) - t0 * (s1 * s22 - s12 * s2) +
                      s2 * (s1 * t2 - t1 * s2)) / det
                gc = (s0 * (s11 * t2 - t1 * s12) - s1 * (s1 * t2 - t1 * s2) +
                      t0 * (s1 * s12 - s11 * s2)) / det
                # a plateau is flat but for the light: the plane's RMS residual within a
                # few times the noise (a blurred spot's dome, a ramp, are no plateau: the
                # plane's slope would be the spot's own profile), blended out from 2 to 4 σ
                res2 = (t00 - 2.0 * (ga * t0 + gb * t1 + gc * t2) + ga * ga * s0 +
                        gb * gb * s11 + gc * gc * s22 + 2.0 * (ga * gb * s1 + ga * gc * s2 +
                                                                gb * gc * s12)) / s0
                sig = max(noise_sigma, 0.01 * contrast, 0.5)
                use = min(max(2.0 - np.sqrt(max(res2, 0.0)) / (2.0 * sig), 0.0), 1.0)
                gb *= use
                gc *= use
                if ga <= 0.5 * contrast:
                    ga = gb = gc = 0.0
    sw = su = sv = suu = svv = suv = 0.0
    t30 = t21 = t12 = t03 = 0.0
    cw = cu_ = cv_ = 0.0
    peak_raw = image[sy, sx]
    for y in range(gy0, gy1):
        spot = rows[y - gy0, 0] | rows[gh + y - gy0, 0] | rows[gh + y - gy0, 1] if bits else 0
        for x in range(gx0, gx1):
            m = mark[y, x]
            if ((spot >> (x - gx0)) & 1) if bits else (m == 1 or m == 2):
                e = sign * np.float64(image[y0 + y, x0 + x]) - bg
                if e > floor:
                    sw += e
                    su += e * x
                    sv += e * y
                    suu += e * x * x
                    svv += e * y * y
                    suv += e * x * y
                    t30 += e * x * x * x
                    t21 += e * x * x * y
                    t12 += e * x * y * y
                    t03 += e * y * y * y
                    if ga > 0.0:                    # the coverage, for the centre
                        c = e * ga / max(ga + gb * (x - xc) + gc * (y - yc), 0.5 * ga)
                        cw += c
                        cu_ += c * x
                        cv_ += c * y
    if sw <= 0:
        out[k, 8] = flags | NO_SIGNAL
        return
    mu, mv = su / sw, sv / sw
    if sign > 0 and np.float64(peak_raw) >= sat:
        flags |= SATURATED
    if sign < 0 and np.float64(peak_raw) <= 0.0:
        flags |= SATURATED
    out[k, 0] = x0 + (cu_ / cw if ga > 0.0 else mu)
    out[k, 1] = y0 + (cv_ / cw if ga > 0.0 else mv)
    out[k, 2] = n
    out[k, 3] = np.float64(peak_raw)
    out[k, 4] = contrast
    out[k, 5] = suu / sw - mu * mu
    out[k, 6] = svv / sw - mv * mv
    out[k, 7] = suv / sw - mu * mv
    # third central moments from the raw ones (E[x³] - 3·x̄·E[x²] + 2·x̄³, and the mixed)
    euu, euv, evv = suu / sw, suv / sw, svv / sw
    out[k, 11] = t30 / sw - 3.0 * mu * euu + 2.0 * mu ** 3
    out[k, 12] = t21 / sw - 2.0 * mu * euv - mv * euu + 2.0 * mu * mu * mv
    out[k, 13] = t12 / sw - 2.0 * mv * euv - mu * evv + 2.0 * mu * mv * mv
    out[k, 14] = t03 / sw - 3.0 * mv * evv + 2.0 * mv ** 3
    out[k, 8] = flags
    out[k, 9] = sign * bg
    out[k, 10] = np.sqrt((sx - pu) ** 2 + (sy - pv) ** 2)


@nb.njit(**_JIT)
def scratch(hmax, wmax):
    """The scratch arrays of :func:`_measure_one` for windows up to ``hmax`` × ``wmax`` px:
    ``mark``, ``stack`` (a region's pixels, then its box's rows) and ``ringbuf``."""
    return (np.empty((hmax, wmax), np.int8), np.empty((hmax * wmax + 2 * hmax, 2), np.int64),
            np.empty(2 * (hmax + wmax) + N_OUT))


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
    mark, stack, ringbuf = scratch(hmax, wmax)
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

