import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsvision.camera import CameraIntrinsics, project_normalized
from vsvision.errors import ConfigError
from vsvision.files.camera import load_camera, save_camera
from vsvision.resources import resource

finite = st.floats(-1e3, 1e3, allow_nan=False)


def test_default_camera_is_a_field_with_focal_factor_1_5(cam):
    assert cam.shape == (256, 512)
    assert cam.focal_ratio == pytest.approx(1.5)
    assert (cam.u0, cam.v0) == (256.0, 128.0)


def test_project_pinhole_eq7(cam):
    pts = np.array([[0.1, -0.05, 0.5], [0.0, 0.0, 2.0], [0.1, 0.1, -1.0]])
    uv = cam.project(pts)
    assert uv[0] == pytest.approx([256 + 495 * 0.2, 128 - 330 * 0.1])
    assert uv[1] == pytest.approx([256, 128])
    assert np.isnan(uv[2]).all()


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.1, 5))
def test_pixels_normalized_round_trip(x, y, z):
    cam = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256)
    xy = project_normalized(np.array([[x * z, y * z, z]]))
    uv = cam.normalized_to_pixels(xy)
    assert cam.pixels_to_normalized(uv) == pytest.approx(xy, abs=1e-12)
    assert xy == pytest.approx(np.array([[x, y]]), abs=1e-12)


@given(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(0.2, 3.0))
def test_field_geometry_matches_frame_rows(x, y, z):
    """A point at frame row r is at (r/2) in the even field and (r-1)/2 in the odd one."""
    field = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256)
    frame = field.frame_from_field("even")
    p = np.array([[x * z, y * z, z]])
    v_frame = frame.project(p)[0, 1]
    assert field.project(p)[0, 1] == pytest.approx(v_frame / 2)
    assert frame.field("odd").project(p)[0, 1] == pytest.approx((v_frame - 1) / 2)
    assert field.other_field("even").v0 == field.v0 - 0.5
    assert frame.field("even") == field
    assert frame.height == 512 and frame.fy == 660.0


def test_camera_file_round_trip(tmp_path, cam):
    path = tmp_path / "c.toml"
    save_camera(cam, path, distortion={"k1": 0.01}, provenance={"source": "test"})
    assert load_camera(path) == cam


def test_coarse_calibration_offsets(cam):
    coarse = load_camera(resource("calibration", "coarse.toml"))
    assert coarse.fx / cam.fx == pytest.approx(1.03)
    assert coarse.fy / cam.fy == pytest.approx(0.98)
    assert coarse.u0 - cam.u0 == pytest.approx(5)
    assert coarse.v0 - cam.v0 == pytest.approx(-3)
    assert coarse == cam.perturbed(0.03, -0.02, 5, -3)


@pytest.mark.parametrize("text, key", [
    ("fx = -1.0\nfy = 330.0\nu0 = 1.0\nv0 = 1.0\nwidth = 512\nheight = 256", "fx"),
    ("fx = 495.0\nfy = nan\nu0 = 1.0\nv0 = 1.0\nwidth = 512\nheight = 256", "fy"),
    ("fx = 495.0\nfy = 330.0\nu0 = 1.0\nwidth = 512\nheight = 256", "v0"),
    ("fx = 495.0\nfy = 330.0\nu0 = 1.0\nv0 = 1.0\nwidth = 512\nheight = 256\nfoo = 1", "foo"),
    ("fx = '495'\nfy = 330.0\nu0 = 1.0\nv0 = 1.0\nwidth = 512\nheight = 256", "fx"),
    ("fx = 495.0\nfy = 330.0\nu0 = 1.0\nv0 = 1.0\nwidth = 0\nheight = 256", "width"),
])
def test_bad_camera_files_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_camera(path)
    msg = str(exc.value)
    assert str(path) in msg and key in msg and "\n" not in msg


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_camera(tmp_path / "none.toml")
    (tmp_path / "m.toml").write_text("fx = = 3")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_camera(tmp_path / "m.toml")


def test_intrinsics_validate():
    with pytest.raises(ConfigError):
        CameraIntrinsics(math.inf, 1, 0, 0, 10, 10)
    with pytest.raises(ConfigError):
        CameraIntrinsics(1, 1, 0, 0, 10.5, 10)
