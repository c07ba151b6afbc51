"""The camera sensor, in numpy (no PyBullet): LED emitters integrated over the pixel area and
composited over the rendered scene with its depth for occlusion, then optics and sensor effects.

LED images are drawn analytically: each LED (a sphere of radius r at camera-frame depth z)
images as an ellipse of semi-axes ``(fx·r/z, fy·r/z)`` whose pixel coverage is integrated by
supersampling; pixels where the rendered cube is nearer than the LED's front are hidden. This is
what makes a noise-free rendered centroid land on the analytic projection (a point-sampled
renderer is off by ~0.13 px RMS on such small spots). Effects, all settings: optical blur (a
Gaussian point-spread function), bloom of saturated LEDs, motion blur over the exposure,
read noise and shot noise (seeded), saturation and quantisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import CameraIntrinsics
from ..files.experiment import SensorSection
from . import _kernels as _k

#: The defaults' one source: the experiment file's ``[sensor]`` schema.
_D = SensorSection()


@dataclass(frozen=True)
class SensorModel:
    """Sensor and optics settings; grey levels are those of the output image.

    Attributes
    ----------
    led_peak : grey level of a pixel fully covered by an LED (before saturation).
    cube_grey : grey level of the cube's matte faces.
    read_noise : standard deviation of additive read noise, grey levels.
    shot_gain : electrons per grey level for shot noise (σ² = signal/gain); 0: none.
    saturation : largest grey level (the output type's maximum for 8 or 16 bits).
    bit_depth : 8 or 16.
    blur_sigma_px : standard deviation of a Gaussian point-spread function, px (0: none).
    bloom_fraction : a saturated LED spreads this fraction of its excess over ``saturation``
        into a Gaussian halo of ``bloom_sigma_px``.
    bloom_sigma_px : halo width, px.
    motion_blur_samples : sub-exposures averaged for the LEDs (1: none).
    exposure_s : exposure time of one field, s (its timestamp is mid-exposure).
    supersample : sub-samples per pixel side for LED coverage.
    noise_pool : draw noise as random windows of a seeded pool of four fields (fast) instead of
        fresh draws per pixel.
    """

    led_peak: float = _D.led_peak
    cube_grey: float = _D.cube_grey
    read_noise: float = _D.read_noise
    shot_gain: float = _D.shot_gain
    saturation: float = _D.saturation
    bit_depth: int = _D.bit_depth
    blur_sigma_px: float = _D.blur_sigma_px
    bloom_fraction: float = _D.bloom_fraction
    bloom_sigma_px: float = _D.bloom_sigma_px
    motion_blur_samples: int = _D.motion_blur_samples
    exposure_s: float = _D.exposure_s
    supersample: int = _D.supersample
    noise_pool: bool = _D.noise_pool


def led_windows(cam: CameraIntrinsics, centres_cam: np.ndarray, radius_m: float,
                pad_px: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Window layout for LED images: origins ``(M, 2)``, uv ``(M, 2)``, radii ``(M, 2)`` (px) and
    the common window height and width (semi-axes ``fx·r/z``, ``fy·r/z``; windows of half-size
    the largest semi-axis rounded up plus ``pad_px``, centred on the rounded image)."""
    c = np.ascontiguousarray(centres_cam, dtype=float).reshape(-1, 3)
    if len(c) == 0:
        return np.empty((0, 2), int), np.empty((0, 2)), np.empty((0, 2)), 0, 0
    if not (c[:, 2] > 0).all():
        raise ValueError("led_windows: every LED centre must be in front of the camera (z > 0)")
    origins, uv, radii, wh, ww = _k.led_layout(c, cam.fx, cam.fy, cam.u0, cam.v0,
                                               float(radius_m), int(pad_px))
    return origins, uv, radii, int(wh), int(ww)


def led_coverage(uv: np.ndarray, radii: np.ndarray, origins: np.ndarray, wh: int, ww: int,
                 supersample: int) -> np.ndarray:
    """Fraction of each window pixel covered by each LED's ellipse, ``(M, wh, ww)``.

    Parameters
    ----------
    uv : (M, 2) ellipse centres, px.  radii : (M, 2) semi-axes, px.
    origins : (M, 2) top-left pixel of each window.  supersample : sub-samples per pixel side.
    """
    return _k.led_coverage(np.ascontiguousarray(uv, dtype=float),
                           np.ascontiguousarray(radii, dtype=float),
                           np.ascontiguousarray(origins, dtype=np.int64), int(wh), int(ww),
                           int(supersample))


def composite_leds(image: np.ndarray, cam: CameraIntrinsics, centres_cam: np.ndarray,
                   radius_m: float, sensor: SensorModel, depth_m: np.ndarray | None = None,
                   image_origin: tuple[int, int] = (0, 0)) -> None:
    """Composite LED images over ``image`` (float32, modified in place).

    Parameters
    ----------
    image : (H, W) float32 scene (grey levels) in the grid of ``cam``, offset by ``image_origin``.
    cam : intrinsics of the full field.
    centres_cam : (S, M, 3) LED centres in the camera frame (m) at S sub-exposure times (S = 1:
        no motion blur); only LEDs to draw.
    radius_m : LED radius, m.
    depth_m : (H, W) camera-frame depth of the rendered scene, m (None: no occlusion).
    image_origin : ``(x0, y0)`` of ``image`` in the field (for regions of interest).
    """
    centres_cam = np.asarray(centres_cam, dtype=float)
    if centres_cam.ndim == 2:
        centres_cam = centres_cam[None]
    s, m, _ = centres_cam.shape
    if m == 0:
        return
    # One window per LED, centred on its mid-exposure image and wide enough for the blur and
    # for the LED's motion over the exposure.
    if s > 1:
        uv_all = cam.project(centres_cam)                                # (S, M, 2)
        travel = np.abs(uv_all - uv_all[s // 2]).max()
    else:
        travel = 0.0
    pad = 2 + int(np.ceil(3 * max(sensor.blur_sigma_px, 0.0))) + int(np.ceil(travel))
    h, w = image.shape
    x0i, y0i = image_origin
    org0, uv0, radii0, wh0, ww0 = led_windows(cam, centres_cam[s // 2], radius_m, pad)
    if s == 1:
        cov = led_coverage(uv0, radii0, org0, wh0, ww0, sensor.supersample)
    else:
        cov = np.zeros((m, wh0, ww0), np.float32)
        for k in range(s):
            _, uv, radii, _, _ = led_windows(cam, centres_cam[k], radius_m, pad)
            cov += led_coverage(uv, radii, org0, wh0, ww0, sensor.supersample)
        cov /= s
    z_front = centres_cam[s // 2, :, 2] - radius_m
    # Occlusion by the scene, then "over" compositing (the LED is in front of the scene); an
    # optical blur applies to each LED's occluded coverage, clipped to the image, before that.
    blur = sensor.blur_sigma_px > 0
    depth = _NONE if depth_m is None else depth_m
    _k.composite(image, cov, org0, depth, depth_m is not None, z_front, x0i, y0i,
                 sensor.led_peak, not blur)
    if blur:
        import cv2

        for i in range(m):
            x0, y0 = org0[i, 0] - x0i, org0[i, 1] - y0i
            xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + ww0, w), min(y0 + wh0, h)
            if xa >= xb or ya >= yb:
                continue
            c = cv2.GaussianBlur(cov[i, ya - y0: yb - y0, xa - x0: xb - x0], (0, 0),
                                 sensor.blur_sigma_px)
            region = image[ya:yb, xa:xb]
            region += c * (sensor.led_peak - region)
    if sensor.bloom_fraction > 0 and sensor.led_peak > sensor.saturation:
        _bloom(image, cam, centres_cam[s // 2], sensor, image_origin)


def _bloom(image: np.ndarray, cam: CameraIntrinsics, centres_cam: np.ndarray,
           sensor: SensorModel, image_origin: tuple[int, int]) -> None:
    amp = sensor.bloom_fraction * (sensor.led_peak - sensor.saturation)
    sig = sensor.bloom_sigma_px
    half = int(np.ceil(4 * sig))
    uv = cam.project(centres_cam)
    h, w = image.shape
    for u, v in uv:
        cu, cv_ = int(round(u)) - image_origin[0], int(round(v)) - image_origin[1]
        ya, yb = max(cv_ - half, 0), min(cv_ + half + 1, h)
        xa, xb = max(cu - half, 0), min(cu + half + 1, w)
        if xa >= xb or ya >= yb:
            continue
        yy, xx = np.mgrid[ya:yb, xa:xb]
        g = np.exp(-(((xx + image_origin[0] - u) ** 2) + (yy + image_origin[1] - v) ** 2)
                   / (2 * sig * sig))
        image[ya:yb, xa:xb] += (amp * g).astype(np.float32)


class NoiseSource:
    """Seeded read and shot noise for whole fields.

    With ``pool``, standard-normal noise is drawn once for four fields and each field takes a
    window at a random offset (about 20× faster than fresh draws); otherwise fresh draws.
    """

    def __init__(self, shape: tuple[int, int], rng: np.random.Generator, pool: bool = True):
        self.shape, self.rng, self.pool = shape, rng, pool
        h, w = shape
        self._pool = rng.standard_normal((2 * h + 1, 2 * w + 1), dtype=np.float32) if pool \
            else None

    def normal(self) -> np.ndarray:
        """A standard-normal field (H, W), float32 (a view when pooled: do not modify)."""
        src, y, x = self.normal_window()
        h, w = self.shape
        return src[y:y + h, x:x + w]

    def normal_window(self) -> tuple[np.ndarray, int, int]:
        """The draw of :meth:`normal` as a C-contiguous array and the ``(y, x)`` offset of the
        field's window in it (the pool, or a fresh (H, W) draw at ``(0, 0)``)."""
        if self._pool is None:
            return self.rng.standard_normal(self.shape, dtype=np.float32), 0, 0
        h, w = self.shape
        return self._pool, int(self.rng.integers(0, h + 1)), int(self.rng.integers(0, w + 1))


def finish(image: np.ndarray, sensor: SensorModel, noise: NoiseSource | None) -> np.ndarray:
    """Noise, saturation and quantisation: float32 scene → uint8 or uint16 image."""
    dtype = np.uint16 if sensor.bit_depth == 16 else np.uint8
    image = np.ascontiguousarray(image, dtype=np.float32)
    read = noise is not None and sensor.read_noise > 0
    shot = noise is not None and sensor.shot_gain > 0
    n1, y1, x1 = noise.normal_window() if read else (_NONE, 0, 0)
    n2, y2, x2 = noise.normal_window() if shot else (_NONE, 0, 0)
    return _k.finish(image, sensor.read_noise if read else 0.0, n1, y1, x1,
                     sensor.shot_gain if shot else 0.0, n2, y2, x2, sensor.saturation,
                     np.empty(image.shape, dtype))


_NONE = np.zeros((1, 1), np.float32)
