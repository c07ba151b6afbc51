"""Compiled kernel (numba) of the acquisition's search (:mod:`.acquire`): candidate pairs alike
in appearance, the similarity each pair defines with the target's basis points, and the
candidates matching the other points' predictions — every hypothesis at once."""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


#: Painted marks on one body share their surround: its levels differ by at most 25 grey
#: levels or this fraction of the marks' contrast, or are within :data:`SURROUND_RATIO` of
#: each other (a large sheet lit unevenly: the level and the contrast scale together).
SURROUND_FRACTION = 0.35
SURROUND_RATIO = 1.5


@nb.njit(**_JIT)
def _surrounds_alike(bmin, bmax, contrast):
    """Whether surround levels from ``bmin`` to ``bmax`` (grey levels) are one body's, for
    marks of ``contrast``."""
    return bmax - bmin <= max(25.0, SURROUND_FRACTION * contrast) or \
        bmax <= SURROUND_RATIO * max(bmin, 1e-9)


@nb.njit(**_JIT)
def pair_hypotheses(u, v, aspect, area, app, bg, emitters, qa, a, b, others, match_fraction,
                    r_m, d_basis_m, kk, w, area_ratio=3.0, size_f=1.0, reach_m=None):
    """Hypotheses (M, N) int: candidate indices of the target's N points.

    Parameters
    ----------
    u, v : (K,) candidate positions, px.  aspect : ``fx / fy`` (rows scaled by it make
        square pixels; 1 without intrinsics).
    area, app, bg : (K,) areas px², appearance (peak for emitters, else contrast) and
        surround level, grey levels.
    emitters : whether the points are emitters (peaks compared) or painted (contrast and
        surround compared).
    qa : (N, 2) the points' plane coordinates, m.  a, b : the basis points' indices.
    others : (N-2,) the other points' indices.
    match_fraction : a prediction's tolerance over the pair's distance.
    r_m : the points' median radius, m (NaN: unknown).  d_basis_m : |q_b - q_a|, m.
    kk : the nearest candidates considered per predicted point (1–3).
    w : (N,) each point's squared radius over the median's (1 where unknown): a candidate's
        area over it is the area it would have at the median radius (a target of dots of
        different sizes).
    area_ratio : the largest ratio of two points' areas (over ``w``).
    size_f : the factor by which a blob's radius may be larger or smaller than the radius's
        image (1: painted marks; emitters: their bloom or faintness).
    reach_m : (N,) each point is matched within this of its prediction too, m (None: no
        such limit).
    """
    k = len(u)
    n = len(qa)
    app_ratio = 1.5 if emitters else 2.5
    cu, cv = u, v * aspect
    no = len(others)
    dqr, dqi = qa[b, 0] - qa[a, 0], qa[b, 1] - qa[a, 1]
    den = dqr * dqr + dqi * dqi
    cap = 4096
    out = np.empty((cap, n), np.int64)
    m = 0
    near = np.empty((no, kk), np.int64)
    nd = np.empty((no, kk))
    cnt = np.empty(no, np.int64)
    # the candidates in order of their column: a prediction looks only at those within its
    # tolerance of its column (ties between equal distances go to the lower index, as in
    # index order)
    order = np.argsort(cu, kind="mergesort")
    scu = cu[order]
    for i in range(k):
        for j in range(k):
            if i == j:
                continue
            ai, aj = area[i] / w[a], area[j] / w[b]
            if max(ai, aj) > area_ratio * min(ai, aj):
                continue
            pi, pj = app[i], app[j]
            if max(pi, pj) > app_ratio * min(pi, pj):
                continue
            if not emitters and not _surrounds_alike(min(bg[i], bg[j]), max(bg[i], bg[j]),
                                                     min(pi, pj)):
                continue
            # the pair's distance in the image's pixels, then in square pixels
            dist = np.hypot(u[j] - u[i], v[j] - v[i])
            du, dv = cu[j] - cu[i], cv[j] - cv[i]
            r_px = np.sqrt(0.5 * (ai + aj) / np.pi)
            if dist <= 3.0 * r_px:
                continue
            if np.isfinite(r_m):
                expect = r_px / r_m * d_basis_m
                if dist < 0.3 / size_f * expect or dist > 1.8 * size_f * expect:
                    continue
            # the similarity z = (c_j - c_i) / (q_b - q_a), complex
            zr = (du * dqr + dv * dqi) / den
            zi = (dv * dqr - du * dqi) / den
            tol2_pair = match_fraction * match_fraction * (du * du + dv * dv)
            z2 = zr * zr + zi * zi                          # the scale squared, px² per m²
            full = True
            for o in range(no):
                tol2 = tol2_pair
                if reach_m is not None:
                    tol2 = min(tol2, reach_m[others[o]] ** 2 * z2)
                tol = np.sqrt(tol2) + 1e-6
                ox, oy = qa[others[o], 0] - qa[a, 0], qa[others[o], 1] - qa[a, 1]
                pu = cu[i] + zr * ox - zi * oy
                pv = cv[i] + zr * oy + zi * ox
                c = 0
                for t in range(kk):
                    nd[o, t] = np.inf
                # the kk nearest candidates (not i, j) alike the pair, kept sorted: areas
                # within ``area_ratio`` and appearance within the pair's ratio of both (what
                # the screen asks of every point; clutter specks nearer the prediction than
                # the point in a perspective view would take its place among the kk otherwise)
                worst = np.inf
                ws = -1
                wo = w[others[o]]
                lo = np.searchsorted(scu, pu - tol)
                hi = np.searchsorted(scu, pu + tol, side="right")
                for x in range(lo, hi):
                    s = order[x]
                    eu, ev = cu[s] - pu, cv[s] - pv
                    d = eu * eu + ev * ev                       # squared distance
                    if d > tol2 or d > worst or (d == worst and s > ws) or s == i or s == j:
                        continue
                    as_ = area[s] / wo
                    if max(as_, ai, aj) > area_ratio * min(as_, ai, aj):
                        continue
                    ps = app[s]
                    if max(ps, pi, pj) > app_ratio * min(ps, pi, pj):
                        continue
                    t = kk - 1
                    while t > 0 and (nd[o, t - 1] > d or
                                     (nd[o, t - 1] == d and near[o, t - 1] > s)):
                        nd[o, t] = nd[o, t - 1]
                        near[o, t] = near[o, t - 1]
                        t -= 1
                    nd[o, t] = d
                    near[o, t] = s
                    c = min(c + 1, kk)
                    worst = nd[o, kk - 1]
                    ws = near[o, kk - 1]
                cnt[o] = c
                if c == 0:
                    full = False
                    break
            if not full:
                continue
            # every combination of the matches
            total = 1
            for o in range(no):
                total *= cnt[o]
            for comb in range(total):
                if m >= cap:
                    grown = np.empty((2 * cap, n), np.int64)
                    grown[:cap] = out
                    out = grown
                    cap *= 2
                out[m, a] = i
                out[m, b] = j
                r = comb
                for o in range(no):
                    out[m, others[o]] = near[o, r % cnt[o]]
                    r //= cnt[o]
                m += 1
    return out[:m]


