"""Compiled kernel (numba): the ellipse of an LED's image fitted to the coverage of its pixels
(used by :mod:`._kernels_led` where the background under some of them is unknown).

Each pixel's coverage by the ellipse is the box filter across its edge, taken as straight over
each of 2 × 2 sub-squares (:func:`_model`); the centre is fitted by Gauss-Newton to the pixels of
known coverage (:func:`_fit`); pixels that read coverage where the fitted ellipse has little are
outliers, dropped before fitting again (:func:`_without_outliers`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def _edge_box(x, y, u, v, rx, ry, size):
    """The coverage of a square of side ``size`` px centred at (x, y) by the ellipse of centre
    (u, v) and semi-axes (rx, ry) px, and its derivatives with respect to (u, v): the square's
    fraction on the inner side of the ellipse's edge taken as straight there (the box filter
    across an edge: the square's extent along the edge's normal (p, q) is a trapezoid, whose
    cumulative is a linear middle of slope 1/max(|p|, |q|) between two quadratic ends)."""
    qx, qy = (x - u) / rx, (y - v) / ry
    rho = np.sqrt(qx * qx + qy * qy)
    if rho < 1e-9:
        return 1.0, 0.0, 0.0
    gx, gy = qx / (rho * rx), qy / (rho * ry)                  # ∇ρ at the pixel
    g = np.sqrt(gx * gx + gy * gy)
    nx, ny = gx / g, gy / g
    a, b = max(abs(nx), abs(ny)), min(abs(nx), abs(ny))
    half = 0.5 * (a + b)
    s = -(rho - 1.0) / g / size                         # inside the edge, in square sides
    if s <= -half:
        return 0.0, 0.0, 0.0
    if s >= half:
        return 1.0, 0.0, 0.0
    flat = 0.5 * (a - b)
    if s < -flat:                                              # the outer quadratic end
        e = s + half
        t, slope = e * e / (2.0 * a * b), e / (a * b)
    elif s > flat:                                             # the inner one
        e = half - s
        t, slope = 1.0 - e * e / (2.0 * a * b), e / (a * b)
    else:
        t, slope = 0.5 + s / a, 1.0 / a
    return t, slope * nx / size, slope * ny / size


#: Sub-squares per pixel side of the LED's pixel coverage model (:func:`_model`).
MODEL_SUBSAMPLES = 2


@nb.njit(**_JIT)
def _model(x, y, u, v, rx, ry):
    """The coverage of pixel (x, y) by the ellipse of centre (u, v) and semi-axes (rx, ry) px,
    and its derivatives with respect to (u, v): the mean of :func:`_edge_box` over
    :data:`MODEL_SUBSAMPLES`² sub-squares (the ellipse's curvature across one of them
    neglected)."""
    qx, qy = (x - u) / rx, (y - v) / ry
    rho = np.sqrt(qx * qx + qy * qy)
    if rho < 1e-9:
        return 1.0, 0.0, 0.0
    g = np.sqrt((qx / (rho * rx)) ** 2 + (qy / (rho * ry)) ** 2)
    s = -(rho - 1.0) / g                          # the pixel's centre inside the edge, px
    if s >= 1.0:                                  # (a pixel's half-diagonal is 0.71 px)
        return 1.0, 0.0, 0.0
    if s <= -1.0:
        return 0.0, 0.0, 0.0
    k = MODEL_SUBSAMPLES
    t = ju = jv = 0.0
    for i in range(k):
        for j in range(k):
            c, du, dv = _edge_box(x + (j + 0.5) / k - 0.5, y + (i + 0.5) / k - 0.5, u, v, rx, ry,
                                  1.0 / k)
            t += c
            ju += du
            jv += dv
    n = k * k
    return t / n, ju / n, jv / n


#: The least sum of squared derivatives of the known pixels' model coverage along each axis
#: (px⁻²) for :func:`_fit` to place the LED: about a fifth of a pixel of its rim.
FIT_MIN_INFO = 0.4


@nb.njit(**_JIT)
def _fit(cov, known, sup, u, v, rx, ry, iters=10):
    """The centre (u, v) of an ellipse of semi-axes (rx, ry) px whose pixel coverage
    (:func:`_model`) best fits the coverage ``cov`` of the ``known`` pixels within the support
    ``sup`` (Gauss-Newton); NaN when the known pixels do not constrain both coordinates."""
    wh, ww = cov.shape
    for _ in range(iters):
        a11 = a12 = a22 = b1 = b2 = 0.0
        for y in range(wh):
            for x in range(ww):
                if not (sup[y, x] and known[y, x]):
                    continue
                model, jx, jy = _model(x, y, u, v, rx, ry)
                r = cov[y, x] - model
                a11 += jx * jx
                a12 += jx * jy
                a22 += jy * jy
                b1 += jx * r
                b2 += jy * r
        det = a11 * a22 - a12 * a12
        if a11 < FIT_MIN_INFO or a22 < FIT_MIN_INFO or det < 0.1 * a11 * a22:
            return np.nan, np.nan
        du = (a22 * b1 - a12 * b2) / det
        dv = (a11 * b2 - a12 * b1) / det
        du, dv = max(min(du, 1.0), -1.0), max(min(dv, 1.0), -1.0)
        u += du
        v += dv
        if abs(du) < 1e-4 and abs(dv) < 1e-4:
            break
    return u, v


@nb.njit(**_JIT)
def fit_around(cov, known, fitset, u, v, rx, ry, grow):
    """:func:`_fit` from (u, v) on the pixels within the ellipse grown by ``grow`` + 1 px
    around it (set in ``fitset``): the support grown by ``grow`` and the pixels just outside
    it, known to be uncovered."""
    wh, ww = cov.shape
    ax, ay = rx + grow + 1.0, ry + grow + 1.0
    for y in range(wh):
        for x in range(ww):
            dx, dy = (x - u) / ax, (y - v) / ay
            fitset[y, x] = dx * dx + dy * dy <= 1.0
    return _fit(cov, known, fitset, u, v, rx, ry)


@nb.njit(**_JIT)
def _residual(cov, known, sup, u, v, rx, ry):
    """RMS of the known support pixels' coverage minus the ellipse's (:func:`_model`)."""
    wh, ww = cov.shape
    s = 0.0
    n = 0
    for y in range(wh):
        for x in range(ww):
            if sup[y, x] and known[y, x]:
                r = cov[y, x] - _model(x, y, u, v, rx, ry)[0]
                s += r * r
                n += 1
    return np.sqrt(s / n) if n else np.nan


#: A known pixel whose coverage exceeds the ellipse's at the estimate by more than
#: ``OUTLIER_COVERAGE``, where the ellipse's is at most ``OUTLIER_MODEL_MAX``, is an outlier
#: (:func:`_outlier`); the estimate without outliers stands within ``OUTLIER_MAX_MOVE`` px of
#: the one with them.
OUTLIER_COVERAGE, OUTLIER_MODEL_MAX, OUTLIER_MAX_MOVE = 0.3, 0.3, 0.5
#: Outliers made unknown and the ellipse fitted to the rest only while they are at most this
#: many and this fraction of the support's known pixels (more: the spot is no LED over a
#: hidden feature, and its shape's residual says so).
OUTLIER_MAX, OUTLIER_MAX_FRACTION = 3, 0.2


@nb.njit(**_JIT)
def _without_outliers(cov, known, sup, fitset, u, v, rx, ry, grow):
    """The LED's centre (u, v) px (window frame) once the support's known pixels that read
    coverage where the ellipse has little (:func:`_outlier`) are made unknown (in place
    on ``known``) and the ellipse fitted to the others (:func:`_fit`, on the support grown by
    ``grow`` + 1 px), twice at most: something of the room under the LED that
    no pixel beyond the support shows (a bright square hidden by the LED and the support, next
    to the silhouette) reads as coverage where the LED has none. The estimate unchanged without
    outliers, or with more than :data:`OUTLIER_MAX` (or :data:`OUTLIER_MAX_FRACTION` of the
    known pixels), or when the fit fails or moves it :data:`OUTLIER_MAX_MOVE` or more."""
    wh, ww = cov.shape
    u0, v0 = u, v
    for _ in range(2):
        n_known = n_out = 0
        for y in range(wh):
            for x in range(ww):
                if sup[y, x] and known[y, x]:
                    n_known += 1
                    if cov[y, x] > OUTLIER_COVERAGE and \
                            _outlier(cov[y, x], _model(x, y, u, v, rx, ry)[0]):
                        n_out += 1
        if n_out == 0 or n_out > OUTLIER_MAX or n_out > OUTLIER_MAX_FRACTION * n_known:
            return u, v
        for y in range(wh):
            for x in range(ww):
                if sup[y, x] and known[y, x] and cov[y, x] > OUTLIER_COVERAGE and \
                        _outlier(cov[y, x], _model(x, y, u, v, rx, ry)[0]):
                    known[y, x] = False
        fu, fv = fit_around(cov, known, fitset, u, v, rx, ry, grow)
        if not (np.isfinite(fu) and (fu - u0) ** 2 + (fv - v0) ** 2 < OUTLIER_MAX_MOVE ** 2):
            return u, v
        u, v = fu, fv
    return u, v


@nb.njit(**_JIT)
def _outlier(c, model):
    """Whether a pixel's known coverage ``c`` is an outlier where the ellipse's is ``model``:
    coverage read where the LED has little (at most :data:`OUTLIER_MODEL_MAX`), by more than
    :data:`OUTLIER_COVERAGE` (an LED's own rim pixel, read above an estimate a fraction of a
    pixel off, is none: dropping it would lead the estimate further off, field after field)."""
    return model <= OUTLIER_MODEL_MAX and c - model > OUTLIER_COVERAGE
