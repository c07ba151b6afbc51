"""Compiled assignment kernels of the vision pipeline (numba): the gated Hungarian
assignment of blobs to predicted points, the labeller's tracked step and the prediction of
the next positions. Definitions in :mod:`.label`."""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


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


@nb.njit(**_JIT)
def columns(uv):
    """The columns of LED images (see :func:`vsvision.vision.label._columns`): ``(C, 2)``
    indices into ``uv`` (K, 2) of each column's images (-1: a column of one), left to right by
    their mean u (ties in the order the columns were formed)."""
    n = uv.shape[0]
    order = np.argsort(uv[:, 0], kind="mergesort")
    free = np.ones(n, np.bool_)
    cols = np.full((n, 2), -1, np.int64)
    mean = np.empty(n)
    nc = 0
    for ai in range(n):
        i = order[ai]
        if not free[i]:
            continue
        free[i] = False
        best, best_du = -1, np.inf
        for bj in range(n):
            j = order[bj]
            if not free[j]:
                continue
            du, dv = abs(uv[j, 0] - uv[i, 0]), abs(uv[j, 1] - uv[i, 1])
            if du < 0.35 * dv and du < best_du:
                best, best_du = j, du
        cols[nc, 0] = i
        mean[nc] = uv[i, 0]
        if best >= 0:
            free[best] = False
            cols[nc, 1] = best
            mean[nc] = (uv[i, 0] + uv[best, 0]) / 2.0
        nc += 1
    rank = np.argsort(mean[:nc], kind="mergesort")
    return cols[:nc][rank]


@nb.njit(**_JIT)
def continue_tracks(uv, vel, ids, age, cand, gate_px, max_speed_px, max_age, next_id):
    """One image of :class:`vsvision.vision.point_pipeline.BlobTracks`: the candidates
    ``cand`` (N, 2) continue the tracks (M of them: last positions ``uv`` (M, 2), velocities
    ``vel`` (M, 2) px per image, ``ids`` (M,), images without a blob ``age`` (M,)).

    A track's prediction is its last position plus its velocity (where it coasts to without
    a blob); the gated assignment takes the predictions within ``gate_px`` plus half the
    fastest track's speed; tracks left over may take a candidate left over within
    ``gate_px + max_speed_px`` of their last position. Tracks more than ``max_age`` images
    without a blob end; candidates left over start tracks numbered from ``next_id``.

    Returns
    -------
    tid : (N,) each candidate's track id.
    uv, vel, ids, age : the tracks after this image (kept ones first, then the new ones).
    next_id : the next free track id.
    """
    n, m = cand.shape[0], uv.shape[0]
    tid = np.full(n, -1, np.int64)
    pos = uv + vel                 # a track without a blob coasts on its velocity
    v2 = vel.copy()
    a2 = age + 1
    if m > 0 and n > 0:
        fastest = 0.0
        for i in range(m):
            fastest = max(fastest, np.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2))
        blob_of = assign(pos, cand, gate_px + 0.5 * fastest)
        free = np.ones(n, np.bool_)
        for i in range(m):
            if blob_of[i] >= 0:
                free[blob_of[i]] = False
        miss, left = np.flatnonzero(blob_of < 0), np.flatnonzero(free)
        if len(miss) > 0 and len(left) > 0:
            more = assign(uv[miss], cand[left], gate_px + max_speed_px)
            for a in range(len(miss)):
                if more[a] >= 0:
                    blob_of[miss[a]] = left[more[a]]
        for i in range(m):
            j = blob_of[i]
            if j >= 0:
                tid[j] = ids[i]
                for c in range(2):
                    v2[i, c] = 0.8 * (cand[j, c] - uv[i, c]) + 0.2 * vel[i, c]
                    pos[i, c] = cand[j, c]
                a2[i] = 0
    nkeep = 0
    for i in range(m):
        if a2[i] <= max_age:
            nkeep += 1
    nnew = 0
    for j in range(n):
        if tid[j] < 0:
            tid[j] = next_id + nnew
            nnew += 1
    out_uv = np.empty((nkeep + nnew, 2))
    out_vel = np.zeros((nkeep + nnew, 2))
    out_ids = np.empty(nkeep + nnew, np.int64)
    out_age = np.zeros(nkeep + nnew, np.int64)
    r = 0
    for i in range(m):
        if a2[i] <= max_age:
            out_uv[r] = pos[i]
            out_vel[r] = v2[i]
            out_ids[r] = ids[i]
            out_age[r] = a2[i]
            r += 1
    for j in range(n):
        if tid[j] >= next_id:
            out_uv[r] = cand[j]
            out_ids[r] = tid[j]
            r += 1
    return tid, out_uv, out_vel, out_ids, out_age, next_id + nnew