@nb.njit(**_JIT)
def screen_hypotheses(hyp, u, v, area, app, bg, emitters, order, turn_q, r2_mean, hull_q,
                      max_area_ratio, max_contrast_ratio, w, size_f=1.0):
    """(M,) bool: the hypotheses (M, N) that pass the cheap checks (see
    :func:`vsvision.vision.acquire._screen`, whose definitions these are).

    ``order`` (N,): the points in turning order around their centre; ``turn_q`` (N,): the sign
    of the target's turn at each (0 where collinear; an image turn the other way counts when
    more than 1.5 px off the line); ``r2_mean``: the mean squared radius, m²
    (NaN: not every point has one); ``hull_q``: the target's hull area in that order, m²;
    ``w`` (N,): as :func:`pair_hypotheses` (areas compared as at the median radius, whose
    square ``r2_mean`` then is); ``size_f``: as :func:`pair_hypotheses`.
    """
    m, n = hyp.shape
    ok = np.ones(m, np.bool_)
    ctv = np.empty(n)
    for h in range(m):
        row = hyp[h]
        dup = False
        for x in range(n):
            for y in range(x + 1, n):
                if row[x] == row[y]:
                    dup = True
        if dup:
            ok[h] = False
            continue
        amin, amax, asum = np.inf, -np.inf, 0.0
        pmin, pmax = np.inf, -np.inf
        bmin, bmax = np.inf, -np.inf
        for x in range(n):
            aa = area[row[x]] / w[x]
            amin, amax, asum = min(amin, aa), max(amax, aa), asum + aa
            pp = app[row[x]]
            pmin, pmax = min(pmin, pp), max(pmax, pp)
            bb = bg[row[x]]
            bmin, bmax = min(bmin, bb), max(bmax, bb)
            ctv[x] = pp
        if amax > max_area_ratio * amin:
            ok[h] = False
            continue
        if emitters:
            if pmax > 1.5 * pmin:
                ok[h] = False
                continue
        else:
            if pmax > max_contrast_ratio * pmin:
                ok[h] = False
                continue
            if not _surrounds_alike(bmin, bmax, np.median(ctv)):
                ok[h] = False
                continue
        # the image points' turning in the target's order: never mirrored nor folded
        hull = 0.0
        for x in range(n):
            p0, p1, p2 = row[order[x]], row[order[(x + 1) % n]], row[order[(x + 2) % n]]
            e0u, e0v = u[p1] - u[p0], v[p1] - v[p0]
            e1u, e1v = u[p2] - u[p1], v[p2] - v[p1]
            t = e0u * e1v - e0v * e1u
            # a turn the wrong way, by more than 1.5 px off the line (a nearly straight turn
            # of the target may come out either way in a noisy image)
            off = abs(t) / max(np.sqrt(e0u * e0u + e0v * e0v), 1e-9)
            if turn_q[x] != 0 and (t > 0) != (turn_q[x] > 0) and off > 1.5:
                ok[h] = False
                break
            hull += u[p0] * v[p1] - u[p1] * v[p0]
        if not ok[h]:
            continue
        if np.isfinite(r2_mean):
            scale2 = 0.5 * abs(hull) / max(hull_q, 1e-12)
            ratio = (asum / n) / (np.pi * r2_mean * scale2)
            if ratio < 0.25 / size_f ** 2 or ratio > 4.0 * size_f ** 2:
                ok[h] = False
    return ok


