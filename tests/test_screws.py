import numpy as np
import pytest

from vsvision.geometry import invert_pose, se3_exp
from vsvision.reference.screws import ConstantScrew, Helix


def body_velocity(poses, t, dt):
    """Numerical body twist of start_from_cam(t)."""
    a, b = poses(np.array([t - dt])), poses(np.array([t + dt]))
    d = invert_pose(a[0]) @ b[0]
    return np.concatenate([d[:3, 3], [d[2, 1], d[0, 2], d[1, 0]]]) / (2 * dt)


def test_helix_pose_integrates_its_screw():
    h = Helix()
    for t in (0.0, 0.3, 1.7, 4.2):
        v = body_velocity(h.start_from_cam, t, 1e-5)
        assert v == pytest.approx(h.screw_at(t)[0], abs=1e-7)
    # the closed form: camera at (R(cos wt - 1), R sin wt, Vz t)
    p = h.start_from_cam(np.array([1.25]))[0][:3, 3]
    w = 4 * np.pi / 5
    assert p == pytest.approx([0.03 * (np.cos(w * 1.25) - 1), 0.03 * np.sin(w * 1.25), 0.025])
    assert np.abs(h.screw_at(np.linspace(0, 10, 200))[:, :2]).max() == pytest.approx(
        0.0754, abs=2e-4)          # Table 1: 75.4 mm/s


def test_constant_screw():
    c = ConstantScrew((0.01, 0.0, 0.02, 0.0, 0.1, 0.0))
    assert c.start_from_cam(np.array([2.0]))[0] == pytest.approx(
        se3_exp(np.array(c.screw), 2.0))
    assert c.screw_at([0.0, 1.0]).shape == (2, 6)


def test_rotation_about_a_point_keeps_it_fixed():
    from vsvision.geometry import transform_points
    from vsvision.reference.screws import rotation_about_axis

    rot = rotation_about_axis(-np.pi / 5, [0, 1, 0], [0, 0, 0.675])
    assert rot.screw[:3] == pytest.approx([np.pi / 5 * 0.675, 0, 0])     # V = -ω r̃ d
    pose = rot.start_from_cam(np.array([2.5]))[0]                         # π/2 about the edge
    d = np.array([[0, 0, 0.675]])
    assert transform_points(invert_pose(pose), d) == pytest.approx(d, abs=1e-12)
    assert pose[:3, 2] == pytest.approx([-1, 0, 0], abs=1e-12)           # turned to look at -x


def test_sigmoid_blend_ends_and_antisymmetry():
    from vsvision.reference.screws import sigmoid_blend

    assert sigmoid_blend(0.0, 1.6) == pytest.approx(1.0)
    assert sigmoid_blend(1.6, 1.6) == pytest.approx(0.0)
    a = np.linspace(0, 0.8, 9)
    assert sigmoid_blend(0.8 + a, 1.6) == pytest.approx(1 - sigmoid_blend(0.8 - a, 1.6))
    assert (np.diff(sigmoid_blend(np.linspace(0, 1.6, 50), 1.6)) < 0).all()


def test_sequence_keeps_each_segments_displacement():
    from vsvision.reference.screws import Sequence, rotation_about_axis

    rot = rotation_about_axis(-np.pi / 5, [0, 1, 0], [0, 0, 0.675]).screw
    seq = Sequence(((0.02, 0, 0, 0, 0, 0), rot, (0.02, 0, 0, 0, 0, 0)), (6.25, 2.5, 6.25), 1.6)
    end = seq.start_from_cam(np.array([seq.duration_s]))[0]
    # without blends: translate, rotate about the edge, translate
    plain = (se3_exp(np.array([0.02, 0, 0, 0, 0, 0]), 6.25) @ se3_exp(np.array(rot), 2.5)
             @ se3_exp(np.array([0.02, 0, 0, 0, 0, 0]), 6.25))
    assert end[:3, :3] == pytest.approx(plain[:3, :3], abs=1e-6)
    assert end[:3, 3] == pytest.approx(plain[:3, 3], abs=2e-3)
    v = body_velocity(seq.start_from_cam, 6.0, 1e-4)
    assert v == pytest.approx(seq.screw_at(6.0)[0], abs=1e-4)
    assert seq.screw_at(np.array([6.25]))[0] == pytest.approx(0.5 * (np.array(
        [0.02, 0, 0, 0, 0, 0]) + np.array(rot)))


def test_every_motion_conforms_to_the_protocol():
    """Each motion the package builds is a Motion: shapes, and its poses are the exact
    integral of its screws (the finite-difference rate matches T*)."""
    from vsvision.geometry import invert_pose, se3_log
    from vsvision.reference.screws import Motion
    from vsvision.servo.setup import load_setup

    motions = [load_setup(name).motion for name in ("helix", "cube_edge")]
    motions.append(load_setup("helix", {"motion": {"type": "constant",
                                                   "screw": [0.01, 0, 0, 0, 0.1, 0]}}).motion)
    for m in motions:
        assert isinstance(m, Motion)
        t = np.linspace(0.0, 5.0, 401)
        screws, poses = m.screw_at(t), m.start_from_cam(t)
        assert screws.shape == (401, 6) and poses.shape == (401, 4, 4)
        rate = se3_log(invert_pose(poses[:-1]) @ poses[1:], float(t[1] - t[0]))
        mid = 0.5 * (screws[:-1] + screws[1:])
        np.testing.assert_allclose(rate, mid, atol=2e-4)
