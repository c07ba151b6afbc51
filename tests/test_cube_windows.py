import numpy as np
import pytest

from vsvision.geometry import invert_pose
from vsvision.vision.cube_windows import CubeWindows, face_target
from vsvision.vision.label import LedLabeller
from vsvision.vision.synthetic import lab_wall, render_cube_view

#: Centroid bound on these views, px: LEDs drawn over a wall texture by a maximum, with no cube
#: body (the kernel's opaque-LED-on-a-silhouette model holds only roughly; rendered scenes
#: are measured to 0.02–0.04 px RMS in tests/test_extract.py and the README).
VIEW_TOL_PX = 0.35


def _view(cam, cube, face, rng, clutter=True):
    pose = invert_pose(cube.nominal_view(face))
    img, uv, vis = render_cube_view(cam, cube, pose, rng)
    if clutter:                      # LEDs over a cluttered wall, the wall dimmer than them
        wall = lab_wall(rng, cam.shape, n_windows=0, n_spots=25).astype(float) * 0.6
        img = np.maximum(img, wall).astype(np.uint8)
    return pose, img, uv, vis


def test_the_faced_side_is_acquired_in_clutter_and_then_tracked(cam, cube, rng):
    _, img, uv, _ = _view(cam, cube, "front", rng)
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    assert win.needs_full_field(lab)
    blobs, ids = win.measure(img, lab)
    assert len(blobs) == 0                            # acquired: reported once confirmed
    assert not win.needs_full_field(lab)              # tracked: windows only
    blobs, ids = win.measure(img, lab)
    assert sorted(ids[ids >= 0].tolist()) == [0, 1, 2, 3]
    for i, p in zip(ids, blobs.uv, strict=True):
        assert np.hypot(*(p - uv[i])) < VIEW_TOL_PX
    blobs, ids = win.measure(img, lab)
    assert sorted(ids.tolist()) == [0, 1, 2, 3]


def test_an_acquisition_not_seen_again_is_withdrawn(cam, cube, rng):
    """A side acquired in one field only (a look-alike of a moment) is never reported: the
    next field does not show its LEDs where the labeller predicts them, the search backs off."""
    _, img, _, _ = _view(cam, cube, "front", rng)
    empty = (lab_wall(rng, cam.shape, n_windows=0, n_spots=25) * 0.6).astype(np.uint8)
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    assert len(win.measure(img, lab)[0]) == 0 and lab.has_prior
    blobs, _ = win.measure(empty, lab)
    assert len(blobs) == 0 and not lab.has_prior
    assert not win.needs_full_field(lab)              # backing off


def test_after_losing_the_cube_the_side_last_faced_is_acquired(cam, cube, rng):
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    pose, img, uv, _ = _view(cam, cube, "right", rng)
    assert win._face_now() == "front"                  # no pose yet: the setting
    win._last_pose = pose                             # tracked until the right side faced
    assert win._face_now() == "right"
    win.measure(img, lab)                             # acquired, confirmed next field
    blobs, ids = win.measure(img, lab)
    assert sorted(ids[ids >= 0].tolist()) == sorted(face_target(cube, "right").ids.tolist())
    for i, p in zip(ids, blobs.uv, strict=True):
        assert np.hypot(*(p - uv[i])) < VIEW_TOL_PX
    assert lab.face == "front"                        # the setting is kept


def test_failed_searches_back_off(cam, cube, rng):
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    empty = (lab_wall(rng, cam.shape, n_windows=0, n_spots=0) * 0.6).astype(np.uint8)
    for _ in range(64):
        blobs, _ = win.measure(empty, lab)
        assert len(blobs) == 0
    assert win.n_searches <= 7                        # 1, 2, 4 ... 32 fields apart


def test_an_leds_silhouette_line_is_its_edge_in_the_image(cam, cube):
    """The line the LED kernel keeps backgrounds on either side of passes through the image of
    the cube's edge under each LED (both ends of it), the LED 3 mm proud of it."""
    from vsvision.geometry import transform_points

    win = CubeWindows(cam, cube, "front")

    class Lab:
        cam_from_cube = invert_pose(cube.nominal_view("front", 0.6, 0.3))

    lines = win._edges(np.arange(8), Lab)
    half = cube.edge_m / 2
    for i in range(8):
        p = cube.points[i]
        edge = np.where(np.abs(p) > half * 0.9, np.sign(p) * half, p)   # on the edge, y kept
        edge[1] = p[1]
        for dy in (-0.05, 0.05):
            q = edge + [0.0, dy, 0.0]
            u, v = cam.project(transform_points(Lab.cam_from_cube, q[None]))[0]
            assert abs(lines[i, 0] * u + lines[i, 1] * v + lines[i, 2]) < 1e-6
        assert np.hypot(*lines[i, :2]) == pytest.approx(1.0)