@nb.njit(**_JIT)
def _square_to_quad(x, y, h):
    """The homography (3, 3) into ``h`` taking the unit square's corners (0,0), (1,0), (1,1),
    (0,1) to the points (x[k], y[k]) (Heckbert's closed form); False when degenerate."""
    dx1, dx2, dx3 = x[1] - x[2], x[3] - x[2], x[0] - x[1] + x[2] - x[3]
    dy1, dy2, dy3 = y[1] - y[2], y[3] - y[2], y[0] - y[1] + y[2] - y[3]
    den = dx1 * dy2 - dx2 * dy1
    if abs(den) < 1e-12:
        return False
    g = (dx3 * dy2 - dx2 * dy3) / den
    hh = (dx1 * dy3 - dx3 * dy1) / den
    h[0, 0], h[0, 1], h[0, 2] = x[1] - x[0] + g * x[1], x[3] - x[0] + hh * x[3], x[0]
    h[1, 0], h[1, 1], h[1, 2] = y[1] - y[0] + g * y[1], y[3] - y[0] + hh * y[3], y[0]
    h[2, 0], h[2, 1], h[2, 2] = g, hh, 1.0
    return True


#: Blur allowed for in :func:`_rounder_by`'s prediction, px (a standard deviation added to
#: the foreshortened mark's along both axes: a small or defocused dot is rounder).
SHAPE_BLUR_PX = 1.0


