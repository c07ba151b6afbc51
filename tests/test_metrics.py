"""Metrics of a run."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsvision.geometry import make_pose, so3_exp
from vsvision.servo.metrics import (
    distance_to_path,
    image_rms_px,
    path_errors,
    step_changes,
    velocity_mae,
)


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
    m = path_errors(ahead, ref, 0.04)
    assert m["lag_mm"]["mean"] == pytest.approx(-2.0)
    assert m["position_error_mm"]["rms"] == pytest.approx(2.0)
    assert m["path_deviation_mm"]["max"] < 2.0 + 1e-9     # on the path (but at its end)
    side = ref.copy()
    side[:, 1, 3] += 0.003                       # 3 mm off the path
    assert path_errors(side, ref, 0.04)["path_deviation_mm"]["rms"] == pytest.approx(3.0)
    turned = ref @ make_pose(so3_exp(np.array([0, 0, np.radians(2.0)])), np.zeros(3))
    assert path_errors(turned, ref, 0.04)["orientation_error_deg"]["max"] == pytest.approx(2.0)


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


def test_divergence_tells_an_unstable_loop_from_a_stable_one():
    """Oscillation past the stability limit, growth and the image-error bound are divergence;
    a large smooth lag, white noise and a transient are not."""
    from vsvision.servo.metrics import divergence

    rng = np.random.default_rng(0)
    n = 250
    t = np.arange(n) * 0.04
    ref = np.zeros((n, 4, 2))
    one = np.ones(n)

    def s(e):
        return ref + e[:, None, None] * np.array([[1.0, 0.5]] * 4)

    lag = 20 * np.sin(2.5 * t)                          # big but smooth: a lag, not unstable
    assert divergence(t, s(lag), ref, one, 2, 50.0) == ""
    noise = ref + rng.normal(0, 0.5, (n, 4, 2))         # white noise
    assert divergence(t, noise, ref, one, 2, 50.0) == ""
    blip = np.full(n, 2.0)
    blip[200:205] = 30.0                                # a transient near the end
    assert divergence(t, s(blip), ref, one, 2, 50.0) == ""
    osc = 2.0 + 4 * np.sin(2 * np.pi * t / (0.04 * 12))  # a limit cycle of a 2-step delay
    assert "oscillates" in divergence(t, s(osc), ref, one, 2, 50.0)
    grow = 2.0 * np.exp(t / 3)
    assert "growing" in divergence(t, s(grow), ref, one, 2, None)
    assert "max_image_error_px = 50" in divergence(t, s(grow), ref, one, 2, 50.0)
    fast = 2.0 + 3 * (-1.0) ** np.arange(n)             # a 2-step oscillation at saturation
    sat = np.where(np.arange(n) % 3 == 0, 0.5, 1.0)
    assert "saturated" in divergence(t, s(fast), ref, sat, 1, 50.0)


def test_the_lag_cut_off_follows_the_frame_period():
    """Steps where the desired camera moves slower than 1 mm/s are left out of the lag, at
    any frame period (the cut-off was fixed at 40 ms steps)."""
    from vsvision.geometry import make_pose

    def along(speed_m_s, dt, n=50):
        return np.stack([make_pose(np.eye(3), [speed_m_s * dt * i, 0.0, 0.0])
                         for i in range(n)])

    for dt in (0.04, 0.1, 0.5):
        slow, fast = along(0.5e-3, dt), along(2e-3, dt)
        behind = fast.copy()
        behind[:, 0, 3] -= 1e-3
        assert math.isnan(path_errors(slow, slow, dt)["lag_mm"]["mean"])
        assert path_errors(behind, fast, dt)["lag_mm"]["mean"] == pytest.approx(1.0)
