import numpy as np
import pytest

from vsvision.vision.detect import AMBIGUOUS, MISSING
from vsvision.vision.point_pipeline import PointPipeline
from vsvision.vision.synthetic import draw_spots, lab_wall, planar_sequence


def _run(pipe, frames):
    out = []
    for _, img, _, _ in frames:
        out += pipe.process(img)
    return out + pipe.flush()


def _tally(plate, frames, results):
    """Visible points, those found with their id, and points reported wrongly: farther than
    3 px from where their id is (another point, a distractor, or an id out of view)."""
    vis = found = wrong = 0
    for (_, _, uv, v), r in zip(frames, results, strict=True):
        vis += int(v.sum())
        for i, p in zip(r.ids, r.blobs.uv, strict=True):
            j = int(np.flatnonzero(plate.ids == i)[0])
            if np.hypot(*(uv[j] - p)) > 3.0:
                wrong += 1
            elif v[j]:
                found += 1
    return vis, found, wrong


def _off(target, frames, results, tol_px, ok_only=False):
    """Rows reported farther than ``tol_px`` from where their id is; with ``ok_only``, the
    RMS error of the ``ok`` rows instead."""
    from vsvision.vision.detect import OK

    errs = [float(np.hypot(*(uv[int(np.flatnonzero(target.ids == i)[0])] - p)))
            for (_, _, uv, _), r in zip(frames, results, strict=True)
            for i, p, q in zip(r.ids, r.blobs.uv, r.blobs.quality, strict=True)
            if q == OK or not ok_only]
    if ok_only:
        return float(np.sqrt(np.mean(np.square(errs))))
    return int(np.count_nonzero(np.array(errs) > tol_px))


def test_automatic_acquisition_and_tracking_in_clutter(plate, sweep):
    pipe = PointPipeline(plate)
    res = _run(pipe, sweep)
    assert len(res) == len(sweep)
    vis, found, wrong = _tally(plate, sweep, res)
    assert wrong == 0 and found >= 0.98 * vis
    assert pipe.n_searches <= 3


@pytest.mark.parametrize("motion", ["exit", "turn"])
def test_points_leaving_and_reentering_keep_their_ids(plate, cam384, motion):
    frames = list(planar_sequence(plate, cam384, np.random.default_rng(5), 120, motion))
    pipe = PointPipeline(plate)
    res = _run(pipe, frames)
    vis, found, wrong = _tally(plate, frames, res)
    assert wrong == 0
    # points leave one by one and are re-acquired once the whole target is back in view
    assert found >= (0.99 if motion == "turn" else 0.75) * vis


def test_a_checkerboard_is_never_taken_for_the_plate(plate, cam384):
    """Seed 3's wall holds a checkerboard poster: with the plate out of view, four of its
    squares (regions cut at fractions of their peak) fit the plate's geometry, but the plate
    between them is not plain — nothing is reported while the plate is away."""
    frames = list(planar_sequence(plate, cam384, np.random.default_rng(3), 60, "exit"))
    assert sum(not f[3].any() for f in frames) >= 20
    res = _run(PointPipeline(plate, cam384), frames)
    vis, found, wrong = _tally(plate, frames, res)
    assert wrong == 0 and found >= 0.75 * vis


def test_jpeg_compressed_images_are_acquired(plate, sweep):
    """JPEG (quality 60) rings around the dots: their top-hat regions run into the artefacts
    and are no spots; the second look cuts them at fractions of their peak."""
    import cv2

    frames = [(k, cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 60])[1],
                               cv2.IMREAD_GRAYSCALE), uv, v) for k, img, uv, v in sweep]
    pipe = PointPipeline(plate)
    vis, found, wrong = _tally(plate, frames, _run(pipe, frames))
    assert wrong == 0 and found >= 0.99 * vis
    assert pipe.n_searches <= 3


def test_failed_searches_back_off(plate, cam384):
    """64 images of clutter without the target: a search at images 0, 2, 5, 10, 19, 36 …
    (waits of 1, 2, 4, 8, 16, 32), not 64 searches."""
    rng = np.random.default_rng(1)
    wall = lab_wall(rng, (288, 384), n_spots=30)
    pipe = PointPipeline(plate)
    for _ in range(64):
        img = np.clip(wall + rng.normal(0, 1.0, wall.shape), 0, 255).astype(np.uint8)
        (r,) = pipe.process(img)
        assert len(r.blobs) == 0 and len(r.missing) == 4
        assert r.missing_quality in (MISSING, AMBIGUOUS)
    assert pipe.n_searches <= 7


def test_an_acquisition_not_confirmed_is_withdrawn(plate):
    r = np.sqrt(140 / np.pi)
    side = r / 0.008 * 0.1
    uv = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * side / 2 + [190.0, 140.0]
    rng = np.random.default_rng(0)
    flash = draw_spots((288, 384), uv, r, 200.0, 15.0, 1.0, rng)
    dark = draw_spots((288, 384), np.empty((0, 2)), r, 200.0, 15.0, 1.0, rng)
    pipe = PointPipeline(plate, confirm_frames=2)
    assert pipe.process(flash) == []             # held back until confirmed
    out = pipe.process(dark)
    assert len(out) == 2 and all(len(o.blobs) == 0 for o in out)
    pipe = PointPipeline(plate, confirm_frames=2)
    out = [pipe.process(flash) for _ in range(3)]
    assert out[0] == [] and out[1] == [] and len(out[2]) == 3
    assert all(len(o.blobs) == 4 for o in out[2])


