import numpy as np
import pytest

from vsvision.geometry import invert_pose, se3_exp
from vsvision.reference.screws import ConstantScrew, Helix


def body_velocity(poses, t, dt):
    """Numerical body twist of start_from_cam(t)."""
    a, b = poses(np.array([t - dt])), poses(np.array([t + dt]))
    d = invert_pose(a[0]) @ b[0]
    return np.concatenate([d[:3, 3], [d[2, 1], d[0, 2], d[1, 0]]]) / (2 * dt)


def test_helix_pose_integrates_its_screw():
    h = Helix()
    for t in (0.0, 0.3, 1.7, 4.2):
        v = body_velocity(h.start_from_cam, t, 1e-5)
        assert v == pytest.approx(h.screw_at(t)[0], abs=1e-7)
    # the NOTES.md closed form: camera at (R(cos wt - 1), R sin wt, Vz t)
    p = h.start_from_cam(np.array([1.25]))[0][:3, 3]
    w = 4 * np.pi / 5
    assert p == pytest.approx([0.03 * (np.cos(w * 1.25) - 1), 0.03 * np.sin(w * 1.25), 0.025])
    assert np.abs(h.screw_at(np.linspace(0, 10, 200))[:, :2]).max() == pytest.approx(
        0.0754, abs=2e-4)          # Table 1: 75.4 mm/s


def test_constant_screw():
    c = ConstantScrew((0.01, 0.0, 0.02, 0.0, 0.1, 0.0))
    assert c.start_from_cam(np.array([2.0]))[0] == pytest.approx(
        se3_exp(np.array(c.screw), 2.0))
    assert c.screw_at([0.0, 1.0]).shape == (2, 6)
