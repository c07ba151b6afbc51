"""Acquisition of a four-emitter planar target seen by three of its points, the fourth hidden by
something at least as bright as itself (an LED in front of an over-exposed window, or of a strip
of the room as bright as the LED: no candidate blob marks it).

Three points fit a pose exactly (up to four ways; the one nearest the pose that puts the
fourth where the parallelogram of the three puts it is taken), so geometry alone verifies
nothing; a hypothesis — three candidates put on three of the target's points — must also look
right: the pose sees the target's side from the front and upright (the camera's y axis within
60° of the target's +y), each candidate's area is that of a point of ``radius_m`` at its depth
(within :data:`AREA_RANGE`), their peaks agree, and the hidden point's image lies in the image
on pixels at least :data:`GLARE_FRACTION` of the three points' level (an LED is there, or glare
as bright as an LED hides it: a dark or grey place holds no LED). Emitters outshine the room:
sets of three much dimmer than the brightest set that passes are dropped (:data:`LEVEL_RATIO`).
When two different hypotheses remain, the result is ``ambiguous``. The caller confirms an
acquisition over the next image (the three points found again where their pose predicts them).
With more than :data:`MAX_CANDIDATES` candidates (a wall of lamps) none is tried: the chance
that three blobs fit by accident grows as their number cubed. A search costs 2-15 ms; it runs
only where a whole-field search of four failed, and backs off as that does.
"""

from __future__ import annotations

from itertools import combinations, permutations

import cv2
import numpy as np

from ..target import PointTarget
from .acquire import Acquisition
from .candidates import Candidates
from .label import solve_pose_points

#: Accepted ratio of a candidate's area to the area of its point's image at the pose's depth.
AREA_RANGE = (0.5, 2.0)
#: Largest ratio of the three points' peaks (max/min, over their excess above zero).
PEAK_RATIO = 1.3
#: The hidden point's pixels (their median over its image) read at least this fraction of the
#: three points' level.
GLARE_FRACTION = 0.95
#: Sets of three whose level is under this fraction of the brightest passing set's are dropped.
LEVEL_RATIO = 0.8
#: Least cosine between the side's normal and the direction to the camera at each point.
MIN_FACING_COS = 0.2
#: Least component along the target's +y of the camera's y axis (60°).
MIN_UPRIGHT = 0.5
#: Slack of the cheap area test on the affine map's scale (perspective, tilt), factor.
AREA_SLACK = 1.3
#: With more candidates than this (a wall of lamps, a busy room: 24-144 in synthetic walls of
#: spots; 5-18 in the fields of the rendered windows room of scene seed 8), no three-point
#: acquisition is tried.
MAX_CANDIDATES = 20
#: Reach of the cheap test for glare near the hidden point's affine image, px.
GLARE_REACH_PX = 4
#: Largest ratio of the three candidates' areas (max/min).
MAX_AREA_SPREAD = 2.5


