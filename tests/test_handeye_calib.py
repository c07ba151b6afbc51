"""Hand-eye calibration (cv2.calibrateHandEye) on exact and noisy synthetic poses."""

import numpy as np
import pytest

from vsvision.calib.handeye import estimate_hand_eye, hand_eye_error
from vsvision.errors import InputError
from vsvision.geometry import invert_pose, make_pose, so3_exp


def _data(rng, n=12, rot=0.4):
    eff_from_cam = make_pose(so3_exp(np.array([-1.5, 0.05, 0.02])), [0.01, 0.03, 0.08])
    world_from_target = make_pose(so3_exp(np.array([0.1, -0.2, 0.3])), [0.4, 0.6, 1.0])
    w_e = np.stack([make_pose(so3_exp(rng.uniform(-rot, rot, 3)), rng.uniform(-0.2, 0.2, 3))
                    for _ in range(n)])
    c_t = invert_pose(w_e @ eff_from_cam) @ world_from_target
    return eff_from_cam, w_e, c_t


def test_exact_hand_eye(rng):
    truth, w_e, c_t = _data(rng)
    est = estimate_hand_eye(w_e, c_t)
    dt, dr = hand_eye_error(est, truth)
    assert dt < 1e-6 and dr < 1e-4


def test_hand_eye_with_noisy_target_poses(rng):
    truth, w_e, c_t = _data(rng, 20)
    noisy = np.stack([m @ make_pose(so3_exp(rng.normal(0, 1e-3, 3)), rng.normal(0, 2e-4, 3))
                      for m in c_t])
    dt, dr = hand_eye_error(estimate_hand_eye(w_e, noisy), truth)
    assert dt < 3.0 and dr < 0.3


def test_degenerate_or_mismatched(rng):
    _, w_e, c_t = _data(rng)
    with pytest.raises(InputError, match="3 or more"):
        estimate_hand_eye(w_e[:5], c_t[:4])
    _, w_flat, c_flat = _data(rng, rot=0.005)
    with pytest.raises(InputError, match="hardly rotate"):
        estimate_hand_eye(w_flat, c_flat)
