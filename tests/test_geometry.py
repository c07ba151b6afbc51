import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from vsvision.geometry import (
    invert_pose,
    look_at,
    move_points,
    pose_to_xyzquat,
    se3_exp,
    skew,
    so3_exp,
    transform_points,
    xyzquat_to_pose,
)

vec = st.lists(st.floats(-2, 2, allow_nan=False), min_size=3, max_size=3)


def twist_matrix(t):
    m = np.zeros((4, 4))
    m[:3, :3] = skew(t[3:])
    m[:3, 3] = t[:3]
    return m


@given(vec, vec, st.floats(0.0, 3.0))
def test_se3_exp_matches_matrix_exponential(v, w, dt):
    t = np.array(v + w)
    assert se3_exp(t, dt) == pytest.approx(expm(twist_matrix(t) * dt), abs=1e-9)


def test_se3_exp_small_angle_and_batch():
    t = np.array([[0.1, 0, 0, 1e-9, 0, 0], [0, 0.2, 0, 0, 0.5, 0]])
    out = se3_exp(t, 0.5)
    assert out.shape == (2, 4, 4)
    assert out[0] == pytest.approx(expm(twist_matrix(t[0]) * 0.5), abs=1e-12)


@given(vec)
def test_so3_exp_is_rotation(w):
    r = so3_exp(np.array(w))
    assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


@settings(max_examples=25)
@given(vec, vec)
def test_move_points_solves_eq5(v, w):
    """The closed form (eq. 6) against numerical integration of dp/dt = -V - Ω × p (eq. 5)."""
    v, w = np.array(v) * 0.1, np.array(w)
    p0 = np.array([[0.1, -0.2, 0.7], [0.0, 0.05, 1.0]])
    sol = solve_ivp(lambda t, p: (-v - np.cross(w, p.reshape(-1, 3))).ravel(), (0, 0.8),
                    p0.ravel(), rtol=1e-10, atol=1e-12)
    got = move_points(p0, np.concatenate([v, w]), 0.8)
    assert got == pytest.approx(sol.y[:, -1].reshape(-1, 3), abs=1e-7)


def test_paper_eq6_formula():
    """Eq. 6 as printed, with r the unit axis and ω the rate."""
    r = np.array([0.0, 1.0, 0.0])
    om, dt = 0.7, 0.9
    v = np.array([0.01, -0.02, 0.03])
    p0 = np.array([0.1, 0.2, 0.8])
    rt = skew(r)
    a = om * dt
    p = (np.eye(3) - np.sin(a) * rt + (1 - np.cos(a)) * rt @ rt) @ p0 - (
        np.eye(3) - (1 - np.cos(a)) / a * rt + (a - np.sin(a)) / a * rt @ rt) @ v * dt
    assert move_points(p0[None], np.concatenate([v, om * r]), dt)[0] == pytest.approx(p)


@given(vec, vec)
def test_pose_round_trips(x, w):
    pose = se3_exp(np.array(x + w), 1.0)
    assert invert_pose(pose) @ pose == pytest.approx(np.eye(4), abs=1e-9)
    assert xyzquat_to_pose(pose_to_xyzquat(pose)) == pytest.approx(pose, abs=1e-9)
    p = np.array([[0.3, -0.1, 2.0]])
    assert transform_points(invert_pose(pose), transform_points(pose, p)) == \
        pytest.approx(p, abs=1e-9)


def test_look_at_convention():
    pose = look_at([0, 0, -1.0], [0, 0, 0], [0, 1.0, 0])
    assert pose[:3, 2] == pytest.approx([0, 0, 1])      # z forward
    assert pose[:3, 1] == pytest.approx([0, 1, 0])      # y down
    assert pose[:3, 0] == pytest.approx([1, 0, 0])      # x = y × z, right
    with pytest.raises(ValueError):
        look_at([0, 0, 0], [0, 0, 0], [0, 1, 0])


@given(arrays(float, (7, 6), elements=st.floats(-3, 3)),
       arrays(float, 7, elements=st.floats(0.0, 2.0)))
