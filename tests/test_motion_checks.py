import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.geometry import plane_image
from vsvision.vision.motion_checks import CONFIRM_STILL_FRACTION, drifting, fixed_spots, plane_map


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=4, max_size=8),
       st.tuples(st.floats(-50, 50), st.floats(-50, 50)))
def test_drifting_flags_at_most_one_point_and_ignores_a_common_motion(steps, common):
    """At most one point drifts, the one departing most from the median step; adding the
    same motion to every point changes nothing."""
    s = np.array(steps)
    out = drifting(s)
    assert out.sum() <= 1
    dep = np.hypot(*(s - np.median(s, axis=0)).T)
    if out.any():
        assert dep[out][0] == dep.max() and dep.max() > 0.4
    np.testing.assert_array_equal(drifting(s + np.array(common)), out)


def test_drifting_tells_one_point_from_two():
    base = np.zeros((5, 2))
    one = base.copy()
    one[3] = [0.6, 0.0]
    assert drifting(one).tolist() == [False, False, False, True, False]
    two = one.copy()
    two[1] = [0.0, 0.5]
    assert not drifting(two).any()                     # which one? none is dropped
    assert not drifting(base + [[0.3, 0.0]] * 5).any()
    assert not drifting(one[:3]).any()                 # fewer than four: no common motion


def test_a_search_places_lost_points_where_the_others_put_them_never_on_a_merged_blob():
    """Three points tracked, the fourth lost: a blob where the tracked ones' geometry puts it
    stands, one a spacing off does not, nor one cut by the image's edge; and a point just
    lost (its track coasting) may not be put on a blob 1.5 times its area."""
    from vsvision.files.target import parse_target
    from vsvision.vision.candidates import Candidates
    from vsvision.vision.motion_checks import places_lost_points
    from vsvision.vision.points import PointTracker

    sq = [[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]]
    target = parse_target({"name": "sq", "polarity": "bright", "points": [
        {"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]]}
        for i, (x, y) in enumerate(sq)]}, "sq")
    uv = np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [np.nan, np.nan]])
    tracker = PointTracker(target)

    def cands(p3, area3=30.0, clipped=False):
        pts = np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], p3])
        z = np.zeros(4)
        return Candidates(pts, np.array([30.0, 30.0, 30.0, area3]), z + 200, z + 150, z + 1,
                          z + 20, np.zeros(4, bool), np.array([False] * 3 + [clipped]))

    cand_of = np.arange(4)
    assert places_lost_points(tracker, cands([101.0, 199.0]), cand_of, uv)
    assert not places_lost_points(tracker, cands([100.0, 260.0]), cand_of, uv)
    assert not places_lost_points(tracker, cands([101.0, 199.0], clipped=True), cand_of, uv)
    tracker.uv = np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [100.5, 199.5]])
    tracker.ref_area = np.full(4, 30.0)               # the fourth coasting, 30 px² alone
    assert places_lost_points(tracker, cands([101.0, 199.0], 40.0), cand_of, uv)
    assert not places_lost_points(tracker, cands([101.0, 199.0], 50.0), cand_of, uv)


def test_a_point_that_did_not_move_with_the_others_is_told_apart():
    """Four points turned, scaled and moved together (and a little perspective): none moved
    apart; one of them left where it was (a lamp fixed in the image): moved apart; one 12 px
    off but moving (perspective): not; fewer than four in both images: never."""
    from vsvision.vision.motion_checks import moved_apart

    first = np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [100.0, 200.0]])
    z = 1.05 * np.exp(1j * np.radians(8.0))
    c = first.mean(axis=0)
    w = (first[:, 0] - c[0] + 1j * (first[:, 1] - c[1])) * z + complex(*c) + 14 - 9j
    now = np.c_[w.real, w.imag] + [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    assert not moved_apart(first, now)
    stuck = now.copy()
    stuck[3] = first[3]
    assert moved_apart(first, stuck)
    off = now.copy()
    off[1] += [0.0, 12.0]
    assert not moved_apart(first, off)
    stuck[0] = np.nan
    assert not moved_apart(first, stuck)


def test_over_many_images_a_still_dot_in_perspective_is_no_lamp():
    """A square plate turning 10 deg about its first dot while its far side shrinks by 10 %
    (tilting away: a homography; that dot stays put while the others move 16-33 px): it
    departs from the others' similarity by more than a tenth of their spread (a lamp, for the
    confirming images' check), from their affine map by less than a fifth (no lamp, for the
    check over many images). A spot fixed in the image while they move is one either way."""
    import cv2

    from vsvision.vision.motion_checks import stayed_put

    first = np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [100.0, 200.0]])
    far = np.array([[100.0, 100.0], [190.0, 105.0], [190.0, 195.0], [100.0, 200.0]])
    a = np.radians(10.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    h = cv2.getPerspectiveTransform(first.astype(np.float32),
                                    ((far - first[0]) @ rot.T + first[0]).astype(np.float32))
    now = cv2.perspectiveTransform(first[None], h)[0]
    assert stayed_put(first, now) == 0
    assert stayed_put(first, now, affine=True) is None
    lamp = first + [[0.0, 0.0], [25.0, -10.0], [25.0, -10.0], [25.0, -10.0]]
    assert stayed_put(first, lamp) == stayed_put(first, lamp, affine=True) == 0


@given(st.integers(0, 2 ** 32 - 1), st.integers(3, 8))
def test_three_points_affine_map_is_the_least_squares_one(seed, n):
    """The compiled three-point map (barycentric coordinates) gives the exact affine
    map :func:`vsvision.geometry.plane_image` solves for; NaN rows stay NaN; three points on
    a line give none."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.1, 0.1, (n, 2))
    uv = rng.uniform(0.0, 400.0, (n, 2))
    keep = np.zeros(n, bool)
    keep[rng.choice(n, 3, replace=False)] = True
    a, b = plane_image(q, uv, keep), plane_map(q, uv, keep)
    e1, e2 = np.diff(q[keep], axis=0)
    if abs(e1[0] * e2[1] - e1[1] * e2[0]) > 1e-6:
        assert b == pytest.approx(a, rel=1e-6, abs=1e-6)
    lost = ~keep
    q[np.flatnonzero(lost)[:1]] = np.nan
    out = plane_map(q, uv, keep)
    assert np.isnan(out[np.flatnonzero(lost)[:1]]).all() and np.isfinite(out[keep]).all()
    q[keep] = np.array([[0.0, 0.0], [0.01, 0.02], [0.03, 0.06]])
    assert plane_map(q, uv, keep) is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=4, max_size=8),
       st.lists(st.booleans(), min_size=8, max_size=8), st.integers(0, 7))
def test_fixed_spots_are_those_that_moved_far_less_than_the_median(steps, still, lost):
    """The points that stayed put (moved by less than a fraction of the median motion) and
    only those, lost points never; none when all are lost."""
    n = len(steps)
    rng = np.random.default_rng(n)
    first = rng.uniform(0, 300, (n, 2))
    step = np.array(steps) * np.where(np.array(still[:n]), 0.0, 1.0)[:, None]
    now = first + step
    now[lost % n] = np.nan
    got = fixed_spots(first, now)
    size = np.hypot(*(now - first).T)           # (as the positions give them: NaN lost)
    mid = np.nanmedian(size)
    assert got.tolist() == [i for i in range(n) if size[i] < CONFIRM_STILL_FRACTION * mid]
    assert (lost % n) not in got.tolist()
    assert fixed_spots(first, np.full_like(first, np.nan)).tolist() == []