@nb.njit(**_JIT)
def _rounder_by(j00, j01, j10, j11, area, elong):
    """How much rounder (log of the ratio of elongations) a mark of isotropic second moments
    (a disc, a square) of image ``area`` px² and measured ``elong`` looks than the view's
    local Jacobian ``J`` (px per plane unit; its singular values' ratio: the foreshortening)
    draws it, allowing :data:`SHAPE_BLUR_PX` of blur; 0 where not measured."""
    if not (np.isfinite(elong) and elong > 0 and area > 0):
        return 0.0
    fro = j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11
    det = abs(j00 * j11 - j01 * j10)
    disc = np.sqrt(max(fro * fro - 4.0 * det * det, 0.0))
    s2 = 0.5 * (fro - disc)
    if not s2 > 0:
        return 0.0
    rho = np.sqrt(0.5 * (fro + disc) / s2)      # σ1 / σ2 of J
    b2 = SHAPE_BLUR_PX ** 2
    # the mark's ellipse of this area and axis ratio: variances a²/4 and b²/4 along its axes
    e_pred = np.sqrt((area / (4.0 * np.pi) * rho + b2) / (area / (4.0 * np.pi) / rho + b2))
    return np.log(e_pred) - np.log(elong)


@nb.njit(**_JIT)
def rounder_by_all(j00, j01, j10, j11, area, elong):
    """:func:`_rounder_by` of each of (N, M) points (Jacobian entries, areas and elongations,
    all (N, M)): (N, M)."""
    out = np.empty(j00.shape)
    for i in range(j00.shape[0]):
        for k in range(j00.shape[1]):
            out[i, k] = _rounder_by(j00[i, k], j01[i, k], j10[i, k], j11[i, k], area[i, k],
                                    elong[i, k])
    return out


@nb.njit(**_JIT)
def grade4(hyp, u, v, area, app, q, q_from_square_inv, r_m, cq, e2, w, size_f=1.0,
           elong=None, shape_tol=np.inf):
    """The homography checks of four-point hypotheses (M, 4), all at once (see
    :func:`vsvision.vision.acquire._grade`, whose definitions these are): each hypothesis'
    homography (M, 3, 3) from the target's plane (closed form through the unit square;
    ``q_from_square_inv`` (3, 3) undoes the square's map onto the target's points ``q``
    (4, 2)), then (M,) passed, appearance score and tilt from upright (deg). ``r_m`` (4,)
    radii, m (NaN: unknown); ``cq``, ``e2`` (2,): the target's centre and +y in its plane;
    ``w`` (4,): as :func:`pair_hypotheses` (the areas' spread is judged as at one radius);
    ``size_f``: as :func:`pair_hypotheses` (above 1 the radii are a gate, not a score);
    ``elong`` (K,) the candidates' elongations and ``shape_tol``: :func:`_rounder_by`'s gate
    (the median over the four; inf: none)."""
    m = hyp.shape[0]
    hs = np.zeros((m, 3, 3))
    ok = np.zeros(m, np.bool_)
    score = np.zeros(m)
    tilt = np.zeros(m)
    hi = np.empty((3, 3))
    x = np.empty(4)
    y = np.empty(4)
    la = np.empty(4)
    lc = np.empty(4)
    lr = np.empty(4)
    dsh = np.empty(4)
    radius = True
    for k in range(4):
        if not np.isfinite(r_m[k]):
            radius = False
    for n in range(m):
        for k in range(4):
            x[k], y[k] = u[hyp[n, k]], v[hyp[n, k]]
        if not _square_to_quad(x, y, hi):
            continue
        h = hi @ q_from_square_inv
        if abs(h[2, 2]) < 1e-15:
            continue
        h = h / h[2, 2]
        hs[n] = h
        good = True
        for k in range(4):
            qx, qy = q[k, 0], q[k, 1]
            px = h[0, 0] * qx + h[0, 1] * qy + h[0, 2]
            py = h[1, 0] * qx + h[1, 1] * qy + h[1, 2]
            pw = h[2, 0] * qx + h[2, 1] * qy + h[2, 2]
            if pw <= 0:
                good = False
                break
            det = ((h[0, 0] * pw - px * h[2, 0]) * (h[1, 1] * pw - py * h[2, 1])
                   - (h[0, 1] * pw - px * h[2, 1]) * (h[1, 0] * pw - py * h[2, 0])) / pw ** 4
            if det <= 0:
                good = False
                break
            a = area[hyp[n, k]]
            if shape_tol < np.inf:
                p2 = pw * pw
                dsh[k] = _rounder_by((h[0, 0] * pw - px * h[2, 0]) / p2,
                                     (h[0, 1] * pw - px * h[2, 1]) / p2,
                                     (h[1, 0] * pw - py * h[2, 0]) / p2,
                                     (h[1, 1] * pw - py * h[2, 1]) / p2, a, elong[hyp[n, k]])
            la[k] = np.log(a / w[k])
            lc[k] = np.log(max(app[hyp[n, k]], 1e-9))
            if radius:
                ratio = a / (np.pi * r_m[k] ** 2 * max(det, 1e-12))
                if ratio < 0.3 / size_f ** 2 or ratio > 3.0 * size_f ** 2:
                    good = False
                    break
                lr[k] = np.log(max(ratio, 1e-12))
        if not good:
            continue
        if shape_tol < np.inf and np.median(dsh) > shape_tol:
            continue                         # round blobs where the view draws them out
        sc = np.std(la) + np.std(lc)
        if radius:
            if size_f == 1.0:                # (a loose gate only: no score)
                sc += np.std(lr) + 0.5 * abs(np.median(lr))
        ok[n] = True
        score[n] = sc
        # uprightness: the image direction of the target's +y at its centre vs image down
        ex0 = h[0, 0] * cq[0] + h[0, 1] * cq[1] + h[0, 2]
        ey0 = h[1, 0] * cq[0] + h[1, 1] * cq[1] + h[1, 2]
        ew0 = h[2, 0] * cq[0] + h[2, 1] * cq[1] + h[2, 2]
        c1x, c1y = cq[0] + 0.01 * e2[0], cq[1] + 0.01 * e2[1]
        ex1 = h[0, 0] * c1x + h[0, 1] * c1y + h[0, 2]
        ey1 = h[1, 0] * c1x + h[1, 1] * c1y + h[1, 2]
        ew1 = h[2, 0] * c1x + h[2, 1] * c1y + h[2, 2]
        ew0 = ew0 if abs(ew0) > 1e-12 else 1e-12
        ew1 = ew1 if abs(ew1) > 1e-12 else 1e-12
        du = ex1 / ew1 - ex0 / ew0
        dv = ey1 / ew1 - ey0 / ew0
        tilt[n] = np.degrees(abs(np.arctan2(du, dv)))
    return ok, score, tilt, hs