def test_a_dim_spot_where_an_led_was_is_not_taken_for_it(cam, cube, rng):
    """An LED tracked and gone (behind a window's glare), a spot at under half the LEDs' level
    1 px from where it was (the window's frame): not the LED, which is missing — followed, it
    would lead the LED's track away from the LED."""
    from vsvision.vision.synthetic import draw_spots

    _, img, uv, _ = _view(cam, cube, "front", rng, clutter=False)
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    win.measure(img, lab)
    _, ids = win.measure(img, lab)
    assert sorted(ids[ids >= 0].tolist()) == [0, 1, 2, 3]
    gone = img.copy()
    x, y = (int(round(c)) for c in uv[1])
    gone[y - 4:y + 5, x - 6:x + 7] = 0
    dim = draw_spots(cam.shape, [uv[1] + [1.0, 0.5]], (2.9, 1.95), 100.0, 0.0, 0.0)
    gone = np.maximum(gone, dim).astype(np.uint8)
    _, ids = win.measure(gone, lab)
    assert 1 not in ids.tolist()
    assert sorted(ids[ids >= 0].tolist()) == [0, 2, 3]


def test_an_led_refined_in_a_window_s_glare_is_read_at_the_leds_level(cam, cube):
    """An LED (230) in front of a saturated window (255) whose softer edge (247) runs just
    below it, re-measured from 1.5 px below its centre (where a first measurement left it):
    at the LEDs' level (the last fields'), of its core's plateaus the LED's own, not the
    glare's brightest. Over 20 placements: median 0.069 px (0.25 px at the brightest)."""
    from test_vision_kernels import _led_in_glare  # the kernel test's scene

    rng = np.random.default_rng(5)
    win = CubeWindows(cam, cube, "front")
    win._sigma = 1.0
    win._level = 230.0
    radii = np.array([[2.9, 1.95]])
    errs = []
    for _ in range(20):
        img, c, edge = _led_in_glare(rng, (80, 120), (60.0, 40.0))
        got = win._refine(img, np.array([[c[0] + 0.3, c[1] + 1.5]]), radii,
                          np.array([[1.0, 0.0, -edge]]))[0]
        errs.append(np.hypot(*(got - c)))
    assert np.median(errs) < 0.1


def test_an_led_drifting_away_from_the_cube_s_pose_is_dropped(cam, cube):
    """Four tracked LEDs moved 2 px right since the field before; one of them (a room's edge
    beside it pulling its measurement) 5.4 px farther: the cube's pose fitted to the four does
    not reproject them within 1 px (the pose takes up much of one LED's error: 1.8 px is
    left), and of them it departs most from the common motion — dropped (the labeller then
    predicts it from the other three); four moving together are kept."""
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    pose = invert_pose(cube.nominal_view("front"))
    ids = cube.face_leds("front")
    uv = cam.project_image(cube.points_in_camera(pose)[ids])
    lab.update(uv)                                          # tracked, with a pose
    moved = uv + [2.0, 0.0]
    assert win._rigid(ids, moved, lab).all()
    drift = moved.copy()
    drift[2] += [5.0, 2.0]
    assert list(win._rigid(ids, drift, lab)) == [True, True, False, True]


def test_an_led_sliding_off_the_cube_within_the_pose_s_tolerance_is_dropped(cam, cube):
    """An LED whose measurement slides onto something bright beside it (a checkerboard's
    square) moves 0.85 px a field off the cube's motion: the pose fitted to the four still
    reprojects them within 1 px (it follows the LED), but the LED alone departs from the
    motion the pose predicts — dropped, so that its track is not led away; 0.2 px is noise."""
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    pose = invert_pose(cube.nominal_view("front"))
    ids = cube.face_leds("front")
    uv = cam.project_image(cube.points_in_camera(pose)[ids])
    lab.update(uv)
    slid = uv + [1.0, 0.5]
    slid[2] += [0.8, 0.3]
    assert list(win._rigid(ids, slid, lab)) == [True, True, False, True]
    noisy = uv + [1.0, 0.5]
    noisy[2] += [0.2, 0.0]
    assert win._rigid(ids, noisy, lab).all()


