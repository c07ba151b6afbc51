"""Synthetic LED images with known sub-pixel centres, for tests, benchmarks and demos.

Spots are drawn with exact-area anti-aliasing (supersampling of each pixel's square), so that the
true centroid of every spot is its nominal centre.
"""

from __future__ import annotations

import numpy as np


def draw_spots(shape: tuple[int, int], centers_uv: np.ndarray, radii_px: np.ndarray | float = 3.0,
               peak: float = 220.0, background: float = 0.0, noise_sigma: float = 0.0,
               rng: np.random.Generator | None = None, supersample: int = 16,
               dtype: type = np.uint8) -> np.ndarray:
    """Draw uniform elliptical spots on a flat background, anti-aliased, with Gaussian noise.

    Parameters
    ----------
    shape : (height, width) in px.
    centers_uv : (K, 2) array, px; pixel centres at integer coordinates.
    radii_px : float, (2,), (K,) or (K, 2) array
        Semi-axes in px: one radius for all, ``(ru, rv)`` for all, one radius per spot, or
        ``(ru, rv)`` per spot.
    peak : grey level of a fully covered pixel above ``background``.
    background : grey level of the background.
    noise_sigma : standard deviation of additive Gaussian noise, grey levels (needs ``rng``).
    rng : seeded generator, required when ``noise_sigma > 0``.
    supersample : sub-samples per pixel side for the coverage.
    dtype : output type; values are rounded and clipped to its range.

    Returns
    -------
    (height, width) array of ``dtype``.
    """
    h, w = shape
    centers = np.atleast_2d(np.asarray(centers_uv, dtype=float))
    r = np.asarray(radii_px, dtype=float)
    if r.ndim == 0:
        r = np.full((len(centers), 2), float(r))
    elif r.shape == (2,):
        r = np.tile(r, (len(centers), 1))
    elif r.shape == (len(centers),):
        r = np.stack([r, r], -1)
    radii = np.broadcast_to(r, (len(centers), 2))
    img = np.full((h, w), float(background))
    n = supersample
    offs = (np.arange(n) + 0.5) / n - 0.5
    for (cu, cv), (ru, rv) in zip(centers, radii, strict=True):
        u0, u1 = max(int(np.floor(cu - ru)) - 1, 0), min(int(np.ceil(cu + ru)) + 2, w)
        v0, v1 = max(int(np.floor(cv - rv)) - 1, 0), min(int(np.ceil(cv + rv)) + 2, h)
        if u0 >= u1 or v0 >= v1:
            continue
        su = (np.arange(u0, u1)[:, None] + offs[None, :]).ravel()
        sv = (np.arange(v0, v1)[:, None] + offs[None, :]).ravel()
        inside = (((su[None, :] - cu) / ru) ** 2 + ((sv[:, None] - cv) / rv) ** 2) <= 1.0
        cover = inside.reshape(v1 - v0, n, u1 - u0, n).mean(axis=(1, 3))
        img[v0:v1, u0:u1] += peak * cover
    if noise_sigma > 0:
        if rng is None:
            raise ValueError("draw_spots: noise_sigma > 0 needs a seeded rng")
        img += rng.normal(0.0, noise_sigma, img.shape)
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
    if info is not None:
        img = np.clip(np.rint(img), info.min, info.max)
    return img.astype(dtype)


def random_layout(rng: np.random.Generator, n: int, shape: tuple[int, int], min_sep_px: float,
                  margin_px: float = 12.0) -> np.ndarray:
    """``n`` random sub-pixel centres ``(n, 2)`` (px) at least ``min_sep_px`` apart."""
    h, w = shape
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform([margin_px, margin_px], [w - 1 - margin_px, h - 1 - margin_px])
        if all(np.hypot(*(p - q)) >= min_sep_px for q in pts):
            pts.append(p)
    return np.array(pts)


def render_cube_view(cam, cube, cam_from_cube: np.ndarray, rng: np.random.Generator,
                     peak: float = 220.0, noise_sigma: float = 2.0) -> tuple[np.ndarray, ...]:
    """Draw the LEDs of ``cube`` seen at ``cam_from_cube`` as anti-aliased ellipses.

    Parameters
    ----------
    cam : CameraIntrinsics of the image drawn.
    cube : LedCube.
    cam_from_cube : (4, 4) pose of the cube in the camera frame.
    rng : seeded generator for the noise.

    Returns
    -------
    image : (H, W) uint8.
    uv : (8, 2) true centres, px.
    visible : (8,) bool.
    """
    pts = cube.points_in_camera(cam_from_cube)
    uv, vis = cube.image(cam_from_cube, cam, 4.0)
    z = pts[vis, 2]
    radii = np.stack([cam.fx * cube.led_radius_m / z, cam.fy * cube.led_radius_m / z], -1)
    img = draw_spots(cam.shape, uv[vis], radii, peak, 0.0, noise_sigma, rng)
    return img, uv, vis


def sample_sequence(n_frames: int = 40, seed: int = 0, yaw_step_rad: float = 0.6 / 39):
    """A synthetic field sequence: the camera swings by ``yaw_step_rad`` a frame from facing the
    front side towards the right one, so that LEDs enter the view (from frame 10 on, with the
    defaults). Yields ``(frame, image, uv (8,2), visible (8,))``.
    """
    from ..files.camera import default_camera
    from ..files.target import load_cube
    from ..geometry import invert_pose

    cam = default_camera()
    cube = load_cube()
    rng = np.random.default_rng(seed)
    for k in range(n_frames):
        yaw = yaw_step_rad * k
        cam_from_cube = invert_pose(cube.nominal_view("front", yaw_rad=yaw))
        img, uv, vis = render_cube_view(cam, cube, cam_from_cube, rng)
        yield k, img, uv, vis
