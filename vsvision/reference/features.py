"""Image-space references: s*(t) and ds*/dt of the cube's LEDs along a reference motion.

``s*(t)`` is the exact projection (eq. 7) of the LEDs seen from the desired pose at t (the
motion integrated exactly, eq. 6); ``ds*/dt = L(s*, Z*)·T*(t)`` (eq. 2) analytically.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import CameraIntrinsics
from ..control.interaction import interaction_matrix_px
from ..geometry import invert_pose, transform_points
from ..target import LedCube


@dataclass
class FeatureReference:
    """The reference features of all 8 LEDs at times ``t`` (n,).

    Attributes
    ----------
    t : (n,) s.  s : (n, 8, 2) px.  ds : (n, 8, 2) px/s.  depth : (n, 8) m.
    visible : (n, 8) bool.  screw : (n, 6) T*(t).  cam0_from_cam : (n, 4, 4) desired poses.
    """

    t: np.ndarray
    s: np.ndarray
    ds: np.ndarray
    depth: np.ndarray
    visible: np.ndarray
    screw: np.ndarray
    cam0_from_cam: np.ndarray


def feature_reference(motion, t: np.ndarray, cam: CameraIntrinsics, cube: LedCube,
                      cam0_from_cube: np.ndarray,
                      points_cam0: np.ndarray | None = None) -> FeatureReference:
    """s*(t), ds*/dt, depths and visibility along ``motion``.

    Parameters
    ----------
    motion : has ``screw_at(t)`` (n, 6) and ``start_from_cam(t)`` (n, 4, 4).
    t : (n,) times, s.  cam : intrinsics of the image measured.  cube : target model.
    cam0_from_cube : (4, 4) the cube's pose in the camera frame at t = 0.
    points_cam0 : (8, 3) the LEDs in the camera frame at t = 0, m, replacing the model's
        (e.g. the first field back-projected); visibility still follows the model.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    poses = motion.start_from_cam(t)                                    # cam0_from_cam
    cam_from_cube = invert_pose(poses) @ cam0_from_cube                 # (n, 4, 4)
    if points_cam0 is None:
        pts = transform_points(cam_from_cube, np.broadcast_to(cube.points, (len(t), 8, 3)))
    else:
        pts = transform_points(invert_pose(poses),
                               np.broadcast_to(np.asarray(points_cam0, float), (len(t), 8, 3)))
    s = cam.project(pts)
    depth = pts[..., 2]
    screw = motion.screw_at(t)
    lpx = interaction_matrix_px(s, depth, cam)                          # (n, 16, 6)
    ds = np.einsum("nij,nj->ni", lpx, screw).reshape(len(t), 8, 2)
    vis = cube.visible(cam_from_cube, cube_from_cam=invert_pose(cam_from_cube), points_cam=pts) \
        & cam.in_image(s)
    return FeatureReference(t, s, ds, depth, vis, screw, poses)
