"""LEDs cut by what stands in front of them: the cube's own body, past its silhouette.

An LED on an edge of the cube that the camera sees past the silhouette shows only the part of
its spot outside the cube: its area falls short of what its depth predicts (an LED's image
area goes as 1/z²) and its centroid lies off its centre, away from the hidden part (up to
0.6 px in a field of the paper's camera), across the edge that cuts it.
:func:`measure_cut` marks an LED of which less than half shows ``occluded`` and, optionally,
moves a cut LED across that edge to where the cube's pose, fitted to the LEDs left whole,
projects it (its position along the edge stays as measured).
"""

from __future__ import annotations

import statistics

import numpy as np

from ..camera import CameraIntrinsics
from ..geometry import transform_points
from ..target import LedCube
from ._kernels_body import led_shows, needs_look, project, refine_pose
from .detect import MERGED, OCCLUDED, OK, Blobs
from .label import solve_pose

#: An LED whose area is below this fraction of the area its depth predicts is ``occluded``.
OCCLUDED_FRACTION = 0.5
#: An LED whose disc the body hides in part (less than this fraction of it visible) is cut.
CUT_VISIBLE = 0.95
#: An LED facing the camera at a cosine under this is looked at for a cut.
GRAZING_COS = 0.5
#: Without a pose to look at, an LED under this fraction of the largest area is looked at.
CUT_FRACTION = 0.9
#: The LEDs left whole must fit their pose within this, px, for the cut ones to be placed.
MAX_FIT_PX = 0.3
#: A cut LED is placed only where its centroid lies within this of the pose's projection, px.
MAX_MOVE_PX = 1.5


def area_ratio(area: np.ndarray, depth_m: np.ndarray, ref: np.ndarray | None = None
               ) -> np.ndarray:
    """(M,) each LED's area over the area its depth predicts, for the LEDs of one image.

    An LED's image area goes as 1/z²: the prediction for LED i is median_j(area_j·z_j²)/z_i²
    over the reference LEDs j (the median stands while fewer than half of them are cut).

    Parameters
    ----------
    area : (M,) areas, px².
    depth_m : (M,) the LEDs' depths (camera z), m, all > 0.
    ref : (M,) bool, the LEDs whose areas make the reference (at least one; default all).
    """
    area = np.asarray(area, dtype=float)
    depth = np.asarray(depth_m, dtype=float)
    if area.shape != depth.shape or area.ndim != 1:
        raise ValueError(f"area and depth_m must both be (M,), got {area.shape} and "
                         f"{depth.shape}")
    if not (depth > 0).all():
        raise ValueError("depth_m must be > 0 (LEDs in front of the camera)")
    ref = np.ones(len(area), bool) if ref is None else np.asarray(ref, bool)
    if ref.shape != area.shape or not ref.any():
        raise ValueError("ref must be (M,) bool with at least one LED")
    az2 = area * depth ** 2
    k = statistics.median(az2[ref].tolist())          # (on a handful: faster than numpy's)
    return az2 / k if k > 0 else np.ones(len(area))


