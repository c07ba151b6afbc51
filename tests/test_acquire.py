import numpy as np
import pytest

from vsvision.geometry import invert_pose, look_at
from vsvision.vision.acquire import acquire_planar
from vsvision.vision.acquire_target import _basis
from vsvision.vision.candidates import Candidates, find_candidates
from vsvision.vision.synthetic import lab_wall, render_planar_scene


def _cands(uv, area=140.0, contrast=215.0, bg=15.0):
    uv = np.asarray(uv, float)
    k = len(uv)
    f = np.full(k, 1.0)
    return Candidates(uv, f * area, f * (contrast + bg), f * contrast, f, f * bg,
                      np.zeros(k, bool), np.zeros(k, bool))


def _square(center, side, angle_deg):
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * side / 2
    return sq @ rot.T + center


def test_the_plate_is_found_in_clutter_and_labelled_upright(plate, sweep):
    whole = [f for f in sweep if f[3].all()]
    for _, img, uv, _ in whole[::10]:
        c = find_candidates(img, "bright")
        assert len(c) > 5                      # clutter
        acq = acquire_planar(c, plate)
        assert acq.status == "found", acq.reason
        assert c.uv[acq.cand_of] == pytest.approx(uv, abs=0.1)


@pytest.mark.parametrize("angle, status", [(0, "found"), (30, "found"), (44, "ambiguous"),
                                           (46, "ambiguous"), (60, "found"), (90, "found")])
def test_symmetric_square_rule(plate, angle, status):
    """A square's four labellings: the most upright one, ambiguous when two are near 45°.
    At 60° and 90° the square looks upright again: ids follow the upright rule."""
    r = np.sqrt(140 / np.pi)
    uv = _square([190.0, 140.0], r / 0.008 * 0.1, angle)
    acq = acquire_planar(_cands(uv), plate)
    assert acq.status == status
    if status == "found":
        got = uv[acq.cand_of]
        assert got[0, 0] < got[1, 0] and got[0, 1] < got[3, 1]   # id 0 upper left


def test_two_copies_of_the_target_are_ambiguous(plate):
    r = np.sqrt(140 / np.pi)
    side = r / 0.008 * 0.1
    uv = np.r_[_square([100.0, 140.0], side, 5), _square([290.0, 140.0], side, 5)]
    assert acquire_planar(_cands(uv), plate).status == "ambiguous"


def test_appearance_rejects_lookalike_quadrilaterals(plate):
    r = np.sqrt(140 / np.pi)
    uv = _square([190.0, 140.0], r / 0.008 * 0.1, 5)
    c = _cands(uv)
    c.area[2] *= 5                             # one blob five times the others
    assert acquire_planar(c, plate).status == "none"
    c = _cands(uv)
    c.background[1] += 120                     # one blob on another surround
    assert acquire_planar(c, plate).status == "none"
    # spacing against radius: the same four blobs, 3x too far apart for their size
    assert acquire_planar(_cands(_square([190.0, 140.0], 3 * r / 0.008 * 0.1, 5)),
                          plate).status == "none"
    assert acquire_planar(_cands(uv[:3]), plate).status == "none"


def test_intrinsics_reject_a_view_no_camera_could_take(plate, cam384):
    pose = invert_pose(look_at(np.array([0.1, -0.05, -0.5]), np.zeros(3),
                               np.array([0.0, 1.0, 0.0])))
    uv, _ = plate.image(pose, cam384)
    assert acquire_planar(_cands(uv), plate, cam384).status == "found"
    bent = uv.copy()
    bent[2] += [0.0, 25.0]                     # a quadrilateral no pose of the plate makes
    assert acquire_planar(_cands(bent), plate, cam384).status == "none"
    assert acquire_planar(_cands(bent), plate).status == "found"   # a homography fits it


def test_nothing_in_pure_clutter(plate, cam384, rng):
    wall = lab_wall(rng, n_spots=40)
    pose = invert_pose(look_at(np.array([0.0, 0.0, -0.55]), np.array([3.0, 0.0, 0.0]),
                               np.array([0.0, 1.0, 0.0])))          # looking away
    img, _, vis = render_planar_scene(cam384, plate, pose, rng, wall)
    assert not vis.any()
    assert acquire_planar(find_candidates(img, "bright"), plate).status in ("none", "ambiguous")


