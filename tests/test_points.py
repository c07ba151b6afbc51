import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsvision.vision.detect import MISSING, OCCLUDED, OK, QUALITY_NAMES
from vsvision.vision.points import PointTracker
from vsvision.vision.spot_measure import measure_at
from vsvision.vision.synthetic import draw_spots


def test_tracking_follows_fast_motion_in_clutter_with_no_swap(plate, sweep):
    tr = PointTracker(plate)
    _, img0, uv0, _ = sweep[0]
    tr.start(img0, uv0 + 2.0)                  # seeds 2.8 px off
    speeds, errs = [], []
    for k, img, uv, vis in sweep[1:]:
        m = tr.step(img, 1.5)
        speeds.append(np.abs(uv - sweep[k - 1][2]).max())
        ok = m.quality == OK
        inner = vis & (uv.min(axis=1) > 8) & (uv[:, 0] < 376) & (uv[:, 1] < 280)
        assert (m.quality[inner] != MISSING).all(), (k, [QUALITY_NAMES[q] for q in m.quality])
        errs.extend(np.hypot(*(m.uv[ok] - uv[ok]).T))
        # ids never swapped: each reported point is its own
        got = np.isfinite(m.uv[:, 0])
        assert (np.hypot(*(m.uv[got] - uv[got]).T) < 5).all()
    assert max(speeds) > 12                   # the sequence moves fast
    assert np.sqrt(np.mean(np.square(errs))) < 0.05


def test_an_occluded_point_is_flagged_and_a_covered_one_is_missing_then_recovered(plate,
                                                                                  cam384, rng):
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    pose = invert_pose(look_at(np.array([0.02, -0.01, -0.55]), np.zeros(3),
                               np.array([0.0, 1.0, 0.0])))
    img, uv, _ = render_planar_scene(cam384, plate, pose, rng, None, big_disc_m=None)
    tr = PointTracker(plate)
    tr.start(img, uv)
    r = int(np.ceil(np.sqrt(tr.ref_area[1] / np.pi)))
    half = img.copy()
    u, v = np.rint(uv[1]).astype(int)
    half[v - r - 2: v + r + 3, u: u + r + 3] = 15          # right half of dot 1 covered
    m = tr.step(half, 1.5)
    assert m.quality[1] == OCCLUDED and (m.quality[[0, 2, 3]] == OK).all()
    gone = img.copy()
    gone[v - r - 2: v + r + 3, u - r - 2: u + r + 3] = 15   # dot 1 covered
    for _ in range(2):
        m = tr.step(gone, 1.5)
        assert m.quality[1] == MISSING and np.isnan(m.uv[1]).all()
    m = tr.step(img, 1.5)                      # uncovered: predicted from the others
    assert m.quality[1] == OK and m.uv[1] == pytest.approx(uv[1], abs=0.05)


