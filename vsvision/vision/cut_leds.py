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

import numpy as np

from ..camera import CameraIntrinsics
from ..geometry import transform_points
from ..target import LedCube
from ._kernels_body import led_shows
from .detect import MERGED, OCCLUDED, OK, Blobs
from .label import solve_pose

#: An LED whose area is below this fraction of the area its depth predicts is ``occluded``.
OCCLUDED_FRACTION = 0.5
#: An LED whose disc the body hides in part (less than this fraction of it visible) is cut.
CUT_VISIBLE = 0.95
#: An LED facing the camera at a cosine under this is looked at for a cut.
GRAZING_COS = 0.3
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
    k = float(np.median(az2[ref]))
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
    # (the common case, no LED near the body's silhouette, on Python numbers: fast)
    id_l, q_l, a_l = np.asarray(ids).tolist(), blobs.quality.tolist(), blobs.area.tolist()
    sel = [k for k, (i, q) in enumerate(zip(id_l, q_l, strict=True)) if i >= 0 and q != MERGED]
    if len(sel) < 4:
        return blobs
    areas = [a_l[k] for k in sel]
    clear = [a_l[k] for k in sel if q_l[k] == OK]   # the reference: LEDs measured whole, clear
    by_area = by_area and len(clear) >= 3
    need_area = by_area and min(areas) < OCCLUDED_FRACTION * max(clear)
    idx = np.array(sel)
    lid = np.asarray(ids)[idx]
    if need_area:
        need_body = True
    elif pose_hint is not None:
        hint = np.asarray(pose_hint, dtype=float)
        cube_from_cam = np.eye(4)
        cube_from_cam[:3, 3] = -hint[:3, :3].T @ hint[:3, 3]   # (the facing needs the eye)
        need_body = bool((cube.facing_cos(cube_from_cam)[lid] < GRAZING_COS).any())
    else:
        need_body = min(areas) < CUT_FRACTION * max(areas)
    if not need_body:
        return blobs
    uv = blobs.uv[idx]
    pose = pose_hint if hint_fitted and pose_hint is not None else \
        solve_pose(lid, uv, cube, cam)
    if pose is None:
        return blobs
    pts = transform_points(pose, cube.points[lid])
    if not (pts[:, 2] > 0).all():
        return blobs
    shows, seen_m = visible_part(pose, cube, lid)
    occ = shows < OCCLUDED_FRACTION
    if need_area:
        # (area_ratio, the reference those measured whole and clear)
        az2 = np.array(areas) * pts[:, 2] ** 2
        occ |= az2 < OCCLUDED_FRACTION * float(np.median(az2[blobs.quality[idx] == OK]))
    cut = shows < CUT_VISIBLE
    moved, new_uv = np.zeros(0, dtype=int), None
    if place and cut.any() and np.count_nonzero(~cut) >= 4:
        fit = solve_pose(lid[~cut], uv[~cut], cube, cam)
        if fit is not None:
            proj = cam.project_image(transform_points(fit, cube.points[lid]))
            off = np.linalg.norm(proj - uv, axis=1)
            # the body biases a centroid across its edge only: the direction in which the
            # visible part's centroid lies off the LED's centre
            across = cam.project_image(transform_points(pose, seen_m[cut])) - \
                cam.project_image(pts[cut])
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
