"""Compiled tracking step of the point tracker (numba): accept, grade and update each point's
track from its spot's measurement (:mod:`._kernels_points`). Definitions in
:meth:`.points.PointTracker.step`."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._kernels import _elongation
from ._kernels_cut import (
    ROUND_MAX_ELONG,
    UNCOVER_MAX_REF_ELONG,
    edge_distance,
    median_area_shape,
    shape_factors,
    uncover,
    uncut_centre,
)
from ._kernels_motion import _coherent, _moved, _similarity, _small_coherent
from ._kernels_points import (
    CLIPPED,
    COVERED,
    N_OUT,
    NO_SIGNAL,
    PLAIN,
    PLAIN_MAX_GROWTH,
    SATURATED,
    TOUCHES_WINDOW,
    _measure_one,
    scratch,
)
from ._kernels_second_look import _partly_merged, _second_look

_JIT = {"cache": True, "nogil": True}

# Quality codes (as in :mod:`.detect`).
_OK, _MERGED, _BORDER, _SATURATED, _MISSING, _OCCLUDED, _BLURRED = 0, 1, 2, 3, 4, 5, 6
#: (internal) missing, merged with clutter: the point is there, behind its blob; it coasts on
#: the others' motion for up to :data:`BLENDED_COAST_FRAMES` images (reported missing)
_BLENDED = 7
BLENDED_COAST_FRAMES = 50
#: Order of the settings vector of :func:`track_points` (:class:`.points.PointTrackerParams`).
PARAM_NAMES = ("search_px", "max_speed_px", "max_area_factor", "occluded_fraction",
               "blur_factor", "min_contrast", "noise_sigma", "saturation", "coherence",
               "fit_tol_px", "velocity_gain", "coast_frames")
#: :func:`step_points`' outcomes: the tracks updated; updated, some point to be placed by the
#: others' geometry; the raw measurement left to the caller, some innovation being large, or
#: every point tracked lost at once (three or more, some velocity known)
UPDATED, UPDATED_PLACE, CHECK, ALL_LOST = 0, 1, 2, 3


@nb.njit(**_JIT)
def _size_change(m, good, ref_area):
    """The points' common change of size since their reference (the target nearer or
    farther): the median ratio of area to reference area over the points ``good`` and measured
    whole in ``m`` (1 without any)."""
    n = len(good)
    ratios = np.empty(n)
    nr = 0
    for i in range(n):
        if good[i] and np.isfinite(ref_area[i]) and ref_area[i] > 0 and \
                not (int(m[i, 8]) & CLIPPED):
            ratios[nr] = m[i, 2] / ref_area[i]
            nr += 1
    return np.median(ratios[:nr]) if nr else 1.0


@nb.njit(**_JIT)
def track_points(image, pred, prev, vel, vel_known, from_model, lost_age, ref_area,
                 ref_contrast, ref_elong, ref_shape, sign, prm):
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
            + 2.0 * min(lost_age[i], 3) + (0.0 if vel_known[i] else max(vmax, 1.5 * r_px[i]))
        hw = int(np.ceil(r_px[i] + seed_r[i] + 2))         # the spot, and a ring beyond
        half[i, 0] = hw
        half[i, 1] = hw
        hw = max(hw, int(np.ceil(1.5 * r_px[i] + search + 4)))     # (a second look's)
        hmax = max(hmax, 2 * hw + 1)
        wmax = max(wmax, 2 * hw + 1)
    m = np.empty((n, N_OUT))
    mark, stack, ringbuf = scratch(hmax, wmax)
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
    ref_med = np.nan                  # the points' median reference area (when one has none)
    shape_med = np.ones(2)            # and shape (the half-extents' factors, if elongated)
    nf = 0
    for i in range(n):
        nf += np.isfinite(ref_area[i])
    if 0 < nf < n:
        known = np.empty((nf, 4))
        j = 0
        for i in range(n):
            if np.isfinite(ref_area[i]):
                known[j] = ref_area[i], ref_elong[i], ref_shape[i, 0], ref_shape[i, 1]
                j += 1
        ref_med, shape_med[0], shape_med[1] = median_area_shape(known)
    found = np.zeros(n, np.bool_)
    big = np.zeros(n, np.bool_)
    merged = np.zeros(n, np.bool_)
    blended = np.zeros(n, np.bool_)
    partly = np.zeros(n, np.bool_)
    d = np.full(n, np.inf)
    ref = np.empty(n)
    suspicious = False
    for i in range(n):
        if not has[i] or not np.isfinite(m[i, 0]):
            continue
        d[i] = np.sqrt((m[i, 0] - pred[i, 0]) ** 2 + (m[i, 1] - pred[i, 1]) ** 2)
        if d[i] > seed_r[i] + r_px[i]:
            continue                                    # a jump: not this point
        if np.isfinite(ref_area[i]) and m[i, 2] < 0.25 * ref_area[i] and \
                not (int(m[i, 8]) & CLIPPED):
            continue            # a sliver, not the point (the bright rim of a plate beside it)
        found[i] = True
        if d[i] > 0.5 * seed_r[i] or from_model[i] or lost_age[i] > 0 or \
                not np.isfinite(ref_area[i]):
            suspicious = True
        # a point never measured yet (coming into view) is as large as the others
        ref[i] = ref_area[i] if np.isfinite(ref_area[i]) else \
            (ref_med if np.isfinite(ref_med) else m[i, 2])
        touches = (int(m[i, 8]) & TOUCHES_WINDOW) > 0
        # larger than the point, or partly merged: larger and drawn out (two spots side by
        # side: a blob alike passing by, which the point's own track would follow as it
        # leaves; measured in the meantime the point's place would be the pair's centre)
        big[i] = m[i, 2] > area_f * ref[i] or touches
        partly[i] = not big[i] and np.isfinite(ref_area[i]) and \
            _partly_merged(m, i, ref[i], ref_elong[i])
    for i in range(n):
        if not big[i] and not partly[i]:
            continue
        touches = (int(m[i, 8]) & TOUCHES_WINDOW) > 0
        rad = np.sqrt(m[i, 2] / np.pi) + 1.0
        other = False
        for j in range(n):
            if j != i and has[j] and not touches and \
                    (pred[j, 0] - m[i, 0]) ** 2 + (pred[j, 1] - m[i, 1]) ** 2 <= rad * rad:
                other = True
        if other and big[i]:
            merged[i] = True
        elif not other:
            found[i] = False                            # merged with clutter: missing
            blended[i] = True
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
    # a second look for points missed while others were measured: the others' common
    # similarity motion since the last image (one point's translation) places each where it
    # must be, and its spot is searched again, nearby (its own prediction may have been on
    # something else: the bright edge of a plate beside a dot, when the velocity was not yet
    # known)
    missed = False
    for i in range(n):
        missed = missed or (has[i] and not good[i] and not merged[i])
    if missed and _second_look(image, pred, prev, m, good, merged, found, d, ref, r_px,
                               ref_area, ref_contrast, ref_elong, sign, search, area_f, min_c,
                               sigma, sat, mark, stack, ringbuf, ref_med):
        suspicious = True
    small = np.zeros(n, np.bool_)          # (after the second look: its points judge too)
    for i in range(n):
        small[i] = good[i] and m[i, 2] < occl_f * ref[i] and not (int(m[i, 8]) & CLIPPED)
    _small_coherent(prev, m[:, :2], good, small, ftol)
    quality = np.full(n, _MISSING, np.int8)
    for i in range(n):
        if merged[i]:
            quality[i] = _MERGED
            continue
        if not good[i]:
            found[i] = False
            if blended[i]:
                quality[i] = _BLENDED
            continue
        f = int(m[i, 8])
        el = _elongation(m[i, 5], m[i, 6], m[i, 7])
        # (the radius of its reference area: its own, or the others' for a point without one;
        # of an elongated reference, its ellipse's half-extents along u and v)
        if not np.isfinite(ref_area[i]):
            fu, fv = shape_med[0], shape_med[1]
        elif ref_elong[i] > ROUND_MAX_ELONG:
            fu, fv = ref_shape[i, 0], ref_shape[i, 1]
        else:
            fu, fv = 1.0, 1.0
        at_edge = (f & CLIPPED) and \
            edge_distance(m, i, w, h) < np.sqrt(ref[i] / np.pi) * max(fu, fv) + 1.5
        if m[i, 2] < occl_f * ref[i] and at_edge:
            good[i] = False                             # leaving the image: missing
            found[i] = False
            continue
        # a spot cut by the image's edge: its centre is that of the whole disc of the point's
        # reference area (its own, or the other points'; scaled by the points' common change
        # of size; an ellipse of that area for an elongated reference) whose part in the image
        # has the spot's centroid; its elongation is the cut's, not blur
        cut = at_edge and m[i, 2] < ref[i] and (np.isfinite(ref_area[i]) or
                                                 np.isfinite(ref_med)) and \
            uncut_centre(m, i, np.sqrt(_size_change(m, good, ref_area) * ref[i] / np.pi), w, h,
                         fu, fv)
        # a spot partly covered by something in front of it (a disc cut by a straight edge):
        # its centre is that of the disc (about its reference area, scaled likewise) whose
        # visible rim it has (:func:`._kernels_cut.uncover`); it is no reference
        if not at_edge and np.isfinite(ref_area[i]) and m[i, 2] < ref[i] and \
                ref_elong[i] <= UNCOVER_MAX_REF_ELONG and \
                uncover(image, sign[i], m, i,
                        np.sqrt(_size_change(m, good, ref_area) * ref[i] / np.pi), ref_elong[i]):
            cut = True
            m[i, 8] = f | COVERED
        blurred = el > blur_f * ref_elong[i] and not cut
        if m[i, 2] < occl_f * ref[i]:
            quality[i] = _OCCLUDED
        elif f & SATURATED:
            quality[i] = _SATURATED
            if not at_edge and not blurred and np.isfinite(ref_area[i]) and \
                    m[i, 2] <= PLAIN_MAX_GROWTH * ref_area[i]:
                m[i, 8] = int(m[i, 8]) | PLAIN      # (else ok: a reference too)
        elif blurred:
            quality[i] = _BLURRED
        elif at_edge:
            quality[i] = _BORDER
        else:
            quality[i] = _OK
    return m, found, good, quality, suspicious


@nb.njit(**_JIT)
def update_tracks(m, found, good, quality, pred, uv, vel, vel_known, from_model, lost_age,
                  ref_area, ref_contrast, ref_elong, ref_shape, gain, coast_frames, nxt, h, w):
    """The tracks after one image (in place): accepted positions, velocities, reference
    appearance (from ``ok`` measurements, and saturated ones otherwise ``ok``), coasting of
    points just lost or merged (moved as the points measured now and before moved: their
    similarity; none when no point is measured: the tracks end); ``nxt`` (N, 2) gets the next
    image's predictions (position + velocity; NaN where the centre leaves an ``h`` × ``w``
    image by more than half the point's radius); the rows of ``m`` of points not ``found``
    get NaN in their first four columns (position, area, peak). Returns whether some point
    lacks a measurement of its own now while two or more have one (the caller then predicts
    it from the others' geometry)."""
    n = len(good)
    n_good = 0
    for i in range(n):
        n_good += good[i]
    back = np.zeros(n, np.bool_)          # found again: placed by the geometry, or lost before
    steady = np.zeros(n, np.bool_)        # measured now and tracked before
    for i in range(n):
        back[i] = good[i] and (from_model[i] or lost_age[i] > 0)
        steady[i] = good[i] and not back[i] and np.isfinite(uv[i, 0])
    # the motion of those since the last image (a similarity; two of them at least): a point
    # coasting moves as they did
    ax, ay, bx, by, zr, zi, den = _similarity(uv, m[:, :2], steady)
    n_steady = 0
    for i in range(n):
        n_steady += steady[i]
    moves = n_steady >= 2 and den > 1e-9
    if moves:
        zr /= den
        zi /= den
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
            plain = quality[i] == _OK or (quality[i] == _SATURATED and (int(m[i, 8]) & PLAIN) > 0)
            if plain and not (int(m[i, 8]) & COVERED):
                if np.isfinite(ref_area[i]):
                    ref_area[i] = 0.8 * ref_area[i] + 0.2 * m[i, 2]
                else:
                    ref_area[i] = m[i, 2]
                if np.isfinite(ref_contrast[i]):
                    ref_contrast[i] = 0.8 * ref_contrast[i] + 0.2 * m[i, 4]
                else:
                    ref_contrast[i] = m[i, 4]
                ref_elong[i] = 0.8 * ref_elong[i] + 0.2 * max(
                    _elongation(m[i, 5], m[i, 6], m[i, 7]), 1.0)
                fu, fv = shape_factors(m[i, 5], m[i, 6], m[i, 7])
                ref_shape[i, 0] = 0.8 * ref_shape[i, 0] + 0.2 * fu
                ref_shape[i, 1] = 0.8 * ref_shape[i, 1] + 0.2 * fv
            uv[i, 0], uv[i, 1] = m[i, 0], m[i, 1]
            lost_age[i] = 0
        else:
            # a point coasts (merged, or just lost) while others are measured; with none
            # measured there is no telling where the target went, and a track searched ever
            # wider could take another point's spot: every track ends
            coast = n_good > 0 and (quality[i] == _MERGED or (has and lost_age[i] < (
                BLENDED_COAST_FRAMES if quality[i] == _BLENDED else coast_frames)))
            if coast and moves and np.isfinite(uv[i, 0]):
                uv[i, 0], uv[i, 1] = _moved(uv[i, 0], uv[i, 1], ax, ay, bx, by, zr, zi)
            elif coast:
                uv[i, 0], uv[i, 1] = pred[i, 0], pred[i, 1]
            else:
                uv[i, 0] = uv[i, 1] = np.nan
            lost_age[i] += 1
    # a point found again moves as the points tracked throughout do (its own velocity is
    # that of before it was lost: a point that left the image and came back had turned)
    cu = cv = 0.0
    nc = 0
    for i in range(n):
        if good[i] and not back[i] and vel_known[i]:
            cu += vel[i, 0]
            cv += vel[i, 1]
            nc += 1
    for i in range(n):
        if back[i] and nc > 0:
            vel[i, 0], vel[i, 1] = cu / nc, cv / nc
            vel_known[i] = True
    n_real = 0
    for i in range(n):
        from_model[i] = False
        nxt[i, 0] = uv[i, 0] + vel[i, 0]
        nxt[i, 1] = uv[i, 1] + vel[i, 1]
        if np.isfinite(uv[i, 0]) and lost_age[i] == 0:
            n_real += 1
    for i in range(n):
        x, y = nxt[i, 0], nxt[i, 1]
        # its centre left the image (by more than half its radius: a point slowing down as it
        # reaches the edge may still show more than half of itself)
        e = 0.5 + (0.5 * np.sqrt(ref_area[i] / np.pi) if np.isfinite(ref_area[i]) else 0.0)
        if x < -e or y < -e or x > w - 1 + e or y > h - 1 + e:
            nxt[i, 0] = nxt[i, 1] = np.nan
        if not found[i]:
            for j in range(4):
                m[i, j] = np.nan
    return n_real < n and n_real >= 2


@nb.njit(**_JIT)
def finish_step(m, found, good, quality, pred, uv, vel, vel_known, from_model, lost_age,
                ref_area, ref_contrast, ref_elong, ref_shape, last_seen, prm, nxt, h, w):
    """The tracks after an image's accepted measurement (:func:`update_tracks`, settings
    ``prm`` as :data:`PARAM_NAMES`, the next image's predictions to ``nxt`` (N, 2) px); a
    point lost now within its radius + 3 px of the ``h`` × ``w`` image's edge gets every
    point's position before as ``last_seen[i]`` (N, 2) (else NaN: it did not leave the
    image); merged with clutter reads ``missing``. Returns :data:`UPDATED` or
    :data:`UPDATED_PLACE`."""
    n = len(pred)
    before = uv.copy()
    some = update_tracks(m, found, good, quality, pred, uv, vel, vel_known, from_model,
                         lost_age, ref_area, ref_contrast, ref_elong, ref_shape, prm[10],
                         int(prm[11]), nxt, h, w)
    for i in range(n):
        if np.isnan(uv[i, 0]) and np.isfinite(before[i, 0]):
            x, y = before[i, 0], before[i, 1]
            a = ref_area[i] if np.isfinite(ref_area[i]) else 12.0
            near = min(min(x, y), min(w - 1 - x, h - 1 - y)) <= np.sqrt(a / np.pi) + 3
            for j in range(n):
                last_seen[i, j, 0] = before[j, 0] if near else np.nan
                last_seen[i, j, 1] = before[j, 1] if near else np.nan
        if quality[i] == _BLENDED:
            quality[i] = _MISSING
    return UPDATED_PLACE if some else UPDATED


@nb.njit(**_JIT)
def step_points(image, pred, uv, vel, vel_known, from_model, lost_age, ref_area,
                ref_contrast, ref_elong, ref_shape, last_seen, sign, prm, nxt):
    """One image of point tracking in one call: :func:`track_points`, then, unless the
    caller must look again (:data:`ALL_LOST`: no point was found while three or more were
    tracked, with some velocity known) or check it (:data:`CHECK`: some innovation is
    large), :func:`finish_step` (the next image's predictions to ``nxt``). Returns ``m`` and
    ``quality`` as :func:`track_points` does, its ``found`` and ``good`` as the columns of
    one (N, 2) array, and the outcome."""
    m, found, good, quality, suspicious = track_points(
        image, pred, uv, vel, vel_known, from_model, lost_age, ref_area, ref_contrast,
        ref_elong, ref_shape, sign, prm)
    n = len(pred)
    fg = np.empty((n, 2), np.bool_)
    n_found = n_tracked = n_known = 0
    for i in range(n):
        fg[i, 0], fg[i, 1] = found[i], good[i]
        n_found += found[i]
        n_tracked += np.isfinite(uv[i, 0])
        n_known += vel_known[i]
    if n_found == 0 and n_tracked >= 3 and n_known > 0:
        return m, quality, fg, ALL_LOST
    if suspicious:
        return m, quality, fg, CHECK
    h, w = image.shape
    outcome = finish_step(m, found, good, quality, pred, uv, vel, vel_known, from_model,
                          lost_age, ref_area, ref_contrast, ref_elong, ref_shape, last_seen,
                          prm, nxt, h, w)
    return m, quality, fg, outcome