def test_a_point_never_takes_a_neighbour_s_spot(plate, cam384, rng):
    """Point 0's dot vanishes while a spot alike appears within its search radius: the
    motion of the other three says it is not point 0."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    pose = invert_pose(look_at(np.array([0.0, 0.0, -0.55]), np.zeros(3),
                               np.array([0.0, 1.0, 0.0])))
    img, uv, _ = render_planar_scene(cam384, plate, pose, rng, None, big_disc_m=None)
    tr = PointTracker(plate)
    tr.start(img, uv)
    tr.step(img, 1.5)
    r = int(np.ceil(np.sqrt(tr.ref_area[0] / np.pi)))
    fake = img.copy()
    u, v = np.rint(uv[0]).astype(int)
    patch = img[v - r - 2: v + r + 3, u - r - 2: u + r + 3].copy()
    fake[v - r - 2: v + r + 3, u - r - 2: u + r + 3] = 15
    fake[v - r - 2 + 9: v + r + 3 + 9, u - r - 2 - 9: u + r + 3 - 9] = patch   # 12.7 px away
    m = tr.step(fake, 1.5)
    assert m.quality[0] == MISSING and (m.quality[1:] == OK).all()


def test_dots_by_a_plate_s_bright_rim_are_found_by_the_others_motion(plate, cam384):
    """A plate with a bright border 4 mm wide, swinging ~15 px per image: right after the start
    (velocities unknown), the search around the right-hand dots' old places meets the rim
    first. The two dots measured on the left give the target's motion, and a second look
    where it puts the others finds them — every dot in every image."""
    from vsvision.vision.synthetic import planar_sequence

    frames = list(planar_sequence(plate, cam384, np.random.default_rng(3), 24, "sweep",
                                  rim=(0.004, 250.0)))
    tr = PointTracker(plate, cam384)
    tr.start(frames[0][1], frames[0][2])
    for _, img, uv, vis in frames[1:]:
        m = tr.step(img, 1.0)
        inner = vis & cam384.in_image(uv, 12.0)          # (not leaving the image)
        assert np.isfinite(m.uv[inner, 0]).all()
        assert np.abs(m.uv[inner] - uv[inner]).max() < 1.0


def test_tracks_end_when_no_point_is_measured(plate):
    """An image without the target (a dropped frame) ends every track: searched ever wider
    from where they were, the points would take each other's spots once the target is back,
    moved by about a spacing."""
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 40.0
    uv0 = sq + [150.0, 120.0]
    img0 = draw_spots((240, 320), uv0, 6.0, 220.0, 15.0)
    tr = PointTracker(plate)
    tr.start(img0, uv0)
    tr.step(np.full((240, 320), 15, np.uint8))
    assert tr.n_tracked == 0
    back = draw_spots((240, 320), uv0 - [58.0, 0.0], 6.0, 220.0, 15.0)   # 1 and 2 near 0, 3
    assert not np.isfinite(tr.step(back).uv).any()


@given(st.floats(2.0, 12.0), st.floats(-0.97, 1.2))
def test_a_cut_disc_s_centre_from_its_visible_part_s_centroid(r, frac):
    """The centre of a disc cut by a line, from the centroid of its part on the near side,
    against the centroid integrated numerically over the disc's chords."""
    from vsvision.vision._kernels_cut import uncut

    d = frac * r                                  # the centre's distance inside the line
    x = np.linspace(-min(d, r), r, 20001)         # the part inside, from the centre
    chord = 2.0 * np.sqrt(np.maximum(r * r - x * x, 0.0))
    s = d + np.trapezoid(x * chord, x) / np.trapezoid(chord, x)
    assert uncut(s, r) == pytest.approx(min(d, r) if d < r else s, abs=2e-3 * r)