def visible_part(cam_from_cube: np.ndarray, cube: LedCube, ids: np.ndarray,
                 n_rings: int = 4, n_angles: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """What of each LED's disc, as the camera sees it, the cube's body does not hide.

    Each LED is a sphere of ``cube.led_radius_m``, its image a disc sampled at ``n_rings`` ×
    ``n_angles`` points of equal area; a point shows when the segment from the camera to the
    sphere's near surface there does not pass through the cube's body (a box of
    ``cube.edge_m``).

    Parameters
    ----------
    cam_from_cube : (4, 4) the cube's pose in the camera frame.
    cube : the target model.
    ids : (M,) LED ids.

    Returns
    -------
    fraction : (M,) the part of each disc that shows, 0–1.
    centroid_m : (M, 3) the centroid of the part that shows, on the disc across the line of
        sight through the LED's centre, cube frame, m (the centre where none shows).
    """
    pose = np.asarray(cam_from_cube, dtype=float)
    if pose.shape != (4, 4):
        raise ValueError(f"cam_from_cube must be (4, 4), got {pose.shape}")
    ids = np.asarray(ids, dtype=int).ravel()
    eye = -pose[:3, :3].T @ pose[:3, 3]                   # the camera centre, cube frame
    return led_shows(eye, np.ascontiguousarray(cube.points[ids]), float(cube.led_radius_m),
                     cube.edge_m / 2, int(n_rings), int(n_angles))


def measure_cut(blobs: Blobs, ids: np.ndarray, cube: LedCube, cam: CameraIntrinsics,
                place: bool = False, pose_hint: np.ndarray | None = None,
                by_area: bool = True, hint_fitted: bool = False) -> Blobs:
    """``blobs`` with the labelled LEDs that the cube's body cuts re-measured.

    The cube's pose is fitted to the labelled LEDs (``merged`` ones left out). An LED becomes
    ``occluded`` (``merged`` takes precedence) when less than :data:`OCCLUDED_FRACTION` of
    its disc shows past the body (:func:`visible_part`) or, with ``by_area``, when its
    area is under that fraction of the area its depth predicts (:func:`area_ratio`, the
    ``ok`` LEDs the reference, three or more). With ``place``, an LED of which less than
    :data:`CUT_VISIBLE` shows is moved, across the body's edge (the direction in which its
    visible part's centroid lies off its centre), to where the pose fitted to the LEDs left
    whole (four or more, fitting them within :data:`MAX_FIT_PX`) projects it, if that is
    within :data:`MAX_MOVE_PX` of its centroid; the intrinsics must then be the camera's (not
    a guess to be calibrated). With fewer than four LEDs, or none cut, ``blobs`` is returned
    as it is; otherwise a copy.

    Parameters
    ----------
    blobs : one image's blobs (K).
    ids : (K,) LED id per blob, -1 unlabelled.
    cube : the target model.
    cam : the image's intrinsics.
    place : place the cut LEDs from the pose.
    pose_hint : (4, 4) a recent pose of the cube (e.g. the labeller's): the body is looked
        at only if it shows an LED at a grazing view (facing cosine under
        :data:`GRAZING_COS`); without it, only if an LED's area is under
        :data:`CUT_FRACTION` of the largest.
    hint_fitted : whether ``pose_hint`` was fitted to these LEDs (then it is the pose).
    by_area : whether the areas are the LEDs' own (thresholded spots on a dark field; not
        a window's measure, which may hold a bright background's glare).
    """
    ids = np.asarray(ids)
    if pose_hint is not None:
        # (the common case, no LED near the body's silhouette, in one compiled call)
        need_area, need_body = needs_look(ids, blobs.quality, blobs.area,
                                          np.asarray(pose_hint, dtype=float),
                                          cube.led_faces(), cube.edge_m / 2, GRAZING_COS,
                                          by_area, MERGED, OK, OCCLUDED_FRACTION)
        if not (need_area or need_body):
            return blobs
    idx = np.flatnonzero((ids >= 0) & (blobs.quality != MERGED))
    if len(idx) < 4:
        return blobs
    lid = ids[idx]
    areas = blobs.area[idx].astype(float)
    ref = blobs.quality[idx] == OK         # the reference areas: LEDs measured whole, clear
    if pose_hint is None:
        need_area = by_area and np.count_nonzero(ref) >= 3 and \
            areas.min() < OCCLUDED_FRACTION * areas[ref].max()
        need_body = need_area or areas.min() < CUT_FRACTION * areas.max()
        if not need_body:
            return blobs
    uv = np.ascontiguousarray(blobs.uv[idx], dtype=float)
    obj = np.ascontiguousarray(cube.points[lid])
    pose = _fit(pose_hint, obj, uv, np.ones(len(idx), bool), cam, lid, cube,
                1.0) if not (hint_fitted and pose_hint is not None) else pose_hint
    if pose is None:
        return blobs
    pts = transform_points(pose, obj)
    if not (pts[:, 2] > 0).all():
        return blobs
    shows, seen_m = visible_part(pose, cube, lid) if need_body else \
        (np.ones(len(idx)), obj)
    occ = shows < OCCLUDED_FRACTION
    if need_area:
        occ |= area_ratio(areas, pts[:, 2], ref) < OCCLUDED_FRACTION
    cut = shows < CUT_VISIBLE
    moved, new_uv = np.zeros(0, dtype=int), None
    if place and cut.any() and np.count_nonzero(~cut) >= 4:
        fit = _fit(pose, obj, uv, ~cut, cam, lid, cube, MAX_FIT_PX)
        if fit is not None:
            proj = _project(cam, fit, obj)
            off = np.linalg.norm(proj - uv, axis=1)
            # the body biases a centroid across its edge only: the direction in which the
            # visible part's centroid lies off the LED's centre
            across = _project(cam, pose, seen_m[cut]) - _project(cam, pose, obj[cut])
            norm = np.linalg.norm(across, axis=1, keepdims=True)
            go = (norm[:, 0] > 1e-6) & (off[cut] <= MAX_MOVE_PX)
            if off[~cut].max() <= MAX_FIT_PX and go.any():
                n = across[go] / norm[go]
                d = proj[cut][go] - uv[cut][go]
                moved = idx[cut][go]
                new_uv = uv[cut][go] + (d * n).sum(axis=1, keepdims=True) * n
    if not occ.any() and not len(moved):
        return blobs
    quality = blobs.quality.copy()
    quality[idx[occ]] = OCCLUDED
    out_uv = blobs.uv
    if len(moved):
        out_uv = out_uv.copy()
        out_uv[moved] = new_uv
    return Blobs(out_uv, blobs.area, blobs.peak, quality)


def _fit(guess: np.ndarray | None, obj: np.ndarray, uv: np.ndarray, use: np.ndarray,
         cam: CameraIntrinsics, ids: np.ndarray, cube: LedCube, max_px: float
         ) -> np.ndarray | None:
    """The pose ``cam_from_cube`` fitted to the LEDs ``use`` of ``obj`` (M, 3) seen at ``uv``
    (M, 2): Gauss-Newton from ``guess`` (a pinhole camera; kept if it fits them within
    ``max_px``), else SQPnP (:func:`.label.solve_pose`)."""
    if guess is not None and cam.distortion is None:
        pose, worst = refine_pose(np.ascontiguousarray(guess, dtype=float), obj, uv, use,
                                  cam.fx, cam.fy, cam.u0, cam.v0, 4)
        if worst <= max_px:
            return pose
    return solve_pose(ids[use], uv[use], cube, cam)


def _project(cam: CameraIntrinsics, cam_from_cube: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """(M, 2) px: the image of the points ``obj`` (M, 3) m (cube frame) at the pose."""
    if cam.distortion is None:
        return project(np.ascontiguousarray(cam_from_cube, dtype=float),
                       np.ascontiguousarray(obj, dtype=float), cam.fx, cam.fy, cam.u0, cam.v0)
    return cam.project_image(transform_points(cam_from_cube, obj))
