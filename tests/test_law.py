"""The tracking law (eq. 4), weighted pseudo-inverse, weights and saturation."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsvision.control.interaction import interaction_matrix_px
from vsvision.control.law import (
    border_margin_px,
    feature_weights,
    saturate,
    smoothstep,
    tracking_law,
    weighted_pinv,
    weighted_pinvs,
)

UV4 = np.array([[150.0, 80.0], [360.0, 82.0], [152.0, 170.0], [358.0, 168.0]])


def _lpx(cam, uv=UV4, z=0.7):
    return interaction_matrix_px(uv, np.full(len(uv), z), cam)


def test_unit_weights_give_the_pseudo_inverse(cam):
    L = _lpx(cam)
    pinv, cond, rank = weighted_pinv(L, np.ones(4))
    assert rank == 6
    np.testing.assert_allclose(pinv, np.linalg.pinv(L), atol=1e-10)
    assert cond == pytest.approx(np.linalg.cond(L))


@given(arrays(float, 6, elements=st.floats(-0.5, 0.5)),
       arrays(float, 4, elements=st.floats(0.05, 1.0)))
def test_feed_forward_of_a_consistent_rate_is_exact(screw, w):
    """L̂⁺·(L·T) = T for any positive weights: the feed-forward reproduces the reference's
    own screw whatever the feature weights."""
    from vsvision.files.camera import default_camera

    L = _lpx(default_camera())
    pinv, _, rank = weighted_pinv(L, w)
    assert rank == 6
    np.testing.assert_allclose(pinv @ (L @ screw), screw, atol=1e-9)


def test_zero_weight_removes_a_feature(cam):
    uv = np.vstack([UV4, [[250.0, 120.0]]])
    L = _lpx(cam, uv)
    pinv, _, _ = weighted_pinv(L, np.array([1, 1, 1, 1, 0.0]))
    np.testing.assert_array_equal(pinv[:, 8:], 0.0)
    np.testing.assert_allclose(pinv[:, :8], np.linalg.pinv(L[:8]), atol=1e-10)


def test_rank_loss_is_reported(cam):
    L = _lpx(cam)
    _, cond, rank = weighted_pinv(L, np.array([1.0, 1.0, 0.0, 0.0]))   # two points: rank 4
    assert rank == 4 and np.isinf(cond)


def test_batched_over_steps(cam):
    L = np.stack([_lpx(cam), _lpx(cam, z=1.0)])
    w = np.array([[1, 1, 1, 1], [1, 0.5, 1, 1.0]])
    pinv, cond, rank = weighted_pinv(L, w)
    assert pinv.shape == (2, 6, 8) and cond.shape == (2,) and (rank == 6).all()
    np.testing.assert_allclose(pinv[1], weighted_pinv(L[1], w[1])[0])


def test_damping_shrinks_the_weak_directions_only(cam):
    L = _lpx(cam)
    (p0, p1), _, _ = weighted_pinvs(L, np.ones(4), (0.0, 50.0))
    _, sv, vt = np.linalg.svd(L, full_matrices=False)
    strong, weak = vt[0], vt[-1]
    # the response to an image error along a direction is scaled by σ²/(σ²+μ²)
    assert np.linalg.norm(p1 @ (L @ strong)) == pytest.approx(
        sv[0] ** 2 / (sv[0] ** 2 + 2500), rel=1e-9)
    assert np.linalg.norm(p1 @ (L @ weak)) < 0.2 * np.linalg.norm(p0 @ (L @ weak))


def test_tracking_law_eq4(cam):
    L = _lpx(cam)
    pinv = np.linalg.pinv(L)
    e = np.arange(8.0) - 4
    ds = L @ np.array([0.01, -0.02, 0.0, 0.0, 0.01, 0.0])
    T = tracking_law(pinv, e, ds, 5.0, True)
    np.testing.assert_allclose(T, -5.0 * pinv @ e + pinv @ ds)
    np.testing.assert_allclose(tracking_law(pinv, e, ds, 5.0, False), -5.0 * pinv @ e)
    # NaN errors of unused (zero-weight) features are ignored
    pw, _, _ = weighted_pinv(L, np.array([1, 1, 1, 0.0]))
    e2 = e.copy()
    e2[6:] = np.nan
    assert np.isfinite(tracking_law(pw, e2, ds, 5.0)).all()


@given(arrays(float, 6, elements=st.floats(-5, 5)))
def test_saturate_keeps_direction_and_limits(screw):
    out, scale = saturate(screw, 0.2, 0.7)
    assert np.abs(out[:3]).max() <= 0.2 + 1e-12 and np.abs(out[3:]).max() <= 0.7 + 1e-12
    np.testing.assert_allclose(out, screw * scale)
    assert 0 < scale <= 1


@given(st.floats(-2, 3))
def test_smoothstep_is_a_monotone_c1_ramp(x):
    y = smoothstep(x, 0.1, 0.6)
    assert 0 <= y <= 1
    assert smoothstep(x + 1e-3, 0.1, 0.6) >= y
    assert smoothstep(0.1, 0.1, 0.6) == 0 and smoothstep(0.6, 0.1, 0.6) == 1


def test_weights_and_margins():
    m = border_margin_px(np.array([[10.0, 100.0], [256.0, 128.0], [-3.0, 5.0]]), 512, 256)
    np.testing.assert_allclose(m, [10.0, 127.0, -3.0])
    w = feature_weights(np.array([0.9, 0.9, 0.0, np.nan]), np.array([100.0, 2.0, 100.0, 50.0]),
                        (0.05, 0.6), (4.0, 24.0))
    np.testing.assert_allclose(w, [1.0, 0.0, 0.0, 0.0])


def test_bad_shapes_raise(cam):
    with pytest.raises(ValueError, match="weighted_pinv"):
        weighted_pinv(_lpx(cam), np.ones(3))