def test_a_dot_leaving_the_image_keeps_its_centre_and_comes_back(plate, cam384, rng):
    """The plate slides out of the image's left edge (1.6 px per frame) and back: a dot cut by
    the edge is ``border`` (not ``blurred``: its elongation is the cut's) and reported at its
    whole disc's centre — its visible part's centroid lies up to half its radius inward —
    then ``missing`` once less than half of it shows, and found again as it comes back."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.detect import BORDER
    from vsvision.vision.synthetic import render_planar_scene

    def frame(x):
        pose = invert_pose(look_at(np.array([x, -0.01, -0.55]), np.array([x, 0.0, 0.0]),
                                   np.array([0.0, 1.0, 0.0])))
        return render_planar_scene(cam384, plate, pose, rng, None, big_disc_m=None)[:2]

    xs = np.r_[np.linspace(0.0, 0.2, 70), np.linspace(0.2, 0.0, 70)[1:]]
    img, uv = frame(xs[0])
    tr = PointTracker(plate)
    tr.start(img, uv)
    cut_err, n_border, back = [], 0, False
    for k, x in enumerate(xs[1:], 1):
        img, uv = frame(x)
        m = tr.step(img, 1.5)
        got = np.isfinite(m.uv[:, 0])
        assert (m.quality[got] != QUALITY_NAMES.index("blurred")).all(), k
        assert (np.hypot(*(m.uv[got] - uv[got]).T) < 1.0).all(), k
        r = np.sqrt(tr.ref_area / np.pi)
        cut = got & (uv[:, 0] + 0.5 < r)
        cut_err.extend(np.hypot(*(m.uv[cut] - uv[cut]).T))
        n_border += int((m.quality == BORDER).sum())
        back = back or (k > 100 and got.all())
        if uv[:, 0].min() > 0.5 * r.max() + 2:
            assert got[uv[:, 0] > 0].all(), k              # half of it or more in view
    assert len(cut_err) >= 8 and n_border >= len(cut_err) and back
    # (the centroids of their parts in view: 0.8-2.2 px off; what remains is the window's
    # background, taken partly beyond the plate, pulling the visible part's centroid)
    assert np.sqrt(np.mean(np.square(cut_err))) < 0.3 and max(cut_err) < 0.5


def test_a_dot_seen_obliquely_leaving_the_image_keeps_its_ellipse_s_centre(plate, cam384,
                                                                          rng):
    """The plate tilted 55 deg about its x axis (dots 1.7 times as wide as tall) slides out of
    the image's left edge: a cut dot's centre is that of its reference ellipse's, whose half-
    width across the edge is 1.3 times the radius of the disc of its area (0.42 px RMS, up to
    0.74 px off; that disc put them 1.26 px RMS, up to 2.2 px, off)."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    tilt = np.radians(55.0)

    def frame(x):
        eye = np.array([x, -0.5 * np.sin(tilt), -0.5 * np.cos(tilt)])
        pose = invert_pose(look_at(eye, np.array([x, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])))
        return render_planar_scene(cam384, plate, pose, rng, None, big_disc_m=None)[:2]

    xs = np.linspace(0.0, 0.19, 160)
    img, uv = frame(xs[0])
    tr = PointTracker(plate)
    tr.start(img, uv)
    cut_err = []
    for x in xs[1:]:
        img, uv = frame(x)
        m = tr.step(img, 1.5)
        got = np.isfinite(m.uv[:, 0])
        half_width = np.sqrt(tr.ref_area / np.pi) * tr.ref_shape[:, 0]
        cut = got & (uv[:, 0] + 0.5 < half_width)
        cut_err.extend(np.hypot(*(m.uv[cut] - uv[cut]).T))
    assert tr.ref_elong.min() > 1.5 and tr.ref_shape[:, 0].min() > 1.2
    assert len(cut_err) >= 12
    assert np.sqrt(np.mean(np.square(cut_err))) < 0.6 and max(cut_err) < 1.1


def test_a_point_first_seen_as_a_sliver_at_the_edge_is_tracked_once_in_view(plate, cam384,
                                                                               rng):
    """Tracks started with two dots a tenth in view at the image's edge (the plate entering):
    their slivers are no reference of the dots' size, and once in view the dots are measured
    ``ok`` (a sliver's area as reference took the whole dots for clutter: missing for ever)."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    def frame(x):
        pose = invert_pose(look_at(np.array([x, -0.01, -0.55]), np.array([x, 0.0, 0.0]),
                                   np.array([0.0, 1.0, 0.0])))
        return render_planar_scene(cam384, plate, pose, rng, None, big_disc_m=None)[:2]

    img, uv = frame(0.19)
    tr = PointTracker(plate)
    m = tr.start(img, uv)
    assert (uv[[0, 3], 0] < -4).all() and np.isfinite(m.uv[[0, 3], 0]).all()
    for x in np.linspace(0.19, 0.1, 12)[1:]:
        img, uv = frame(x)
        m = tr.step(img, 1.5)
    assert (m.quality == OK).all() and np.hypot(*(m.uv - uv).T).max() < 0.05
    assert np.ptp(tr.ref_area) < 0.1 * tr.ref_area.mean()


@given(st.floats(2.0, 12.0), st.floats(-0.95, 0.95))
def test_a_disc_segment_s_area_and_centroid(r, frac):
    """The part of a disc beyond a chord (:func:`._kernels_cut._segment`) against the closed
    forms of its area and centroid; skewed towards its round side."""
    from vsvision.vision._kernels_cut import _segment

    d = frac * r
    area, off, var_n, var_t, skew = _segment(d, r)
    exact = 0.5 * np.pi * r * r + d * np.sqrt(r * r - d * d) + r * r * np.arcsin(d / r)
    assert area == pytest.approx(exact, rel=2e-3)
    assert off == pytest.approx((2.0 / 3.0) * (r * r - d * d) ** 1.5 / exact, abs=3e-3 * r)
    assert 0 < var_n < var_t and skew > 0


def _covered(img, uv, r, frac, ang, rng):
    """``img`` with the dot at ``uv`` covered beyond a straight edge ``frac``·r from its centre
    towards ``ang`` (a dark cover, its edge anti-aliased), noise σ 2."""
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]].astype(float)
    dist = (xx - uv[0]) * np.cos(ang) + (yy - uv[1]) * np.sin(ang) - frac * r
    cover = np.clip(dist + 0.5, 0, 1) * (np.hypot(xx - uv[0], yy - uv[1]) < r + 5)
    out = img * (1 - cover) + 15 * cover + rng.normal(0, 2, img.shape)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def test_a_dot_partly_covered_is_measured_at_its_disc_s_centre(plate, cam384, rng):
    """Something in front of a dot covers it up to a straight edge, at 12 angles: the visible
    part's centroid lies 0.3-3 px off (that is what it was reported at); the tracker places it
    at the centre of the disc whose visible rim it fits — ``ok`` while half of it or more shows,
    ``occluded`` below."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import render_planar_scene

    pose = invert_pose(look_at(np.array([0.02, -0.01, -0.55]), np.zeros(3),
                               np.array([0.0, 1.0, 0.0])))
    img, uv, _ = render_planar_scene(cam384, plate, pose, rng, None, big_disc_m=None)
    start = PointTracker(plate)
    start.start(img, uv)
    r = np.sqrt(start.ref_area[1] / np.pi)
    for frac, want, tol in ((-0.3, OCCLUDED, 0.3), (0.1, OK, 0.1), (0.5, OK, 0.1),
                            (0.7, OK, 0.1)):
        errs, plain = [], []
        for ang in np.linspace(0, 2 * np.pi, 12, endpoint=False):
            im = _covered(img, uv[1], r, frac, ang, rng)
            tr = PointTracker(plate)
            tr.start(img, uv)
            tr.step(img, 1.5)
            m = tr.step(im, 1.5)
            assert m.quality[1] == want and (m.quality[[0, 2, 3]] == OK).all()
            errs.append(np.hypot(*(m.uv[1] - uv[1])))
            c = measure_at(im, uv[1:2], np.array([[14, 14]]), "bright", 6.0)["uv"][0]
            plain.append(np.hypot(*(c - uv[1])))
        assert max(errs) < tol, (frac, max(errs))
        assert min(plain) > 0.3                         # the visible part's centroid


