"""Latency compensation: the per-LED filterpy Kalman filters and the commanded-screw predictor."""

import numpy as np
import pytest

from vsvision.control.predict import KalmanPredictor, predict_from_commands
from vsvision.geometry import move_points


def test_kalman_predicts_a_constant_velocity_track_across_the_latency(rng):
    kf = KalmanPredictor(8, accel_px_s2=5.0, meas_px=0.05)
    v = rng.uniform(-60, 60, (8, 2))                 # px/s
    p0 = rng.uniform(100, 200, (8, 2))
    for k in range(30):
        t = 0.04 * k
        z = p0 + v * t + rng.normal(0, 0.05, (8, 2))
        z[3] = np.nan                                # LED 3 never seen
        kf.update(t, z)
    t_last = 0.04 * 29
    pred = kf.predict(t_last + 0.08, max_age_s=0.2)
    truth = p0 + v * (t_last + 0.08)
    ok = np.arange(8) != 3
    assert np.abs(pred[ok] - truth[ok]).max() < 0.15
    assert np.isnan(pred[3]).all()
    # holding the last measurement instead would be off by v·δ
    assert np.abs(v[ok] * 0.08).max() > 1.0


def test_kalman_restarts_a_feature_after_a_gap():
    kf = KalmanPredictor(1, accel_px_s2=50.0, meas_px=0.05, reset_after_s=0.1)
    for k in range(10):
        kf.update(0.04 * k, np.array([[100.0 + 40.0 * 0.04 * k, 50.0]]))
    assert kf.filters[0].x[1] == pytest.approx(40.0, abs=2.0)        # du/dt learnt
    kf.update(2.0, np.array([[300.0, 60.0]]))                         # after 1.6 s unseen
    np.testing.assert_allclose(kf.filters[0].x, [300.0, 0.0, 60.0, 0.0])
    assert np.isnan(kf.predict(3.0, max_age_s=0.5)).all()


def test_commanded_prediction_is_exact_with_true_depths(cam):
    pts = np.array([[0.1, -0.05, 0.7], [-0.12, 0.08, 0.8], [0.0, 0.0, 0.65]])
    uv = cam.project(pts)
    screws = [np.array([0.05, -0.02, 0.01, 0.1, -0.2, 0.05]), np.array([0.03, 0, 0, 0, 0.3, 0])]
    durs = [0.04, 0.02]
    moved = move_points(move_points(pts, screws[0], 0.04), screws[1], 0.02)
    pred = predict_from_commands(uv, pts[:, 2], cam, screws, durs)
    np.testing.assert_allclose(pred, cam.project(moved), atol=1e-9)
    # with no command the measurement is returned unchanged
    np.testing.assert_allclose(predict_from_commands(uv, pts[:, 2], cam, [], []), uv)