@nb.njit(**_JIT)
def plain_between(hyp, u, v, area, bg, contrast, image, tol, samples):
    """(M,) bool: whether the image between each hypothesis' neighbouring points is plain
    (:func:`.acquire_checks.plain_between`, which orders ``hyp`` (M, N) around the hull).

    Along each hull edge, beyond 2.5 blob radii (``sqrt(area/π)``) of either end, ``samples``
    nearest-pixel samples; at most 20 % of those inside the image may differ from the points'
    median surround level ``bg`` by more than ``tol`` times their median contrast.
    """
    m, n = hyp.shape
    h, w = image.shape
    out = np.ones(m, np.bool_)
    tmp_b = np.empty(n)
    tmp_c = np.empty(n)
    for i in range(m):
        for j in range(n):
            tmp_b[j] = bg[hyp[i, j]]
            tmp_c[j] = abs(contrast[hyp[i, j]])
        level = np.median(tmp_b)
        lim = tol * np.median(tmp_c)
        n_valid = 0
        n_far = 0
        for j in range(n):
            p0, p1 = hyp[i, j], hyp[i, (j + 1) % n]
            du, dv = u[p1] - u[p0], v[p1] - v[p0]
            length = max(np.sqrt(du * du + dv * dv), 1e-9)
            a = 2.5 * np.sqrt(max(area[p0], 1.0) / np.pi) / length
            b = 1.0 - 2.5 * np.sqrt(max(area[p1], 1.0) / np.pi) / length
            if b <= a:
                continue
            for s in range(samples):
                t = a + (b - a) * s / (samples - 1)
                x = int(np.floor(u[p0] + t * du + 0.5))
                y = int(np.floor(v[p0] + t * dv + 0.5))
                if 0 <= x < w and 0 <= y < h:
                    n_valid += 1
                    if abs(np.float64(image[y, x]) - level) > lim:
                        n_far += 1
        out[i] = n_far <= 0.2 * n_valid
    return out