def test_seeded_tracking(plate, sweep):
    pipe = PointPipeline(plate, init=sweep[0][2] + [1.5, -1.0])
    res = _run(pipe, sweep)
    vis, found, wrong = _tally(plate, sweep, res)
    assert wrong == 0 and pipe.n_searches == 0 and found >= 0.95 * vis


def test_non_planar_targets_need_intrinsics():
    from vsvision.errors import InputError
    from vsvision.files.target import load_target

    with pytest.raises(InputError, match="not planar.*--camera"):
        PointPipeline(load_target())


def _l_frame():
    """Nine LEDs on two panels of a bracket: five on a front panel (facing -z), four on a side
    panel (facing +x) — a non-planar target that is no cube."""
    from vsvision.files.target import parse_target

    pts = [[-0.1, -0.05, 0], [0.0, -0.06, 0], [0.08, -0.05, 0], [-0.09, 0.05, 0],
           [0.07, 0.06, 0], [0.1, -0.05, 0.04], [0.1, -0.04, 0.12], [0.1, 0.05, 0.05],
           [0.1, 0.06, 0.13]]
    nrm = [[[0.0, 0.0, -1.0]]] * 5 + [[[1.0, 0.0, 0.0]]] * 4
    doc = {"name": "bracket", "polarity": "bright", "body": {"kind": "none"},
           "points": [{"id": 10 + i, "xyz_m": p, "normals": n, "radius_m": 0.004,
                       "kind": "emitter"} for i, (p, n) in enumerate(zip(pts, nrm, strict=True))]}
    return parse_target(doc, "bracket")


def _bracket_frames(target, cam, yaw0, n):
    """The bracket turning in front of a cluttered wall: dark panels, LEDs as discs."""
    import cv2

    from vsvision.geometry import invert_pose, look_at

    rng = np.random.default_rng(2)
    wall = lab_wall(rng, (288, 384), n_windows=1, n_posters=2, n_spots=30).astype(np.float32)
    panels = ((np.array([[-0.12, -0.08, 0], [0.1, -0.08, 0], [0.1, 0.08, 0], [-0.12, 0.08, 0]]),
               np.array([0, 0, -1.0])),
              (np.array([[0.1, -0.08, 0], [0.1, -0.08, 0.15], [0.1, 0.08, 0.15], [0.1, 0.08, 0]]),
               np.array([1.0, 0, 0])))
    out = []
    for k in range(n):
        yaw = yaw0 + 0.025 * k
        eye = np.array([0.55 * np.sin(yaw), -0.05, -0.55 * np.cos(yaw)])
        pose = invert_pose(look_at(eye, np.array([0.0, 0, 0.04]), np.array([0, 1.0, 0])))
        uv, vis = target.image(pose, cam)
        img = wall * 0.6
        for corners, nv in panels:
            pc = corners @ pose[:3, :3].T + pose[:3, 3]
            if (pose[:3, :3] @ nv) @ pc.mean(0) < 0:
                cv2.fillPoly(img, [np.rint(cam.project(pc) * 16).astype(np.int32)], 20.0,
                             cv2.LINE_AA, 4)
        spots = draw_spots((288, 384), uv[vis], 0.004 * 450 / 0.55, 235.0, 0.0, 1.0, rng)
        img = np.clip(np.maximum(img, spots.astype(np.float32)), 0, 255).astype(np.uint8)
        out.append((k, img, uv, vis))
    return out


@pytest.mark.parametrize("yaw0", [-0.9, 0.2])
def test_a_non_planar_target_is_acquired_by_its_faces(cam384, yaw0):
    """Acquired from one of its faces (the front panel alone, or both in view), the pose
    places the other points; the side's LEDs come into view where the pose puts them (never
    while it turns them away)."""
    target = _l_frame()
    frames = _bracket_frames(target, cam384, yaw0, 60)
    pipe = PointPipeline(target, cam384)
    res = _run(pipe, frames)
    vis, found, wrong = _tally(target, frames, res)
    assert wrong <= 1 and found >= 0.975 * vis
    assert pipe.n_searches <= 3         # (one more when a point stays lost in view)
    # a side LED that comes into view merged with a lamp beside it is not followed as the
    # merged blob drifts off it (until it has been measured alone once, a point must fit the
    # others' geometry): 10 rows more than 1 px off and 4 more than 1.5 px (14 and 5 before)
    assert _off(target, frames, res, 1.0) <= 10 and _off(target, frames, res, 1.5) <= 4


@pytest.mark.parametrize("seeded", [True, False])
def test_dots_two_pixels_from_a_bright_rim_never_take_it(plate, cam384, seeded):
    """The plate 12.5 cm wide with a bright border 2 mm wide: the dots' edges 2 px from it.
    A search that meets the rim first finds a sliver of it (a few px² of the dot's ~140), which
    is not the dot: missing, then found again — never a point reported on the rim (21-38
    rows 10-90 px off before). Right after the start (the velocity unknown, ~15 px per frame)
    the one dot measured gives the others' translation (84-92 % found before); a dot's skirt
    stops short of the rim's rise (RMS 0.080 px before)."""
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource

    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    doc["body"]["size_m"] = [0.125, 0.125, 0.005]
    tight = parse_target(doc, "tight")
    frames = list(planar_sequence(tight, cam384, np.random.default_rng(3), 80, "sweep",
                                  rim=(0.002, 250.0)))
    pipe = PointPipeline(tight, cam384, init=frames[0][2] if seeded else None)
    res = _run(pipe, frames)
    vis, found, wrong = _tally(tight, frames, res)
    assert wrong == 0 and found >= 0.99 * vis
    assert _off(tight, frames, res, 0.0, ok_only=True) <= 0.02


