"""Appearance checks of acquisition (:mod:`.acquire`): painted marks on a plate have plain
plate between their neighbours along the rim of their hull, and a set of marks far less
salient than other blobs alike each other may not stand for the target; a target of emitters
is searched for among the blobs that outshine most of the scene."""

from __future__ import annotations

import cv2
import numpy as np

from . import _kernels_acquire as _ka
from .candidates import Candidates

#: A set of painted marks is outshone by blobs this many times more contrasted (and as large
#: at least): a set that passes every check is dropped when another passing set is that much
#: more contrasted, and the set chosen is ``ambiguous`` when N - 1 candidates alike each other
#: outshine it (the specks of a plate's texture fit a small square as well as its dots do,
#: where a view in strong perspective keeps the dots themselves from being placed).
OUTSHINE_RATIO = 2.5
#: ... or this many times larger and at least as contrasted.
OUTSIZE_RATIO = 3.0
#: An emitter's blob peaks at this quantile of the image's grey levels or above: a light
#: source outshines most of its scene (text, specks and edges on a lit table in a real lab's
#: images peak below it, however bright against their own surround) ...
SCENE_QUANTILE = 0.9
#: ... or at this fraction of its brightest areas (this quantile) at least: a window or lamp
#: the exposure clips may cover more of the image and outshine the LEDs.
BRIGHTEST_QUANTILE, BRIGHTEST_FRACTION = 0.999, 0.8
#: The quantiles are taken over about this many pixels (a regular subsample of the image).
SCENE_SAMPLE_PX = 20000


def scene_level(image: np.ndarray) -> float:
    """The grey level an emitter's blob must peak at in ``image`` (H, W): the lower of its
    :data:`SCENE_QUANTILE` and :data:`BRIGHTEST_FRACTION` of its :data:`BRIGHTEST_QUANTILE`
    (over a regular subsample of about :data:`SCENE_SAMPLE_PX` pixels)."""
    step = max(1, int(np.sqrt(image.size / SCENE_SAMPLE_PX)))
    sub = np.ravel(image[::step, ::step])
    k = [int(SCENE_QUANTILE * (len(sub) - 1)), int(BRIGHTEST_QUANTILE * (len(sub) - 1))]
    part = np.partition(sub, k)
    return min(float(part[k[0]]), BRIGHTEST_FRACTION * float(part[k[1]]))


def outshining(c: Candidates, image: np.ndarray, memo: dict | None = None) -> Candidates:
    """The bright candidates ``c`` of ``image`` that may be emitters: those whose peak reaches
    :func:`scene_level` (in their order). ``memo``: a dict kept for this image (as
    :func:`.candidates.find_candidates`' memo), where its ``scene_level`` is kept for the next
    search and ``dimmer`` says how many were left out (for a search's reason), if any."""
    if not len(c):
        return c
    memo = {} if memo is None else memo
    if "scene_level" not in memo:
        memo["scene_level"] = scene_level(image)
    keep = c.peak >= memo["scene_level"]
    if keep.all():
        return c
    memo["dimmer"] = (f" ({int((~keep).sum())} blobs dimmer than most of the scene left "
                      f"out: an LED outshines it; seed dim ones with --init)")
    return c.subset(np.flatnonzero(keep))


def rim_order(q: np.ndarray, order: np.ndarray) -> np.ndarray:
    """The points of ``q`` (N, 2) on their hull's edges (corners and those between them),
    in the angular ``order`` (N,): the neighbours along the rim between which a plate is
    plain (a grid's inner points lie among dots)."""
    hull = cv2.convexHull(q.astype(np.float32), returnPoints=False).ravel()
    if len(hull) < 3:
        return order
    poly = q[hull]
    scale = float(np.ptp(q, axis=0).max())
    on = np.zeros(len(q), bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        e = b - a
        t = np.clip(((q - a) @ e) / max(float(e @ e), 1e-18), 0.0, 1.0)
        on |= np.hypot(*(q - (a + t[:, None] * e)).T) <= 1e-6 * scale
    return order[on[order]]


def plain_between(hyp: np.ndarray, c: Candidates, order: np.ndarray, image: np.ndarray,
                   tol: float = 0.25, samples: int = 16) -> np.ndarray:
    """(M,) bool: whether the plate between each hypothesis' neighbouring points (M, N) is as
    plain as their surround, all at once: between each two neighbours along the rim of their
    hull (the points on it in the target's plane order, ``order`` (R,):
    :class:`.acquire_target._TargetConsts`), beyond 2.5 blob radii of either end,
    80 % of ``samples`` image samples must stay within ``tol`` of the points' median
    contrast from their surround level. Painted dots on
    a plate pass; a checkerboard's or a poster's squares, whose surround is their own
    pattern, do not. Compiled: :func:`._kernels_acquire.plain_between`."""
    return _ka.plain_between(np.ascontiguousarray(hyp[:, order], dtype=np.int64),
                             np.ascontiguousarray(c.uv[:, 0]), np.ascontiguousarray(c.uv[:, 1]),
                             c.area.astype(float), c.background.astype(float),
                             c.contrast.astype(float), np.ascontiguousarray(image), float(tol),
                             int(samples))


def outshone(c: Candidates, idx: np.ndarray, w: np.ndarray) -> bool:
    """Whether N - 1 candidates not in ``idx`` (N,), alike each other (areas within 3x,
    contrasts within 2.5x), are each :data:`OUTSHINE_RATIO` times more contrasted than the
    median of ``idx``'s blobs and at least as large as their median (area over ``w``), or
    each :data:`OUTSIZE_RATIO` times larger and at least as contrasted (specks of a poster's
    print fit a small plate as well as the plate's dots, one cut by the image's edge, fit
    the large one)."""
    n = len(idx)
    con, area = np.median(c.contrast[idx]), np.median(c.area[idx] / w)
    rest = np.ones(len(c), bool)
    rest[idx] = False
    for strong in (rest & (c.contrast >= OUTSHINE_RATIO * con) & (c.area >= area),
                   rest & (c.area >= OUTSIZE_RATIO * area) & (c.contrast >= con)):
        if _alike_group(c, np.flatnonzero(strong), n - 1):
            return True
    return False


def _alike_group(c: Candidates, strong: np.ndarray, m: int) -> bool:
    """Whether ``m`` of the candidates ``strong`` are alike each other (areas within 3x,
    contrasts within 2.5x)."""
    if len(strong) < m:
        return False
    sa, sc = c.area[strong], c.contrast[strong]
    for k in range(len(strong)):
        alike = (sa >= sa[k]) & (sa <= 3.0 * sa[k]) & (sc >= sc[k] / 2.5) & (sc <= 2.5 * sc[k])
        if alike.sum() >= m:
            return True
    return False


__all__ = ["OUTSHINE_RATIO", "OUTSIZE_RATIO", "outshone", "plain_between", "rim_order"]