def test_a_whole_dot_foreshortened_in_noise_is_not_taken_for_a_covered_one(rng):
    """Whole ellipses (a round dot's reference; axes 0.8-0.95 of its radius across, noise
    σ 6, any orientation): smaller and elongated like a cut disc, but not skewed —
    :func:`._kernels_cut.uncover` leaves them where they are. A cut disc drawn alike is
    uncovered."""
    from vsvision.vision import _kernels_points as kp
    from vsvision.vision._kernels_cut import uncover

    r = 6.5
    for k in range(60):
        c = np.array([30.0, 30.0]) + rng.uniform(-0.5, 0.5, 2)
        q = rng.uniform(0.8, 0.95)
        img = draw_spots((61, 61), c, (r * q, r), peak=215.0, background=15.0,
                         noise_sigma=6.0, rng=rng)
        if k % 2:
            img = np.ascontiguousarray(img.T)
            c = c[::-1]
        m = kp.measure_points(img, c[None].copy(), np.array([[14, 14]]), np.array([1.0]),
                              np.array([6.0]), np.array([200.0]), 20.0, 6.0, 255.0)
        before = m[0, :2].copy()
        assert not uncover(img, 1.0, m, 0, r, 1.0), (k, q)
        assert (m[0, :2] == before).all()
    img = draw_spots((61, 61), np.array([30.2, 29.7]), r, peak=215.0, background=15.0)
    img[:, 33:] = 15                                    # covered from 2.8 px right of centre
    m = kp.measure_points(img, np.array([[30.0, 30.0]]), np.array([[14, 14]]),
                          np.array([1.0]), np.array([6.0]), np.array([200.0]), 20.0, 0.0, 255.0)
    assert uncover(img, 1.0, m, 0, r, 1.0)
    assert m[0, :2] == pytest.approx([30.2, 29.7], abs=0.1)