def test_a_shadow_sweeping_the_plate_loses_no_dot(plate, cam384):
    """The light dimmed to 45 % left of an edge that sweeps the image (the robot's shadow):
    each dot entering the shadow keeps its track (82.6 % found with five searches before: the
    seed level was half the dot's lit contrast)."""
    from vsvision.vision.synthetic import shadow_edge

    frames = [(k, shadow_edge(img, 60.0 + 3.0 * k), uv, v) for k, img, uv, v in
              planar_sequence(plate, cam384, np.random.default_rng(3), 80, "sweep")]
    pipe = PointPipeline(plate, cam384)
    vis, found, wrong = _tally(plate, frames, _run(pipe, frames))
    assert wrong == 0 and found >= 0.99 * vis
    assert pipe.n_searches == 1


@pytest.mark.parametrize("tilt_deg", [55, 65])
def test_a_plate_seen_steeply_is_acquired(plate, cam384, tilt_deg):
    """55-65 deg off the plate's normal the similarity from the basis pair places the other
    dots beyond the usual 30 % of the pair's distance: a second search with a looser match
    finds it (it was never acquired)."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    a = np.radians(tilt_deg)
    pose = invert_pose(look_at(np.array([0.55 * np.sin(a), -0.02, -0.55 * np.cos(a)]),
                               np.zeros(3), np.array([0.0, 1.0, 0.0])))
    wall = lab_wall(np.random.default_rng(2))
    frames = []
    for k in range(3):
        img, uv, vis = render_planar_scene(cam384, plate, pose, np.random.default_rng(k), wall,
                                           big_disc_m=(0.0, 0.0, 0.025))
        frames.append((k, img, uv, vis))
    vis, found, wrong = _tally(plate, frames, _run(PointPipeline(plate, cam384), frames))
    assert wrong == 0 and found == vis == 12


@pytest.mark.parametrize("distance_m, seeded", [(0.3, False), (0.22, False), (0.22, True)])
def test_a_plate_seen_close_is_acquired_and_tracked(plate, cam384, distance_m, seeded):
    """Dots 24-33 px wide (the plate 0.22-0.3 m away): a start's window grows until the dot
    fits (it lay inside the dot, or the dot ran out of it: never confirmed before), and when
    the top-hat's element is too narrow for them a wider one finds them."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    pose = invert_pose(look_at(np.array([0.0, 0.0, -distance_m]), np.zeros(3),
                               np.array([0.05, 1.0, 0.0])))
    wall = lab_wall(np.random.default_rng(2))
    frames = []
    for k in range(4):
        img, uv, vis = render_planar_scene(cam384, plate, pose, np.random.default_rng(k), wall,
                                           big_disc_m=None)
        frames.append((k, img, uv, vis))
    pipe = PointPipeline(plate, cam384, init=frames[0][2] if seeded else None)
    vis, found, wrong = _tally(plate, frames, _run(pipe, frames))
    assert wrong == 0 and found == vis == 16


def test_a_board_entering_the_image_is_acquired_by_its_part_in_view(cam384):
    """An 8-LED board slides into the image from its side: acquired as soon as six of its
    LEDs are in view and confirmed (its part in view, the rest beyond the border), not only
    once all eight are; the others get their ids as they enter; no LED reported wrongly."""
    from vsvision.files.target import parse_target

    pts = [(-0.06, -0.04), (-0.02, -0.04), (0.02, -0.04), (0.07, 0.0), (-0.06, 0.04),
           (-0.02, 0.04), (0.02, 0.04), (0.06, 0.04)]
    board = parse_target({"name": "board", "polarity": "bright",
                          "body": {"kind": "plate", "size_m": [0.18, 0.12, 0.005]},
                          "points": [{"id": i, "xyz_m": [x, y, 0.0],
                                      "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.003,
                                      "kind": "emitter"} for i, (x, y) in enumerate(pts)]},
                         "board")
    frames = list(planar_sequence(board, cam384, np.random.default_rng(5), 120, "exit",
                                  big_disc_m=None))[80:]
    res = _run(PointPipeline(board, cam384), frames)
    vis, found, wrong = _tally(board, frames, res)
    n_vis = [int(f[3].sum()) for f in frames]
    six, eight = n_vis.index(6), n_vis.index(8)
    first = next(k for k, r in enumerate(res) if len(r.ids))
    assert wrong == 0
    assert first <= six + 1 < eight             # (found by its part in view, confirmed)
    assert found >= 0.88 * vis


def _board4():
    from vsvision.files.target import parse_target

    pts = [(-0.06, -0.04), (0.06, -0.04), (-0.06, 0.04), (0.06, 0.04)]
    return parse_target({"name": "board4", "polarity": "bright",
                         "points": [{"id": i, "xyz_m": [x, y, 0.0],
                                     "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.004,
                                     "kind": "emitter"} for i, (x, y) in enumerate(pts)]},
                        "board4")


