"""The analytic plant: exact kinematics, projected LEDs, the noise model."""

import numpy as np
import pytest

from vsvision.geometry import invert_pose, se3_exp
from vsvision.plant.analytic import AnalyticPlant


def _plant(cube, cam, noise=(0.0, 0.0), seed=0, **kw):
    world_from_cube = np.eye(4)
    p = AnalyticPlant(cube, world_from_cube, cam, np.random.default_rng(seed), noise, **kw)
    p.reset(cube.nominal_view("front", 0.675))
    return p


def test_motion_is_the_se3_exponential(cube, cam):
    p = _plant(cube, cam)
    start = p.world_from_cam.copy()
    T = np.array([0.02, -0.01, 0.03, 0.05, -0.1, 0.2])
    rep = p.step(T, 0.04)
    assert not rep.velocity_saturated and p.time_s == pytest.approx(0.04)
    np.testing.assert_allclose(p.world_from_cam, start @ se3_exp(T, 0.04), atol=1e-12)
    uv = p.measure("even")
    truth, vis = cube.image(invert_pose(p.world_from_cam), cam, 2.0)
    np.testing.assert_allclose(uv[vis], truth[vis], atol=1e-9)
    assert np.isnan(uv[~vis]).all() and vis.sum() == 4


def test_velocity_limits_scale_the_screw(cube, cam):
    p = _plant(cube, cam, max_linear_m_s=0.2, max_angular_rad_s=0.7)
    rep = p.step(np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.04)
    assert rep.velocity_saturated and rep.scale == pytest.approx(0.5)


def test_noise_model_is_seeded_and_has_the_set_spread(cube, cam):
    a = _plant(cube, cam, (0.3, 0.1), seed=7)
    b = _plant(cube, cam, (0.3, 0.1), seed=7)
    ref = _plant(cube, cam).measure("even")
    da = np.stack([a.measure("even") - ref for _ in range(400)])
    db = np.stack([b.measure("even") - ref for _ in range(400)])
    np.testing.assert_array_equal(np.isnan(da), np.isnan(db))
    np.testing.assert_array_equal(da[np.isfinite(da)], db[np.isfinite(db)])
    sd = np.nanstd(da.reshape(-1, 2), axis=0)
    np.testing.assert_allclose(sd, [0.3, 0.1], rtol=0.1)


def test_odd_field_grid(cube, cam):
    p = _plant(cube, cam)
    even, odd = p.measure("even"), p.measure("odd")
    ok = np.isfinite(even[:, 0])
    np.testing.assert_allclose(odd[ok, 1], even[ok, 1] - 0.5, atol=1e-9)   # v0 - 1/2 px


def test_bad_noise():
    from vsvision.files.camera import default_camera
    from vsvision.files.target import load_cube

    with pytest.raises(ValueError, match="noise_px"):
        AnalyticPlant(load_cube(), np.eye(4), default_camera(), np.random.default_rng(0),
                      (-1.0, 0.0))
