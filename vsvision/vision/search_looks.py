"""The further looks of a whole-field search that finds nothing.

Used by :class:`.point_pipeline.PointPipeline`.

Each look is a pair of candidate settings (or None: the same candidates as the look before)
and acquisition settings (or None: the usual ones). In order:

- regions that are no spot cut at fractions of their peak: a dot whose top-hat region runs
  into compression artefacts (JPEG ringing), a gamma-lifted or over-exposed surround, a bright
  neighbour (more clutter candidates too: only as a further look); before a looser match:
  with one point merged into a lit area, a looser match completes the others with a blob
  alike (LEDs among lamps);
- the target seen steeply (50-65 deg off its normal): the similarity the basis pair defines
  places the other points farther off their blobs;
- those candidates with a looser match and a wider spread of areas: a target seen in strong
  perspective (close, turned), for a set large in the image only;
- dots seen close, too wide for the top-hat's element: a wider one, then with the split
  candidates and the perspective's looser match (seen close and turned);
- dots wider still: the image averaged down (usual, then looser match), the "wide" looks.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from ..target import PointTarget
from .acquire import AcquireParams, Acquisition
from .acquire_target import _consts
from .candidates import CandidateParams, Candidates

#: The match fraction of a second search when the first finds nothing (a target seen steeply).
STEEP_MATCH_FRACTION = 0.45
#: The match fraction of a further search, on the split candidates: a target seen in strong
#: perspective (a plate near the camera, turned), whose basis pair's similarity places the
#: other points up to half the pair's distance off.
PERSPECTIVE_MATCH_FRACTION = 0.6
#: ... and the areas of its dots may differ by this factor (near and far dots).
PERSPECTIVE_AREA_RATIO = 5.0
#: ... only for a target spanning this fraction of the image's larger side at least: strong
#: perspective is a target seen close, large in the image (four specks of a poster's print
#: fit a small square as loosely, the target nowhere in view).
PERSPECTIVE_MIN_SPAN = 0.25
#: The top-hat's element of a further search (dots seen close, wider than the usual one), px.
BIG_TOPHAT_PX = 101
#: The factors the last searches average the image down by (dots wider still: seen closer,
#: or by a camera of many pixels), each while the image is at least twice as wide as its
#: element there (:attr:`.candidates.CandidateParams.downscale`).
DOWNSCALES = (4, 8, 16)


def further_looks(cp: CandidateParams, ap: AcquireParams
                  ) -> tuple[list[tuple[CandidateParams | None, AcquireParams | None]], int]:
    """The looks after the first (candidates ``cp``, acquisition ``ap``), in order, and how
    many of them come before the wide ones (the image averaged down)."""
    looks: list[tuple[CandidateParams | None, AcquireParams | None]] = []
    if not cp.split:
        looks.append((replace(cp, split=True), None))
    if ap.match_fraction < STEEP_MATCH_FRACTION:
        looks.append((None, replace(ap, match_fraction=STEEP_MATCH_FRACTION)))
    persp = replace(ap, match_fraction=max(ap.match_fraction, PERSPECTIVE_MATCH_FRACTION),
                    max_area_ratio=max(ap.max_area_ratio, PERSPECTIVE_AREA_RATIO))
    looks.append((replace(cp, split=True), persp))
    if cp.tophat_px < BIG_TOPHAT_PX:
        looks.append((replace(cp, tophat_px=BIG_TOPHAT_PX,
                              max_area_px=max(cp.max_area_px, 0.8 * BIG_TOPHAT_PX ** 2)),
                      None))
        looks.append((replace(cp, tophat_px=BIG_TOPHAT_PX, split=True,
                              max_area_px=max(cp.max_area_px, 0.8 * BIG_TOPHAT_PX ** 2)),
                      persp))
    n_usual = len(looks)
    for f in DOWNSCALES:
        if cp.tophat_px * f > BIG_TOPHAT_PX:
            looks.append((replace(cp, downscale=f, split=False,
                                  max_area_px=max(cp.max_area_px,
                                                  0.8 * (f * cp.tophat_px) ** 2)), None))
            looks.append((None, persp))
    return looks, n_usual


def perspective_view_checked(acq: Acquisition, c: Candidates, params: AcquireParams | None,
                             shape: tuple[int, int], target: PointTarget | None = None
                             ) -> Acquisition:
    """``acq`` (found among candidates ``c`` with acquisition ``params``), or none if
    ``params`` is the perspective's looser match and the set spans less than
    :data:`PERSPECTIVE_MIN_SPAN` of the image's larger side (``shape`` (H, W)), or (with the
    planar ``target``) its blobs' areas, each over the area its point's neighbourhood takes
    in the image (the fitted homography's local scale), spread more than the usual
    ``max_area_ratio`` (:class:`.acquire.AcquireParams`): near dots are larger, as the
    perspective says, not any blob alike."""
    if acq.status != "found" or params is None or \
            params.match_fraction < PERSPECTIVE_MATCH_FRACTION:
        return acq
    why = ""
    if _span(c, acq.cand_of) < PERSPECTIVE_MIN_SPAN * max(shape):
        why = "a set too small in the image for a view in perspective"
    elif target is not None and target.is_planar and \
            _area_spread(c, acq.cand_of, target) > AcquireParams().max_area_ratio:
        why = "blob areas unlike the perspective of the view"
    if not why:
        return acq
    return replace(acq, status="none", cand_of=np.full_like(acq.cand_of, -1), reason=why)


def _area_spread(c: Candidates, cand_of: np.ndarray, target: PointTarget) -> float:
    """The largest ratio of two placed blobs' areas, each over its point's weight
    (:func:`.acquire_target._area_weights`) and the local area scale of the homography from
    the target's plane to the blobs (|det J| = |det H| / w³ at the point); 1 if none fits."""
    k_ = _consts(target)
    seen = np.flatnonzero(cand_of >= 0)
    if len(seen) < 4:
        return 1.0
    q, uv = k_.q[seen], c.uv[cand_of[seen]]
    h, _ = cv2.findHomography(q, uv, 0)
    if h is None:
        return 1.0
    w = q @ h[2, :2] + h[2, 2]
    scale = np.abs(np.linalg.det(h)) / np.abs(w) ** 3
    a = c.area[cand_of[seen]] / k_.weights[seen] / scale
    return float(a.max() / max(a.min(), 1e-12))


def _span(c: Candidates, cand_of: np.ndarray) -> float:
    """The largest distance between two blobs an acquisition placed, px."""
    uv = c.uv[cand_of[cand_of >= 0]]
    return float(np.hypot(*(uv[:, None] - uv[None]).transpose(2, 0, 1)).max()) if len(uv) else 0.0


__all__ = ["BIG_TOPHAT_PX", "DOWNSCALES", "PERSPECTIVE_AREA_RATIO", "PERSPECTIVE_MATCH_FRACTION",
           "PERSPECTIVE_MIN_SPAN", "STEEP_MATCH_FRACTION", "further_looks",
           "perspective_view_checked"]
