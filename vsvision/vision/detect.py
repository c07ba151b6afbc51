"""LED blob detection over a whole field and sub-pixel centroids in windows.

Detection: threshold (fixed, or automatic from the field's background and peak), 8-connected
regions, rejection of regions too small, too large or too elongated, flagging of merged blobs
(two LEDs touching) and of blobs at the border or saturated. Centroids: intensity-weighted over a
window around each region, after subtracting the window's own background (the mean of its
outermost ring of pixels), shared with the window tracker (:mod:`.track`). The pixel work is done
by compiled kernels (:mod:`._kernels`), one call per field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import InputError
from . import _kernels as _k

cv2.setNumThreads(1)  # OpenCV's threading slows these small images down

#: Quality codes of a measured blob, as written in CSV files. One value per row; where several
#: apply, the first of ``merged, occluded, saturated, blurred, border, ok`` is written
#: (:data:`QUALITY_PRECEDENCE`). ``missing``: a point expected and not measured; ``ambiguous``:
#: the target's points could not be told apart in that image.
QUALITY_NAMES = ("ok", "merged", "border", "saturated", "missing", "occluded", "blurred",
                 "ambiguous")
OK, MERGED, BORDER, SATURATED, MISSING, OCCLUDED, BLURRED, AMBIGUOUS = range(8)
QUALITY_PRECEDENCE = (MERGED, OCCLUDED, SATURATED, BLURRED, BORDER, OK)


@dataclass(frozen=True)
class DetectorParams:
    """Settings of whole-field detection.

    Attributes
    ----------
    threshold : float or None
        Fixed threshold in the input's grey levels; ``None`` chooses it automatically as
        ``background + auto_fraction·(max - background)``.
    auto_fraction : float
        Fraction of the field's contrast used by the automatic threshold.
    min_contrast : float
        Grey levels by which the field's maximum must exceed its background for any blob.
    min_area_px, max_area_px : float
        Accepted area of one thresholded region, px² (a merged blob may reach twice the max).
    max_elongation : float
        Largest ratio of principal standard deviations of one LED image (a field makes 3×2 px
        ellipses of round spots: 1.5); more elongated regions are flagged merged if their area
        allows two LEDs, and rejected beyond twice this ratio.
    merge_area_factor : float
        With 3 or more regions, one larger than this factor times the median area is merged.
    margin_px : int
        Pixels added around each region's bounding box for its centroid window.
    max_window_px : int
        Largest centroid window side, px.
    saturation : float or None
        Grey level at or above which a peak is saturated; ``None``: the input type's maximum.
    """

    threshold: float | None = None
    auto_fraction: float = 0.3
    min_contrast: float = 20.0
    min_area_px: float = 3.0
    max_area_px: float = 400.0
    max_elongation: float = 2.0
    merge_area_factor: float = 1.7
    margin_px: int = 3
    max_window_px: int = 41
    saturation: float | None = None

    def __post_init__(self) -> None:
        if self.threshold is not None and not np.isfinite(self.threshold):
            raise ValueError(f"threshold must be finite, got {self.threshold}")
        if not 0 < self.auto_fraction < 1:
            raise ValueError(f"auto_fraction must be in (0, 1), got {self.auto_fraction}")
        if not 0 < self.min_area_px <= self.max_area_px:
            raise ValueError("need 0 < min_area_px <= max_area_px")
        if self.margin_px < 1 or self.max_window_px < 3:
            raise ValueError("need margin_px >= 1 and max_window_px >= 3")


@dataclass
class Blobs:
    """Measured blobs of one image (K of them).

    Attributes
    ----------
    uv : (K, 2) float array, px, sub-pixel centroids (NaN where missing).
    area : (K,) float array, px², thresholded area.
    peak : (K,) float array, input grey levels, brightest pixel.
    quality : (K,) int array, codes of :data:`QUALITY_NAMES`.
    """

    uv: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    area: np.ndarray = field(default_factory=lambda: np.empty(0))
    peak: np.ndarray = field(default_factory=lambda: np.empty(0))
    quality: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int8))

    def __len__(self) -> int:
        return len(self.uv)

    def subset(self, idx: np.ndarray) -> Blobs:
        """Blobs ``idx`` (an index or boolean array)."""
        return Blobs(self.uv[idx], self.area[idx], self.peak[idx], self.quality[idx])


def check_image(image: np.ndarray) -> np.ndarray:
    """A 2-D grey image of a supported type (uint8, uint16, float32; float64 is converted),
    else :class:`InputError` (also for an empty image or a float image with NaN or infinite
    pixels)."""
    if not isinstance(image, np.ndarray) or image.ndim != 2:
        raise InputError(f"image must be a 2-D grey array, got "
                         f"{getattr(image, 'shape', type(image).__name__)}")
    if image.dtype not in (np.uint8, np.uint16, np.float32):
        if image.dtype != np.float64:
            raise InputError(f"image type {image.dtype} not supported (uint8, uint16 or "
                             f"float32)")
        image = image.astype(np.float32)
    if image.size == 0:
        raise InputError("image is empty")
    if image.dtype == np.float32 and not np.isfinite(image).all():
        raise InputError("image has NaN or infinite pixels")
    return np.ascontiguousarray(image)


_TYPE_MAX = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}


def saturation_level(image: np.ndarray, params: DetectorParams) -> float:
    """Grey level counted as saturated for this image."""
    if params.saturation is not None:
        return float(params.saturation)
    return _TYPE_MAX.get(image.dtype, np.inf)


def auto_threshold(image: np.ndarray, params: DetectorParams) -> tuple[float | None, float]:
    """The detection threshold (grey levels; ``None`` when the field has no contrast) and the
    field's noise standard deviation (grey levels), both from a sparse sample of the field.

    Threshold ``background + auto_fraction·(max - background)``, the background the median of
    ``image[::8, ::16]``; noise from the median absolute difference of neighbouring pixels
    over every 16th row (blind to flat regions such as the cube's faces)."""
    image = check_image(image)
    t, sigma, _ = _threshold(image, params)
    return t, sigma


def field_stats(image: np.ndarray) -> tuple[np.ndarray, float, float, float]:
    """A checked image's per-row maxima ``(H,)``, maximum, background (the median of
    ``image[::8, ::16]``) and noise standard deviation (grey levels), as
    :func:`auto_threshold` takes them."""
    if image.dtype == np.uint8:
        rowmax, vmax, bg, mad = _k.field_stats_u8(image)
    else:
        rowmax = image.max(axis=1)
        vmax = float(rowmax.max())
        sub = image[::8, ::16].ravel()
        bg = float(np.partition(sub, sub.size // 2)[sub.size // 2])
        mad = _neighbour_mad(image)
    return rowmax, float(vmax), float(bg), _mad_sigma(mad)


def noise_sigma(image: np.ndarray) -> float:
    """A checked image's noise standard deviation, grey levels, as :func:`field_stats` gives
    it (from the median absolute difference of horizontal neighbours), alone."""
    mad = _k.neighbour_mad_u8(image) if image.dtype == np.uint8 else _neighbour_mad(image)
    return float(_mad_sigma(mad))


def _mad_sigma(mad: float) -> float:
    """The standard deviation of Gaussian noise whose neighbours' differences have the
    median absolute value ``mad`` (grey levels)."""
    return mad / (0.6745 * np.sqrt(2.0))


def _neighbour_mad(image: np.ndarray) -> float:
    """:func:`._kernels.neighbour_mad_u8` of an image of another type."""
    rows = image[4::16, :256].astype(np.float64)
    d = np.abs(rows[:, 1:] - rows[:, :-1]).ravel()
    return float(np.partition(d, d.size // 2)[d.size // 2]) if d.size else 0.0


def _threshold(image: np.ndarray, params: DetectorParams) -> tuple[float | None, float,
                                                                    np.ndarray]:
    """:func:`auto_threshold` of a checked image, with the per-row maxima ``(H,)``."""
    rowmax, vmax, bg, sigma = field_stats(image)
    if vmax - bg < params.min_contrast:
        return None, sigma, rowmax
    if params.threshold is not None:
        return float(params.threshold), sigma, rowmax
    return bg + params.auto_fraction * (vmax - bg), sigma, rowmax


def measure_windows(image: np.ndarray, origins: np.ndarray, size: tuple[int, int],
                    threshold: float | None = None, noise_sigma: float = 0.0,
                    moments: bool = False) -> tuple[np.ndarray, ...]:
    """Background-subtracted intensity centroids in equal-sized windows.

    The background of each window is the mean of its outermost ring of pixels; the centroid
    weights are the pixels' excess over it, kept only where that excess is above
    ``max(4·noise_sigma, 1.5 % of the window's contrast)``, so that background noise far from
    the spot adds nothing (a tight support without the bias of a high threshold). A window
    whose ring is not flat (its standard deviation above ``2·noise_sigma + 1``: an LED on a
    step of the background, such as the cube's silhouette) finds the step's line where the ring
    crosses between its low and high levels, takes each pixel's background from its side, and
    weighs the spot's coverage fraction over its support.

    Parameters
    ----------
    image : (H, W) C-contiguous array.
    origins : (K, 2) int array, ``(x0, y0)`` top-left pixel of each window, inside the image.
    size : ``(wh, ww)`` window height and width, px (both ≥ 3).
    threshold : grey level for the area count (pixels above it); ``None``: above half the peak.
    noise_sigma : the image's noise standard deviation, grey levels.
    moments : also return the spot's second moments.

    Returns
    -------
    uv : (K, 2) centroids, px (NaN where the window holds no signal).
    area : (K,) pixels above the threshold, px².
    peak : (K,) brightest pixel, grey levels.
    contrast : (K,) peak minus the window's background, grey levels.
    cov : (K, 3) weighted second moments ``(σuu, σvv, σuv)``, px²; only with ``moments``.
    """
    image = check_image(image)
    wh, ww = size
    origins = np.asarray(origins, dtype=np.int64).reshape(-1, 2)
    h, w = image.shape
    if wh < 3 or ww < 3 or wh > h or ww > w:
        raise ValueError(f"window size {size} must be at least 3×3 and fit the image {h}×{w}")
    if len(origins) and ((origins < 0).any() or (origins[:, 0] > w - ww).any()
                         or (origins[:, 1] > h - wh).any()):
        raise ValueError("every window must lie inside the image")
    m = _k.measure_windows(image, origins, wh, ww,
                           np.nan if threshold is None else float(threshold), float(noise_sigma))
    out = (m[:, :2].copy(), m[:, 2].copy(), m[:, 3].copy(), m[:, 4].copy())
    return out + (m[:, 5:].copy(),) if moments else out


def window_origins(centers: np.ndarray, size: tuple[int, int],
                   shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Top-left corners ``(K, 2)`` of windows of ``size`` centred on ``centers`` (px), shifted to
    stay inside an image of ``shape``; and a (K,) bool, True where a window had to be shifted."""
    wh, ww = size
    h, w = shape
    want = np.rint(np.asarray(centers, dtype=float) - [(ww - 1) / 2, (wh - 1) / 2]).astype(int)
    got = np.minimum(np.maximum(want, 0), [w - ww, h - wh])
    return got, (got != want).any(axis=1)


def elongation(cov: np.ndarray) -> np.ndarray:
    """Ratio of principal standard deviations from second moments ``(K, 3)`` → ``(K,)``."""
    suu, svv, suv = cov[:, 0], cov[:, 1], cov[:, 2]
    tr = suu + svv
    disc = np.sqrt((suu - svv) ** 2 + 4 * suv**2)
    return np.sqrt(np.maximum(tr + disc, 0.0) / np.maximum(tr - disc, 1e-9))


def detect(image: np.ndarray, params: DetectorParams | None = None) -> Blobs:
    """Find LED blobs over a whole image.

    The threshold (:func:`auto_threshold`) splits the image into 8-connected regions; regions
    whose bounding box is smaller than ``min_area_px`` or wider or taller than
    ``max_window_px`` are dropped; each remaining region is measured in a window of one common
    size (the largest box plus ``margin_px`` on each side, :func:`measure_windows`). A region
    more elongated than ``max_elongation`` (or, among 3 or more, larger than
    ``merge_area_factor`` times the median area) is a merged pair when its area allows two
    LEDs; regions outside the area limits or beyond twice the elongation are rejected. When
    fewer than four blobs are found and more pixels lie above the automatic threshold than
    they and one region too large hold (a surface above it: the cube's side), the threshold
    is taken again over that surface's level (the median of the pixels above the first).

    Parameters
    ----------
    image : (H, W) grey array (uint8, uint16 or float32).
    params : detection settings.

    Returns
    -------
    Blobs, sorted by ``v`` then ``u``; merged blobs flagged ``MERGED`` (their centroid is that of
    the merged region, not of either LED), blobs touching the image border ``BORDER``, blobs
    whose peak reaches saturation ``SATURATED``.
    """
    params = params or _DEFAULT
    image = check_image(image)
    stats = _threshold(image, params)
    blobs = _detect(image, params, stats)
    t = stats[0]
    if t is not None and params.threshold is None and len(blobs) < 4:
        # a surface above the threshold — a side of the cube lifted over it by the camera's
        # gain or gamma, or dim or defocused LEDs — holds the LEDs in one region with it: the
        # threshold is taken again over that surface's level (the median above the first)
        above = image > t
        if int(np.count_nonzero(above)) > float(blobs.area.sum()) + params.max_area_px:
            level, vmax = float(np.median(image[above])), float(stats[2].max())
            if vmax - level >= params.min_contrast:
                again = _detect(image, params, (level + params.auto_fraction * (vmax - level),
                                                stats[1], stats[2]))
                if len(again) > len(blobs):
                    blobs = again
    return blobs


def _detect(image: np.ndarray, params: DetectorParams,
            stats: tuple[float | None, float, np.ndarray]) -> Blobs:
    """:func:`detect` of a checked image whose :func:`_threshold` is ``stats``."""
    t, sigma, rowmax = stats
    if t is None:
        return Blobs()
    uv, area, peak, quality = _k.detect_kernel(
        image, rowmax, t, sigma, params.min_area_px, params.max_area_px, params.max_elongation,
        params.merge_area_factor, params.margin_px, params.max_window_px,
        saturation_level(image, params))
    return Blobs(uv, area, peak, quality)


_DEFAULT = DetectorParams()


@dataclass
class PointResult:
    """One image's measurement of a target's points, or of unlabelled blobs.

    Attributes
    ----------
    blobs : the measured blobs (K).
    ids : (K,) point id per blob (-1: unlabelled).
    track_ids : (K,) persistent track id per blob.
    missing : ids of points not measured.
    missing_quality : the quality written for them (``missing`` or ``ambiguous``).
    """

    blobs: Blobs
    ids: np.ndarray
    track_ids: np.ndarray
    missing: np.ndarray
    missing_quality: int = MISSING
