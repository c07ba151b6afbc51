import numpy as np
import pytest

from vsvision.geometry import invert_pose
from vsvision.target import FACES
from vsvision.vision.label import LedLabeller, assign, cold_start, face_order


def view(cube, cam, face, yaw):
    cam_from_cube = invert_pose(cube.nominal_view(face, yaw_rad=yaw))
    vis = np.flatnonzero(cube.visible(cam_from_cube))
    return cam.project(cube.points_in_camera(cam_from_cube))[vis], vis


def test_face_order_paper_convention():
    uv = np.array([[10.0, 90.0], [100.0, 10.0], [12.0, 12.0], [98.0, 88.0]])
    # X1 upper right, X2 upper left, X3 lower right, X4 lower left
    assert list(face_order(uv)) == [1, 2, 3, 0]


@pytest.mark.parametrize("face", FACES)
@pytest.mark.parametrize("yaw", [0.0, 0.25, -0.25, 0.55, -0.55])
def test_cold_start_from_geometry(face, yaw, cube, cam, rng):
    uv, vis = view(cube, cam, face, yaw)
    perm = rng.permutation(len(uv))
    ids = cold_start(uv[perm] + rng.normal(0, 0.2, uv.shape), face, cube, cam)
    assert list(ids) == list(vis[perm])


def test_assign_rejects_spurious_and_reports_missing():
    pred = np.array([[10.0, 10.0], [50.0, 50.0], [np.nan, np.nan], [90.0, 20.0]])
    blobs = np.array([[50.5, 49.0], [11.0, 10.0], [200.0, 200.0]])
    out = assign(pred, blobs, gate_px=5)
    assert list(out) == [1, 0, -1, -1]


def test_ids_persist_around_the_edge_with_reflections_and_dropout(cube, cam, rng):
    """Camera swings from the front side to the right one: LEDs 5, 7 enter, 1, 3 leave."""
    lab = LedLabeller(cam, cube, "front")
    seen_sets = set()
    for k, yaw in enumerate(np.linspace(0.0, np.pi / 2 - 0.05, 150)):
        uv, vis = view(cube, cam, "front", yaw)
        keep = np.ones(len(uv), bool)
        if k > 5 and k % 7 == 0:
            keep[rng.integers(len(uv))] = False          # one LED not seen
        uv, vis = uv[keep], vis[keep]
        spur = rng.uniform([0, 0], [511, 255], (1, 2))     # a reflection
        every = cam.project(cube.points_in_camera(invert_pose(cube.nominal_view("front",
                                                                                yaw_rad=yaw))))
        far = np.nanmin(np.linalg.norm(every - spur, axis=1)) > 20
        allb = np.vstack([uv + rng.normal(0, 0.1, uv.shape), spur])
        ids = lab.update(allb)
        assert list(ids[:-1]) == list(vis)
        if far:
            assert ids[-1] == -1
        seen_sets.add(tuple(sorted(vis)))
    assert (0, 2, 5, 7) in seen_sets and any(1 in s and 5 in s for s in seen_sets)


def test_expected_and_reset(cube, cam):
    lab = LedLabeller(cam, cube, "front")
    uv, vis = view(cube, cam, "front", 0.0)
    lab.update(uv)
    assert set(np.flatnonzero(lab.expected())) == set(vis)
    assert lab.cam_from_cube is not None
    assert lab.cam_from_cube[2, 3] == pytest.approx(0.675 + 0.125, abs=1e-3)
    lab.reset()
    assert not lab.has_prior


