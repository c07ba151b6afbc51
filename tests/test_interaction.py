import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import vsvision
from vsvision.camera import project_normalized
from vsvision.geometry import move_points

coord = st.floats(-0.5, 0.5)


@given(st.lists(st.tuples(coord, coord, st.floats(0.3, 3.0)), min_size=1, max_size=6),
       st.lists(st.floats(-0.5, 0.5), min_size=6, max_size=6))
def test_interaction_matrix_predicts_feature_motion(points, screw):
    """ds/dt = L·T (eq. 2), checked against moving the points (eq. 5/6) by a small step."""
    p = np.array([[x * z, y * z, z] for x, y, z in points])
    t = np.array(screw)
    xy = project_normalized(p)
    lmat = vsvision.interaction_matrix(xy, p[:, 2])
    assert lmat.shape == (2 * len(p), 6)
    dt = 1e-6
    xy2 = project_normalized(move_points(p, t, dt))
    assert (lmat @ t) == pytest.approx(((xy2 - xy) / dt).ravel(), rel=1e-4, abs=1e-4)


def test_known_rows_and_pixel_form(cam):
    lmat = vsvision.interaction_matrix(np.array([[0.1, -0.2]]), np.array([2.0]))
    assert lmat[0] == pytest.approx([-0.5, 0, 0.05, -0.02, -1.01, -0.2])
    assert lmat[1] == pytest.approx([0, -0.5, -0.1, 1.04, 0.02, -0.1])
    uv = cam.normalized_to_pixels(np.array([[0.1, -0.2]]))
    lpx = vsvision.interaction_matrix_px(uv, np.array([2.0]), cam)
    assert lpx[0] == pytest.approx(lmat[0] * cam.fx)
    assert lpx[1] == pytest.approx(lmat[1] * cam.fy)


def test_batched_over_runs():
    xy = np.random.default_rng(0).uniform(-0.3, 0.3, (5, 4, 2))
    z = np.full((5, 4), 0.8)
    out = vsvision.interaction_matrix(xy, z)
    assert out.shape == (5, 8, 6)
    assert out[3] == pytest.approx(vsvision.interaction_matrix(xy[3], z[3]))
    with pytest.raises(ValueError):
        vsvision.interaction_matrix(xy, z[:, :3])