def test_a_search_that_moves_a_tracked_point_s_id_is_refused(cam384):
    """A 4-LED board sweeping half out of the image: while one LED is still tracked, a
    whole-field search finds four wall spots alike elsewhere; it would move the tracked LED's
    id onto one of them, so it is refused (54 rows reported wrongly otherwise)."""
    board = _board4()
    rng = np.random.default_rng(0)
    frames = list(planar_sequence(board, cam384, rng, 40, "sweep", lab_wall(rng, n_windows=0),
                                  big_disc_m=None))
    res = _run(PointPipeline(board, cam384), frames)
    vis, found, wrong = _tally(board, frames, res)
    assert wrong == 0
    assert found >= 0.95 * vis


def _lattice12():
    """Twelve dots on the border of a 4 x 4 grid 2 cm apart (a lattice: local tracking
    across a jump of more than half its spacing would take a neighbour's dot)."""
    from vsvision.files.target import parse_target

    grid = [(i, j) for j in range(4) for i in range(4) if i in (0, 3) or j in (0, 3)]
    return parse_target({"name": "lattice12", "polarity": "bright",
                         "body": {"kind": "plate", "size_m": [0.1, 0.1, 0.005]},
                         "points": [{"id": k, "xyz_m": [(i - 1.5) * 0.02, (j - 1.5) * 0.02, 0.0],
                                     "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.004,
                                     "kind": "painted"} for k, (i, j) in enumerate(grid)]},
                        "lattice12")


def test_a_lattice_jumping_between_two_images_keeps_its_ids(cam384):
    """A recording cut: the 12-dot lattice, drifting slowly, jumps back by about three and a
    half of its spacings between two images. Tracked locally, a few dots land on their
    neighbours' spots and the rest are lost; fewer than half measured, a whole-field search
    runs, and its acquisition of all twelve overrules the few that slipped (they kept wrong
    ids for the rest of the run otherwise)."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    lattice = _lattice12()
    rng = np.random.default_rng(2)
    wall = lab_wall(rng, n_windows=6)
    frames = []
    for k, x in enumerate([0.004 * j for j in range(12)] + [0.004 * j - 0.02 for j in range(12)]):
        pose = invert_pose(look_at(np.array([x, -0.02, -0.55]), np.array([x, 0.0, 0.0]),
                                   np.array([0.1, 1.0, 0.0])))
        img, uv, vis = render_planar_scene(cam384, lattice, pose, rng, wall)
        frames.append((k, img, uv, vis))
    jump = np.median(np.hypot(*(frames[12][2] - frames[11][2]).T))
    assert 3 * 16.0 < jump < 4 * 16.0              # (the spacing is about 16 px)
    res = _run(PointPipeline(lattice), frames)
    vis, found, wrong = _tally(lattice, frames, res)
    assert wrong == 0
    assert found >= 0.95 * vis


def test_a_lattice_moving_by_nearly_its_spacing_is_acquired_at_once(cam384):
    """The 12-dot lattice (spacing ~16 px) swept by ~15 px per image: in the image after an
    acquisition, before the velocities are known, each dot's window meets a neighbour's dot
    first and the acquisition is not confirmed; searched for again there, the target is found
    moved as a plausible similarity, and the two acquisitions give the velocities (without
    this the acquisitions fail until the sweep slows: 576 of 720 found)."""
    lattice = _lattice12()
    frames = list(planar_sequence(lattice, cam384, np.random.default_rng(3), 60, "sweep",
                                  big_disc_m=None))
    assert np.median(np.hypot(*(frames[1][2] - frames[0][2]).T)) > 14.0
    pipe = PointPipeline(lattice)
    res = _run(pipe, frames)
    vis, found, wrong = _tally(lattice, frames, res)
    assert wrong == 0
    assert found >= 0.99 * vis
    assert pipe.n_searches <= 3


def test_two_acquisitions_in_a_row_stand_for_one_motion_only_if_plausible():
    from vsvision.vision.motion_checks import plausible_motion as _plausible_motion

    a = np.array([[0.0, 0.0], [16.0, 0.0], [16.0, 16.0], [0.0, 16.0], [8.0, 30.0]])
    turn = np.radians(8.0)
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    assert _plausible_motion(a, a @ rot.T * 1.1 + [15.0, -4.0])
    quarter = np.array([[0.0, -1.0], [1.0, 0.0]])
    assert not _plausible_motion(a, a @ quarter.T + [15.0, 0.0])    # a symmetry, no motion
    assert not _plausible_motion(a, 1.5 * a)                          # too large a scale
    b = a + [15.0, 0.0]
    b[2] += [16.0, 0.0]                          # (onto its neighbour's place)
    assert not _plausible_motion(a, b)                                # one point off


def _close_view(cam, plate, rng, wall, yaw_deg, pitch_deg, distance_m, hide=None, specks=0):
    """An image of the plate seen close and turned (strong perspective) in front of ``wall``;
    ``hide``: a dot id covered by a dark card of the plate's level; ``specks``: faint spots of
    the plate's texture (contrast 30, radius 1-1.6 px) scattered between the dots."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    y, p = np.radians(yaw_deg), np.radians(pitch_deg)
    eye = distance_m * np.array([np.sin(y) * np.cos(p), np.sin(p), -np.cos(y) * np.cos(p)])
    pose = invert_pose(look_at(eye, np.zeros(3), np.array([0.0, 1.0, 0.0])))
    img, uv, vis = render_planar_scene(cam, plate, pose, rng, wall, big_disc_m=(0.0, 0.0, 0.025))
    if specks:
        pts = uv.mean(axis=0) + (rng.random((specks, 2)) - 0.5) * np.ptp(uv, axis=0) * 1.1
        pts = pts[np.hypot(*(pts[:, None] - uv[None]).transpose(2, 0, 1)).min(axis=1) > 12]
        spots = draw_spots(img.shape, pts, rng.uniform(1.0, 1.6, len(pts)), 30.0, 0.0)
        img = np.clip(img.astype(int) + spots, 0, 255).astype(np.uint8)
    if hide is not None:
        u, v = uv[hide]
        r = int(0.012 * cam.fx / distance_m)
        img = img.copy()
        img[max(int(v) - r, 0):int(v) + r, max(int(u) - r, 0):int(u) + r] = 15
        vis = vis.copy()
        vis[hide] = False
    return img, uv, vis


