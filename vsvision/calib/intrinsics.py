"""Intrinsic calibration of one field's camera from views of the LED cube (8 known,
non-coplanar points), with OpenCV.

The initial guess comes from the views where one side's four coplanar LEDs are seen (Zhang's
closed form, ``cv2.initCameraMatrix2D``, principal point at the image centre); the estimate is
then refined over every view's LEDs, all of them 3-D (``cv2.calibrateCameraExtended`` with the
guess), which also gives a standard deviation per parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..camera import CameraIntrinsics, LensDistortion
from ..errors import ConfigError, InputError
from ..geometry import make_pose
from ..target import FACES, LedCube

#: Fewest views and LEDs per view the calibration accepts.
MIN_VIEWS, MIN_POINTS = 3, 4


@dataclass
class View:
    """One calibration view: LED ``ids`` (M,) seen at ``uv`` (M, 2) px, and its ``frame``."""

    frame: int
    ids: np.ndarray
    uv: np.ndarray


@dataclass
class IntrinsicsResult:
    """An intrinsic calibration.

    Attributes
    ----------
    camera : the estimated intrinsics.
    distortion : ``k1, k2, p1, p2, k3`` (zeros unless estimated).
    rms_px : reprojection RMS over all LEDs, px.
    std : standard deviation of ``fx, fy, u0, v0`` (and distortion terms estimated), px.
    cam_from_cube : (V, 4, 4) the cube's pose in each view.
    per_view_rms_px : (V,) reprojection RMS per view, px.
    frames : (V,) frame numbers of the views used.
    """

    camera: CameraIntrinsics
    distortion: dict
    rms_px: float
    std: dict
    cam_from_cube: np.ndarray
    per_view_rms_px: np.ndarray
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, int))


def _face_planar(cube: LedCube, view: View) -> tuple[np.ndarray, np.ndarray] | None:
    """The view's LEDs of its best-covered side in that side's plane (M, 3) with z = 0, and
    their pixels; None without four LEDs of one side."""
    best = None
    for face in FACES:
        on = np.isin(view.ids, cube.face_leds(face))
        if on.sum() == 4:
            best = on
            break
    if best is None:
        return None
    pts = cube.points[view.ids[best]]
    # two in-plane axes of that side: the cube's y and the horizontal axis of the side
    spread = pts.max(axis=0) - pts.min(axis=0)
    horiz = 0 if spread[0] > spread[2] else 2
    plane = np.stack([pts[:, horiz], pts[:, 1], np.zeros(len(pts))], axis=1)
    return plane.astype(np.float32), view.uv[best].astype(np.float32)


def initial_guess(cube: LedCube, views: list[View], size: tuple[int, int]) -> np.ndarray:
    """3×3 camera matrix guess from the single-side views (Zhang), or from the image size.

    Parameters
    ----------
    size : (width, height) px.
    """
    planar = [p for p in (_face_planar(cube, v) for v in views) if p is not None]
    if len(planar) >= 2:
        try:
            k = cv2.initCameraMatrix2D([p[0] for p in planar], [p[1] for p in planar], size,
                                       aspectRatio=0)          # fx and fy independently
            if np.isfinite(k).all() and k[0, 0] > 0 and k[1, 1] > 0:
                return k
        except cv2.error:
            pass
    w, h = size
    return np.array([[w, 0, (w - 1) / 2], [0, w, (h - 1) / 2], [0, 0, 1.0]])


def usable_view(view: View, cube: LedCube) -> View | None:
    """The view as OpenCV can use it: 6 or more LEDs, or 4 coplanar ones (a 5-LED view keeps
    the 4 of one side: OpenCV's first pose of a non-planar view needs 6 points)."""
    if len(view.ids) != len(view.uv) or not np.isfinite(view.uv).all() or \
            len(np.unique(view.ids)) != len(view.ids):
        return None
    if len(view.ids) >= 6:
        return view
    for face in FACES:
        on = np.isin(view.ids, cube.face_leds(face))
        if on.sum() == 4:
            return View(view.frame, view.ids[on], view.uv[on])
    return None


def check_views(views: list[View], source: str, cube: LedCube | None = None) -> list[View]:
    """The usable views (see :func:`usable_view`); an :class:`InputError` if fewer than 3 remain or
    they are degenerate (all from one pose)."""
    from ..files.target import load_cube

    cube = cube or load_cube()
    ok = [u for u in (usable_view(v, cube) for v in views) if u is not None]
    if len(ok) < MIN_VIEWS:
        raise InputError(f"{source}: {len(ok)} views with 4 coplanar or 6 labelled LEDs, "
                         f"{MIN_VIEWS} needed (of {len(views)} images)")
    centroids = np.array([v.uv.mean(axis=0) for v in ok])
    spans = np.array([np.ptp(v.uv, axis=0) for v in ok])
    if np.ptp(centroids, axis=0).max() < 2.0 and np.ptp(spans, axis=0).max() < 2.0:
        raise InputError(f"{source}: the {len(ok)} views are all alike (the same pose?): "
                         f"calibration needs views from different poses")
    return ok


def calibrate_intrinsics(views: list[View], cube: LedCube, size: tuple[int, int],
                         distortion: bool = False, source: str = "calibration views"
                         ) -> IntrinsicsResult:
    """Estimate fx, fy, u0, v0 (zero skew), optionally radial distortion k1, k2.

    Parameters
    ----------
    views : the labelled LEDs of each image.
    size : (width, height) of the images, px.
    distortion : also estimate k1, k2 (p1 = p2 = k3 = 0).

    Raises
    ------
    InputError
        Too few or degenerate views, or OpenCV cannot solve.
    """
    views = check_views(views, source, cube)
    obj = [cube.points[v.ids].astype(np.float32) for v in views]
    img = [v.uv.astype(np.float32) for v in views]
    k0 = initial_guess(cube, views, size)
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    if not distortion:
        flags |= cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    try:
        rms, k, d, rvecs, tvecs, std_in, _, per_view = cv2.calibrateCameraExtended(
            obj, img, size, k0.copy(), np.zeros(5), flags=flags, criteria=crit)
    except cv2.error as exc:
        raise InputError(f"{source}: OpenCV could not calibrate: "
                         f"{str(exc).strip().splitlines()[-1]}") from None
    if not (np.isfinite(k).all() and k[0, 0] > 0 and k[1, 1] > 0):
        raise InputError(f"{source}: calibration diverged (fx = {k[0, 0]:.4g}, "
                         f"fy = {k[1, 1]:.4g})")
    d = np.asarray(d).ravel()
    dist = {"k1": float(d[0]), "k2": float(d[1]), "p1": 0.0, "p2": 0.0, "k3": 0.0}
    try:
        cam = CameraIntrinsics(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                               int(size[0]), int(size[1]),
                               LensDistortion(**dist) if distortion else None)
    except ConfigError as exc:
        raise InputError(f"{source}: the calibration is not a camera: {exc}") from None
    s = np.asarray(std_in).ravel()
    std = {"fx": float(s[0]), "fy": float(s[1]), "u0": float(s[2]), "v0": float(s[3])}
    if distortion:
        std |= {"k1": float(s[4]), "k2": float(s[5])}
    poses = np.stack([make_pose(cv2.Rodrigues(r)[0], np.asarray(t).ravel())
                      for r, t in zip(rvecs, tvecs, strict=True)])
    return IntrinsicsResult(cam, dist, float(rms), std, poses, np.asarray(per_view).ravel(),
                            np.array([v.frame for v in views]))


__all__ = ["MIN_POINTS", "MIN_VIEWS", "IntrinsicsResult", "View", "calibrate_intrinsics",
           "check_views", "initial_guess"]
