"""Checks that points tracked together move together: one point whose measurement slides onto
something beside it (a bright square of a checkerboard behind an LED) departs from the motion
the others share, a little more each image, while a pose fitted to all of them follows it;
and whether two acquisitions of a target in a row are one plausible motion."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry import plane_image
from . import _kernels_motion as _km
from ._kernels_second_look import PARTLY_MERGED_AREA

if TYPE_CHECKING:
    from .candidates import Candidates
    from .points import PointTracker

#: Pose-fit residual, px, from which tracked LEDs are checked for one drifting off the cube
#: (:meth:`.cube_windows.CubeWindows._rigid`; well-measured LEDs leave 0.01-0.03 px).
DRIFT_WATCH_PX = 0.1
#: Largest departure of a point's motion from the one predicted for it, px per image (LEDs
#: measured in the rendered rooms depart by 0.01-0.2 px a field; one sliding onto a bright
#: square beside it by 0.5-2.5 px).
DRIFT_TOL_PX = 0.4
#: A point drifts when its departure is also this many times every other point's.
DRIFT_RATIO = 3.0


def departures(step: np.ndarray) -> np.ndarray:
    """(M,) px: how far each point's step ``step`` (M, 2) px lies from the points' median
    step (their common motion, robust to one point's)."""
    step = np.asarray(step, dtype=float).reshape(-1, 2)
    return np.hypot(*(step - np.median(step, axis=0)).T)


def drifting(step: np.ndarray, tol_px: float = DRIFT_TOL_PX,
             ratio: float = DRIFT_RATIO) -> np.ndarray:
    """(M,) bool: the one point (if any) of M >= 4 whose step ``step`` (M, 2) px — its motion
    since the image before minus the motion predicted for it — departs from the points' median
    step by more than ``tol_px`` and ``ratio`` times as much as any other; all False
    otherwise (two departing alike cannot be told apart from the others moving)."""
    step = np.asarray(step, dtype=float).reshape(-1, 2)
    out = np.zeros(len(step), bool)
    if len(step) < 4:
        return out
    dep = departures(step)
    order = np.argsort(dep)
    worst, second = dep[order[-1]], dep[order[-2]]
    if worst > tol_px and worst > ratio * second:
        out[order[-1]] = True
    return out


#: Two acquisitions in a row stand for one motion when a similarity turning by at most this
#: (deg) and scaling by at most :data:`AGAIN_MAX_SCALE` (or its inverse) moves every point of
#: the first onto the second within :data:`AGAIN_FIT_PX` px (a labelling turned by a
#: symmetry of the target, a quarter turn of a square lattice, is no motion between images).
AGAIN_MAX_TURN_DEG = 20.0
AGAIN_MAX_SCALE = 1.25
AGAIN_FIT_PX = 3.0


def plausible_motion(a: np.ndarray, b: np.ndarray, fit_px: float | None = None) -> bool:
    """Whether points ``a`` (K, 2) px moved to ``b`` (K, 2) px as a similarity within the
    limits above (least squares, complex-number form ``b = s·a + t``; each point within
    ``fit_px`` of it, default :data:`AGAIN_FIT_PX`)."""
    sim = _similarity(a, b)
    if sim is None:
        return False
    za, zb = a[:, 0] + 1j * a[:, 1], b[:, 0] + 1j * b[:, 1]
    ca, cb = za - za.mean(), zb - zb.mean()
    scale = abs(sim)
    if not 1.0 / AGAIN_MAX_SCALE <= scale <= AGAIN_MAX_SCALE:
        return False
    if abs(np.degrees(np.angle(sim))) > AGAIN_MAX_TURN_DEG:
        return False
    return float(np.max(np.abs(cb - sim * ca))) <= (AGAIN_FIT_PX if fit_px is None else fit_px)


def _similarity(a: np.ndarray, b: np.ndarray, keep: np.ndarray | None = None
                ) -> complex | None:
    """The least-squares similarity's factor ``s`` of the points ``keep`` (K,) bool (default
    all) at ``a`` (K, 2) px moved to ``b`` (K, 2) px (``b - mean(b) = s · (a - mean(a))`` in
    complex numbers; :func:`._kernels_motion._similarity`), None when the points coincide."""
    keep = np.ones(len(a), bool) if keep is None else keep
    _, _, _, _, zr, zi, den = _km._similarity(a, b, keep)
    return None if den <= 0 else complex(zr, zi) / den


def plane_map(q: np.ndarray, uv: np.ndarray, keep: np.ndarray,
              predict_only: bool = False) -> np.ndarray | None:
    """:func:`vsvision.geometry.plane_image` (the images (N, 2) px of plane points ``q``
    (N, 2) under the map fitted to the points ``keep`` (N,) bool at ``uv`` (N, 2) px), its
    three-point affine case compiled (:func:`._kernels_motion.affine3`; NaN rows of ``q``
    give NaN rows)."""
    if np.count_nonzero(keep) == 3:
        out = np.full((len(q), 2), np.nan)
        return out if _km.affine3(q, uv, keep, out) else None
    return plane_image(q, uv, keep, predict_only)


#: An acquisition confirmed stands only if, from the image it was made in to the last one
#: confirming it, no point stayed put — moved less than this fraction of the others' median
#: motion — while departing from the similarity the others moved by (fitted without it) by
#: more than :data:`CONFIRM_FIT_FRACTION` of their spread (:data:`AGAIN_FIT_PX` at least): a
#: lamp fixed in the image, taken for an LED of a board moving past it (a camera watching a
#: robot). A view's perspective changing moves no point that way.
CONFIRM_STILL_FRACTION = 0.3
CONFIRM_FIT_FRACTION = 0.1


def moved_apart(first: np.ndarray, now: np.ndarray) -> bool:
    """Whether one of the points at ``first`` (N, 2) px and now at ``now`` (N, 2) px (NaN
    rows: not in both; four or more) stayed put while the others moved, as
    :data:`CONFIRM_STILL_FRACTION` and :data:`CONFIRM_FIT_FRACTION` say."""
    return stayed_put(first, now) is not None


#: Over many images (``affine``), a point stayed put only if it departs from the map of the
#: others' places then to now by this fraction of their spread: on ViSP's recording of a
#: plate in perspective (500 images) a dot that stayed put while the others moved departed
#: by up to 0.118 of their spread from their affine map, over 50 and 100 images (by 0.25 and
#: 0.39 from their similarity).
WATCH_FIT_FRACTION = 0.2


def stayed_put(first: np.ndarray, now: np.ndarray, affine: bool = False) -> int | None:
    """The first of the points at ``first`` (N, 2) px and now at ``now`` (N, 2) px (NaN
    rows: not in both; four or more) that stayed put while the others moved, as
    :data:`CONFIRM_STILL_FRACTION` and :data:`CONFIRM_FIT_FRACTION` say; None if none did.
    With ``affine`` (over many images: a view's perspective changes), the others' motion is
    the map of their places then to now (:func:`plane_map`: the affine map of three, a
    homography of more), not their similarity, and the departure must be
    :data:`WATCH_FIT_FRACTION` of their spread."""
    both = np.flatnonzero(np.isfinite(first[:, 0]) & np.isfinite(now[:, 0]))
    if len(both) < 4:
        return None
    za, zb = first[both, 0] + 1j * first[both, 1], now[both, 0] + 1j * now[both, 1]
    step = np.abs(zb - za)
    # (the others' median is at most the whole set's value at the upper middle: none below a
    # fraction of that stayed put, the usual case, told at once; nor while the whole set
    # moved less than a third of AGAIN_FIT_PX: no departure could pass it)
    srt = np.sort(step)
    n = len(srt)
    if 0.5 * float(srt[(n - 1) // 2] + srt[n // 2]) < AGAIN_FIT_PX / 3:
        return None
    for k in np.flatnonzero(step < CONFIRM_STILL_FRACTION * float(srt[(n + 1) // 2])):
        o = np.arange(len(both)) != k
        rest = np.delete(srt, np.searchsorted(srt, step[k]))     # (the others', in order)
        if step[k] >= CONFIRM_STILL_FRACTION * 0.5 * float(rest[(n - 2) // 2] +
                                                            rest[(n - 1) // 2]):
            continue
        spread = float(np.max(np.abs(za[o] - za[o].mean())))
        if affine:
            moved = plane_map(first[both], now[both], o)
            if moved is None:
                continue
            off = float(np.hypot(*(moved[k] - now[both[k]])))
        else:
            sim = _similarity(first[both], now[both], o)
            if sim is None:
                continue
            off = abs(zb[o].mean() + sim * (za[k] - za[o].mean()) - zb[k])
        frac = WATCH_FIT_FRACTION if affine else CONFIRM_FIT_FRACTION
        if off > max(AGAIN_FIT_PX, frac * spread):
            return int(both[k])
    return None


def fixed_spots(first: np.ndarray, now: np.ndarray) -> np.ndarray:
    """The points at ``first`` (N, 2) px and now at ``now`` (N, 2) px (NaN rows: lost) that
    stayed put while the others moved: indices (K,) of those that moved by less than
    :data:`CONFIRM_STILL_FRACTION` of the median motion (not of the largest: one point
    sliding far, onto something else, leaves the others no less moved). An acquisition of
    four points made on two such spots (lamps fixed in the image) gives none of its ids to
    trust, where one spot taken for a point leaves the others' labelling right."""
    step = np.hypot(*(now - first).T)
    if not np.isfinite(step).any():
        return np.zeros(0, int)
    return np.flatnonzero(step < CONFIRM_STILL_FRACTION * np.nanmedian(step))


#: A target whose every point was lost at once and is found again as if no velocity were
#: known stands if its points moved as a plausible similarity within this fraction of their
#: spread (:data:`AGAIN_FIT_PX` at least: the view's perspective may change in a jerk).
JUMP_FIT_FRACTION = 0.05


def jumped(tracker: PointTracker, image: np.ndarray, pred: np.ndarray) -> tuple | None:
    """The measurement of :meth:`.points.PointTracker.step` (the kernel's tuple) of an image
    in which the tracker lost every point at once, searched again as if no velocity were
    known — the whole target jumped (a jerk of the robot from rest, an image dropped) —
    if three or more points are found and moved as a plausible similarity (within
    :data:`JUMP_FIT_FRACTION` of their spread); else None. ``pred`` (N, 2) px: the
    predictions."""
    again = tracker.measure_unknown_velocity(image, pred)
    ok = again[2] & np.isfinite(tracker.uv[:, 0])
    if ok.sum() < 3:
        return None
    tol = max(AGAIN_FIT_PX, JUMP_FIT_FRACTION * float(np.ptp(tracker.uv[ok], axis=0).max()))
    return again if plausible_motion(tracker.uv[ok], again[0][ok, :2], tol) else None


#: A search while three points or more are measured places each lost one within this
#: fraction of its distance to the nearest measured point from where their geometry puts it
#: (an affine map of three drifts off a plate seen in changing perspective).
PREDICTED_AGREE_FRACTION = 0.35


def places_lost_points(tracker: PointTracker, c: Candidates, cand_of: np.ndarray,
                       uv: np.ndarray) -> bool:
    """Whether an acquisition (``cand_of`` (N,) into candidates ``c``) made while a
    :class:`.points.PointTracker` measures points at ``uv`` (N, 2) px (NaN: lost) places each
    lost point on a blob seen whole (not cut by the image's edge) and within
    :data:`PREDICTED_AGREE_FRACTION` of its distance to the nearest measured point (3 px at
    least) from where the measured ones' geometry (three or more) puts it — four points fit
    any blob for the fourth, and a clutter spot alike the dots beyond the plate would take a
    hidden dot's id — and never a point just lost (its track coasting) on a blob
    :data:`._kernels_second_look.PARTLY_MERGED_AREA` times its area (merged with a blob alike
    passing by)."""
    tracked = np.isfinite(uv[:, 0])
    new = ~tracked & (cand_of >= 0)
    if not new.any():
        return True
    ref = np.where(new & np.isfinite(tracker.uv[:, 0]), tracker.ref_area, np.nan)
    if (c.area[np.maximum(cand_of, 0)] > PARTLY_MERGED_AREA * ref).any():
        return False
    if tracked.sum() < 3:
        return True                    # (two points' similarity predicts too loosely)
    if c.clipped[cand_of[new]].any():
        return False
    model = tracker.model(uv, tracked)
    if model is None:
        return True
    want = model[new]
    near = np.min(np.hypot(*(want[:, None] - uv[tracked][None]).transpose(2, 0, 1)), axis=1)
    off = np.hypot(*(c.uv[cand_of[new]] - want).T)
    return bool((off <= np.maximum(3.0, PREDICTED_AGREE_FRACTION * near)).all())


__all__ = [
    "AGAIN_FIT_PX",
    "AGAIN_MAX_SCALE",
    "AGAIN_MAX_TURN_DEG",
    "CONFIRM_FIT_FRACTION",
    "CONFIRM_STILL_FRACTION",
    "DRIFT_RATIO",
    "DRIFT_TOL_PX",
    "DRIFT_WATCH_PX",
    "JUMP_FIT_FRACTION",
    "PREDICTED_AGREE_FRACTION",
    "WATCH_FIT_FRACTION",
    "departures",
    "drifting",
    "fixed_spots",
    "jumped",
    "moved_apart",
    "places_lost_points",
    "plane_map",
    "plausible_motion",
    "stayed_put",
]