def test_a_plate_seen_close_and_turned_is_acquired_never_its_texture(plate, cam384):
    """The plate 22-40 cm from the camera, turned up to 55 deg and pitched up to 40 deg, with
    faint specks of its texture between the dots: four specks fit a small square as well as
    the dots fit the large one, and the perspective moves the dots beyond the basis pair's
    similarity. The specks are never taken for the dots (outshone: blobs alike each other and
    2.5x more contrasted are there), and the dots are found by the looser looks (without
    these rules: 36 of 60 found, 12 acquisitions of other blobs)."""
    found = other = n = 0
    for seed in range(30):
        rng = np.random.default_rng(1000 + seed)
        yaw, pitch, dist = rng.uniform(-55, 55), rng.uniform(-40, 40), rng.uniform(0.22, 0.4)
        scene = np.random.default_rng(seed)
        img, uv, vis = _close_view(cam384, plate, scene, lab_wall(scene, n_windows=6), yaw,
                                   pitch, dist, specks=40)
        if not vis.all():
            continue
        n += 1
        pipe = PointPipeline(plate, confirm_frames=0)
        res = pipe.process(img)
        if pipe.last_status != "found":
            continue
        got = res[0].blobs.uv
        near = np.hypot(*(got[:, None] - uv[None]).transpose(2, 0, 1)).min(axis=1)
        if (near > 1.0).any():
            other += 1                  # a blob that is no dot (a rotated labelling is not)
        else:
            found += 1
    assert n >= 25
    assert other == 0
    assert found >= 0.8 * n


@pytest.mark.parametrize("seed, yaw0, yaw_step, pitch_step, dist",
                         [(0, -50, 2.5, 1.2, 0.25), (5, -45, 2.0, 1.5, 0.26)])
def test_a_dot_hidden_while_the_plate_turns_close_by_is_found_again(plate, cam384, seed, yaw0,
                                                                   yaw_step, pitch_step, dist):
    """A dark card hides one dot for 20 images while the camera orbits the plate 25 cm away:
    the three others' affine map drifts off it in the changing perspective, so a dot lost for
    three images makes searches due; what they find for it while the others are tracked must
    be whole and near where those place it (a checkerboard's square beyond the plate fits
    four points as well). Without these rules the dot is not found again, or late, and seed 5
    puts its id on the square (found 136 / 144 of 180, 0 / 5 rows wrong)."""
    rng = np.random.default_rng(seed)
    wall = lab_wall(rng, n_windows=6)
    frames = []
    for k in range(50):
        img, uv, vis = _close_view(cam384, plate, rng, wall, yaw0 + yaw_step * k,
                                   25 - pitch_step * k, dist, hide=2 if 10 <= k < 30 else None)
        frames.append((k, img, uv, vis))
    res = _run(PointPipeline(plate), frames)
    vis, found, wrong = _tally(plate, frames, res)
    assert wrong == 0
    assert found >= 0.98 * vis
    assert 2 in res[31].ids                         # back within two images of showing


@pytest.mark.parametrize("distance_m", [0.3, 0.45])
def test_a_grid_of_dark_dots_in_perspective_is_acquired(distance_m):
    """A 6 x 6 grid of dark dots (3 cm apart) on a white sheet lit unevenly (0.72-1.05 across
    the image), seen turned up to 35 deg, pitched up to 30 deg and rolled up to 14 deg, each
    image a cold start: the similarity of two corners misses the inner dots by more than a
    spacing, so the four corners are found first and their homography places the others; the
    sheet's surround level spans 1.4x (without these: none of the images acquired)."""
    from vsvision.camera import CameraIntrinsics
    from vsvision.files.target import parse_target
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    cam = CameraIntrinsics(fx=600.0, fy=600.0, u0=319.5, v0=239.5, width=640, height=480)
    grid = parse_target({"name": "grid36", "polarity": "dark",
                         "body": {"kind": "plate", "size_m": [0.2, 0.2, 0.001]},
                         "points": [{"id": 6 * j + i, "xyz_m": [(i - 2.5) * 0.03,
                                                                (j - 2.5) * 0.03, 0.0],
                                     "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.011,
                                     "kind": "painted"} for j in range(6) for i in range(6)]},
                        "grid36")
    labelled = 0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        wall = lab_wall(rng, n_windows=0)
        yaw, pitch = np.radians(rng.uniform(-35, 35)), np.radians(rng.uniform(-30, 30))
        roll = rng.uniform(-0.25, 0.25)
        eye = distance_m * np.array([np.sin(yaw) * np.cos(pitch), np.sin(pitch),
                                     -np.cos(yaw) * np.cos(pitch)])
        pose = invert_pose(look_at(eye, np.zeros(3), np.array([np.sin(roll), np.cos(roll), 0])))
        img, uv, vis = render_planar_scene(cam, grid, pose, rng, wall, plate_level=225.0)
        assert vis.all()
        img = np.clip(img * np.linspace(0.72, 1.05, img.shape[1])[None, :], 0, 255)
        pipe = PointPipeline(grid, confirm_frames=0)
        res = pipe.process(img.astype(np.uint8))
        assert pipe.last_status == "found"
        got = np.full((36, 2), np.nan)
        got[res[0].ids] = res[0].blobs.uv
        assert np.hypot(*(got - uv).T).max() < 3.0                 # every id on its dot
        labelled += 1
    assert labelled == 4


