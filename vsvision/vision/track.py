"""Window tracking: measure LEDs in small windows around predicted positions.

Predictions may come from the previous field, a filter (see ``vsvision.control``) or a model
(the cube projected from an estimated pose, :mod:`.label`). Each LED is measured in one window;
an LED whose window holds no spot (contrast too low, or the spot runs off the window) is reported
lost, and :func:`track` falls back to whole-field detection for the lost ones only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels as _k
from .detect import (
    BORDER,
    MISSING,
    Blobs,
    DetectorParams,
    _detect,
    _threshold,
    check_image,
    saturation_level,
)
from .label import assign


@dataclass(frozen=True)
class TrackerParams:
    """Settings of window tracking.

    Attributes
    ----------
    window_px : (height, width) of each window, px; large enough for the spot plus the
        prediction error plus a ring of background.
    min_contrast : float
        Grey levels a window's peak must exceed its background by.
    max_offset_px : float
        A centroid farther than this from the window's centre (px) is re-measured in a window
        re-centred on it (once).
    """

    window_px: tuple[int, int] = (11, 15)
    min_contrast: float = 20.0
    max_offset_px: float = 2.0


def track_windows(image: np.ndarray, predicted: np.ndarray,
                  params: TrackerParams | None = None, noise_sigma: float = 0.0) -> Blobs:
    """Measure one spot per predicted position, each in its own window.

    Parameters
    ----------
    image : (H, W) grey array.
    predicted : (M, 2) predicted pixel positions (px).
    params : tracking settings.
    noise_sigma : the image's noise standard deviation, grey levels.

    Returns
    -------
    Blobs of length M, in the order of ``predicted``; lost LEDs have NaN ``uv`` and quality
    ``MISSING``; windows shifted to stay inside the image ``BORDER``; saturated peaks
    ``SATURATED``.

    Notes
    -----
    Each window (:func:`.detect.measure_windows`, no threshold) is centred on the rounded
    prediction; a centroid more than ``max_offset_px`` from the window's centre is measured
    again in a window centred on it. An LED is lost when its prediction is NaN, its window's
    contrast is below ``min_contrast``, or its centroid stays more than ``max_offset_px + 1.5``
    px off centre.
    """
    return _track_windows(check_image(image), np.asarray(predicted, dtype=float).reshape(-1, 2),
                          params or _DEFAULT, noise_sigma)


def _track_windows(image: np.ndarray, predicted: np.ndarray, params: TrackerParams,
                   noise_sigma: float) -> Blobs:
    """:func:`track_windows` of a checked image and (M, 2) float predictions."""
    if len(predicted) == 0:
        return Blobs()
    wh, ww = params.window_px
    h, w = image.shape
    if wh < 3 or ww < 3 or wh > h or ww > w:
        raise ValueError(f"window_px {params.window_px} must be at least 3×3 and fit the image "
                         f"{h}×{w}")
    uv, area, peak, quality = _k.track_kernel(
        image, predicted, wh, ww, float(noise_sigma), float(params.min_contrast),
        float(params.max_offset_px), saturation_level(image, _DET))
    return Blobs(uv, area, peak, quality)


def track(image: np.ndarray, predicted: np.ndarray, params: TrackerParams | None = None,
          detector: DetectorParams | None = None, gate_px: float = 8.0) -> Blobs:
    """Window tracking with whole-field fallback for the LEDs it loses.

    Parameters
    ----------
    image : (H, W) grey array.
    predicted : (M, 2) predicted positions, px (NaN rows: no prediction, reported missing).
    params, detector : tracking and detection settings.
    gate_px : lost LEDs are matched one-to-one (:func:`.label.assign`) to fallback detections
        within this distance of their predictions.

    Returns
    -------
    Blobs of length M in the order of ``predicted``.
    """
    image = check_image(image)
    detector = detector or _DET
    predicted = np.asarray(predicted, dtype=float).reshape(-1, 2)
    stats = _threshold(image, detector)           # shared by the windows and the fallback
    out = _track_windows(image, predicted, params or _DEFAULT, stats[1])
    need = (out.quality == MISSING) & np.isfinite(predicted).all(axis=1)
    if need.any():
        found = _detect(image, detector, stats)
        if len(found):
            blob_of = assign(predicted[need], found.uv, gate_px)
            close = blob_of >= 0
            idx = np.flatnonzero(need)[close]
            src = blob_of[close]
            out.uv[idx] = found.uv[src]
            out.area[idx] = found.area[src]
            out.peak[idx] = found.peak[src]
            out.quality[idx] = found.quality[src]
    return out


_DEFAULT = TrackerParams()
_DET = DetectorParams()
__all__ = ["BORDER", "TrackerParams", "track", "track_windows"]