def test_pose_from_distorted_pixels_with_the_lens_model(cube, cam):
    """Measured pixels carry the lens' distortion: the pose fitted with the camera's lens model
    is the true one; ignoring the lens, it is off."""
    from dataclasses import replace

    from vsvision.camera import LensDistortion
    from vsvision.geometry import se3_exp
    from vsvision.vision.label import solve_pose

    lens = replace(cam, distortion=LensDistortion(-0.12, 0.06))
    cam_from_cube = invert_pose(cube.nominal_view("front", 0.6, 0.4)) @ \
        se3_exp(np.array([0.1, 0.05, 0.0, 0.0, 0.1, 0.0]), 1.0)
    uv, vis = cube.image(cam_from_cube, lens)
    ids = np.flatnonzero(vis)
    uv_img = lens.distort_pixels(uv[ids])
    pose = solve_pose(ids, uv_img, cube, lens, refine=True)
    assert pose == pytest.approx(cam_from_cube, abs=1e-6)
    naive = solve_pose(ids, uv_img, cube, cam, refine=True)
    assert np.abs(naive[:3, 3] - cam_from_cube[:3, 3]).max() > 1e-3


def test_a_restart_can_keep_the_leds_velocities(cam, cube):
    """A cold start on LEDs that kept moving (the side acquired again while some of its LEDs
    were still tracked) predicts them moved on, not standing still."""
    pose = invert_pose(cube.nominal_view("front"))
    uv, vis = cube.image(pose, cam)
    lab = LedLabeller(cam, cube, "front")
    step = np.array([1.5, -0.5])
    for k in range(3):
        lab.update(uv[vis] + k * step)
    for keep, moved in ((True, step), (False, np.zeros(2))):
        before = lab._vel.copy()
        lab.reset(keep_velocity=keep)
        lab.update(uv[vis] + 3 * step)
        got = lab.predicted[vis] - (uv[vis] + 3 * step)
        assert got == pytest.approx(np.tile(moved, (vis.sum(), 1)), abs=1e-9)
        lab._vel = before


def test_an_led_lost_for_a_while_is_predicted_from_the_three_still_tracked(cube, cam, rng):
    """The front side's LED 1 is not seen for 12 frames while the view swings back and forth:
    the pose fitted to the three others (from the last pose) keeps predicting it where the
    cube carries it (coasting at its own last velocity would lose it after 5 frames, far off
    on a curved path), and it gets its id back when seen again, moving on as the others do
    (not at the velocity it had when lost)."""
    lab = LedLabeller(cam, cube, "front")
    for k in range(40):
        yaw = 0.25 * np.sin(k / 4.0)
        cam_from_cube = invert_pose(cube.nominal_view("front", yaw_rad=yaw))
        truth = cam.project(cube.points_in_camera(cam_from_cube))
        seen = [0, 2, 3] if 10 <= k < 22 else [0, 1, 2, 3]
        if k > 10:           # the prediction made in the frame before (the tracked LEDs'
            # own are up to 1.7 px off on this accelerating path)
            assert np.hypot(*(lab.predicted[1] - truth[1])) < 3.0
        ids = lab.update(truth[seen] + rng.normal(0, 0.05, (len(seen), 2)))
        assert list(ids) == seen


@pytest.mark.parametrize("yaw", [0.0, 0.15])
def test_a_start_from_three_leds_and_a_pose_predicts_the_fourth(cube, cam, yaw):
    """Three LEDs labelled by an acquisition with the pose it fitted: tracked from there, the
    fourth predicted where the pose shows it, the others where they are."""
    cam_from_cube = invert_pose(cube.nominal_view("front", yaw_rad=yaw))
    ids = cube.face_leds("front")
    uv = cam.project_image(cube.points_in_camera(cam_from_cube)[ids])
    lab = LedLabeller(cam, cube, "front")
    assert lab.start(ids[[0, 1, 3]], uv[[0, 1, 3]], cam_from_cube).tolist() == \
        ids[[0, 1, 3]].tolist()
    assert lab.has_prior
    np.testing.assert_allclose(lab.predicted[ids], uv, atol=1e-6)
    np.testing.assert_allclose(lab.cam_from_cube, cam_from_cube, atol=1e-6)
    assert np.isnan(lab.uv[ids[2]]).all()
