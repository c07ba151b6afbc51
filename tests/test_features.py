import numpy as np
import pytest

from vsvision.geometry import invert_pose
from vsvision.reference.features import feature_reference
from vsvision.reference.screws import Helix


def test_reference_features_and_their_derivative(cam, cube):
    cam0_from_cube = invert_pose(cube.nominal_view("front", 0.675))
    h = Helix()
    t = np.linspace(0, 10, 251)
    ref = feature_reference(h, t, cam, cube, cam0_from_cube)
    assert ref.s.shape == (251, 8, 2) and ref.visible[:, :4].all() and not ref.visible[:, 4:].any()
    # ds*/dt = L(s*, Z*)·T* (eq. 2) against finite differences of s*(t)
    dt = 1e-5
    a = feature_reference(h, t - dt, cam, cube, cam0_from_cube).s
    b = feature_reference(h, t + dt, cam, cube, cam0_from_cube).s
    num = (b - a) / (2 * dt)
    assert ref.ds[:, :4] == pytest.approx(num[:, :4], abs=1e-4)
    # without the forward motion, X1 circles with radius fx·R/Z px (and fy·R/Z vertically)
    flat = feature_reference(Helix(vz_m_s=0.0), t, cam, cube, cam0_from_cube)
    z = flat.depth[0, 0]
    assert np.ptp(flat.s[:, 0, 0]) / 2 == pytest.approx(cam.fx * 0.03 / z, rel=1e-3)
    assert np.ptp(flat.s[:, 0, 1]) / 2 == pytest.approx(cam.fy * 0.03 / z, rel=1e-3)
    assert ref.depth[0, 0] == pytest.approx(0.675 - cube.led_offset_m / np.sqrt(2), abs=1e-9)
