"""``vsvision calibrate``: rendered views through the vision pipeline to intrinsics and
hand-eye (the target: from ≤ 20 views, fx, fy within 0.5 %, u0, v0 within 1 px)."""

import subprocess
import sys

import numpy as np
import pytest

from vsvision.app.calibrate import calibrate, load_truth, read_poses, simulate_views
from vsvision.errors import InputError
from vsvision.files.camera import default_camera, load_camera
from vsvision.files.handeye import load_hand_eye
from vsvision.resources import resource


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    folder = tmp_path_factory.mktemp("views")
    simulate_views(folder, 20, seed=2)
    return folder


def test_simulated_calibration_meets_the_targets(views, tmp_path, cube):
    truth_cam, truth_he = load_truth(views)
    assert abs(truth_cam.fx / default_camera().fx - 1) > 1e-3      # not the guess
    rep = calibrate([str(views)], tmp_path / "cam.toml", views / "poses.csv",
                    default_camera(), cube, max_views=20, truth=(truth_cam, truth_he))
    c = load_camera(tmp_path / "cam.toml")
    assert abs(c.fx / truth_cam.fx - 1) < 0.005 and abs(c.fy / truth_cam.fy - 1) < 0.005
    assert abs(c.u0 - truth_cam.u0) < 1.0 and abs(c.v0 - truth_cam.v0) < 1.0
    assert len(rep.intrinsics.frames) <= 20 and rep.intrinsics.rms_px < 0.1
    he = load_hand_eye(tmp_path / "cam_hand_eye.toml")
    from vsvision.calib.handeye import hand_eye_error

    dt, dr = hand_eye_error(he, truth_he)
    assert dt < 3.0 and dr < 0.2
    assert any("vs truth" in line for line in rep.lines())


def test_poses_that_do_not_match(views, tmp_path, cube):
    bad = tmp_path / "poses.csv"
    lines = (views / "poses.csv").read_text().splitlines()
    bad.write_text("\n".join(lines[:5]) + "\n")
    with pytest.raises(InputError, match="poses and images do not match"):
        calibrate([str(views)], tmp_path / "c.toml", bad, default_camera(), cube)
    (tmp_path / "junk.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="not a poses table"):
        read_poses(tmp_path / "junk.csv")


def test_cli_simulate_and_errors(tmp_path):
    def run(*a):
        return subprocess.run([sys.executable, "-m", "vsvision", "calibrate", *a],
                              capture_output=True, text=True)

    r = run("--simulate", "12", "--seed", "4", "--out", str(tmp_path / "c.toml"))
    assert r.returncode == 0, r.stderr
    assert "vs truth" in r.stdout and (tmp_path / "c_hand_eye.toml").exists()
    r = run(str(tmp_path / "c_views"), "--views", "2", "--out", str(tmp_path / "d.toml"))
    assert r.returncode == 2 and "3 needed" in r.stderr and "Traceback" not in r.stderr
    r = run("--out", str(tmp_path / "e.toml"))
    assert r.returncode == 2 and "IMAGES" in r.stderr
    r = run("--perturb", "2", "--out", str(tmp_path / "pert"))
    assert r.returncode == 0 and (tmp_path / "pert" / "coarse_001.toml").exists()
    assert np.isfinite(load_camera(tmp_path / "pert" / "coarse_000.toml").fx)


def test_small_simulated_calibrations_work_or_say_why(tmp_path):
    """--simulate 10 (once: 0 views of 0 images) calibrates; the tour is always rendered finely
    enough for the labels to be tracked. Four views are too few for a hand-eye transform: one
    line saying so, the camera file kept."""
    import subprocess
    import sys

    from vsvision.files.camera import load_camera

    out = tmp_path / "c10.toml"
    r = subprocess.run([sys.executable, "-m", "vsvision", "calibrate", "--simulate", "10",
                        "--seed", "1", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    truth = load_camera(tmp_path / "c10_views" / "truth_camera.toml")
    got = load_camera(out)
    assert abs(got.fx / truth.fx - 1) < 0.005 and abs(got.u0 - truth.u0) < 1.0
    assert "hand-eye vs truth" in r.stdout
    mm = float(r.stdout.split("hand-eye vs truth:")[1].split("mm")[0])
    assert mm < 5.0
    out4 = tmp_path / "c4.toml"
    r = subprocess.run([sys.executable, "-m", "vsvision", "calibrate", "--simulate", "4",
                        "--seed", "1", "--out", str(out4)], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "6 or more views" in r.stderr and out4.exists()


def test_a_distorting_lens_is_calibrated_with_distortion(tmp_path, cube):
    """Views rendered through a barrel lens (k1 = -0.12, k2 = 0.06): calibrating with
    ``distortion`` recovers k1 within 0.01 and the intrinsics to the usual bounds; without it
    the views' poses disagree with the robot's, and the calibration says so."""
    lens = load_camera(resource("calibration", "camera_lens.toml"))
    folder = tmp_path / "views"
    simulate_views(folder, 16, seed=5, camera=lens)
    truth = load_truth(folder)
    assert truth[0].distortion == lens.distortion
    rep = calibrate([str(folder)], tmp_path / "cam.toml", folder / "poses.csv",
                    default_camera(), cube, distortion=True, max_views=16, truth=truth)
    c = load_camera(tmp_path / "cam.toml")
    assert abs(c.distortion.k1 - lens.distortion.k1) < 0.01
    assert abs(c.fx / truth[0].fx - 1) < 0.005 and abs(c.u0 - truth[0].u0) < 1.0
    assert any("k1" in line for line in rep.lines())
    with pytest.raises(InputError, match="disagree with the robot poses"):
        calibrate([str(folder)], tmp_path / "p.toml", folder / "poses.csv",
                  default_camera(), cube, distortion=False, max_views=16)
