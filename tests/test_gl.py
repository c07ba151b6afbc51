"""The OpenGL matrices of the pinhole camera: a camera-frame point, through the view and
projection matrices, lands where eq. 7 puts it (in the convention TinyRenderer was measured to
follow: u = (x_ndc + 1)·w/2, v = (1 - y_ndc)·h/2 - 1), for the whole field or a region."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsvision.camera import CameraIntrinsics
from vsvision.geometry import se3_exp
from vsvision.plant.gl import FAR_M, NEAR_M, projection_matrix, view_matrix

CAM = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256)


@given(st.floats(-0.3, 0.3), st.floats(-0.2, 0.2), st.floats(0.3, 3.0),
       st.integers(0, 400), st.integers(0, 200), st.integers(8, 100), st.integers(8, 50))
def test_a_point_lands_on_its_pinhole_pixel(x, y, z, x0, y0, w, h):
    pose = se3_exp(np.array([0.1, -0.2, 0.3, 0.2, -0.1, 0.05]), 1.0)     # world_from_cam
    p_cam = np.array([x, y, z])
    p_world = pose[:3, :3] @ p_cam + pose[:3, 3]
    view = np.array(view_matrix(pose)).reshape(4, 4).T                   # column-major
    eye = view @ np.r_[p_world, 1.0]
    assert eye[:3] == pytest.approx([x, -y, -z], abs=1e-9)              # y up, z backwards
    proj = np.array(projection_matrix(CAM, roi=(x0, y0, w, h))).reshape(4, 4).T
    clip = proj @ eye
    ndc = clip[:3] / clip[3]
    u, v = CAM.project(p_cam[None])[0]
    assert (ndc[0] + 1) * w / 2 == pytest.approx(u - x0, abs=1e-6)
    assert (1 - ndc[1]) * h / 2 - 1 == pytest.approx(v - y0, abs=1e-6)
    # the depth maps the clipping range onto [-1, 1]
    assert -1 - 1e-9 <= ndc[2] <= 1 + 1e-9 or not NEAR_M <= z <= FAR_M