def test_se3_exp_paths_agree(screws, dts):
    """The component-wise path for many screws, the scalar path for one, and the general
    broadcasting path give the same exponentials (and se3_log inverts them)."""
    from vsvision.geometry import se3_exp, se3_log

    many = se3_exp(screws, dts)
    one = np.stack([se3_exp(s, float(d)) for s, d in zip(screws, dts, strict=True)])
    general = se3_exp(screws[None], dts[None])[0]
    np.testing.assert_allclose(many, one, atol=1e-12)
    np.testing.assert_allclose(many, general, atol=1e-12)
    small = screws * 0.1
    np.testing.assert_allclose(se3_log(se3_exp(small, 1.0), 1.0), small, atol=1e-9)


@given(arrays(float, 3, elements=st.floats(-1.5, 1.5)))
def test_rpy_round_trip(rpy):
    from vsvision.geometry import matrix_to_rpy, rpy_to_matrix

    r = rpy_to_matrix(rpy)
    np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(r)), r, atol=1e-9)


@given(st.integers(4, 12), st.integers(0, 2**31 - 1))
def test_fit_homographies_recovers_the_homography_of_exact_points(n, seed):
    """Points of a plane mapped by a homography (a perspective view, a fold-free one) are
    mapped back onto by the fitted one, all sets at once, within 1e-6 px; the fit is scaled to
    h[2, 2] = 1."""
    from vsvision.geometry import fit_homographies

    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.1, 0.1, (n, 2))
    h = np.array([[900.0, 30.0, 200.0], [-20.0, 880.0, 150.0], [0.0, 0.0, 1.0]])
    hs = np.stack([h + np.r_[rng.normal(0, 40, (2, 3)), [rng.uniform(-1, 1, 2).tolist()
                                                         + [0.0]]] for _ in range(5)])
    qh = np.c_[q, np.ones(n)]
    p = np.einsum("nj,mij->mni", qh, hs)
    uv = p[..., :2] / p[..., 2:]
    fit = fit_homographies(q, uv)
    back = np.einsum("nj,mij->mni", qh, fit)
    assert np.abs(back[..., :2] / back[..., 2:] - uv).max() < 1e-6
    assert fit[:, 2, 2] == pytest.approx(1.0)


@given(st.floats(-0.5, 0.5), st.floats(0.5, 3.0), st.floats(-50, 50), st.floats(-50, 50),
       st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3))
def test_plane_image_recovers_the_map_it_is_fitted_to(angle, scale, tx, ty, g, h):
    """A plane's points mapped by a homography (a similarity with a perspective row): fitted
    to four or more, every point's image is recovered; to three, the affine map's; to two
    (``predict_only``), the similarity's; to one, none."""
    from vsvision.geometry import plane_image

    q = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1], [0.0, 0.05],
                  [0.05, 0.0]]) * 1000.0
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    hm = np.array([[c, -s, tx], [s, c, ty], [g, h, 1.0]])
    w = np.c_[q, np.ones(len(q))] @ hm.T
    uv = w[:, :2] / w[:, 2:]
    for n in (4, 6):
        keep = np.arange(6) < n
        assert plane_image(q, uv, keep) == pytest.approx(uv, rel=1e-5, abs=1e-4)
    aff = np.c_[q, np.ones(6)] @ np.linalg.solve(np.c_[q[:3], np.ones(3)], uv[:3])
    assert plane_image(q, uv, np.arange(6) < 3) == pytest.approx(aff, abs=1e-6)
    two = np.arange(6) < 2
    assert plane_image(q, uv, two) is None
    z = complex(*(uv[1] - uv[0])) / complex(*(q[1] - q[0]))
    sim = complex(*uv[0]) + z * (q[:, 0] + 1j * q[:, 1] - complex(*q[0]))
    assert plane_image(q, uv, two, predict_only=True) == pytest.approx(
        np.c_[sim.real, sim.imag], abs=1e-6)
    assert plane_image(q, uv, np.arange(6) < 1, predict_only=True) is None