def acquire_three(c: Candidates, target: PointTarget, cam, image: np.ndarray) -> Acquisition:
    """The target among candidates ``c`` with one of its four points hidden (see the module).

    Parameters
    ----------
    c : candidate blobs (``uv`` px, ``area`` px², ``peak`` grey levels), ranked.
    target : planar target of four emitters with ``radius_m``; upright, its +y points down
        the image (the LED cube's sides).
    cam : the image's intrinsics.
    image : (H, W) grey image the candidates come from.

    Returns
    -------
    Acquisition whose ``cand_of`` (4,) is -1 for the hidden point, with the pose
    ``cam_from_target``.
    """
    none = np.full(target.n_points, -1)
    if target.n_points != 4 or not target.is_planar or cam is None or \
            not np.isfinite(target.radius_m).all():
        return Acquisition("none", none, reason="three of four points need a planar target of "
                                                "four points with radius_m, and intrinsics")
    k = len(c)
    if k < 3:
        return Acquisition("none", none, reason="fewer than three candidate blobs")
    if k > MAX_CANDIDATES:
        # (the chance that three blobs of a busy room fit by accident grows as their number
        # cubed: three points are no evidence there)
        return Acquisition("none", none, reason=f"{k} candidate blobs: too many for three "
                                                "points to tell the target from the room")
    obj = np.ascontiguousarray(target.points, dtype=np.float64)
    normal = target.normals[:, 0]
    r = target.radius_m
    q = target.plane_coords()
    e1, e2 = target.plane_axes()
    y_q = np.array([e1[1], e2[1]])                  # the target's +y in plane coordinates
    if np.hypot(*y_q) < 0.5:
        return Acquisition("none", none, reason="the target's +y is not in its plane")
    # the 24 assignments of three blobs to three of the points: their plane coordinates'
    # inverses, the point left hidden, and the sign of a view from the front
    perms = np.array(list(permutations(range(4), 3)))
    hidden = np.array([int(np.setdiff1d(np.arange(4), p)[0]) for p in perms])
    inv = np.linalg.inv(np.concatenate([q[perms], np.ones((len(perms), 3, 1))], axis=2))
    mirror_sign = -np.sign(np.cross(e1, e2) @ normal[0])
    found: list[tuple[float, np.ndarray, np.ndarray, float]] = []
    h, w = image.shape
    tris = np.array(list(combinations(range(k), 3)))                      # (T, 3)
    pk, ar = c.peak[tris], c.area[tris]
    with np.errstate(invalid="ignore"):
        alike = np.isfinite(pk).all(1) & (pk.min(1) > 0) & \
            (pk.max(1) <= PEAK_RATIO * pk.min(1)) & (ar.min(1) > 0) & \
            (ar.max(1) <= MAX_AREA_SPREAD * ar.min(1))
    tris, pk, ar = tris[alike], pk[alike], ar[alike]
    # the affine maps (plane -> image) the three fit exactly, one per assignment, and cheap
    # tests on them first: the side seen from the front (not mirrored), upright (its +y down
    # the image), and the blobs' areas those of points at the depth the map's scale allows (an
    # emitter's image is pi·fx·fy·r²/z² px²; the map's determinant is fx·fy/z² times the
    # side's cosine to the camera, between MIN_FACING_COS and 1)
    uvs = c.uv[tris]                                                      # (T, 3, 2)
    aff = np.einsum("pij,tjk->tpik", inv, uvs)                            # (T, 24, 3, 2)
    lin = aff[:, :, :2].swapaxes(2, 3)                                    # (T, 24, 2, 2)
    det = lin[..., 0, 0] * lin[..., 1, 1] - lin[..., 0, 1] * lin[..., 1, 0]
    down = lin @ y_q                                                      # (T, 24, 2)
    low = np.pi * r[perms][None] ** 2 * np.abs(det)[..., None]           # (T, 24, 3) px²
    arp = ar[:, None, :]
    cheap = (det * mirror_sign > 0) & (down[..., 1] >= MIN_UPRIGHT * np.hypot(*down.T).T) & \
        (arp >= AREA_RANGE[0] * low / AREA_SLACK).all(axis=2) & \
        (arp <= AREA_RANGE[1] * AREA_SLACK * low / MIN_FACING_COS).all(axis=2)
    # and something as bright as the three near where the parallelogram they span puts the
    # hidden point (perspective moves it a few px: the brightest within GLARE_REACH_PX)
    guess = np.einsum("pj,tpjk->tpk", np.c_[q[hidden], np.ones(len(perms))], aff)
    gu, gv = np.rint(guess[..., 0]), np.rint(guess[..., 1])
    inside = (gu >= 0) & (gu < w) & (gv >= 0) & (gv < h)
    reach = 2 * GLARE_REACH_PX + 1
    bright = cv2.dilate(image, np.ones((reach, reach), np.uint8))
    near = np.zeros(cheap.shape)
    near[inside] = bright[gv[inside].astype(int), gu[inside].astype(int)]
    levels = np.median(pk, axis=1)                                        # (T,)
    cheap &= inside & (near >= GLARE_FRACTION * levels[:, None])
    for t, j in zip(*np.nonzero(cheap), strict=True):
        tri, uv = tris[t], np.ascontiguousarray(uvs[t], dtype=np.float64)
        level = float(levels[t])
        pts, hid = perms[j], int(hidden[j])
        pose = _pose(cam, obj, pts, hid, uv, guess[t, j])
        if pose is None:
            continue
        rot = pose[:3, :3]
        p_cam = obj @ rot.T + pose[:3, 3]
        z = p_cam[:, 2]
        if (z <= 0.05).any() or rot[1, 1] < MIN_UPRIGHT:
            continue
        n_cam = normal @ rot.T
        facing = -(n_cam * p_cam).sum(1) / np.linalg.norm(p_cam, axis=1)
        if (facing < MIN_FACING_COS).any():
            continue
        ax = np.stack([cam.fx * r / z, cam.fy * r / z], axis=1)          # semi-axes, px
        ratio = c.area[tri] / (np.pi * ax[pts, 0] * ax[pts, 1])
        if (ratio < AREA_RANGE[0]).any() or (ratio > AREA_RANGE[1]).any():
            continue
        at = cam.project_image(p_cam[hid:hid + 1])[0]
        if not _glare(image, at, ax[hid], level, h, w):
            continue
        cand_of = np.full(4, -1)
        cand_of[pts] = tri
        found.append((float(np.abs(np.log(ratio)).sum()), cand_of, pose, level))
    if not found:
        return Acquisition("none", none, reason="no three blobs look like three of the "
                                                "target's points with the fourth in glare")
    # emitters outshine the room's spots: sets at under LEVEL_RATIO of the brightest set's
    # level are not the target (a grid of lamps on a wall fits a rectangle's corners too)
    top = max(f[3] for f in found)
    found = [f for f in found if f[3] >= LEVEL_RATIO * top]
    found.sort(key=lambda t: t[0])
    best = found[0]
    distinct = {tuple(f[1]) for f in found}
    if len(distinct) > 1:
        return Acquisition("ambiguous", none, best[0], f"{len(distinct)} sets of three blobs "
                           "fit three of the target's points", len(distinct))
    return Acquisition("found", best[1], best[0], "", 1, best[2])


