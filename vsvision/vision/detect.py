"""LED blob detection over a whole field and sub-pixel centroids in windows.

Detection: threshold (fixed, or automatic from the field's background and peak), external contours
(OpenCV), rejection of regions too small, too large or too elongated, flagging of merged blobs
(two LEDs touching) and of blobs at the border or saturated. Centroids: intensity-weighted over a
window around each region, after subtracting the window's own background (the median of its
outermost ring of pixels) — one vectorised computation over all windows, shared with the window
tracker (:mod:`.track`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import InputError

cv2.setNumThreads(1)  # OpenCV's threading slows these small images down

#: Quality codes of a measured blob, as written in CSV files.
QUALITY_NAMES = ("ok", "merged", "border", "saturated", "missing")
OK, MERGED, BORDER, SATURATED, MISSING = range(5)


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
    """A 2-D grey image of a supported type (uint8, uint16, float32), else :class:`InputError`."""
    if not isinstance(image, np.ndarray) or image.ndim != 2:
        raise InputError(f"image must be a 2-D grey array, got "
                         f"{getattr(image, 'shape', type(image).__name__)}")
    if image.dtype not in (np.uint8, np.uint16, np.float32):
        if image.dtype == np.float64:
            return image.astype(np.float32)
        raise InputError(f"image type {image.dtype} not supported (uint8, uint16 or float32)")
    if image.size == 0:
        raise InputError("image is empty")
    return np.ascontiguousarray(image)


_TYPE_MAX = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}


def saturation_level(image: np.ndarray, params: DetectorParams) -> float:
    """Grey level counted as saturated for this image."""
    if params.saturation is not None:
        return float(params.saturation)
    return _TYPE_MAX.get(image.dtype, np.inf)


def auto_threshold(image: np.ndarray, params: DetectorParams) -> tuple[float | None, float]:
    """The detection threshold (grey levels; ``None`` when the field has no contrast) and the
    field's noise standard deviation (grey levels), both from a sparse sample of the field."""
    _, vmax, _, _ = cv2.minMaxLoc(image)
    sub = image[::8, ::16].ravel()
    n = sub.size
    part = np.partition(sub, n // 2)
    bg = float(part[n // 2])
    # Noise from neighbouring-pixel differences: blind to flat regions such as the cube's faces.
    rows = image[4::16, :256].astype(np.int32 if image.dtype != np.float32 else np.float32)
    d = np.abs(rows[:, 1:] - rows[:, :-1]).ravel()
    sigma = float(np.partition(d, d.size // 2)[d.size // 2]) / (0.6745 * np.sqrt(2.0))
    if vmax - bg < params.min_contrast:
        return None, sigma
    if params.threshold is not None:
        return float(params.threshold), sigma
    return bg + params.auto_fraction * (vmax - bg), sigma


@functools.lru_cache(maxsize=64)
def _window_basis(wh: int, ww: int, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat pixel offsets ``(P,)`` of a window in an image of row ``stride``, the mask of its
    outer ring ``(P,)`` and the moment basis ``(P, 6)`` = ``1, u, v, u², v², uv`` (window px)."""
    v, u = np.mgrid[:wh, :ww]
    offsets = (v * stride + u).ravel()
    ring = ((v == 0) | (v == wh - 1) | (u == 0) | (u == ww - 1)).ravel()
    u = u.ravel().astype(np.float32)
    v = v.ravel().astype(np.float32)
    basis = np.stack([np.ones_like(u), u, v, u * u, v * v, u * v], 1)
    return offsets, ring, basis


@functools.lru_cache(maxsize=64)
def _ring_path(wh: int, ww: int) -> tuple[np.ndarray, ...]:
    """Rows and columns of a window's outer ring, in order around it (clockwise); the index of
    each ring pixel's successor; the window's row and column grids."""
    ys = [0] * ww + list(range(1, wh)) + [wh - 1] * (ww - 1) + list(range(wh - 2, 0, -1))
    xs = list(range(ww)) + [ww - 1] * (wh - 1) + list(range(ww - 2, -1, -1)) + [0] * (wh - 2)
    n = len(ys)
    vv, uu = np.mgrid[:wh, :ww]
    return np.array(ys), np.array(xs), (np.arange(n) + 1) % n, vv, uu


def _quantile_sorted(x: np.ndarray, q: float) -> float:
    """Linear-interpolated quantile ``q`` (0..1) of an already sorted 1-D array."""
    pos = q * (len(x) - 1)
    i = int(pos)
    j = min(i + 1, len(x) - 1)
    return float(x[i] + (pos - i) * (x[j] - x[i]))


def _step_weights(win: np.ndarray, level: float, peak: float) -> np.ndarray:
    """Centroid weights of a spot lying over a straight step of the background.

    The step's line is found where the ring crosses from its low to its high level (two
    crossings); each pixel's background is the level of its side. A spot pixel covering a
    fraction ``c`` of the pixel over a background ``b`` reads ``b + c·(peak - b)``, so ``c`` is
    recovered on either side, and the weights are ``c`` over the spot's support (pixels above
    the high level, grown by one pixel). Without exactly two crossings, the weights are the
    excess over the high level.
    """
    wh, ww = win.shape
    ys, xs, nxt_all, vv, uu = _ring_path(wh, ww)
    r = win[ys, xs]
    rs = np.sort(r)
    lo_v, hi_v = _quantile_sorted(rs, 0.1), _quantile_sorted(rs, 0.9)
    high = r > 0.5 * (lo_v + hi_v)
    core = win > hi_v + level
    grown = core.copy()
    grown[1:] |= core[:-1]
    grown[:-1] |= core[1:]
    g2 = grown.copy()
    g2[:, 1:] |= grown[:, :-1]
    g2[:, :-1] |= grown[:, 1:]
    trans = np.flatnonzero(high != high[nxt_all])
    n_high = int(high.sum())
    if len(trans) != 2 or n_high in (0, len(r)):
        return np.maximum(win - (hi_v + level), 0.0)
    nxt = nxt_all[trans]
    px = 0.5 * (xs[trans] + xs[nxt])
    py = 0.5 * (ys[trans] + ys[nxt])
    side = (px[1] - px[0]) * (vv - py[0]) - (py[1] - py[0]) * (uu - px[0])
    ring_side = side[ys, xs]
    hi_pos = 2 * int(np.count_nonzero(ring_side[high] > 0)) > n_high   # the high side's sign
    r_sum, hi_sum = float(r.sum()), float(r[high].sum())
    lo_level, hi_level = (r_sum - hi_sum) / (len(r) - n_high), hi_sum / n_high
    bgimg = np.where((side > 0) == hi_pos, hi_level, lo_level)
    cov = np.clip((win - bgimg) / np.maximum(peak - bgimg, 1e-6), 0.0, 1.0)
    return (cov * g2).astype(np.float32)


def measure_windows(image: np.ndarray, origins: np.ndarray, size: tuple[int, int],
                    threshold: float | None = None, noise_sigma: float = 0.0,
                    moments: bool = False) -> tuple[np.ndarray, ...]:
    """Background-subtracted intensity centroids in equal-sized windows, vectorised.

    The background of each window is the mean of its outermost ring of pixels; the centroid
    weights are the pixels' excess over it, kept only where that excess is above
    ``max(4·noise_sigma, 1.5 % of the window's contrast)``, so that background noise far from
    the spot adds nothing (a tight support without the bias of a high threshold). A window
    whose ring is not flat (an LED on a step of the background, such as the cube's silhouette)
    weighs the excess over the ring's brightest pixel instead. All windows are reduced together
    by matrix products.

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
    wh, ww = size
    offsets, ring, basis = _window_basis(wh, ww, image.shape[1])
    start = origins[:, 1] * image.shape[1] + origins[:, 0]
    win = np.take(image.reshape(-1), start[:, None] + offsets).astype(np.float32)   # (K, P)
    # Background. Where the window's outer ring is flat (its spread no more than the noise
    # explains), the ring's mean is subtracted and pixels above the support level weigh their
    # excess. Where it is not (an LED on the cube's silhouette: a step under the spot), the
    # weights are the excess over the ring's brightest level plus the support level, so that
    # neither side of the step weighs in.
    rv = win[:, ring]
    bg = rv.mean(axis=1)
    flat = rv.std(axis=1) <= 2.0 * noise_sigma + 1.0
    peak = win.max(axis=1)
    contrast = peak - bg
    lev = (bg + 0.5 * contrast) if threshold is None else np.float32(threshold)
    area = (win > np.reshape(lev, (-1, 1))).astype(np.float32) @ basis[:, 0]
    level = np.maximum(0.015 * contrast, 4.0 * noise_sigma)
    steps = [(i, _step_weights(win[i].reshape(wh, ww), float(level[i]), float(peak[i])))
             for i in np.flatnonzero(~flat)]
    win -= bg[:, None]
    win *= win > level[:, None]
    for i, weights in steps:
        win[i] = weights.ravel()
    mom = win @ (basis if moments else basis[:, :3])                      # (K, 3 or 6)
    sw = mom[:, 0]
    inv = 1.0 / np.maximum(sw, 1e-30)
    inv[sw <= 0] = np.nan
    cu = mom[:, 1] * inv
    cv = mom[:, 2] * inv
    uv = np.empty((len(origins), 2))
    uv[:, 0] = origins[:, 0] + cu
    uv[:, 1] = origins[:, 1] + cv
    if not moments:
        return uv, area, peak, contrast
    cov = mom[:, 3:] * inv[:, None]
    cov[:, 0] -= cu * cu
    cov[:, 1] -= cv * cv
    cov[:, 2] -= cu * cv
    return uv, area, peak, contrast, cov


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
    t, sigma = auto_threshold(image, params)
    if t is None:
        return Blobs()
    if image.dtype == np.uint8:
        mask = cv2.threshold(image, t, 255, cv2.THRESH_BINARY)[1]
    else:
        mask = cv2.compare(image, t, cv2.CMP_GT)
    contours = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
    # Per-region bookkeeping on a handful of boxes is cheaper in plain Python than in numpy.
    maxw, mina = params.max_window_px, params.min_area_px
    boxes = [b for b in map(cv2.boundingRect, contours)
             if b[2] * b[3] >= mina and b[2] <= maxw and b[3] <= maxw]
    if not boxes:
        return Blobs()
    h, w = image.shape
    m2 = 2 * params.margin_px
    wh = min(max(b[3] for b in boxes) + m2, maxw, h)
    ww = min(max(b[2] for b in boxes) + m2, maxw, w)
    ox, oy, edge = [], [], []
    for x, y, bw, bh in boxes:
        x0 = x + (bw - ww) // 2
        y0 = y + (bh - wh) // 2
        cx, cy = min(max(x0, 0), w - ww), min(max(y0, 0), h - wh)
        ox.append(cx)
        oy.append(cy)
        edge.append(cx != x0 or cy != y0 or x == 0 or y == 0 or x + bw >= w or y + bh >= h)
    origins = np.array([ox, oy]).T
    uv, area, peak, _, cov = measure_windows(image, origins, (wh, ww), t, sigma, moments=True)
    elong = elongation(cov)
    n = len(boxes)
    lo, hi = params.min_area_px, params.max_area_px
    big = area > params.merge_area_factor * np.sort(area)[n // 2] if n >= 3 else False
    merged = ((elong > params.max_elongation) | big) & (area <= 2 * hi) & (area >= 2 * lo)
    ok = (area >= lo) & (((area <= hi) & (elong <= 2 * params.max_elongation)) | merged)
    ok &= uv[:, 0] == uv[:, 0]
    quality = np.where(merged, MERGED, np.where(edge, BORDER, np.where(
        peak >= saturation_level(image, params), SATURATED, OK))).astype(np.int8)
    order = np.lexsort((uv[:, 0], uv[:, 1]))
    order = order[ok[order]]
    return Blobs(uv[order], area[order], peak[order], quality[order])


_DEFAULT = DetectorParams()