def test_a_glint_beside_a_dot_is_not_taken_while_the_velocities_are_unknown(plate):
    """The plate starting fast (22 px in the first image, slowing down) and turning, a glint
    alike a dot lighting up 9 px from where a dot was acquired: tracked before any velocity is
    known, that dot takes the glint (nearer its last place) within the points' coherence; as
    a motion, the four no plausible similarity, so the target searched for again there stands
    (without this the glint is followed as the dot: 19 wrong rows)."""
    rng = np.random.default_rng(0)
    start = np.array([[140.0, 90.0], [240.0, 90.0], [240.0, 190.0], [140.0, 190.0]])
    uv, frames = start.copy(), []
    for k in range(20):
        if k:
            uv = uv + 22.0 * 0.55 ** (k - 1) * np.array([[1.0], [1.0], [1.15], [1.3]]) * [1, 0]
        img = draw_spots((288, 384), uv, 6.0, 200.0, 20.0, 2.0, rng)
        if k:
            img = np.maximum(img, draw_spots((288, 384), start[3:] + [9.0, 0.0], 4.5, 200.0))
        frames.append((k, img, uv.copy(), np.ones(4, bool)))
    res = _run(PointPipeline(plate), frames)
    vis, found, wrong = _tally(plate, frames, res)
    assert wrong == 0
    assert found == vis == 80


def _led_board():
    """The 4-dot plate's square as LEDs 3 mm in radius on a dark board (emitters)."""
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource

    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    for p in doc["points"]:
        p["kind"], p["radius_m"] = "emitter", 0.003
    return parse_target(doc, "led_board")


