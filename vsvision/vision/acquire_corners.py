"""Acquisition of a dense planar target in perspective (a grid of dots seen turned): its four
corners found first, as a four-point target, whose homography places its other points (the
similarity two points define misses a grid's inner dots by more than their spacing when the
grid is seen turned). Used by :func:`.acquire.acquire_planar` for targets of more than four
points."""

from __future__ import annotations

from itertools import combinations

import cv2
import numpy as np

from ..target import PointTarget
from . import _kernels_corners as _kc
from .acquire import AcquireParams, _consts, _grade4, _screen, _unique_rows, pair_hypotheses
from .acquire_views import _part
from .candidates import Candidates

#: The corner quadrilaterals whose homography places a dense target's other points, at most:
#: of those holding enough candidates for them, half the largest in the image, half those
#: holding the fewest others.
CORNER_QUADS = 48
#: The largest corner quadrilaterals (of those with enough candidates alike their corners)
#: whose inside is counted.
CORNER_INSIDE_MAX = 2048
#: A point placed by the corners' homography takes the nearest candidate within this fraction
#: of its distance to the nearest other placed point.
CORNER_MATCH_FRACTION = 0.3
#: A candidate within this of a corner quadrilateral's edge counts as inside it, px.
CORNER_EDGE_MARGIN_PX = 2.0


def _corners(target: PointTarget) -> np.ndarray:
    """(4,) indices of the target's four points spanning the largest quadrilateral (a grid's
    corners), kept on the target."""
    cached = target.__dict__.get("_acquire_corners")
    if cached is not None:
        return cached
    q = _consts(target).q
    hull = cv2.convexHull(q.astype(np.float32), returnPoints=False).ravel()
    best, out = -1.0, np.arange(4)
    for quad in combinations(sorted(hull.tolist()), 4):
        pts = q[list(quad)]
        order = np.argsort(np.arctan2(*(pts - pts.mean(axis=0)).T[::-1]))
        area = float(_quad_areas(pts[order][None])[0])
        if area > best:
            best, out = area, np.array(quad)[order]
    object.__setattr__(target, "_acquire_corners", out)
    return out


def _quad_areas(pts: np.ndarray) -> np.ndarray:
    """(M,) the areas of quadrilaterals ``pts`` (M, 4, 2), their corners in polygon order
    (the shoelace formula)."""
    x, y = pts[..., 0], pts[..., 1]
    return 0.5 * np.abs((x * np.roll(y, -1, axis=1) - y * np.roll(x, -1, axis=1)).sum(axis=1))


def _largest_first(area: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``area`` (M,) from the largest down, ties in index order (a stable sort):
    the first ``k`` at least (and every one tied with the k-th), or all."""
    if len(area) <= 2 * k:
        return np.argsort(-area, kind="stable")
    top = np.flatnonzero(area >= np.partition(area, len(area) - k)[len(area) - k])
    return top[np.argsort(-area[top], kind="stable")]


def corner_hypotheses(c: Candidates, target: PointTarget, p: AcquireParams) -> np.ndarray:
    """Hypotheses (M, N) of a target of more than four points from its corners: the corners
    searched for as a four-point target (pairs, similarity, screen, exact homographies and
    their checks), then each of the :data:`CORNER_QUADS` first quadrilaterals' homography
    places every point, which takes the nearest candidate within
    :data:`CORNER_MATCH_FRACTION` of its distance to the nearest other placed point."""
    idx = _corners(target)
    sub = _part(target, idx)
    k_ = _consts(sub)
    qs = k_.q
    emit = k_.emit
    cand = pair_hypotheses(c, sub, p)
    if not len(cand):
        return np.empty((0, target.n_points), np.int64)
    quads = _unique_rows(cand[_screen(cand, c, sub, qs, p)])
    if not len(quads):
        return np.empty((0, target.n_points), np.int64)
    # the quadrilaterals that can hold the other points (as many candidates alike the corners
    # inside, or on an edge, as the target has points besides its corners): the largest (any
    # four neighbours of a grid fit its corners' square as well), and those holding the
    # fewest others (blobs alike the dots around the grid make larger ones)
    app = (c.peak if emit else c.contrast).astype(float)
    area_c = c.area.astype(float)
    ratio, app_ratio = float(p.max_area_ratio), 1.5 if emit else float(p.max_contrast_ratio)
    enough = _kc.corner_alike(quads, area_c, app, k_.weights, ratio, app_ratio, False)[0] \
        >= target.n_points                                  # (alike anywhere, first)
    quads = quads[enough]
    area = _quad_areas(c.uv[quads])
    # the largest that pass the homography's checks: graded in order of area, as many as
    # needed (a grid's many squares of alike dots pass them nearly all)
    order = _largest_first(area, 2 * CORNER_INSIDE_MAX)
    big: list[int] = []
    for k in range(0, len(area), CORNER_INSIDE_MAX):
        if k + CORNER_INSIDE_MAX > len(order) < len(area):
            order = _largest_first(area, len(area))
        chunk = order[k:k + CORNER_INSIDE_MAX]
        ok, _, _, _ = _grade4(quads[chunk], c, sub, qs, p)
        big.extend(chunk[ok][:CORNER_INSIDE_MAX - len(big)].tolist())
        if len(big) >= CORNER_INSIDE_MAX:
            break
    big = np.array(big, np.int64)
    quads, area = quads[big], area[big]
    _, alike = _kc.corner_alike(quads, area_c, app, k_.weights, ratio, app_ratio, True)
    inside = _kc.inside_counts(c.uv[:, 0].copy(), c.uv[:, 1].copy(), quads, alike,
                              CORNER_EDGE_MARGIN_PX) \
        if len(quads) else np.zeros(0, int)
    keep = inside >= target.n_points - 4
    quads, inside, area = quads[keep], inside[keep], area[keep]
    half = CORNER_QUADS // 2
    pick = np.r_[np.argsort(-area, kind="stable")[:half], np.lexsort((-area, inside))[:half]]
    quads = quads[np.unique(pick)]
    q = _consts(target).q
    src = q[idx].astype(np.float32)
    hs = np.array([cv2.getPerspectiveTransform(src, c.uv[quad].astype(np.float32))
                   for quad in quads]).reshape(-1, 3, 3)
    near, ok = _kc.homography_places(q.astype(float), hs, c.uv[:, 0].copy(),
                                     c.uv[:, 1].copy(), CORNER_MATCH_FRACTION)
    near, quads = near[ok], quads[ok]
    near[:, idx] = quads
    return near


__all__ = ["corner_hypotheses"]
