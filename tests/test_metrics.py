"""Metrics of a run."""

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsvision.experiment.metrics import (
    distance_to_path,
    image_rms_px,
    path_errors,
    step_changes,
    velocity_mae,
)
from vsvision.geometry import make_pose, so3_exp


def test_velocity_mae_units():
    T = np.array([[0.01, 0.0, 0.0, np.radians(1.0), 0, 0], [-0.01, 0.0, 0.0, 0, 0, 0]])
    m = velocity_mae(T, np.zeros_like(T))
    assert m["vx"] == pytest.approx(10.0) and m["wx"] == pytest.approx(0.5)


def test_image_rms_ignores_unused():
    s = np.zeros((2, 8, 2))
    s[:, 4:] = np.nan
    s[0, 0] = [3.0, 4.0]
    assert image_rms_px(s, np.zeros_like(s)) == pytest.approx(np.sqrt(25 / 8))


def _line(n=50, v=0.01):
    t = np.arange(n) * 0.04
    return np.stack([make_pose(np.eye(3), [v * ti, 0.0, 0.5]) for ti in t])


def test_path_errors_lag_sign_and_deviation():
    ref = _line()
    ahead = ref.copy()
    ahead[:, 0, 3] += 0.002                      # 2 mm ahead along the path
    m = path_errors(ahead, ref)
    assert m["lag_mm"]["mean"] == pytest.approx(-2.0)
    assert m["position_error_mm"]["rms"] == pytest.approx(2.0)
    assert m["path_deviation_mm"]["max"] < 2.0 + 1e-9     # on the path (but at its end)
    side = ref.copy()
    side[:, 1, 3] += 0.003                       # 3 mm off the path
    assert path_errors(side, ref)["path_deviation_mm"]["rms"] == pytest.approx(3.0)
    turned = ref @ make_pose(so3_exp(np.array([0, 0, np.radians(2.0)])), np.zeros(3))
    assert path_errors(turned, ref)["orientation_error_deg"]["max"] == pytest.approx(2.0)


@given(arrays(float, (5, 3), elements=st.floats(-1, 1)),
       arrays(float, (4, 3), elements=st.floats(-1, 1)))
def test_distance_to_path_is_the_polyline_distance(points, path):
    d = distance_to_path(points, path)
    dense = np.concatenate([a + np.linspace(0, 1, 201)[:, None] * (b - a)
                            for a, b in itertools.pairwise(path)])
    brute = np.linalg.norm(points[:, None] - dense[None], axis=-1).min(axis=1)
    assert (d <= brute + 1e-12).all() and (brute - d < 0.02).all()


def test_step_changes():
    w = np.ones((6, 8))
    w[3:, 7] = 0.5
    fb = np.zeros((6, 6))
    fb[1, 0] = 0.01
    jump = np.zeros(6)
    jump[3] = 0.002
    sc = step_changes(fb, jump, w)
    assert sc["switch_steps"] == 1 and sc["switch_max_dT"] == pytest.approx(0.002)
    assert sc["steady_max_dT"] == pytest.approx(0.01)
