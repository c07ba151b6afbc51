"""The compiled core kernels against the numpy formulations: the SE(3) exponential (against
scipy's matrix exponential), the analytic plant's step and the LED image from one pose."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm

from vsvision import _jit
from vsvision.geometry import invert_pose, se3_exp, skew
from vsvision.plant._analytic_kernel import analytic_step

finite = st.floats(-3, 3, allow_nan=False)


def _twist_matrix(screw):
    m = np.zeros((4, 4))
    m[:3, :3] = skew(screw[3:])
    m[:3, 3] = screw[:3]
    return m


@given(arrays(float, 6, elements=finite), st.floats(1e-3, 1.0))
def test_se3_pair_is_the_matrix_exponential_and_its_inverse(screw, dt):
    fwd, inv = _jit.se3_exp_pair(screw, dt)
    assert fwd == pytest.approx(expm(_twist_matrix(screw) * dt), abs=1e-9)
    assert inv @ fwd == pytest.approx(np.eye(4), abs=1e-12)


@given(arrays(float, (5, 6), elements=finite), arrays(float, 5, elements=st.floats(0, 1)))
def test_se3_of_arrays_is_the_compiled_one_at_a_time(screws, dts):
    """One source of the entries (geometry.se3_entries): numpy on arrays, numba per screw."""
    many = se3_exp(screws, dts)
    one = np.stack([_jit.se3_exp_pair(s, d)[0] for s, d in zip(screws, dts, strict=True)])
    assert many == pytest.approx(one, abs=1e-12)


@given(arrays(float, 6, elements=finite), st.floats(0.01, 2.0), st.floats(0.01, 2.0))
def test_analytic_step_scales_to_the_limits_and_moves_all_three_poses(screw, vlin, vang):
    rng = np.random.default_rng(0)
    pose = se3_exp(rng.normal(size=6), 1.0)
    world_from_cube = se3_exp(rng.normal(size=6), 1.0)
    cube_from_cam = invert_pose(world_from_cube) @ pose
    cam_from_cube = invert_pose(cube_from_cam)
    p0 = pose.copy()
    scale = analytic_step(pose, cube_from_cam, cam_from_cube, screw, 0.04, 1 / vlin,
                               1 / vang)
    applied = screw * scale
    ratio = max(np.abs(p0[:3, :3] @ screw[:3]).max() / vlin, np.abs(screw[3:]).max() / vang)
    assert scale == pytest.approx(1.0 if ratio <= 1 else 1 / ratio)
    assert pose == pytest.approx(p0 @ se3_exp(applied, 0.04), abs=1e-12)
    assert cube_from_cam == pytest.approx(invert_pose(world_from_cube) @ pose, abs=1e-9)
    assert cam_from_cube @ cube_from_cam == pytest.approx(np.eye(4), abs=1e-9)


@given(arrays(float, 6, elements=st.floats(-0.6, 0.6)), st.floats(0.0, 40.0))
def test_led_image_from_one_pose_is_the_numpy_path(pert, margin):
    """LedCube.image with ``cube_from_cam`` (the compiled single-pose path) against the
    general path, around the front view and past the edges."""
    from vsvision.files.camera import default_camera
    from vsvision.files.target import load_cube

    cube, cam = load_cube(), default_camera().other_field("even")
    cube_from_cam = cube.nominal_view("front") @ se3_exp(pert, 1.0)
    cam_from_cube = invert_pose(cube_from_cam)
    uv1, vis1 = cube.image(cam_from_cube, cam, margin, cube_from_cam=cube_from_cam)
    uv2, vis2 = cube.image(cam_from_cube, cam, margin)
    assert np.array_equal(vis1, vis2)
    assert uv1[vis1] == pytest.approx(uv2[vis2], abs=1e-9)
