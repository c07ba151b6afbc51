"""Compiled kernel (numba): the centre of an LED image over a structured background, in a
window of a real scene (used by :class:`vsvision.vision.cube_windows.CubeWindows`).

An LED hides what lies behind it: a pixel it covers by a fraction ``c`` reads
``b + c·(peak - b)`` over a background ``b``, ``peak`` the LED's own level (its core's plateau,
at a level the window's outer ring does not show: a window behind the LED may be brighter, and
then the LED darkens it). Where ``b`` is known, ``c`` is recovered, and the centroid of ``c`` is
the LED's centre. The background under a pixel of the LED's support (its
ellipse grown by a margin) is interpolated along the pixel's column, between the nearest pixels
outside the support above and below it and along its row: with all four ends (and the corners
they span), row + column interpolation - their bilinear overlap (Coons' patch: exact for a
background that is a sum of a function of u and one of v — a poster's stripes crossing a band);
else along whichever direction's pair of ends agrees better (a vertical silhouette, a gradient:
exact). A pixel
whose two ends disagree by more than its coverage can bear is of unknown coverage; when there
are such pixels, the LED's ellipse (its image semi-axes given) is fitted to the coverage of the
others instead (Gauss-Newton on the centre: :mod:`._kernels_led_fit`), the pixels just outside
it, known to be uncovered, included. The support then shrinks around the estimate, pass after
pass; the RMS difference between the known coverage and the ellipse's tells how much the spot
looks like an LED.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels_led_fit import _model, _residual, _without_outliers, fit_around

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def _side(line, x, y):
    """Signed distance (px) of pixel (x, y) from ``line`` (a, b, c: a·x + b·y + c, unit
    normal); 0 without a line (NaN)."""
    if np.isnan(line[0]):
        return 0.0
    return line[0] * x + line[1] * y + line[2]


@nb.njit(**_JIT)
def _ends(win, sup, y, x, vertical, line):
    """The nearest pixels outside ``sup`` before and after (y, x) along its column
    (``vertical``) or row: their indices (-1 or the line's length where none, or across
    ``line`` from the pixel unless it straddles it)."""
    wh, ww = win.shape
    n = wh if vertical else ww
    i = y if vertical else x
    s0 = _side(line, x, y)
    a = i - 1
    while a >= 0 and (sup[a, x] if vertical else sup[y, a]):
        a -= 1
    b = i + 1
    while b < n and (sup[b, x] if vertical else sup[y, b]):
        b += 1
    if abs(s0) > 0.7:
        if a >= 0 and s0 * (_side(line, x, a) if vertical else _side(line, a, y)) < 0:
            a = -1
        if b < n and s0 * (_side(line, x, b) if vertical else _side(line, b, y)) < 0:
            b = n
    return a, b


@nb.njit(**_JIT)
def _coons(win, sup, y, x, line):
    """The background at (y, x) from all four ends (the column's and the row's) and the
    corners they span: row interpolation + column interpolation - their bilinear overlap
    (Coons' patch), exact for any background that is a sum of a function of x and one of y
    (a poster's stripes crossing a band, a gradient); NaN when an end or a corner is missing
    (outside the window, under the LED, or across the silhouette)."""
    wh, ww = win.shape
    ya, yb = _ends(win, sup, y, x, True, line)
    xa, xb = _ends(win, sup, y, x, False, line)
    if ya < 0 or yb >= wh or xa < 0 or xb >= ww:
        return np.nan
    s0 = _side(line, x, y)
    for cy in (ya, yb):
        for cx in (xa, xb):
            if sup[cy, cx] or s0 * _side(line, cx, cy) < 0:
                return np.nan
    tx = (x - xa) / (xb - xa)
    ty = (y - ya) / (yb - ya)
    row = win[y, xa] + (win[y, xb] - win[y, xa]) * tx
    col = win[ya, x] + (win[yb, x] - win[ya, x]) * ty
    bil = (win[ya, xa] * (1 - tx) + win[ya, xb] * tx) * (1 - ty) + \
        (win[yb, xa] * (1 - tx) + win[yb, xb] * tx) * ty
    return row + col - bil


@nb.njit(**_JIT)
def _line_background(win, sup, y, x, vertical, line):
    """Background at (y, x) interpolated between the nearest pixels outside ``sup`` along the
    column (``vertical``) or the row; returns (value, its possible error — the two ends'
    difference —, whether both ends were found, the brighter end's level). With one end, its
    value is held, its error unbounded (an edge may lie under the LED) unless the background
    is flat beyond the end. An end across ``line`` (the silhouette: another surface) from the
    pixel is missing, unless the pixel straddles it."""
    wh, ww = win.shape
    n = wh if vertical else ww
    i = y if vertical else x
    a, b = _ends(win, sup, y, x, vertical, line)
    if a < 0 and b >= n:
        return np.nan, np.inf, False, -np.inf
    if a < 0 or b >= n:
        # one end: its value held; its error unbounded (an edge may lie under the LED) unless
        # the background is flat beyond the end (its next two pixels outwards, on its side
        # of the line): then that flatness, over the distance held
        e = b if a < 0 else a
        val = win[e, x] if vertical else win[y, e]
        step = -1 if a >= 0 else 1                        # outwards from the end
        f1, f2 = e + step, e + 2 * step
        if f2 < 0 or f2 >= n:
            return val, np.inf, False, val
        s0 = _side(line, x, y)
        v1 = win[f1, x] if vertical else win[y, f1]
        v2 = win[f2, x] if vertical else win[y, f2]
        if abs(s0) > 0.7 and s0 * (_side(line, x, f2) if vertical else _side(line, f2, y)) < 0:
            return val, np.inf, False, val
        flat = max(abs(val - v1), abs(v1 - v2))
        return val, (flat + 1.0) * max(1.0, 0.5 * abs(i - e)), False, val
    va = win[a, x] if vertical else win[y, a]
    vb = win[b, x] if vertical else win[y, b]
    return va + (vb - va) * (i - a) / (b - a), abs(vb - va), True, max(va, vb)


#: Least difference between the LED's level and the background under a pixel for its coverage
#: to be read, grey levels.
MIN_CONTRAST = 8.0
#: A single end held over a flat background beyond it stands for a pixel's background only
#: where the ends the pixel has the other way differ by more than this (grey levels) and by four
#: times the hold's own doubt, one of them as bright as the LED or brighter: the edge of an
#: over-exposed window runs across under the LED.
HOLD_MIN_SPREAD = 30.0
#: A pixel whose pair of ends one way and single (flat, sure) end the other read coverages this
#: far apart is of unknown coverage.
SPLIT_COVERAGE = 0.45


@nb.njit(**_JIT)
def _contrast(peak, b):
    """``peak - b``, kept away from 0 (a background brighter than the LED — an over-exposed
    window behind it — gives a negative one: the LED darkens it)."""
    con = peak - b
    if abs(con) < 1e-6:
        return 1e-6
    return con


@nb.njit(**_JIT)
def _coverage(win, cu, cv, rx, ry, peak, tol, grow, cov, known, sup, line):
    """The support (``sup``: the ellipse grown by ``grow`` px around (cu, cv)), each support
    pixel's coverage ``cov`` and whether it is ``known``; pixels outside the support are known
    with coverage 0. Returns the number of support pixels of unknown coverage."""
    wh, ww = win.shape
    ax, ay = rx + grow, ry + grow
    for y in range(wh):
        for x in range(ww):
            dx, dy = (x - cu) / ax, (y - cv) / ay
            sup[y, x] = dx * dx + dy * dy <= 1.0
    n_unknown = 0
    for y in range(wh):
        for x in range(ww):
            cov[y, x] = 0.0
            known[y, x] = True
            if not sup[y, x]:
                continue
            p = win[y, x]
            if abs(p - peak) <= 0.5:
                cov[y, x] = 1.0
                continue
            bv, dv, two_v, hv = _line_background(win, sup, y, x, True, line)
            bh, dh, two_h, hh = _line_background(win, sup, y, x, False, line)
            # all four ends and their corners (:func:`_coons`); else the direction with both
            # ends that agree better (the column on a tie); without one, a single end each
            # way, which must agree
            two = two_v or two_h
            bc = _coons(win, sup, y, x, line) if two_v and two_h else np.nan
            if np.isfinite(bc):
                b, d = bc, min(dv, dh)
            elif two_v and (not two_h or dv <= dh):
                b, d = bv, dv
            elif two_h:
                b, d = bh, dh
            elif np.isfinite(bv) and np.isfinite(bh):
                b, d = 0.5 * (bv + bh), abs(bv - bh)
            else:
                b, d = np.nan, np.inf
            # a single end held over a flat background beyond it, where it is surer than the
            # above (a window's edge under the LED, across its column, and the silhouette
            # closing its row)
            if not np.isfinite(bc) and d > HOLD_MIN_SPREAD:
                if not two_h and np.isfinite(bh) and 4.0 * dh < d and \
                        hv >= peak - MIN_CONTRAST:
                    b, d, two = bh, dh, True
                if not two_v and np.isfinite(bv) and 4.0 * dv < d and \
                        hh >= peak - MIN_CONTRAST:
                    b, d, two = bv, dv, True
            if np.isnan(b):
                known[y, x] = False
                n_unknown += 1
                continue
            # a pair of ends one way, a single end the other, flat beyond it and sure, that
            # reads a coverage far from the pair's: the background is not known (a stripe of
            # the room as tall as the LED runs under it along its row, the silhouette closing
            # the row, the column's ends on the stripe's surround above and below)
            if not np.isfinite(bc) and two:
                c1 = min(max((p - b) / _contrast(peak, b), 0.0), 1.0)
                for b2, d2, two2 in ((bh, dh, two_h), (bv, dv, two_v)):
                    if two2 or not np.isfinite(b2):
                        continue
                    con2 = _contrast(peak, b2)
                    c2 = min(max((p - b2) / con2, 0.0), 1.0)
                    if abs(c1 - c2) > SPLIT_COVERAGE and d2 * (1.0 - c2) / abs(con2) <= tol:
                        b = np.nan
                if np.isnan(b):
                    known[y, x] = False
                    n_unknown += 1
                    continue
            con = _contrast(peak, b)
            c = min(max((p - b) / con, 0.0), 1.0)
            if two and 0.5 * d * (1.0 - c) / abs(con) > tol:
                known[y, x] = False                      # both ends, too far apart to tell
                n_unknown += 1
                continue
            cov[y, x] = c
            # the coverage's possible error from the background's (half the ends' difference;
            # a background as bright as the LED leaves it unknown)
            if abs(peak - b) < MIN_CONTRAST or 0.5 * d * (1.0 - c) / abs(con) > tol:
                known[y, x] = False
                n_unknown += 1
    return n_unknown


@nb.njit(**_JIT)
def _centroid(cov, sup):
    """The centroid (u, v) px (window frame) of the coverage over the support; NaN if none."""
    wh, ww = cov.shape
    m0 = m1 = m2 = 0.0
    for y in range(wh):
        for x in range(ww):
            if sup[y, x]:
                c = cov[y, x]
                m0 += c
                m1 += c * x
                m2 += c * y
    if m0 <= 0:
        return np.nan, np.nan
    return m1 / m0, m2 / m0


@nb.njit(**_JIT)
def led_centroids(image, origins, wh, ww, start, radii, tol, grows, lines, levels=None):
    """Centres (K, 2) px (image frame) of K LEDs in windows ``origins`` (K, 2) of size
    (wh, ww), from ``start`` (K, 2) px with image semi-axes ``radii`` (K, 2) px, and in column 2
    the coverage's sum over the last support (the LED's area, px²), in column 3 the LED's level
    (its core's brightest pixel, grey levels), in column 4 the RMS difference between the
    known pixels' coverage and an ellipse's there (how much the spot looks like the LED), in
    column 5 the area with each pixel of unknown coverage counted as the ellipse covers it;
    NaN where none. ``lines`` (K, 3): each LED's silhouette in the image, ``a·u + b·v + c``
    px with a unit normal (the cube's edge the LED sits on: the background differs across it),
    NaN rows where unknown. ``levels`` (K,): the LEDs' expected levels, grey levels (NaN or
    None: unknown): of the core's plateaus, the one nearest it is the LED's (a window's glare
    behind an LED has plateaus of its own); without it, the brightest.
    One pass per margin of ``grows`` (px, e.g. 1.2 then 0.6): the support is the ellipse grown
    by it around the previous estimate (the first: ``start``)."""
    k = origins.shape[0]
    out = np.full((k, 6), np.nan)
    win = np.empty((wh, ww))
    cov = np.empty((wh, ww))
    known = np.empty((wh, ww), np.bool_)
    sup = np.empty((wh, ww), np.bool_)
    fitset = np.empty((wh, ww), np.bool_)
    line = np.empty(3)
    ring = np.empty(2 * (wh + ww))
    core = np.empty(wh * ww)
    for n in range(k):
        x0, y0 = origins[n, 0], origins[n, 1]
        for y in range(wh):
            for x in range(ww):
                win[y, x] = np.float64(image[y0 + y, x0 + x])
        nr = 0
        for x in range(ww):
            ring[nr], ring[nr + 1] = win[0, x], win[wh - 1, x]
            nr += 2
        for y in range(1, wh - 1):
            ring[nr], ring[nr + 1] = win[y, 0], win[y, ww - 1]
            nr += 2
        # the LED's own level: its core's plateau — the brightest core pixel with two others
        # within 3 levels, at a level the window's outer ring does not show (what lies around
        # the LED may be brighter: an over-exposed window behind part of it)
        cu0, cv0 = start[n, 0] - x0, start[n, 1] - y0
        ax, ay = 0.6 * radii[n, 0] + 0.7, 0.6 * radii[n, 1] + 0.7
        nc = 0
        for y in range(wh):
            for x in range(ww):
                dx, dy = (x - cu0) / ax, (y - cv0) / ay
                if dx * dx + dy * dy <= 1.0:
                    core[nc] = win[y, x]
                    nc += 1
        peak, loose, any_peak = -np.inf, -np.inf, -np.inf
        want = np.nan if levels is None else levels[n]
        for j in range(nc):
            p = core[j]
            any_peak = max(any_peak, p)
            seen = 0
            for i in range(nr):
                if abs(ring[i] - p) <= 4.0:
                    seen += 1
            if seen > 1:
                continue
            loose = max(loose, p)
            near = 0
            for i in range(nc):
                if i != j and abs(core[i] - p) <= 3.0:
                    near += 1
            if near >= 2:
                if np.isfinite(want) and np.isfinite(peak):
                    if abs(p - want) < abs(peak - want):
                        peak = p
                else:
                    peak = max(peak, p)
        if not np.isfinite(peak):
            peak = loose if np.isfinite(loose) else any_peak
        if not np.isfinite(peak):
            continue
        u, v = start[n, 0] - x0, start[n, 1] - y0
        rx, ry = radii[n, 0], radii[n, 1]
        line[0], line[1] = lines[n, 0], lines[n, 1]
        line[2] = lines[n, 2] + lines[n, 0] * x0 + lines[n, 1] * y0     # window frame
        for p, g in enumerate(grows):
            if not (np.isfinite(u) and np.isfinite(v)):
                break
            n_unknown = _coverage(win, u, v, rx, ry, peak, tol, g, cov, known, sup, line)
            if n_unknown == 0:
                u, v = _centroid(cov, sup)
                continue
            # pixels of unknown coverage: the LED's shape, fitted to the others, places it
            # (pixels just outside the support, known to be uncovered, bound it too)
            fu, fv = fit_around(cov, known, fitset, u, v, rx, ry, g)
            if np.isfinite(fu) and abs(fu - u) < 2.0 and abs(fv - v) < 2.0:
                u, v = fu, fv
            elif p == 0:
                u, v = _centroid(cov, sup)
            # (else the last pass's estimate stands: this pass's known pixels do not fix both
            # coordinates, and their centroid counts the unknown ones as uncovered)
        if np.isfinite(u) and np.isfinite(v):
            out[n, 0], out[n, 1] = x0 + u, y0 + v
            area = full = 0.0
            for y in range(wh):
                for x in range(ww):
                    if sup[y, x]:
                        area += cov[y, x]
                        full += cov[y, x] if known[y, x] else _model(x, y, u, v, rx, ry)[0]
            out[n, 2] = area
            out[n, 5] = full
            out[n, 3] = peak
            out[n, 4] = _residual(cov, known, sup, u, v, rx, ry)
            # (the shape's and area's columns as measured; the centre without outliers)
            u, v = _without_outliers(cov, known, sup, fitset, u, v, rx, ry, grows[-1])
            if np.isfinite(u) and np.isfinite(v):
                out[n, 0], out[n, 1] = x0 + u, y0 + v
    return out
