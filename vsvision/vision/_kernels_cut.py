"""Compiled geometry of a spot cut by the image's edge or covered in part by something in front
of it (numba): the centre of the whole disc from its visible part. Used by the point tracker
(:mod:`._kernels_track`, :meth:`.points.PointTracker.start`)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels import _elongation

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


#: A reference shape elongated beyond this is an ellipse, not a disc, where the image's edge
#: cuts it (a dot seen obliquely: its extent across the edge is its ellipse's).
ROUND_MAX_ELONG = 1.2


@nb.njit(**_JIT)
def shape_factors(suu, svv, suv):
    """The half-extents along u and along v of a uniform ellipse of second moments ``suu,
    svv, suv`` (px²), over the radius of the disc of its area: ``sqrt(s_cc) / det^(1/4)``
    (1, 1 for a disc, or for moments of no ellipse)."""
    det = suu * svv - suv * suv
    if not (det > 0.0) or not (suu > 0.0) or not (svv > 0.0):
        return 1.0, 1.0
    q = det ** 0.25
    return np.sqrt(suu) / q, np.sqrt(svv) / q


@nb.njit(**_JIT)
def median_area_shape(rows):
    """Spots' (K, 4) rows of area (px²), elongation and :func:`shape_factors`: their median
    area and, if their median elongation is beyond :data:`ROUND_MAX_ELONG`, their median
    shape factors (else 1, 1: a disc)."""
    fu = fv = 1.0
    if np.median(rows[:, 1]) > ROUND_MAX_ELONG:
        fu, fv = np.median(rows[:, 2]), np.median(rows[:, 3])
    return np.median(rows[:, 0]), fu, fv


@nb.njit(**_JIT)
def uncut_centre(m, i, r, w, h, fu=1.0, fv=1.0):
    """A spot cut by the image's edge (``m[i]``, its centroid that of its part inside the
    image, an image of ``w`` × ``h`` px): its centre as that of a disc of radius ``r`` px
    (:func:`uncut` across each edge it is cut by, in place), or of an ellipse of that disc's
    area whose half-extents along u and v are ``fu`` and ``fv`` times ``r`` (a vertical or
    horizontal cut of an ellipse is one of a disc scaled along the cut's normal and
    sheared along the cut); whether it was cut."""
    cut = False
    for c, size, f in ((0, w, fu), (1, h, fv)):
        rc = r * f
        lo = m[i, c] + 0.5                          # inside the low edge (-0.5 px)
        hi = size - 0.5 - m[i, c]                   # inside the high edge
        if lo < rc:
            m[i, c] = uncut(lo, rc) - 0.5
            cut = True
        elif hi < rc:
            m[i, c] = size - 0.5 - uncut(hi, rc)
            cut = True
    return cut


@nb.njit(**_JIT)
def uncut_spots(uv, area, cov, clipped, ok, h, w):
    """(N,) bool: the spots measured when tracks start (centroids ``uv`` (N, 2) px, areas
    (N,) px², second moments ``cov`` (N, 3) px², windows ``clipped`` by the image's edge,
    ``ok`` measured) that the image's edge cuts, each placed (in place on ``uv``) at the
    centre of the disc of the whole spots' median area (of the ellipse of that area and their
    median shape, if they are elongated beyond :data:`ROUND_MAX_ELONG`: a plate seen
    obliquely) whose part in the ``h`` × ``w`` image has its centroid (:func:`uncut_centre`).
    Such a spot's area and shape are no reference: a point seen first as a sliver at the edge
    would be taken for clutter once in view."""
    n = uv.shape[0]
    cut = np.zeros(n, np.bool_)
    whole = np.empty((n, 4))
    k = 0
    for i in range(n):
        if ok[i] and not clipped[i]:
            fu, fv = shape_factors(cov[i, 0], cov[i, 1], cov[i, 2])
            whole[k] = area[i], _elongation(cov[i, 0], cov[i, 1], cov[i, 2]), fu, fv
            k += 1
    if k == 0:
        return cut
    med, fu, fv = median_area_shape(whole[:k])
    r = np.sqrt(med / np.pi)
    for i in range(n):
        if not (ok[i] and clipped[i]) or area[i] >= med:
            continue
        if edge_distance(uv, i, w, h) < r * max(fu, fv):
            cut[i] = uncut_centre(uv, i, r, w, h, fu, fv)
    return cut


#: A spot is taken for a disc cut by something in front of it (not the image's edge) only below
#: this fraction of its reference area, above :data:`UNCOVER_MIN_AREA`, and for a reference
#: shape about round (elongation up to :data:`UNCOVER_MAX_REF_ELONG`).
UNCOVER_MAX_AREA, UNCOVER_MIN_AREA, UNCOVER_MAX_REF_ELONG = 0.97, 0.2, 1.2
#: Nor a spot of a radius under this (px): a small spot's pixel count is too coarse an area.
UNCOVER_MIN_RADIUS = 3.0
#: The spot's shape must be the cut disc's: its elongation within this fraction of the model's
#: and beyond the reference's by half the model's rise at least, its spread along the chord
#: within this fraction of the model's, and its skewness across the chord (towards the disc's
#: round side) at least this fraction of the model's and :data:`UNCOVER_SKEW_FLOOR` (a whole
#: dot foreshortened, in noise of σ 6 grey levels, is skewed by up to 0.03; a disc cut to 93 %
#: of its area by 0.04).
UNCOVER_ELONG_TOL, UNCOVER_SPREAD_TOL, UNCOVER_MIN_SKEW = 0.2, 0.25, 0.25
UNCOVER_SKEW_FLOOR = 0.04


@nb.njit(**_JIT)
def _segment(d, r):
    """The part of a disc of radius ``r`` beyond a chord at ``d`` px from its centre (the
    centre inside it for ``d > 0``): its area (px²), its centroid's distance from the centre
    (px), its variances across and along the chord (px²) and its skewness across the chord
    (towards the round side; midpoint rule over 64 strips parallel to the chord)."""
    n = 64
    dx = (r + d) / n
    a = m1 = m2 = m3 = t2 = 0.0
    for j in range(n):
        x = -d + (j + 0.5) * dx
        h = np.sqrt(max(r * r - x * x, 0.0))
        a += 2.0 * h * dx
        m1 += 2.0 * h * x * dx
        m2 += 2.0 * h * x * x * dx
        m3 += 2.0 * h * x * x * x * dx
        t2 += (2.0 / 3.0) * h * h * h * dx
    xb = m1 / a
    var_n = m2 / a - xb * xb
    mu3 = m3 / a - 3.0 * xb * m2 / a + 2.0 * xb ** 3
    return a, xb, var_n, t2 / a, mu3 / var_n ** 1.5


@nb.njit(**_JIT)
def uncover(image, sign, m, i, r, ref_elong):
    """A spot partly covered by something in front of it, in ``image`` (``sign``: +1 bright,
    -1 dark): its row ``m[i]`` of the point tracker's measurements (centroid, area, second and
    third moments, background), ``r`` the radius (px) of its whole disc, ``ref_elong`` its
    reference shape's elongation. When its area and shape are those of a disc cut by a
    straight edge (:func:`_segment`: the chord whose segment has the spot's area, the cut's
    normal the spot's minor axis, oriented by its skewness towards the round side), the disc
    is fitted to the visible rim (:func:`_fit_rim`, from the centroid moved by the segment's
    offset) and the spot placed at its centre (in place); whether it was. A whole ellipse
    (foreshortened, blurred: not skewed), or a fit that finds the disc's part beyond the chord
    uncovered, is no cut.

    Measured (``tests/test_points.py``, a dot of radius 6.8 px, noise σ 2): the centroid of the
    visible part lies 0.3-4 px off; the disc's centre fitted 0.03-0.05 px RMS while half the
    dot or more shows, 0.13 px at 30 %; a cut leaving 95 % or more of the dot (skewness under
    :data:`UNCOVER_SKEW_FLOOR`) stays at its centroid, up to 0.25 px off."""
    full = np.pi * r * r
    frac = m[i, 2] / full
    if not (UNCOVER_MIN_AREA <= frac < UNCOVER_MAX_AREA) or r < UNCOVER_MIN_RADIUS:
        return False
    lo, hi = -r, r                      # the chord's distance: the segment's area is the spot's
    for _ in range(30):
        d = 0.5 * (lo + hi)
        if _segment(d, r)[0] > m[i, 2]:
            hi = d
        else:
            lo = d
    d = 0.5 * (lo + hi)
    _, off, var_n, var_t, skew = _segment(d, r)
    suu, svv, suv = m[i, 5], m[i, 6], m[i, 7]
    tr = suu + svv
    disc = np.sqrt((suu - svv) ** 2 + 4.0 * suv * suv)
    l1, l2 = 0.5 * (tr + disc), 0.5 * (tr - disc)
    if l2 <= 1e-9:
        return False
    el = np.sqrt(l1 / l2)
    el_model = np.sqrt(var_t / var_n)
    if abs(el / el_model - 1.0) > UNCOVER_ELONG_TOL or abs(l1 / var_t - 1.0) > UNCOVER_SPREAD_TOL \
            or el < ref_elong + 0.5 * (el_model - 1.0):
        return False
    # the minor axis (the eigenvector of l2), then the skewness along it
    if abs(suv) > 1e-12:
        nx, ny = suv, l2 - suu
    elif suu <= svv:
        nx, ny = 1.0, 0.0
    else:
        nx, ny = 0.0, 1.0
    nn = np.sqrt(nx * nx + ny * ny)
    nx, ny = nx / nn, ny / nn
    mu3 = m[i, 11] * nx ** 3 + 3.0 * m[i, 12] * nx * nx * ny + \
        3.0 * m[i, 13] * nx * ny * ny + m[i, 14] * ny ** 3
    s = mu3 / l2 ** 1.5
    if abs(s) < max(UNCOVER_MIN_SKEW * skew, UNCOVER_SKEW_FLOOR):
        return False
    if s < 0:                            # towards the round side, away from the cover
        nx, ny = -nx, -ny
    cu, cv = m[i, 0] - off * nx, m[i, 1] - off * ny
    fu, fv = _fit_rim(image, sign, cu, cv, nx, ny, d, r, sign * m[i, 9], True)
    if not np.isfinite(fu):             # a short arc: its radius is the reference's
        fu, fv = _fit_rim(image, sign, cu, cv, nx, ny, d, r, sign * m[i, 9], False)
    if not (np.isfinite(fu) and (fu - cu) ** 2 + (fv - cv) ** 2 < 1.0):
        return False
    m[i, 0], m[i, 1] = fu, fv
    return True


@nb.njit(**_JIT)
def _rim(ex, ey, rho, rr):
    """A disc of radius ``rr`` px's coverage of the pixel at (ex, ey) = ``rho`` px (> 0) from its
    centre — a ramp across its rim one pixel's extent along its normal wide, not clipped to
    [0, 1] — and its derivatives with respect to the centre (u, v) and ``rr``."""
    gx, gy = ex / rho, ey / rho
    ext = abs(gx) + abs(gy)                       # a pixel's extent across the rim
    return 0.5 - (rho - rr) / ext, gx / ext, gy / ext, 1.0 / ext


@nb.njit(**_JIT)
def _fit_rim(image, sign, cu, cv, nx, ny, d, r, bg, free_r):
    """The centre (u, v) px of a disc of radius ``r`` px fitted (Gauss-Newton) to the visible
    part of a spot in ``image`` (``sign``: +1 bright, -1 dark; ``bg`` its background, signed
    grey levels) from its estimate (cu, cv), the cover beyond the chord at ``d`` px from the
    centre across the unit normal (nx, ny) (pointing to the round side): the pixels within
    ``r`` + 2 px of the centre and 1 px or more on the visible side of the chord, their coverage
    the excess over ``bg`` in units of the spot's level (its inner pixels' mean), the disc's
    coverage a ramp across its rim one pixel's extent along its normal wide, its radius fitted
    too (``free_r``; else ``r``). NaN when the pixels do not fix them, or when the disc's
    pixels beyond the chord are not covered."""
    h, w = image.shape
    x0, x1 = max(int(cu - r - 3), 0), min(int(cu + r + 4), w)
    y0, y1 = max(int(cv - r - 3), 0), min(int(cv + r + 4), h)
    lev = 0.0
    nl = 0
    for y in range(y0, y1):                       # the spot's level: its inner visible pixels
        for x in range(x0, x1):
            dx, dy = x - cu, y - cv
            if dx * dx + dy * dy <= (r - 1.5) ** 2 and dx * nx + dy * ny > -d + 1.5:
                lev += sign * np.float64(image[y, x])
                nl += 1
    if nl < 3:
        return np.nan, np.nan
    con = lev / nl - bg
    if con <= 0.0:
        return np.nan, np.nan
    # the centre, and the rim's radius too (the area's radius differs from it by a tenth of a
    # pixel; with ``free_r``): a 3 × 3 Gauss-Newton system, solved by Cramer's rule
    u, v, rr = cu, cv, r
    a = np.empty((3, 3))
    b = np.empty(3)
    jac = np.empty(3)
    step = np.empty(3)
    for _ in range(8):
        a[:, :] = 0.0
        b[:] = 0.0
        for y in range(y0, y1):
            for x in range(x0, x1):
                dx, dy = x - cu, y - cv
                if dx * nx + dy * ny <= -d + 1.0:
                    continue                      # at or beyond the chord: the cover's
                ex, ey = x - u, y - v
                rho = np.sqrt(ex * ex + ey * ey)
                if rho > r + 2.0 or rho < 1e-9:
                    continue
                t, jac[0], jac[1], jac[2] = _rim(ex, ey, rho, rr)
                if t <= 0.0 or t >= 1.0:
                    continue                      # the model flat there: no gradient
                res = (sign * np.float64(image[y, x]) - bg) / con - t
                for p in range(3):
                    b[p] += jac[p] * res
                    for q in range(3):
                        a[p, q] += jac[p] * jac[q]
        if not free_r:
            a[0, 2] = a[1, 2] = a[2, 0] = a[2, 1] = b[2] = 0.0
            a[2, 2] = 1.0
        if a[0, 0] < 0.5 or a[1, 1] < 0.5 or a[2, 2] < 0.5:
            return np.nan, np.nan
        c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
        c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
        c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
        det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
        if det < 1e-3 * a[0, 0] * a[1, 1] * a[2, 2]:
            return np.nan, np.nan
        step[0] = (b[0] * c00 + a[0, 1] * (a[1, 2] * b[2] - b[1] * a[2, 2]) +
                   a[0, 2] * (b[1] * a[2, 1] - a[1, 1] * b[2])) / det
        step[1] = (a[0, 0] * (b[1] * a[2, 2] - a[1, 2] * b[2]) + b[0] * c01 +
                   a[0, 2] * (a[1, 0] * b[2] - b[1] * a[2, 0])) / det
        step[2] = (a[0, 0] * (a[1, 1] * b[2] - b[1] * a[2, 1]) +
                   a[0, 1] * (b[1] * a[2, 0] - a[1, 0] * b[2]) + b[0] * c02) / det
        u += step[0]
        v += step[1]
        rr += step[2]
        if abs(step[0]) < 1e-4 and abs(step[1]) < 1e-4:
            break
    if abs(rr - r) > 1.0:
        return np.nan, np.nan
    # the cover must be there: the disc's pixels beyond the chord (its coverage there 0.75 or
    # more) are short of it by half or more (a whole spot, its shape's skewness noise, is not)
    want = got = 0.0
    for y in range(y0, y1):
        for x in range(x0, x1):
            dx, dy = x - cu, y - cv
            if dx * nx + dy * ny > -d:
                continue
            ex, ey = x - u, y - v
            rho = np.sqrt(ex * ex + ey * ey)
            t = 1.0 if rho < 1e-9 else min(_rim(ex, ey, rho, rr)[0], 1.0)
            if t >= 0.75:
                want += t
                got += min(max((sign * np.float64(image[y, x]) - bg) / con, 0.0), 1.0)
    if want < 1.5 or got > 0.5 * want:
        return np.nan, np.nan
    return u, v