def test_a_start_s_windows_grow_to_dots_known_to_be_wide(plate, rng):
    """Discs 100 px in radius (a camera of many pixels, close): a start's window (from an
    acquisition: 2 px off) doubled three times lies inside them and they are missing; told
    how wide they are (an acquisition's candidates, a quarter of the image for seeds) the
    windows grow until they fit."""
    uv = np.array([[300.4, 250.6], [800.2, 260.3], [790.7, 720.1], [310.5, 710.8]])
    img = draw_spots((1000, 1100), uv, 100.0, 200.0, 20.0, 1.5, rng)
    m = PointTracker(plate).start(img, uv + 1.0, search_px=2.0, noise_sigma=1.5)
    assert not np.isfinite(m.uv).any()
    for grow in (250.0, np.full(4, 208.0)):
        m = PointTracker(plate).start(img, uv + 1.0, search_px=2.0, noise_sigma=1.5,
                                      grow_to_px=grow)
        assert m.uv == pytest.approx(uv, abs=0.05)
        assert (m.quality == OK).all()


def test_dots_near_saturation_in_noise_keep_their_reference_as_they_shrink(plate, rng):
    """Dots at 250 grey levels in noise of 8 (a noisy camera: their peaks clip at 255, all but
    a few rows ``saturated``) going away, from 7 to 4 px in radius over 40 images: their
    reference area follows them as an ``ok`` one's would, so none is called occluded (with the
    reference frozen at the start's, the last 15 images were)."""
    from vsvision.vision.detect import SATURATED

    tr = PointTracker(plate)
    n_sat = 0
    for k in range(40):
        r = 7.0 - 3.0 * k / 39
        uv = _square([150.0 + 0.5 * k, 120.0], 6.0 * r)
        img = draw_spots((240, 320), uv, r, 238.0, 12.0, 8.0, rng)
        m = tr.start(img, uv, noise_sigma=8.0) if k == 0 else tr.step(img, 8.0)
        assert np.isin(m.quality, (SATURATED, OK)).all(), (k, m.quality)
        n_sat += int((m.quality == SATURATED).sum())
        assert m.uv == pytest.approx(uv, abs=0.25)
    assert n_sat > 0.9 * 160
    assert tr.ref_area == pytest.approx(m.area, rel=0.25)        # (noise adds a few px²)


def _square(c, side=45.0):
    return np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * side + c


def test_a_target_jumping_from_rest_is_searched_again_as_if_its_velocity_were_unknown(plate,
                                                                                     rng):
    """Small LEDs (2 px) at rest, then the whole target jumps 12 px in one image (a jerk of
    the robot, an image dropped) and turns its view a little: every point is beyond its
    search, so all are searched again as if no velocity were known, and kept as they moved
    as one similarity (within 5 % of their spread)."""
    tr = PointTracker(plate)
    uv = _square([160.0, 120.0])
    tr.start(draw_spots((240, 320), uv, 2.0, 230.0, 20.0, 1.5, rng), uv, noise_sigma=1.5)
    for _ in range(4):
        m = tr.step(draw_spots((240, 320), uv, 2.0, 230.0, 20.0, 1.5, rng), 1.5)
    assert np.isfinite(m.uv).all()
    jumped = uv + [3.0, -12.0] + np.array([[0.0, 0.0], [1.5, 0.0], [2.0, 1.0], [0.0, 1.5]])
    m = tr.step(draw_spots((240, 320), jumped, 2.0, 230.0, 20.0, 1.5, rng), 1.5)
    assert m.uv == pytest.approx(jumped, abs=0.1)
    # clutter, not the target: four spots each near a point, moved unlike one view (sheared)
    tr2 = PointTracker(plate)
    tr2.start(draw_spots((240, 320), uv, 2.0, 230.0, 20.0, 1.5, rng), uv, noise_sigma=1.5)
    for _ in range(4):
        tr2.step(draw_spots((240, 320), uv, 2.0, 230.0, 20.0, 1.5, rng), 1.5)
    scattered = uv + np.array([[12.0, 0.0], [12.0, 0.0], [-12.0, 0.0], [-12.0, 0.0]])
    m = tr2.step(draw_spots((240, 320), scattered, 2.0, 230.0, 20.0, 1.5, rng), 1.5)
    assert not np.isfinite(m.uv).any()


