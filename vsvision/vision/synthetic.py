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


def add_leds(image: np.ndarray, centers_uv: np.ndarray, core_px: float = 3.0,
             bloom_px: float = 4.0, bloom: float = 90.0) -> np.ndarray:
    """LEDs as a camera exposed for the scene shows them: a saturated core of radius
    ``core_px`` (anti-aliased) in a Gaussian bloom of ``bloom_px`` standard deviation and
    ``bloom`` grey levels at its centre, added to ``image`` (H, W) (any dtype; the result is
    clipped to it). ``centers_uv`` (K, 2) px."""
    h, w = image.shape
    top = float(np.iinfo(image.dtype).max) if image.dtype.kind in "ui" else 255.0
    img = image.astype(float)
    yy, xx = np.mgrid[0:h, 0:w]
    for cu, cv in np.atleast_2d(np.asarray(centers_uv, dtype=float)):
        d2 = (xx - cu) ** 2 + (yy - cv) ** 2
        img += bloom * np.exp(-d2 / (2.0 * bloom_px ** 2))
        cover = np.clip(core_px + 0.5 - np.sqrt(d2), 0.0, 1.0)
        img = img * (1.0 - cover) + 2.0 * top * cover
    return np.clip(np.rint(img), 0, top).astype(image.dtype)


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