def _led_frames(board, cam, n, core_px, bloom_px, distractors=(), seed=0, yaw_deg=0.0,
                slow=False):
    """The board 0.55 m away sliding up past ``distractors`` (K, 2) px, fixed in the image
    (lamps, reflections: LEDs alike), in front of a cluttered wall, seen turned by
    ``yaw_deg``; ``slow``: slowing down from 2 px per image and back (a robot reversing);
    LEDs drawn as a camera exposed for the room shows them
    (:func:`vsvision.vision.synthetic.add_leds`)."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import add_leds

    rng = np.random.default_rng(seed)
    wall = (lab_wall(rng, (288, 384), n_windows=1, n_posters=2, n_spots=20) * 0.5
            ).astype(np.uint8)
    out = []
    yaw = np.radians(yaw_deg)
    for k in range(n):
        y = -0.03 + (0.0025 * k if not slow else 0.05 * np.sin(k / 20.0))
        eye = np.array([0.02 + 0.55 * np.sin(yaw), y, -0.55 * np.cos(yaw)])
        pose = invert_pose(look_at(eye, np.array([0.0, y, 0.0]), np.array([0.05, 1.0, 0.0])))
        uv, vis = board.image(pose, cam)
        img = add_leds(wall.copy(), np.r_[uv, np.reshape(distractors, (-1, 2))], core_px,
                       bloom_px)
        img = np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)
        out.append((k, img, uv, vis))
    return out


@pytest.mark.parametrize("core_px, bloom_px", [(7.0, 8.0), (1.0, 1.5)])
def test_leds_bloomed_or_faint_are_acquired_whatever_their_radius(cam384, core_px, bloom_px):
    """An LED's image is sized by its brightness and the exposure, not by its radius: LEDs
    3 mm in radius seen 0.55 m away (an image radius of 2.5 px) shown with a core of 7 px in a
    wide bloom, or of 1 px, are acquired and tracked (held to their radius, none: the
    radius-to-spacing check refuses every true set)."""
    board = _led_board()
    frames = _led_frames(board, cam384, 30, core_px, bloom_px)
    res = _run(PointPipeline(board), frames)
    vis, found, wrong = _tally(board, frames, res)
    assert wrong == 0
    assert found >= 0.95 * vis


@pytest.mark.parametrize("seeded", [True, False])
def test_an_led_alike_passing_over_a_target_led_never_takes_its_id(cam384, seeded):
    """The board (tracked from given positions, or acquired) slides up past a lamp alike its
    LEDs, fixed
    in the image, which one LED crosses: while they overlap (partly merged: larger and drawn
    out) the LED is missing, coasting on the others' motion, and after it is the LED again,
    never the lamp (without this the LED's track stays on the lamp as it leaves)."""
    board = _led_board()
    probe = _led_frames(board, cam384, 1, 3.0, 4.0)[0][2]
    lamp = probe[0] + [1.0, -30.0]             # on LED 0's way, 15 images up
    frames = _led_frames(board, cam384, 40, 3.0, 4.0, [lamp])
    res = _run(PointPipeline(board, init=frames[0][2] if seeded else None), frames)
    vis, found, wrong = _tally(board, frames, res)
    assert wrong == 0
    assert found >= 0.85 * vis


@pytest.mark.parametrize("seeded", [False, True])
def test_dots_wider_than_any_element_are_acquired_and_tracked(seeded):
    """A camera of many pixels close to a plate: dots 55 px in radius, 500 px apart
    in a 1024x768 image of a cluttered lab, the plate sliding by 14 px per image. No
    top-hat element of the usual widths holds them; the image averaged down does."""
    from vsvision.camera import CameraIntrinsics
    from vsvision.files.target import parse_target
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.spot_measure import measure_at
    from vsvision.vision.synthetic import render_planar_scene

    cam = CameraIntrinsics(fx=1200.0, fy=1200.0, u0=511.5, v0=383.5, width=1024, height=768)
    corners = [(-0.025, -0.025), (0.025, -0.025), (0.025, 0.025), (-0.025, 0.025)]
    plate = parse_target({"name": "close", "polarity": "bright",
                          "body": {"kind": "plate", "size_m": [0.09, 0.09, 0.005]},
                          "points": [{"id": i, "xyz_m": [x, y, 0.0],
                                      "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.0055,
                                      "kind": "painted"} for i, (x, y) in enumerate(corners)]},
                         "close")
    wall = lab_wall(np.random.default_rng(4))
    frames = []
    for k in range(5):
        eye = np.array([0.0014 * k - 0.003, 0.0005 * k, -0.12])
        pose = invert_pose(look_at(eye, eye * [1, 1, 0], np.array([0.1, 1.0, 0.0])))
        img, uv, vis = render_planar_scene(cam, plate, pose, np.random.default_rng(k), wall)
        frames.append((k, img, uv, vis))
    pipe = PointPipeline(plate, cam, init=frames[0][2] if seeded else None)
    res = _run(pipe, frames)
    vis, found, wrong = _tally(plate, frames, res)
    assert wrong == 0 and found == vis == 20
    # as precise as the point kernel measuring each dot where it is (the renderer's discs
    # this wide are 0.07-0.09 px off their projected centres, the same in both)
    for (_, img, uv, _), r in zip(frames, res, strict=True):
        alone = measure_at(img, uv, np.full((4, 2), 70), "bright", np.full(4, 56.0), 20.0, 1.5)
        assert r.blobs.uv == pytest.approx(alone["uv"][r.ids], abs=0.01)


def _plate_past_lamp(lamp, n, step_px, hidden_until=0):
    """``n`` frames of a 90 px square of dots rising ``step_px`` per image past a lamp alike
    them at ``lamp`` (2,) px, fixed in the image; the fourth dot hidden before image
    ``hidden_until``."""
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 45.0
    rng = np.random.default_rng(4)
    frames = []
    for k in range(n):
        uv = sq + [160.0, 170.0 - step_px * k]
        shown = uv if k >= hidden_until else uv[:3]
        img = draw_spots((288, 384), np.r_[shown, [lamp]], 7.0, 200.0, 20.0, 1.5, rng)
        frames.append((k, img, uv, np.r_[np.ones(3, bool), [k >= hidden_until]]))
    return frames


def test_a_lamp_fixed_in_the_image_taken_for_a_hidden_dot_is_never_confirmed(plate):
    """The plate rises 7 px per image past a lamp alike its dots, fixed in the image, while
    the dot beside the lamp is hidden: the four blobs fit the plate and are tracked into the
    next images, but the lamp stays put while the others move, so the acquisition is never
    confirmed; the dot once in view, the plate is acquired with it. No row is wrong."""
    frames = _plate_past_lamp(np.array([118.0, 200.0]), 14, 7.0, hidden_until=5)
    res = _run(PointPipeline(plate), frames)
    _, found, wrong = _tally(plate, frames, res)
    assert wrong == 0
    assert found >= 4 * 6                       # acquired with the dot once past the lamp


def test_a_lamp_taken_for_a_hidden_dot_of_a_slow_plate_is_forgotten_once_it_moved(plate):
    """As above, the plate rising 0.5 px per image past a lamp beside the hidden dot's path:
    too slowly for the confirming images to show the lamp staying put. Once the three dots
    moved away from it (a fifth of their spread, within the 100 images after the
    acquisition), the point on the lamp is forgotten, predicted from the others, and found on
    its own dot (from image 31; without this rule it stays on the lamp in all 60)."""
    lamp = np.array([95.0, 190.0])
    frames = _plate_past_lamp(lamp, 60, 0.5, hidden_until=5)
    res = _run(PointPipeline(plate), frames)
    on_lamp = [k for k, r in enumerate(res) for i, u in zip(r.ids, r.blobs.uv, strict=True)
               if i == 3 and np.hypot(*(u - lamp)) < 1.0]
    assert on_lamp and max(on_lamp) < 35                      # (it was, at first)
    late = [(r, f[2]) for f, r in zip(frames, res, strict=True) if f[0] >= 35]
    assert all(np.hypot(*(r.blobs.uv - uv[r.ids]).T).max() < 0.5 for r, uv in late
               if len(r.ids))
    assert sum(3 in r.ids.tolist() for r, _ in late) >= 22    # found on its own dot


def test_a_track_on_a_lamp_fixed_in_the_image_is_forgotten_once_the_others_moved(plate):
    """A seed put on a lamp beside its dot (the plate rising 0.5 px per image): once the
    others moved a fifth of their spread within the last 50 images while it stayed put, the
    point is forgotten, predicted from them and found on its own dot (from image 55, the
    check running in every fifth image; without this rule it stays on the lamp in all 80)."""
    lamp = np.array([95.0, 190.0])
    frames = _plate_past_lamp(lamp, 80, 0.5)
    seeds = np.r_[frames[0][2][:3], [lamp]]
    res = _run(PointPipeline(plate, init=seeds), frames)
    at = [dict(zip(r.ids.tolist(), r.blobs.uv, strict=True)) for r in res]
    on_lamp = [k for k, a in enumerate(at) if 3 in a and np.hypot(*(a[3] - lamp)) < 1.0]
    assert on_lamp and max(on_lamp) < 60
    for (k, _, uv, _), a in zip(frames, at, strict=True):
        if k >= 60:
            assert 3 in a and np.hypot(*(a[3] - uv[3])) < 0.5, k


def test_specks_small_in_the_image_are_no_plate_seen_in_perspective(plate):
    """Four bright specks of unequal size (areas 5x apart) on a dark patch, 30 px apart, and no
    plate in view: a view in strong perspective would fit them, but strong perspective is a
    target seen close, large in the image; a small set is held to the usual area ratio, and
    nothing is reported."""
    rng = np.random.default_rng(2)
    specks = np.array([[60.0, 230.0], [90.0, 231.0], [93.0, 259.0], [61.0, 262.0]])
    radii = np.array([[3.0, 3.0], [1.5, 1.5], [3.3, 3.3], [2.0, 2.0]])
    frames = []
    for k in range(4):
        img = draw_spots((288, 384), specks + [k, 0.0], radii, 160.0, 30.0, 1.5, rng)
        frames.append((k, img, np.full((4, 2), np.nan), np.zeros(4, bool)))
    res = _run(PointPipeline(plate), frames)
    assert not any(len(r.ids) for r in res)


def _led_board():
    from vsvision.files.target import parse_target

    return parse_target({"name": "leds", "polarity": "bright",
                         "points": [{"id": i, "xyz_m": [x, y, 0.0],
                                     "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.003,
                                     "kind": "emitter"}
                                    for i, (x, y) in enumerate([(-0.05, -0.05), (0.05, -0.05),
                                                                (0.05, 0.05), (-0.05, 0.05)])]},
                        "leds")


@pytest.mark.parametrize("peak, found", [(135.0, False), (255.0, True)])
def test_leds_outshine_the_scene_printed_marks_do_not(peak, found):
    """A lit table (grey 180) fills most of the image; on a dark device (grey 60) four small
    marks in a square: printed ones (grey 135, as a real lab camera sees a keypad's letters)
    are no LED board, however alike and bright against the device (the search's reason says
    why); LEDs at the same places (saturated) are acquired."""
    rng = np.random.default_rng(3)
    marks = np.array([[150.0, 120.0], [190.0, 121.0], [191.0, 161.0], [149.0, 160.0]])
    frames = []
    for k in range(4):
        uv = marks + [1.5 * k, 0.5 * k]
        img = draw_spots((288, 384), uv, 2.0, peak - 60.0, 0.0, 0.0, rng).astype(float)
        img[80:200, 110:230] += 60.0
        img[:80] += 180.0
        img[200:] += 180.0
        img[:, :110] = np.maximum(img[:, :110], 180.0)
        img[:, 230:] = np.maximum(img[:, 230:], 180.0)
        img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
        frames.append((k, img, uv, np.ones(4, bool)))
    board = _led_board()
    pipe = PointPipeline(board)
    vis, got, wrong = _tally(board, frames, _run(pipe, frames))
    assert wrong == 0
    assert (got == vis) if found else (got == 0)
    # (the reason a search fails says so, and what to do)
    assert found or ("dimmer than most of the scene" in pipe.last_status and \
        "--init" in pipe.last_status)


def test_an_acquisition_on_two_spots_fixed_in_the_image_is_withdrawn_and_not_made_again():
    """No LED board in view: four alike LEDs, two of them lamps fixed in the image at a
    square's diagonal, two moving past them (a camera watching a robot), fit the board. Once
    two of the four stayed put while the others moved, none of the acquisition's ids is to
    trust: every point is dropped (not only the one checked), and no later acquisition takes
    those spots, so that nothing is reported from then on (without it: three of the four
    reported in every image to the end)."""
    board = _led_board()
    rng = np.random.default_rng(1)
    lamps = np.array([[150.0, 100.0], [210.0, 160.0]])
    frames = []
    for k in range(60):
        moving = np.array([[210.0, 100.0], [150.0, 160.0]]) + [1.0 * k, 0.3 * k]
        img = draw_spots((288, 384), np.r_[lamps, moving], 3.0, 255.0, 10.0, 2.0, rng)
        frames.append((k, img, np.full((4, 2), -100.0), np.zeros(4, bool)))
    res = _run(PointPipeline(board), frames)
    n = [len(r.ids) for r in res]
    assert len(res) == 60
    assert 0 < sum(n[:10]) and sum(n[12:]) == 0
