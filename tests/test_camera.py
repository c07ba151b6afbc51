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
    back = load_camera(path)
    assert back.pinhole() == cam and back.distortion.k1 == 0.01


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


# ---- lens distortion ---------------------------------------------------------------------
from vsvision.camera import LensDistortion  # noqa: E402

LENS = LensDistortion(-0.12, 0.06, 0.0015, -0.001)


def test_distortion_follows_opencv_projectpoints(cam):
    """distort_pixels ∘ project is OpenCV's projectPoints with the same coefficients."""
    import cv2

    c = CameraIntrinsics(cam.fx, cam.fy, cam.u0, cam.v0, cam.width, cam.height, LENS)
    pts = np.random.default_rng(0).uniform([-0.3, -0.15, 0.6], [0.3, 0.15, 1.0], (50, 3))
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), c.K, c.dist_coeffs)
    assert c.project_image(pts) == pytest.approx(ref.reshape(-1, 2), abs=1e-9)
    assert c.project(pts) == pytest.approx(cam.project(pts), abs=1e-12)   # still eq. 7


@given(st.floats(-0.5, 511.5), st.floats(-0.5, 255.5), st.floats(-0.3, 0.05),
       st.floats(-0.05, 0.1), st.floats(-0.003, 0.003), st.floats(-0.003, 0.003))
def test_undistort_inverts_distort_over_the_image(u, v, k1, k2, p1, p2):
    c = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256, LensDistortion(k1, k2, p1, p2))
    uv = np.array([[u, v]])
    assert c.distort_pixels(c.undistort_pixels(uv)) == pytest.approx(uv, abs=1e-7)


def test_a_lens_without_distortion_is_the_pinhole_camera(cam):
    c = CameraIntrinsics(cam.fx, cam.fy, cam.u0, cam.v0, cam.width, cam.height,
                         LensDistortion())
    assert c.distortion is None and c == cam and c.dist_coeffs is None
    uv = np.array([[3.0, 4.0]])
    assert np.array_equal(c.undistort_pixels(uv), uv)


def test_fields_and_frame_share_the_lens(cam):
    """The coefficients act on normalised coordinates: a point's distortion is the same
    whether seen in the frame or in a field."""
    c = CameraIntrinsics(cam.fx, cam.fy, cam.u0, cam.v0, cam.width, cam.height, LENS)
    frame, odd = c.frame_from_field("even"), c.other_field("even")
    assert frame.distortion == odd.distortion == LENS
    pts = np.array([[0.2, 0.1, 0.7], [-0.25, -0.1, 0.8]])
    for k in (c, frame, odd):
        assert k.pixels_to_normalized(k.project_image(pts)) == pytest.approx(
            LENS.distort(project_normalized(pts)), abs=1e-12)


def test_distortion_folding_inside_the_image_is_refused(cam):
    with pytest.raises(ConfigError, match="folds back inside the image"):
        CameraIntrinsics(cam.fx, cam.fy, cam.u0, cam.v0, cam.width, cam.height,
                         LensDistortion(-1.5))
    with pytest.raises(ConfigError, match="distortion 'k2'"):
        LensDistortion(0.0, float("nan"))


def test_camera_file_distortion_is_loaded_and_saved(tmp_path):
    c = load_camera(resource("calibration", "camera_lens.toml"))
    assert c.distortion == LensDistortion(-0.12, 0.06)
    save_camera(c, tmp_path / "c.toml")
    assert load_camera(tmp_path / "c.toml") == c
    (tmp_path / "bad.toml").write_text(
        "fx = 495.0\nfy = 330.0\nu0 = 256.0\nv0 = 128.0\nwidth = 512\nheight = 256\n"
        "[distortion]\nk1 = -2.0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*folds back"):
        load_camera(tmp_path / "bad.toml")
