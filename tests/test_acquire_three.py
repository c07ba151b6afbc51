import numpy as np
import pytest

from vsvision.geometry import invert_pose
from vsvision.target import PointTarget
from vsvision.vision.acquire_three import acquire_three
from vsvision.vision.candidates import find_candidates
from vsvision.vision.cube_windows import LED_CANDIDATES, face_target
from vsvision.vision.synthetic import lab_wall, render_cube_view


def _scene(cam, cube, rng, behind, yaw=0.0, value=240, clutter=True):
    """The front side's LEDs over a wall (dimmer than them), LED ``behind`` in front of a
    5 px strip at ``value`` (glare as bright as the LED: it shows but for a bulge either
    side)."""
    pose = invert_pose(cube.nominal_view("front", yaw_rad=yaw))
    img, uv, _ = render_cube_view(cam, cube, pose, rng)
    if clutter:
        wall = lab_wall(rng, cam.shape, n_windows=0, n_spots=6).astype(float) * 0.6
        img = np.maximum(img, wall).astype(np.uint8)
    x, y = (int(round(c)) for c in uv[behind])
    img[y - 20:y + 21, x - 2:x + 3] = value
    return img, uv, pose


@pytest.mark.parametrize("behind, yaw", [(2, 0.0), (0, 0.2), (3, -0.15)])
def test_three_leds_and_the_fourth_in_glare_are_the_side(cam, cube, rng, behind, yaw):
    img, uv, pose = _scene(cam, cube, rng, behind, yaw)
    facet = face_target(cube, "front")
    c = find_candidates(img, "bright", LED_CANDIDATES, 2.0)
    acq = acquire_three(c, facet, cam, img)
    assert acq.status == "found", acq.reason
    hidden = facet.ids == behind
    assert (acq.cand_of[hidden] == -1).all()
    for i, k in zip(facet.ids[~hidden], acq.cand_of[~hidden], strict=True):
        assert np.hypot(*(c.uv[k] - uv[i])) < 1.0          # each LED its own candidate
    assert np.linalg.norm(acq.cam_from_target[:3, 3] - pose[:3, 3]) < 0.02      # m


def test_three_leds_with_the_fourth_s_place_dark_are_no_side(cam, cube, rng):
    """No LED at the fourth corner, nor glare to hide one: not the side."""
    img, _, _ = _scene(cam, cube, rng, 2, value=0, clutter=False)
    c = find_candidates(img, "bright", LED_CANDIDATES, 2.0)
    acq = acquire_three(c, face_target(cube, "front"), cam, img)
    assert acq.status == "none" and (acq.cand_of == -1).all()


def test_two_sides_alike_in_glare_are_ambiguous(cam, cube, rng):
    """Two copies of the three LEDs and the glare side by side, alike: which is the side?
    ``ambiguous``, never a guess (one copy alone is found)."""
    pose = invert_pose(cube.nominal_view("front", distance_m=1.0))
    img, uv, _ = render_cube_view(cam, cube, pose, rng)
    x, y = (int(round(c)) for c in uv[2])
    img[y - 15:y + 16, x - 2:x + 3] = 240
    x0, x1 = int(uv[:4, 0].min()) - 8, int(uv[:4, 0].max()) + 9
    twin = img.copy()
    twin[:, x1 + 20:x1 + 20 + (x1 - x0)] = img[:, x0:x1]
    facet = face_target(cube, "front")
    one = acquire_three(find_candidates(img, "bright", LED_CANDIDATES, 2.0), facet, cam, img)
    assert one.status == "found"
    c = find_candidates(twin, "bright", LED_CANDIDATES, 2.0)
    acq = acquire_three(c, facet, cam, twin)
    assert acq.status == "ambiguous" and (acq.cand_of == -1).all()


def test_walls_of_lamps_without_the_cube_give_no_side(cam):
    """Walls with windows and dozens to hundreds of spots of an LED's size and brightness, no
    cube: three of the spots and a window fit a side by accident, so with more than
    MAX_CANDIDATES candidates no three-point acquisition is tried; the cube's pipeline reports
    nothing on any of them, each seen four times."""
    from vsvision.files.target import load_cube
    from vsvision.vision.cube_windows import CubeWindows
    from vsvision.vision.label import LedLabeller

    cube = load_cube()
    for seed in range(12):
        rng = np.random.default_rng(seed)
        img = lab_wall(rng, cam.shape, n_windows=int(rng.integers(0, 8)),
                       n_spots=int(rng.integers(50, 600))).astype(np.uint8)
        win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
        for _ in range(4):
            _, ids = win.measure(img, lab)
            assert not (ids >= 0).any()
    c = find_candidates(img, "bright", LED_CANDIDATES, 2.0)
    acq = acquire_three(c, face_target(cube, "front"), cam, img)
    assert len(c) > 20 and acq.status == "none" and "too many" in acq.reason


def test_only_four_point_planar_targets_with_radii(cam, cube):
    five = PointTarget("five", np.arange(5), np.c_[np.random.default_rng(0).random((5, 2)),
                                                    np.zeros(5)],
                       np.tile([[0.0, 0.0, -1.0], [np.nan] * 3], (5, 1, 1)), np.full(5, 0.004),
                       ("emitter",) * 5, ("bright",) * 5, {"kind": "none"})
    img = np.zeros(cam.shape, np.uint8)
    c = find_candidates(img, "bright", LED_CANDIDATES, 2.0)
    acq = acquire_three(c, five, cam, img)
    assert acq.status == "none" and "four points" in acq.reason
    assert acquire_three(c, face_target(cube, "front"), None, img).status == "none"
