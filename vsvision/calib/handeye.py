"""Hand-eye calibration: the camera's pose on the effector from views at known robot poses
(``cv2.calibrateHandEye``, Tsai–Lenz, then Park–Martin as a check)."""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import InputError
from ..geometry import invert_pose, make_pose, rotation_angle


def estimate_hand_eye(world_from_effector: np.ndarray, cam_from_target: np.ndarray,
                      method: int = cv2.CALIB_HAND_EYE_PARK, source: str = "hand-eye"
                      ) -> np.ndarray:
    """``effector_from_cam`` (4, 4) from V >= 3 views.

    Parameters
    ----------
    world_from_effector : (V, 4, 4) robot poses (effector in the robot base / world frame).
    cam_from_target : (V, 4, 4) the (static) target's pose seen by the camera in each view.

    Raises
    ------
    InputError
        Fewer than 3 views, or rotations too alike to determine the transform.
    """
    a = np.asarray(world_from_effector, dtype=float)
    b = np.asarray(cam_from_target, dtype=float)
    if len(a) != len(b) or len(a) < 3:
        raise InputError(f"{source}: {len(a)} robot poses for {len(b)} views; 3 or more "
                         f"matching pairs needed")
    rel = rotation_angle(invert_pose(a[0])[:3, :3] @ a[1:, :3, :3])
    if np.degrees(rel).max() < 2.0:
        raise InputError(f"{source}: the robot poses hardly rotate (at most "
                         f"{np.degrees(rel).max():.2f} deg): hand-eye calibration needs "
                         f"rotations about two axes")
    r, t = cv2.calibrateHandEye([m[:3, :3] for m in a], [m[:3, 3] for m in a],
                                [m[:3, :3] for m in b], [m[:3, 3] for m in b], method=method)
    return make_pose(r, np.asarray(t).ravel())


def hand_eye_residual(world_from_effector: np.ndarray, cam_from_target: np.ndarray,
                      effector_from_cam: np.ndarray) -> tuple[float, float]:
    """How much the views disagree with a hand-eye transform: the (static) target's pose in
    the world, ``world_from_effector · effector_from_cam · cam_from_target`` (V, 4, 4), is one
    pose when they agree; its RMS spread about its first view, translation (mm) and rotation
    (deg)."""
    w = np.asarray(world_from_effector) @ effector_from_cam @ np.asarray(cam_from_target)
    d = invert_pose(w[0]) @ w
    t = np.linalg.norm(d[:, :3, 3], axis=1) * 1e3
    r = np.degrees(rotation_angle(d[:, :3, :3]))
    return float(np.sqrt(np.mean(t ** 2))), float(np.sqrt(np.mean(r ** 2)))


def hand_eye_error(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Translation (mm) and rotation (deg) difference between two ``effector_from_cam``."""
    d = invert_pose(truth) @ estimate
    return float(np.linalg.norm(d[:3, 3]) * 1e3), float(np.degrees(rotation_angle(d[:3, :3])))


__all__ = ["estimate_hand_eye", "hand_eye_error", "hand_eye_residual"]