def test_a_small_spot_where_a_point_jumped_from_never_takes_its_track(plate, rng):
    """The target jumps 11 px; beside one point, on the other side, a spot a quarter of its
    area (a lamp's reflection, a speck of clutter) lies within its search while its own dot
    is beyond: the small spot moved unlike the others is not the point (missing, then found
    again where the others' motion puts it)."""
    tr = PointTracker(plate)
    uv = _square([160.0, 120.0])
    img = draw_spots((240, 320), uv, 4.0, 220.0, 20.0, 1.5, rng)
    tr.start(img, uv, noise_sigma=1.5)
    for _ in range(4):
        tr.step(draw_spots((240, 320), uv, 4.0, 220.0, 20.0, 1.5, rng), 1.5)
    speck = uv[2] + [-4.0, 5.0]
    for k in range(1, 4):
        now = uv + [0.0, -11.0 * k]
        img = np.maximum(draw_spots((240, 320), now, 4.0, 220.0, 20.0, 1.5, rng),
                         draw_spots((240, 320), [speck], 2.0, 220.0, 20.0))
        m = tr.step(img, 1.5)
        got = np.isfinite(m.uv[:, 0])
        assert got[[0, 1, 3]].all()
        assert m.uv[got] == pytest.approx(now[got], abs=0.3)
    assert got.all()


def test_a_dot_back_in_view_is_predicted_by_the_others_motion_since_it_left(plate, rng):
    """A plate seen in strong perspective rises until one dot leaves the image's top and comes
    back: with three dots tracked, their plane's affine map puts it 30 px off, where a blob
    alike lies; their motion since it was last seen puts it on its dot, found again there
    and never on the blob."""
    q = plate.plane_coords()
    h0 = np.array([[1500.0, 0.0, 190.0], [-600.0, 1500.0, 0.0], [3.0, 0.0, 1.0]])

    def view(dv):
        h = h0.copy()
        h[1, 2] = dv
        w = np.c_[q, np.ones(4)] @ h.T
        return w[:, :2] / w[:, 2:]

    shifts = np.r_[np.linspace(150.0, 95.0, 8), np.linspace(95.0, 150.0, 8)]
    top = int(np.argmin(view(140.0)[:, 1]))
    others = np.arange(4) != top
    uv = view(shifts[0])
    tr = PointTracker(plate)
    tr.start(draw_spots((330, 384), uv, 5.0, 220.0, 20.0, 1.5, rng), uv, noise_sigma=1.5)
    seen_again = None
    for k, dv in enumerate(shifts[1:], 1):
        uv = view(dv)
        a = np.linalg.solve(np.c_[q[others], np.ones(3)], uv[others])
        decoy = np.r_[q[top], 1.0] @ a                    # where the plane's affine map puts it
        assert np.hypot(*(decoy - uv[top])) > 20.0
        inside = uv[top, 1] > 6.0
        spots = uv if inside else uv[others]
        img = np.maximum(draw_spots((330, 384), spots, 5.0, 220.0, 20.0, 1.5, rng),
                         draw_spots((330, 384), [decoy], 5.0, 220.0, 20.0))
        m = tr.step(img, 1.5)
        if np.isfinite(m.uv[top, 0]):
            assert np.hypot(*(m.uv[top] - uv[top])) < 1.0
            if k > 8 and seen_again is None:
                seen_again = k
    assert seen_again is not None and seen_again <= 14


def test_a_seeded_start_on_wide_dots_follows_a_motion_of_two_radii(plate, rng):
    """Dots 60 px in radius (a camera of many pixels), seeded, then moving 125 px per image
    before any velocity is known: each is searched within 1.5 radii beyond the usual reach
    (16 px would miss every one), and all are followed."""
    uv = _square([420.0, 520.0], 250.0)
    tr = PointTracker(plate)
    m = tr.start(draw_spots((1100, 1400), uv, 60.0, 220.0, 20.0, 1.5, rng, supersample=4),
                 uv + 2.0, noise_sigma=1.5, grow_to_px=275.0)
    assert np.isfinite(m.uv).all()
    for k in (1, 2):
        now = uv + [125.0 * k, 0.0]
        m = tr.step(draw_spots((1100, 1400), now, 60.0, 220.0, 20.0, 1.5, rng, supersample=4),
                    1.5)
        assert m.uv == pytest.approx(now, abs=0.1)
