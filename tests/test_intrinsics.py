"""Intrinsic calibration from views of the LED cube (real OpenCV)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.calib.intrinsics import View, calibrate_intrinsics, initial_guess
from vsvision.errors import InputError
from vsvision.files.camera import default_camera
from vsvision.geometry import invert_pose, make_pose, so3_exp


def _views(cube, cam, rng, n=12, noise=0.0):
    views = []
    for i in range(n):
        yaw = rng.uniform(-0.6, 0.6)
        base = cube.nominal_view("front", rng.uniform(0.6, 0.85), yaw)
        tilt = so3_exp(rng.uniform([-0.12, -0.15, -0.35], [0.12, 0.15, 0.35]))
        cam_from_cube = invert_pose(base @ make_pose(tilt, np.zeros(3)))
        uv, vis = cube.image(cam_from_cube, cam, 3.0)
        ids = np.flatnonzero(vis)
        views.append(View(i, ids, uv[ids] + rng.normal(0, noise, (len(ids), 2))))
    return views


@settings(max_examples=8)
@given(st.floats(-0.04, 0.04), st.floats(-0.04, 0.04), st.floats(-8, 8), st.floats(-8, 8),
       st.integers(0, 10_000))
def test_recovers_random_intrinsics(dfx, dfy, du, dv, seed):
    from vsvision.files.target import load_cube

    cube = load_cube()
    truth = default_camera().perturbed(dfx, dfy, du, dv)
    views = _views(cube, truth, np.random.default_rng(seed), 12, noise=0.02)
    res = calibrate_intrinsics(views, cube, (512, 256))
    c = res.camera
    assert abs(c.fx / truth.fx - 1) < 0.005 and abs(c.fy / truth.fy - 1) < 0.005
    assert abs(c.u0 - truth.u0) < 1.0 and abs(c.v0 - truth.v0) < 1.0
    assert res.rms_px < 0.1 and set(res.std) >= {"fx", "fy", "u0", "v0"}
    assert res.cam_from_cube.shape == (12, 4, 4)


def test_noise_free_views_are_exact(cube, rng):
    truth = default_camera().perturbed(0.02, -0.01, 3.0, -2.0)
    res = calibrate_intrinsics(_views(cube, truth, rng), cube, (512, 256))
    assert res.rms_px < 1e-3
    np.testing.assert_allclose([res.camera.fx, res.camera.fy, res.camera.u0, res.camera.v0],
                               [truth.fx, truth.fy, truth.u0, truth.v0], atol=1e-2)


def test_initial_guess_from_single_side_views(cube, rng):
    truth = default_camera()
    k = initial_guess(cube, _views(cube, truth, rng, 10), (512, 256))
    assert abs(k[0, 0] / truth.fx - 1) < 0.2 and abs(k[1, 1] / truth.fy - 1) < 0.2


def test_distortion_estimate_is_near_zero_for_a_pinhole(cube, rng):
    res = calibrate_intrinsics(_views(cube, default_camera(), rng, 15, 0.01), cube,
                               (512, 256), distortion=True)
    assert abs(res.distortion["k1"]) < 0.05 and "k1" in res.std


def test_bad_views(cube, rng):
    views = _views(cube, default_camera(), rng, 5)
    with pytest.raises(InputError, match="3 needed"):
        calibrate_intrinsics(views[:2], cube, (512, 256), source="x")
    few = [View(v.frame, v.ids[:3], v.uv[:3]) for v in views]
    with pytest.raises(InputError, match="0 views"):
        calibrate_intrinsics(few, cube, (512, 256))
    same = [View(i, views[0].ids, views[0].uv) for i in range(5)]
    with pytest.raises(InputError, match="all alike"):
        calibrate_intrinsics(same, cube, (512, 256))