def test_a_five_point_target_is_found_by_its_least_squares_homography(cam384):
    """More than four points: the homography is fitted by least squares and its residuals
    must stay within tolerance; a blob moved off the plate's layout is refused."""
    from vsvision.files.target import parse_target

    pts = [(-0.05, -0.05), (0.05, -0.05), (0.05, 0.05), (-0.05, 0.05), (0.0, -0.02)]
    plate5 = parse_target({"name": "five", "points": [
        {"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.008}
        for i, (x, y) in enumerate(pts)]}, "five.toml")
    pose = invert_pose(look_at(np.array([0.05, -0.03, -0.5]), np.zeros(3),
                               np.array([0.1, 1.0, 0.0])))
    uv, _ = plate5.image(pose, cam384)
    r = np.sqrt(140 / np.pi)
    scale = r / 0.008
    clutter = np.array([[40.0, 40.0], [330.0, 60.0], [300.0, 250.0], [60.0, 230.0]])
    c = _cands(np.r_[uv, clutter], area=np.pi * (0.008 * scale) ** 2)
    acq = acquire_planar(c, plate5)
    assert acq.status == "found" and (acq.cand_of == np.arange(5)).all()
    moved = uv.copy()
    moved[4] += [0.0, 12.0]                   # off the layout by far more than the tolerance
    assert acquire_planar(_cands(np.r_[moved, clutter], area=np.pi * (0.008 * scale) ** 2),
                          plate5).status == "none"


# ---- the compiled search against plain numpy -----------------------------------------------
from vsvision.vision import _kernels_acquire as _ka  # noqa: E402
from vsvision.vision import acquire as _acq  # noqa: E402


def _numpy_hypotheses(c, target, aspect=1.0, match_fraction=0.3, kk=3, reach_m=None):
    """Every hypothesis by brute force: each ordered pair alike, its similarity, then every
    choice among the (up to ``kk``) nearest candidates within tolerance (and ``reach_m`` (N,)
    m, scaled) of each other point that are alike the pair too (areas within 3x, contrasts
    within 2.5x of both)."""
    from itertools import product

    q = target.plane_coords()
    a, b = _basis(q)
    qa = q[:, 0] + 1j * q[:, 1]
    cu = c.uv[:, 0] + 1j * c.uv[:, 1] * aspect
    r_m = float(np.nanmedian(target.radius_m))
    others = [k for k in range(len(q)) if k not in (a, b)]
    out = set()
    for i in range(len(c)):
        for j in range(len(c)):
            ai, aj = c.area[i], c.area[j]
            pi, pj = c.contrast[i], c.contrast[j]
            bi, bj = sorted((c.background[i], c.background[j]))
            if i == j or max(ai, aj) > 3 * min(ai, aj) or max(pi, pj) > 2.5 * min(pi, pj) or \
                    (bj - bi > max(25.0, 0.35 * min(pi, pj)) and bj > 1.5 * bi):
                continue
            dist = np.hypot(*(c.uv[j] - c.uv[i]))
            r_px = np.sqrt(0.5 * (ai + aj) / np.pi)
            expect = r_px / r_m * abs(qa[b] - qa[a])
            if dist <= 3 * r_px or not 0.3 * expect <= dist <= 1.8 * expect:
                continue
            z = (cu[j] - cu[i]) / (qa[b] - qa[a])
            tol = match_fraction * abs(cu[j] - cu[i])
            choices = []
            for o in others:
                tol_o = tol if reach_m is None else min(tol, reach_m[o] * abs(z))
                d = np.abs(cu[i] + z * (qa[o] - qa[a]) - cu)
                d[[i, j]] = np.inf
                amax = np.maximum(c.area, max(ai, aj))
                amin = np.minimum(c.area, min(ai, aj))
                cmax = np.maximum(c.contrast, max(pi, pj))
                cmin = np.minimum(c.contrast, min(pi, pj))
                d[(amax > 3 * amin) | (cmax > 2.5 * cmin)] = np.inf
                near = [s for s in np.argsort(d, kind="stable")[:kk] if d[s] <= tol_o]
                choices.append(near)
            for pick in product(*choices):
                h = np.empty(len(q), int)
                h[a], h[b], h[others] = i, j, pick
                out.add(tuple(h))
    return out


def test_compiled_hypotheses_are_the_brute_force_ones(plate, sweep):
    for _, img, _, _ in sweep[::15]:
        c = find_candidates(img, "bright")
        q = plate.plane_coords()
        a, b = _basis(q)
        others = np.array([k for k in range(4) if k not in (a, b)])
        got = _ka.pair_hypotheses(
            np.ascontiguousarray(c.uv[:, 0]), np.ascontiguousarray(c.uv[:, 1]), 1.0, c.area,
            c.contrast, c.background, False, q, a, b, others, 0.3,
            float(np.nanmedian(plate.radius_m)), float(np.hypot(*(q[b] - q[a]))), 3,
            np.ones(4))
        assert {tuple(h) for h in got.tolist()} == _numpy_hypotheses(c, plate)
        assert len(got) == len({tuple(h) for h in got.tolist()})       # each made once


def test_a_dense_target_s_points_are_matched_within_their_neighbours_reach(cam384):
    """A 3x3 grid of dots in clutter, seen turned: the compiled hypotheses (candidates
    searched by column) are the brute force ones, each point matched within its nearest
    neighbour's distance of its prediction, and the grid is still found."""
    from vsvision.files.target import parse_target
    from vsvision.vision.acquire_target import _consts

    grid = parse_target({"name": "grid9", "polarity": "bright",
                         "body": {"kind": "plate", "size_m": [0.1, 0.1, 0.005]},
                         "points": [{"id": 3 * r + k, "xyz_m": [0.03 * k - 0.03,
                                                                0.03 * r - 0.03, 0.0],
                                     "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.004,
                                     "kind": "painted"} for r in range(3) for k in range(3)]},
                        "grid9")
    k_ = _consts(grid)
    assert k_.reach_m == pytest.approx(np.full(9, 0.03))
    wall = lab_wall(np.random.default_rng(3))
    pose = invert_pose(look_at(np.array([0.08, -0.05, -0.4]), np.zeros(3),
                               np.array([0.3, 1.0, 0.0])))
    img, uv, _ = render_planar_scene(cam384, grid, pose, np.random.default_rng(0), wall)
    c = find_candidates(img, "bright")
    q, a, b = k_.q, k_.a, k_.b
    for mf, kk in ((0.3, 1), (0.6, 3)):
        got = _ka.pair_hypotheses(
            np.ascontiguousarray(c.uv[:, 0]), np.ascontiguousarray(c.uv[:, 1]), 1.0, c.area,
            c.contrast, c.background, False, q, a, b, k_.others, mf, k_.r_m,
            float(np.hypot(*(q[b] - q[a]))), kk, np.ones(9), 3.0, 1.0, k_.reach_m)
        want = _numpy_hypotheses(c, grid, match_fraction=mf, kk=kk, reach_m=k_.reach_m)
        assert {tuple(h) for h in got.tolist()} == want and len(want)
    acq = acquire_planar(c, grid, None, image=img)
    assert acq.status == "found"
    assert c.uv[acq.cand_of] == pytest.approx(uv, abs=0.3)


def _numpy_homographies4(hyp, c, q):
    """Four-point homographies (M, 3, 3), each the solution of its 8x8 linear system (numpy,
    all at once); (M,) bool where the system is not singular."""
    uv = c.uv[hyp]
    m = len(hyp)
    x, y = q[:, 0], q[:, 1]
    u, v = uv[..., 0], uv[..., 1]
    a = np.zeros((m, 8, 8))
    a[:, 0::2, 0], a[:, 0::2, 1], a[:, 0::2, 2] = x, y, 1
    a[:, 0::2, 6], a[:, 0::2, 7] = -u * x, -u * y
    a[:, 1::2, 3], a[:, 1::2, 4], a[:, 1::2, 5] = x, y, 1
    a[:, 1::2, 6], a[:, 1::2, 7] = -v * x, -v * y
    ok = np.abs(np.linalg.det(a)) > 1e-12
    h = np.zeros((m, 3, 3))
    sol = np.linalg.solve(a[ok], uv.reshape(m, 8)[ok][..., None])[..., 0]
    h[ok] = np.c_[sol, np.ones(len(sol))].reshape(-1, 3, 3)
    return ok, h


def test_compiled_grading_is_the_general_paths(plate, sweep):
    """Four points: the closed-form homographies and the compiled checks give what the
    general path (8x8 solves, numpy, then the numpy checks) gives, hypothesis for hypothesis."""
    q = plate.plane_coords()
    n_ok = 0
    for _, img, _, _ in sweep[::15]:
        c = find_candidates(img, "bright")
        hyp = np.array(sorted(_numpy_hypotheses(c, plate)))
        ok, h = _numpy_homographies4(hyp, c, q)
        ok, score, tilt = _acq._grade(hyp, h, ok, c, plate, q, _acq.AcquireParams())
        ok4, score4, tilt4, h4 = _acq._grade4(hyp, c, plate, q, _acq.AcquireParams())
        assert np.array_equal(ok, ok4)
        assert score4[ok] == pytest.approx(score[ok], abs=1e-9)
        assert tilt4[ok] == pytest.approx(tilt[ok], abs=1e-6)
        assert h4[ok] == pytest.approx(h[ok], rel=1e-7, abs=1e-7)
        n_ok += int(ok.sum())
    assert n_ok > 5


def test_squares_of_a_checkerboard_are_no_dot_plate(plate, cam384):
    """With the plate out of view, four squares of a checkerboard poster (regions cut at
    fractions of their peak) pass the geometry, appearance and pose checks; the plate between
    painted dots must be plain, and between those squares it is the checkerboard."""
    from vsvision.vision.candidates import CandidateParams

    wall = lab_wall(np.random.default_rng(3), n_windows=6)
    x = 0.45 * np.sin(0.03 * 40)
    pose = invert_pose(look_at(np.array([x, 0, -0.55]), np.array([x, 0, 0]),
                               np.array([0, 1.0, 0])))
    img, _, vis = render_planar_scene(cam384, plate, pose, np.random.default_rng(40), wall,
                                      big_disc_m=(0.0, 0.0, 0.025))
    assert not vis.any()
    c = find_candidates(img, "bright", CandidateParams(split=True))
    # without the image, sets of squares pass (one, or several: ambiguous)
    assert acquire_planar(c, plate, cam384).status in ("found", "ambiguous")
    assert acquire_planar(c, plate, cam384, image=img).status == "none"


def test_round_blobs_where_the_view_draws_its_dots_out_are_no_plate(plate, cam384):
    """The plate seen 60 deg off its normal, turned about a diagonal: its 8 mm dots are drawn
    out 2:1 by the view, and found. Round blobs at the same places, of the same areas and
    contrasts, fit the same homography, but no view draws them so: not the plate (found
    without the shape's check: the AprilTag-like case of four round squares on a thin
    rhombus)."""
    from vsvision.vision.acquire import AcquireParams

    a = np.radians(60.0)
    eye = 0.5 * (np.sin(a) * np.array([1.0, -1.0, 0.0]) / np.sqrt(2) +
                 np.cos(a) * np.array([0.0, 0.0, -1.0]))
    pose = invert_pose(look_at(eye, np.zeros(3), np.array([0, 1.0, 0])))
    uv = cam384.project_image(plate.points_in_camera(pose))
    area = np.pi * (0.008 * cam384.fx / 0.5) ** 2 * np.cos(a)

    def blobs(elongation):
        c = _cands(uv, area)
        c.elongation[:] = elongation
        return c

    drawn_out = acquire_planar(blobs(1.0 / np.cos(a)), plate)
    assert drawn_out.status == "found"
    assert np.array_equal(drawn_out.cand_of, np.arange(4))
    assert acquire_planar(blobs(1.0), plate).status == "none"
    assert acquire_planar(blobs(1.0), plate, params=AcquireParams(
        max_rounder_ratio=np.inf)).status == "found"
    # emitters' blobs are their light's shape: not checked
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource

    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    for pt in doc["points"]:
        pt["kind"] = "emitter"
    board = parse_target(doc, "leds")
    assert acquire_planar(blobs(1.0), board).status == "found"


def test_specks_are_no_painted_marks(plate):
    """Four specks of 3 px² on a square of the plate's radius-to-spacing ratio (a texture's,
    found on ViSP's rotated Klimt image) are no plate; with no least area they were, and as
    emitters (a field's LEDs are a few pixels) they are a board of LEDs."""
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource
    from vsvision.vision.acquire import AcquireParams

    area = 3.0
    uv = _square([190.0, 140.0], np.sqrt(area / np.pi) / 0.008 * 0.1, 5)
    assert acquire_planar(_cands(uv, area), plate).status == "none"
    assert acquire_planar(_cands(uv, area), plate,
                          params=AcquireParams(min_mark_area_px=0.1)).status == "found"
    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    for pt in doc["points"]:
        pt["kind"] = "emitter"
    assert acquire_planar(_cands(uv, area), parse_target(doc, "leds")).status == "found"
    # the plate among specks: its blobs' indices are the candidates' own
    big = _square([190.0, 140.0], np.sqrt(140 / np.pi) / 0.008 * 0.1, 5)
    specks, dots = _cands(uv + [0.0, 100.0], area), _cands(big)
    both = Candidates(*(np.concatenate([getattr(specks, f), getattr(dots, f)])
                        for f in ("uv", "area", "peak", "contrast", "elongation",
                                  "background", "saturated", "clipped")))
    acq = acquire_planar(both, plate)
    assert acq.status == "found" and np.array_equal(acq.cand_of, np.arange(4, 8))


def test_a_board_with_rows_of_leds_is_found(cam384):
    """Points in rows (three or four on a line, as on an LED board or a dot grid) make no turn
    there: neither a rounding error's sign in the target nor the image noise's may reject the
    board (it was never found)."""
    from vsvision.files.target import parse_target

    pts = [[x, y, 0.0] for y in (-0.04, 0.04) for x in (-0.06, -0.02, 0.02, 0.06)]
    pts[3] = [0.07, 0.0, 0.0]
    doc = {"name": "board", "polarity": "bright",
           "points": [{"id": i, "xyz_m": p, "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.003,
                       "kind": "emitter"} for i, p in enumerate(pts)]}
    board = parse_target(doc, "board")
    rng = np.random.default_rng(4)
    for dist in (0.6, 0.9, 1.2):
        for x in (-0.1, 0.0, 0.1):
            pose = invert_pose(look_at(np.array([x, -0.02, -dist]), np.array([0.7 * x, 0, 0]),
                                       np.array([0.1, 1.0, 0.0])))
            uv, _ = board.image(pose, cam384)
            uv = uv + rng.normal(0.0, 0.05, uv.shape)
            area = np.pi * (0.003 * 450 / dist) ** 2
            acq = acquire_planar(_cands(uv, area=area, contrast=230.0, bg=20.0), board, cam384)
            assert acq.status == "found", (dist, x, acq.reason)
            assert (acq.cand_of == np.arange(8)).all()


def test_labellings_a_rotation_relates_share_one_pose_check(plate, cam384, monkeypatch):
    """A square plate's four labellings of one set of blobs are the same pose turned: one pose
    check (SQPnP) for all four, and the same acquisition as checking each."""
    calls = []
    real = _acq._pose_check

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    pose = invert_pose(look_at(np.array([0.02, -0.01, -0.55]), np.zeros(3),
                               np.array([0.05, 1.0, 0.0])))
    uv, _ = plate.image(pose, cam384)
    c = _cands(uv, area=np.pi * (0.008 * 450 / 0.55) ** 2)
    monkeypatch.setattr(_acq, "_pose_check", counting)
    acq = acquire_planar(c, plate, cam384)
    assert acq.status == "found" and (acq.cand_of == np.arange(4)).all()
    assert len(calls) == 1
    monkeypatch.setattr(type(plate), "plane_rotations", lambda self, tol_m=1e-6: [np.arange(4)])
    calls.clear()
    again = acquire_planar(c, plate, cam384)
    assert len(calls) == 4 and (again.cand_of == acq.cand_of).all()
    assert again.score == pytest.approx(acq.score, abs=1e-9)


def test_a_plate_of_dots_of_different_sizes_is_found(cam384):
    """Dots of 12, 8, 6 and 4 mm on one plate (an orientation mark among them): their areas
    are compared as at one size, each against its own radius (never found before: a 9:1
    spread of areas looked like clutter)."""
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource

    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    for pt, r in zip(doc["points"], (0.012, 0.008, 0.006, 0.004), strict=True):
        pt["radius_m"] = r
    target = parse_target(doc, "sizes")
    pose = invert_pose(look_at(np.array([0.03, -0.02, -0.55]), np.zeros(3),
                               np.array([0.05, 1.0, 0.0])))
    img, uv, _ = render_planar_scene(cam384, target, pose, np.random.default_rng(1),
                                     lab_wall(np.random.default_rng(2)), big_disc_m=None)
    for cam in (None, cam384):
        acq = acquire_planar(find_candidates(img, "bright"), target, cam, image=img)
        assert acq.status == "found"
        c = find_candidates(img, "bright")
        assert c.uv[acq.cand_of] == pytest.approx(uv, abs=0.3)


def test_a_target_on_a_line_says_to_seed_it():
    """Four dots on a line: no homography, nothing to acquire them by — the reason says so
    (it said no arrangement looked like the target)."""
    from vsvision.files.target import parse_target

    line = parse_target({"name": "bar", "points": [
        {"id": i, "xyz_m": [x, 0.0, 0.0], "normals": [[0.0, 0.0, -1.0]]}
        for i, x in enumerate((-0.06, -0.02, 0.02, 0.06))]}, "bar")
    acq = acquire_planar(_cands([[100.0 + 40 * i, 120.0] for i in range(4)]), line)
    assert acq.status == "none" and "lie on a line" in acq.reason and "--init" in acq.reason


def test_three_of_four_points_on_a_line_say_to_seed_them():
    """Four points, three of them on a line (a bar with a dot beside it): no four-point
    homography is defined — the reason says so, not a singular matrix's traceback."""
    from vsvision.files.target import parse_target

    bar = parse_target({"name": "bar", "points": [
        {"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]]}
        for i, (x, y) in enumerate(((-0.06, 0.0), (-0.02, 0.0), (0.02, 0.0), (0.0, 0.05)))]},
        "bar")
    uv = [[100.0, 120.0], [140.0, 120.0], [180.0, 120.0], [160.0, 170.0]]
    acq = acquire_planar(_cands(uv), bar)
    assert acq.status == "none" and "three of four" in acq.reason


@pytest.mark.parametrize("shape, k", [((4000, 4), 60), ((800, 12), 9), ((500, 4), 3),
                                      ((1, 4), 5), ((300, 3), 2 ** 21)])
def test_unique_rows_are_numpys(shape, k):
    """Distinct rows in lexicographic order, whether they fit one key (few indices) or not
    (many points, or indices too large)."""
    h = np.random.default_rng(k).integers(0, k, shape)
    got = _acq._unique_rows(h)
    want = np.unique(h, axis=0)
    assert got.shape == want.shape and (got == want).all()



def test_a_lamp_alike_off_the_led_board_is_no_led_of_it(cam384):
    """Four LEDs on a dark board, one of them hidden, and a lamp alike on the wall below the
    board: LEDs alike fit any quadrilateral, but between the lamp and the LEDs lies the wall,
    not the plain board."""
    from vsvision.files.target import parse_target
    from vsvision.vision.synthetic import draw_spots

    doc = {"name": "led board", "polarity": "bright",
           "body": {"kind": "plate", "size_m": [0.135, 0.135, 0.005], "albedo": 0.05},
           "points": [{"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]],
                       "radius_m": 0.004, "kind": "emitter"}
                      for i, (x, y) in enumerate([(-0.05, -0.05), (0.05, -0.05),
                                                  (0.05, 0.05), (-0.05, 0.05)])]}
    board = parse_target(doc, "board")
    yy, xx = np.mgrid[0:768, 0:1536]
    wall = (110 + 40 * np.sin(xx / 37.0) * np.sin(yy / 53.0)).astype(np.float32)
    pose = invert_pose(look_at(np.array([0.0, 0.0, -0.55]), np.array([0.02, 0.0, 0.0]),
                               np.array([0.05, 1.0, 0.0])))
    img, uv, vis = render_planar_scene(cam384, board, pose, np.random.default_rng(5), wall)
    assert vis.all()
    r_px = 0.004 * cam384.fx / 0.55
    lamp_cam = np.array([-0.05, 0.1, 0.0]) @ pose[:3, :3].T + pose[:3, 3]    # below the board
    lamp = cam384.project(lamp_cam[None])[0]
    out = img.astype(np.float64)
    for centre, radius, level in ((uv[3], r_px + 2.0, 15.0), (lamp, r_px, 230.0)):
        cover = draw_spots(img.shape, centre[None], radius, 1.0, 0.0, dtype=np.float64)
        out = out * (1.0 - cover) + level * cover          # LED 3 hidden; the lamp lit
    img = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    c = find_candidates(img, "bright")
    assert len(c) == 4                                  # three LEDs and the lamp
    at = int(np.argmin(np.hypot(*(c.uv - lamp).T)))
    assert np.hypot(*(c.uv[at] - lamp)) < 0.5
    # without the image, the lamp is taken for an LED of the board
    acq = acquire_planar(c, board)
    assert acq.status == "found" and at in acq.cand_of
    assert acquire_planar(c, board, image=img).status == "none"