def lab_wall(rng: np.random.Generator, shape: tuple[int, int] = (768, 1536),
             n_windows: int = 2, n_posters: int = 4, n_spots: int = 12) -> np.ndarray:
    """A procedural cluttered wall texture ``shape`` (uint8): grey panels and furniture, bright
    windows (saturated), high-contrast posters (stripes, checkers, text-like bars), and small
    bright spots (lamps, reflections)."""
    import cv2

    h, w = shape
    img = np.full(shape, rng.uniform(60, 110), dtype=np.float32)
    for _ in range(40):                               # panels, cupboards, cables
        x0, y0 = rng.integers(0, w), rng.integers(0, h)
        x1, y1 = x0 + rng.integers(10, w // 4), y0 + rng.integers(10, h // 3)
        img[y0:y1, x0:x1] = rng.uniform(20, 170)
    for _ in range(n_posters):
        x0, y0 = rng.integers(0, w - 200), rng.integers(0, h - 200)
        pw, ph = rng.integers(80, 200), rng.integers(80, 200)
        yy, xx = np.mgrid[0:ph, 0:pw]
        period = rng.integers(6, 24)
        pat = ((xx // period + yy // period) % 2) if rng.random() < 0.5 else (xx // period) % 2
        img[y0:y0 + ph, x0:x0 + pw] = np.where(pat, 235.0, 15.0)
    for _ in range(n_windows):
        x0, y0 = rng.integers(0, w - 300), rng.integers(0, h // 2)
        img[y0:y0 + rng.integers(100, 300), x0:x0 + rng.integers(100, 300)] = 255.0
    for _ in range(n_spots):
        cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                   int(rng.integers(3, 9)), float(rng.uniform(200, 255)), -1, cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    return np.clip(img, 0, 255).astype(np.uint8)


def render_planar_scene(cam, target, cam_from_target: np.ndarray, rng: np.random.Generator,
                        wall: np.ndarray | None = None, wall_distance_m: float = 1.5,
                        wall_size_m: tuple[float, float] = (4.0, 2.0), dot_level: float = 230.0,
                        plate_level: float = 15.0, noise_sigma: float = 1.5,
                        big_disc_m: tuple[float, float, float] | None = None,
                        rim: tuple[float, float] | None = None,
                        supersample: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An image of a planar point target (dots on a plate) in front of a textured wall.

    The plate (``target.body['size_m']`` x and y) carries the points as discs of
    ``target.radius_m`` (bright or dark per their polarity) and optionally one larger disc
    ``big_disc_m = (x, y, radius)`` (plate-plane metres) and a bright border ``rim = (width_m,
    level)`` (a bevelled aluminium plate's edge catching the light); the wall, parallel to the plate
    ``wall_distance_m`` behind it, shows the texture ``wall``. Rendered at ``supersample``×
    by perspective warps and averaged down (exact-area anti-aliasing in the limit), then noise.

    Parameters
    ----------
    cam : intrinsics of the image.
    target : a planar PointTarget whose plane is z = const in its frame.
    cam_from_target : (4, 4) pose of the target in the camera frame.

    Returns
    -------
    image : (H, W) uint8.
    uv : (N, 2) projected point centres, px.
    visible : (N,) bool (facing, centre inside the image).
    """
    import cv2

    s = int(supersample)
    h, w = cam.shape
    k = cam.K.copy()
    k[:2] *= s
    k[0, 2] += (s - 1) / 2                      # pixel centres of the supersampled grid
    k[1, 2] += (s - 1) / 2
    pose = np.asarray(cam_from_target, dtype=float)
    z0 = float(target.points[:, 2].mean())

    def plane_h(z: float, px_per_m: float, size_m: tuple[float, float]) -> np.ndarray:
        # texture pixel (i, j) -> target-plane point (x, y, z): x = (i + .5)/ppm - sx/2
        a = np.array([[1 / px_per_m, 0, -size_m[0] / 2 + 0.5 / px_per_m],
                      [0, 1 / px_per_m, -size_m[1] / 2 + 0.5 / px_per_m], [0, 0, 1]])
        m = pose[:3, :3] @ np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0]], float)
        m[:, 2] = pose[:3, :3] @ np.array([0, 0, z]) + pose[:3, 3]
        return k @ m @ a

    big = np.zeros((h * s, w * s), np.float32)
    if wall is not None:
        ppm = wall.shape[1] / wall_size_m[0]
        # the wall lies behind the plate: +z of the target frame is away from its seen side
        side = -np.sign(np.nanmean(target.normals[:, 0, 2]) or -1.0)
        hw_ = plane_h(z0 + side * wall_distance_m, ppm, wall_size_m)
        big = cv2.warpPerspective(wall.astype(np.float32), hw_, (w * s, h * s),
                                  flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=70.0)
    size = target.body.get("size_m", (0.2, 0.2, 0.005))
    ppm = 4000.0                                # plate texture: 0.25 mm per pixel
    tw, th = int(size[0] * ppm), int(size[1] * ppm)
    tex = np.full((th, tw), plate_level, np.float32)
    if rim is not None:
        b = max(int(round(rim[0] * ppm)), 1)
        tex[:b], tex[-b:], tex[:, :b], tex[:, -b:] = rim[1], rim[1], rim[1], rim[1]
    mask = np.ones((th, tw), np.float32)
    for (x, y, _), r, pol in zip(target.points, target.radius_m, target.polarity, strict=True):
        rr = r if np.isfinite(r) else 0.005
        cv2.circle(tex, (int(round(((x + size[0] / 2) * ppm - 0.5) * 16)),
                         int(round(((y + size[1] / 2) * ppm - 0.5) * 16))),
                   int(round(rr * ppm * 16)),
                   float(dot_level if pol == "bright" else 250.0 - dot_level), -1,
                   cv2.LINE_AA, 4)
    if big_disc_m is not None:
        x, y, r = big_disc_m
        cv2.circle(tex, (int(round(((x + size[0] / 2) * ppm - 0.5) * 16)),
                         int(round(((y + size[1] / 2) * ppm - 0.5) * 16))),
                   int(round(r * ppm * 16)),
                   float(dot_level), -1, cv2.LINE_AA, 4)
    hp = plane_h(z0, ppm, (size[0], size[1]))
    plate = cv2.warpPerspective(tex, hp, (w * s, h * s), flags=cv2.INTER_LINEAR)
    cover = cv2.warpPerspective(mask, hp, (w * s, h * s), flags=cv2.INTER_LINEAR)
    big = big * (1 - cover) + plate * cover
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    if noise_sigma > 0:
        img = img + rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
    uv, vis = target.image(pose, cam, 0.0)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), uv, vis


def planar_sequence(target, cam, rng: np.random.Generator, n_frames: int = 60,
                    motion: str = "sweep", wall: np.ndarray | None = None,
                    distance_m: float = 0.55, big_disc_m: tuple | None = (0.0, 0.0, 0.025),
                    rim: tuple[float, float] | None = None, plate_level: float = 15.0):
    """Frames of a planar target seen by a moving camera in front of a cluttered wall.

    ``motion``: ``sweep`` (lateral swings, up to ~15 px per frame, with a slight roll),
    ``exit`` (slides out of the image and back), ``turn`` (rolls about the optical axis, ~0.7°
    per frame), ``still``; ``rim``: the plate's bright border and ``plate_level`` its grey
    level (:func:`render_planar_scene`; a white plate for dark dots).
    Yields ``(frame, image, uv (N, 2), visible (N,))``.
    """
    from ..geometry import invert_pose, look_at

    wall = lab_wall(rng, n_windows=6) if wall is None else wall
    for k in range(n_frames):
        if motion == "sweep":
            x = 0.3 * np.sin(0.09 * k)
            eye, at, up = np.array([x, -0.02, -distance_m]), np.array([0.7 * x, 0, 0]), \
                np.array([0.1, 1.0, 0])
        elif motion == "exit":
            x = 0.45 * np.sin(0.03 * k)
            eye, at, up = np.array([x, 0.0, -distance_m]), np.array([x, 0, 0]), \
                np.array([0, 1.0, 0])
        elif motion == "turn":
            a = 0.012 * k
            eye, at, up = np.array([0.0, 0.0, -distance_m]), np.zeros(3), \
                np.array([np.sin(a), np.cos(a), 0])
        elif motion == "still":
            eye, at, up = np.array([0.03, -0.02, -distance_m]), np.zeros(3), \
                np.array([0.05, 1.0, 0])
        else:
            raise ValueError(f"unknown motion {motion!r}")
        cam_from_target = invert_pose(look_at(eye, at, up))
        img, uv, vis = render_planar_scene(cam, target, cam_from_target, rng, wall,
                                           big_disc_m=big_disc_m, rim=rim,
                                           plate_level=plate_level)
        yield k, img, uv, vis


#: The camera effects :func:`camera_effect` applies, with their default strength.
CAMERA_EFFECTS = {"jpeg": 60.0, "motion_blur": 7.0, "noise": 6.0, "over_exposed": 2.5,
                  "under_exposed": 0.4, "gamma": 0.5, "vignetting": 0.5, "defocus": 2.0}


def camera_effect(image: np.ndarray, effect: str, rng: np.random.Generator,
                  strength: float | None = None) -> np.ndarray:
    """What a real camera does to an image (H, W) uint8, for robustness studies.

    ``effect`` (``strength``, default :data:`CAMERA_EFFECTS`'s): ``jpeg`` (quality 1–100),
    ``motion_blur`` (a horizontal box, px long), ``noise`` (Gaussian σ, grey levels; from
    ``rng``), ``over_exposed`` / ``under_exposed`` (gain, clipped), ``gamma`` (exponent),
    ``vignetting`` (relative fall-off at the half-width) and ``defocus`` (Gaussian σ, px).
    Returns a new uint8 image.
    """
    import cv2

    if effect not in CAMERA_EFFECTS:
        raise ValueError(f"unknown camera effect {effect!r} (choose from "
                         f"{', '.join(CAMERA_EFFECTS)})")
    s = CAMERA_EFFECTS[effect] if strength is None else float(strength)
    f = image.astype(np.float32)
    if effect == "jpeg":
        _, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(s)])
        f = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE).astype(np.float32)
    elif effect == "motion_blur":
        n = max(int(round(s)), 1)
        f = cv2.filter2D(f, -1, np.full((1, n), 1.0 / n, np.float32))
    elif effect == "noise":
        f = f + rng.normal(0.0, s, f.shape).astype(np.float32)
    elif effect in ("over_exposed", "under_exposed"):
        f = f * s
    elif effect == "gamma":
        f = 255.0 * (f / 255.0) ** s
    elif effect == "vignetting":
        h, w = f.shape
        yy, xx = np.mgrid[0:h, 0:w]
        f = f * (1.0 - s * ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (w / 2) ** 2)
    elif effect == "defocus":
        f = cv2.GaussianBlur(f, (0, 0), s)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


def shadow_edge(image: np.ndarray, edge_px: float, factor: float = 0.45,
                blur_px: float = 6.0) -> np.ndarray:
    """The light dimmed to ``factor`` left of the column ``edge_px`` (px), the edge blurred
    by a Gaussian of σ ``blur_px``: the shadow of the robot or the camera over a scene.
    ``image`` (H, W) uint8; returns a new uint8 image."""
    import cv2

    h, w = image.shape
    gain = np.where(np.arange(w) < edge_px, factor, 1.0).astype(np.float32)
    gain = cv2.GaussianBlur(np.tile(gain, (h, 1)), (0, 0), blur_px)
    return np.clip(np.rint(image * gain), 0, 255).astype(np.uint8)


def occluding_bar(image: np.ndarray, left_px: float, width_px: float, angle_rad: float = 0.3,
                  level: float = 20.0) -> np.ndarray:
    """A dark bar (grey ``level``) in front of the scene: a band ``width_px`` px wide whose left
    edge crosses row 0 at column ``left_px``, turned ``angle_rad`` from the vertical, its edges
    anti-aliased (a pixel's fraction covered, one pixel's extent across): a cable or the
    robot's arm passing between the camera and a target. ``image`` (H, W) uint8; returns a new
    uint8 image."""
    h, w = image.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    across = (xx - left_px) * c - yy * s                     # px from the left edge, rightwards
    ext = abs(c) + abs(s)
    cover = np.clip(0.5 + across / ext, 0, 1) * np.clip(0.5 + (width_px - across) / ext, 0, 1)
    out = image * (1.0 - cover) + level * cover
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