def _pose(cam, obj: np.ndarray, pts: np.ndarray, hid: int, uv: np.ndarray,
          guess_px: np.ndarray) -> np.ndarray | None:
    """The pose ``cam_from_target`` (4, 4) that fits points ``obj[pts]`` (3, 3) m to ``uv``
    (3, 2) px: SQPnP on them and the hidden point ``obj[hid]`` put at ``guess_px`` (the
    parallelogram the three span, as an affine camera sees it), then Levenberg–Marquardt on
    the three alone from there (:func:`.label.solve_pose_points`). (P3P's own solutions are
    ill-conditioned for a rectangle's corners seen nearly face on: the pair of solutions near
    the true pose turns complex under 0.1 px of noise.)"""
    start = solve_pose_points(obj[np.r_[pts, hid]], np.vstack([uv, guess_px]), cam)
    return None if start is None else solve_pose_points(obj[pts], uv, cam, guess=start)


def _glare(image: np.ndarray, q: np.ndarray, ax: np.ndarray, level: float, h: int,
           w: int) -> bool:
    """Whether the hidden point's image at ``q`` (px, semi-axes ``ax`` px) lies in the image on
    pixels whose median reads at least :data:`GLARE_FRACTION` of ``level``."""
    if not np.isfinite(q).all():
        return False
    if q[0] < ax[0] + 1 or q[0] > w - 2 - ax[0] or q[1] < ax[1] + 1 or q[1] > h - 2 - ax[1]:
        return False
    x0, x1 = int(np.floor(q[0] - ax[0])), int(np.ceil(q[0] + ax[0])) + 1
    y0, y1 = int(np.floor(q[1] - ax[1])), int(np.ceil(q[1] + ax[1])) + 1
    yy, xx = np.mgrid[y0:y1, x0:x1]
    inside = ((xx - q[0]) / ax[0]) ** 2 + ((yy - q[1]) / ax[1]) ** 2 <= 1.0
    if not inside.any():
        return False
    return bool(np.median(image[y0:y1, x0:x1][inside]) >= GLARE_FRACTION * level)


__all__ = ["AREA_RANGE", "GLARE_FRACTION", "acquire_three"]
