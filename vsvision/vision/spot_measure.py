"""One spot measured near each prediction, each in a window of its own with the window's own
background and threshold (a dot on a dark plate a few pixels from the plate's bright edge is
measured on its dark surround): the measurement under every tracker and candidate search
(:mod:`.points`, :mod:`.candidates`, :mod:`.cube_windows`), compiled
(:func:`._kernels_points.measure_points`)."""

from __future__ import annotations

import time

import numpy as np

from . import _kernels_points as _kp
from . import thread_split as _ts
from .detect import _TYPE_MAX, elongation

#: Spots measured in one call from which :func:`measure_at` measures half of them in a second
#: thread (a whole image's candidates; a tracker's few points stay in one).
PARALLEL_MIN = 32


def measure_at(image: np.ndarray, pred: np.ndarray, half: np.ndarray,
               polarity: str | np.ndarray, seed_r: np.ndarray | float,
               min_contrast: float = 20.0, noise_sigma: float = 0.0,
               saturation: float | None = None,
               ref_contrast: np.ndarray | None = None, attempts: int = 4) -> dict:
    """Measure one spot near each prediction, each in its own window.

    Parameters
    ----------
    image : (H, W) grey array, C-contiguous (uint8, uint16 or float32).
    pred : (M, 2) predicted positions, px (NaN rows: not measured).
    half : (M, 2) int window half-sizes (x, y), px.
    polarity : ``bright``/``dark``, or (M,) of them.
    seed_r : (M,) or scalar: the spot is searched within this radius, px: the pixel nearest
        the prediction above half ``ref_contrast`` (without it, or when nothing reaches that
        level, half the brightest contrast within reach if that is a quarter of
        ``ref_contrast`` at least: a dot in a shadow), climbed to its spot's brightest pixel.
    min_contrast, noise_sigma : grey levels.
    ref_contrast : (M,) the spots' expected contrasts, grey levels (NaN or 0: unknown).
    attempts : measurements tried when a spot's region runs out of its window (1–4: the dark
        side's background, the bright side's, then 75 % and 90 % of the contrast as level).
    saturation : grey level of a saturated peak (default: the image type's maximum).

    Returns
    -------
    dict of arrays: ``uv`` (M, 2) px (NaN: no spot), ``area`` (M,) px² above half contrast,
    ``peak``, ``contrast``, ``background`` (M,) grey levels, ``cov`` (M, 3) px² (σuu, σvv, σuv),
    ``elongation`` (M,), and (M,) bool ``saturated``, ``clipped`` (window cut by the image
    edge), ``touches`` (the region reaches the window's edge: larger than the window),
    ``other`` (another region above the level in the window), ``seed_dist`` (M,) px.
    """
    pred = np.ascontiguousarray(pred, dtype=float).reshape(-1, 2)
    m = len(pred)
    if isinstance(polarity, str):
        sign = np.full(m, 1.0 if polarity == "bright" else -1.0)
    else:
        sign = np.where(np.asarray(polarity) == "dark", -1.0, 1.0)
    sat = float(saturation) if saturation is not None else _TYPE_MAX.get(image.dtype, np.inf)
    seed_r = np.asarray(seed_r, float)
    if ref_contrast is None:
        ref = np.zeros(m)
    else:
        ref = np.asarray(ref_contrast, float)
        ref = np.where(np.isfinite(ref), ref, 0.0) if not np.isfinite(ref).all() else ref
    args = (pred, np.ascontiguousarray(half, dtype=np.int64).reshape(-1, 2), sign,
            seed_r.copy() if seed_r.shape == (m,) else np.full(m, float(seed_r)), ref)
    rest = (float(min_contrast), float(noise_sigma), sat, int(attempts))
    pool = _ts.pool() if m >= PARALLEL_MIN and _ts.SPLIT.use() else None
    if pool is None:
        out = _kp.measure_points(image, *args, *rest)
    else:
        # the kernel releases the GIL: the second half is measured in another thread (each
        # spot's measurement is independent of the others: the same result as one call)
        h = m // 2
        second = pool.submit(_kp.measure_points, image, *(a[h:] for a in args), *rest)
        t0 = time.perf_counter()
        own = _kp.measure_points(image, *(a[:h] for a in args), *rest)
        t1 = time.perf_counter()
        out = np.concatenate([own, second.result()])
        _ts.SPLIT.record(t1 - t0, time.perf_counter() - t1)
    f = out[:, 8]
    flags = np.where(f == f, f, 0.0).astype(np.int64)           # (NaN: not measured)
    cov = out[:, 5:8]
    return {
        "uv": out[:, :2], "area": out[:, 2], "peak": out[:, 3], "contrast": out[:, 4],
        "cov": cov, "elongation": elongation(cov), "background": out[:, 9],
        "saturated": (flags & _kp.SATURATED) > 0, "clipped": (flags & _kp.CLIPPED) > 0,
        "touches": (flags & _kp.TOUCHES_WINDOW) > 0, "other": (flags & _kp.OTHER_BLOB) > 0,
        "seed_dist": out[:, 10],
    }


__all__ = ["PARALLEL_MIN", "measure_at"]
