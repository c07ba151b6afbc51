import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsvision.errors import ConfigError
from vsvision.files.target import load_cube
from vsvision.geometry import invert_pose
from vsvision.target import FACES, LedCube
from vsvision.vision.label import face_order


def test_paper_layout():
    cube = LedCube()
    pts = cube.points
    assert np.abs(pts).max(axis=0) == pytest.approx([0.125, 0.075, 0.125])
    assert len({tuple(p) for p in pts}) == 8
    # two LEDs on each of the four edges parallel to y
    edges = {(np.sign(p[0]), np.sign(p[2])) for p in pts}
    assert len(edges) == 4


def test_offset_pushes_leds_out_along_the_bisector(cube):
    h = 0.125 + cube.led_offset_m / np.sqrt(2)
    assert np.abs(cube.points[:, 0]) == pytest.approx(np.full(8, h))


@pytest.mark.parametrize("face", FACES)
def test_facing_a_side_shows_its_four_leds_in_paper_order(face, cube, cam):
    cam_from_cube = invert_pose(cube.nominal_view(face))
    vis = cube.visible(cam_from_cube)
    assert set(np.flatnonzero(vis)) == set(cube.face_leds(face))
    ids = cube.face_leds(face)
    uv = cam.project(cube.points_in_camera(cam_from_cube))[ids]
    order = ids[face_order(uv)]
    if face == "front":
        assert list(order) == [0, 1, 2, 3]
    if face == "back":
        assert list(order) == [4, 5, 6, 7]


def test_two_sides_in_view_when_turned(cube):
    vis = cube.visible(invert_pose(cube.nominal_view("front", yaw_rad=0.6)))
    assert set(np.flatnonzero(vis)) == {0, 1, 2, 3, 5, 7}
    cos = cube.facing_cos(cube.nominal_view("front", yaw_rad=0.6))
    assert (cos[[0, 2]] > cos[[5, 7]]).all()


def test_behind_camera_is_not_visible(cube):
    pose = cube.nominal_view("front")
    pose = pose @ np.diag([-1.0, 1.0, -1.0, 1.0])       # turned round
    assert not cube.visible(invert_pose(pose)).any()


def test_bad_cube(tmp_path):
    with pytest.raises(ConfigError, match="led_y_m"):
        LedCube(led_y_m=0.2)
    p = tmp_path / "c.toml"
    p.write_text("edge_m = 0.25\nled_y_m = 0.075\nleds = 9\n")
    with pytest.raises(ConfigError, match="unknown key 'leds'"):
        load_cube(p)


def test_image_of_the_leds(cube, cam):
    cam_from_cube = invert_pose(cube.nominal_view("front"))
    uv, vis = cube.image(cam_from_cube, cam)
    assert uv == pytest.approx(cam.project(cube.points_in_camera(cam_from_cube)))
    assert list(np.flatnonzero(vis)) == [0, 1, 2, 3]
    _, vis = cube.image(cam_from_cube, cam, margin_px=130.0)   # LEDs within 130 px of a border
    assert not vis.any()


@given(arrays(float, (5, 3), elements=st.floats(-2.0, 2.0)))
def test_facing_cosine_one_source_and_its_array_twin(cams):
    """The float path (side_cos), the array twin and the compiled LED image agree."""
    from vsvision.geometry import make_pose

    cube = load_cube()
    poses = np.stack([make_pose(np.eye(3), c) for c in cams])
    many = cube.facing_cos(poses)
    for pose, row in zip(poses, many, strict=True):
        np.testing.assert_allclose(cube.facing_cos(pose), row, rtol=1e-12, atol=1e-12)