def test_an_led_found_again_must_be_where_the_others_pose_puts_it(cam, cube):
    """An LED lost for a field is predicted by the pose of the other three; found again
    1.5 px from that prediction (on the bright square it slid onto) it is not the LED, at
    0.1 px it is."""
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    pose = invert_pose(cube.nominal_view("front"))
    ids = cube.face_leds("front")
    uv = cam.project_image(cube.points_in_camera(pose)[ids])
    lab.update(uv)
    three = [0, 1, 3]
    lab.update(uv[three] + [0.5, 0.0], always_model=True)
    pred = lab.predicted[ids]
    assert np.isfinite(pred).all()
    back = pred.copy()
    back[2] += [1.5, 0.0]
    assert list(win._rigid(ids, back, lab)) == [True, True, False, True]
    back[2] -= [1.4, 0.0]
    assert win._rigid(ids, back, lab).all()


def _hidden(img, p, value):
    """A vertical strip of the room at ``value`` behind the LED at ``p`` (px): 5 px wide,
    brighter than the LED where ``value`` > its level (a window's glare) — it hides the LED
    but for a pixel's bulge either side."""
    out = img.copy()
    x, y = (int(round(c)) for c in p)
    out[y - 20:y + 21, x - 2:x + 3] = value
    return out


def test_a_side_with_one_led_hidden_by_glare_is_acquired_from_three(cam, cube, rng):
    """One LED of the side faced in front of a strip of glare as bright as itself: no candidate
    marks it, so the side's four are never found; its three others are (their pose puts the
    fourth on the glare), confirmed in the next field, with their ids; the fourth is predicted
    where that pose shows it."""
    _, img, uv, _ = _view(cam, cube, "front", rng)
    hid = _hidden(img, uv[2], 240)
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    assert len(win.measure(hid, lab)[0]) == 0 and lab.has_prior
    blobs, ids = win.measure(hid, lab)
    assert sorted(ids[ids >= 0].tolist()) == [0, 1, 3]
    for i, p in zip(ids, blobs.uv, strict=True):
        assert np.hypot(*(p - uv[i])) < VIEW_TOL_PX
    assert np.hypot(*(lab.predicted[2] - uv[2])) < 1.0


def test_three_leds_with_a_dark_place_for_the_fourth_are_no_side(cam, cube, rng):
    """The same three LEDs with the fourth's place dark (no LED there, nor glare to hide one):
    three blobs of a rectangle's corners are no side of the cube — nothing is acquired."""
    _, img, uv, _ = _view(cam, cube, "front", rng, clutter=False)
    gone = _hidden(img, uv[2], 0)
    win, lab = CubeWindows(cam, cube, "front"), LedLabeller(cam, cube, "front")
    blobs, _ = win.measure(gone, lab)
    assert len(blobs) == 0 and not lab.has_prior


def test_leds_half_in_front_of_a_window_are_flagged_doubtful(tmp_path):
    """The helix in a room of over-exposed windows (scene seed 3), rendered open loop: LEDs
    measured by their coverage alone whose shape the LED's ellipse explains poorly are
    ``doubtful`` — every LED measured more than 0.25 px off is, the others are within 0.15 px."""
    import csv

    import cv2

    from vsvision.cli.commands import main
    from vsvision.servo.setup import load_setup
    from vsvision.vision.pipeline import VisionPipeline

    sets = ["--set", "scene.backdrop=windows", "--set", "scene.seed=3"]
    assert main(["render", "helix", "--out", str(tmp_path), "--frames", "30", "-q", *sets]) == 0
    truth = {}
    with open(tmp_path / "truth.csv") as fh:
        for r in csv.DictReader(fh):
            if r["field"] == "even":
                truth[int(r["frame"]), int(r["led_id"])] = (float(r["u_px"]), float(r["v_px"]))
    setup = load_setup("helix", {"scene.backdrop": "windows", "scene.seed": 3})
    pipe = VisionPipeline(setup.camera, setup.cube, field="even", face=setup.cfg.start.face,
                          mode="windows", backoff=False)
    doubtful_err, other_err = [], []
    for k in range(30):
        img = cv2.imread(str(tmp_path / f"f{k:06d}_even.png"), cv2.IMREAD_UNCHANGED)
        res = pipe.process(img, k, "field", "even")
        uv, kept = res.led_uv(), res.led_uv(doubtful=False)
        assert np.isnan(kept[res.doubtful]).all()
        for i in range(4):
            if np.isfinite(uv[i, 0]):
                err = float(np.hypot(*(uv[i] - truth[k, i])))
                (doubtful_err if i in res.doubtful else other_err).append(err)
    assert len(doubtful_err) >= 3 and max(doubtful_err) > 0.25
    assert max(other_err) < 0.15
