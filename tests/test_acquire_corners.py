import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.files.target import parse_target
from vsvision.vision import _kernels_corners as _kc
from vsvision.vision.acquire import AcquireParams, _consts
from vsvision.vision.acquire_corners import _corners, _largest_first, corner_hypotheses
from vsvision.vision.candidates import Candidates


def _grid():
    return parse_target({"name": "grid", "polarity": "dark",
                         "body": {"kind": "plate", "size_m": [0.2, 0.2, 0.001]},
                         "points": [{"id": 6 * j + i, "xyz_m": [(i - 2.5) * 0.03,
                                                                (j - 2.5) * 0.03, 0.0],
                                     "normals": [[0.0, 0.0, -1.0]], "kind": "painted"}
                                    for j in range(6) for i in range(6)]}, "grid")


def test_a_grids_corners_are_its_four_extreme_points():
    grid = _grid()
    corners = grid.ids[_corners(grid)]
    assert sorted(corners.tolist()) == [0, 5, 30, 35]


def test_the_corners_homography_places_a_grid_seen_in_perspective():
    """Candidates: the grid's 36 dots under a strong homography and a dozen clutter specks;
    a similarity of two corners misses the inner dots by more than a spacing, the corners'
    homography places every one on its own dot, never on clutter."""
    grid = _grid()
    q = _consts(grid).q
    src = q[_corners(grid)].astype(np.float32)
    dst = np.array([[150, 100], [500, 60], [540, 430], [130, 380]], np.float32)
    h = cv2.getPerspectiveTransform(src, dst)
    w = np.c_[q, np.ones(len(q))] @ h.T
    uv = w[:, :2] / w[:, 2:]
    rng = np.random.default_rng(0)
    clutter = rng.uniform([0, 0], [640, 480], (30, 2))
    clutter = clutter[np.hypot(*(clutter[:, None] - uv[None]).transpose(2, 0, 1)).min(axis=1)
                      > 15]
    allc = np.r_[uv, clutter]
    n = len(allc)
    area = np.r_[np.full(36, 300.0), np.full(n - 36, 40.0)]      # (the clutter: specks)
    c = Candidates(allc, area, np.full(n, 40.0), np.full(n, 150.0), np.ones(n),
                   np.full(n, 200.0), np.zeros(n, bool), np.zeros(n, bool))
    hyps = corner_hypotheses(c, grid, AcquireParams(match_fraction=0.6, max_area_ratio=5.0))
    truth = np.arange(36)
    rotations = [np.asarray(p) for p in grid.plane_rotations()]
    # the four labellings of the square grid, each placing every dot on one of the dots
    assert len(hyps) >= 1
    assert any(any((h[p] == truth).all() for p in rotations) or (h == truth).all()
               for h in hyps)
    assert all((h < 36).all() for h in hyps)                      # never a clutter blob


def _inside_reference(uv, quads, alike, margin_px):
    """Each candidate's signed distances to a quadrilateral's four edge lines, all at once."""
    a = uv[quads]
    b = np.roll(a, -1, axis=1)
    e = b - a
    length = np.maximum(np.hypot(e[..., 0], e[..., 1]), 1e-9)
    rel = uv[None, None, :, :] - a[:, :, None, :]
    cross = (e[..., 0, None] * rel[..., 1] - e[..., 1, None] * rel[..., 0]) / length[..., None]
    orient = np.sign(np.sum(a[..., 0] * b[..., 1] - b[..., 0] * a[..., 1], axis=1))
    inside = (cross * orient[:, None, None] >= -margin_px).all(axis=1) & alike
    return inside.sum(axis=1) - 4


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 2.0, 10.0]))
def test_the_inside_counts_are_the_edge_half_planes(seed, margin):
    """Candidates inside a convex quadrilateral (either turn) or within the margin of its
    edges' lines, among those alike its corners, its corners not counted."""
    rng = np.random.default_rng(seed)
    uv = rng.uniform(0, 200, (40, 2))
    quads = np.array([rng.choice(40, 4, replace=False) for _ in range(30)])
    # convex, in polygon order: the four sorted by angle about their centre, some reversed
    for q in quads:
        c = uv[q].mean(axis=0)
        q[:] = q[np.argsort(np.arctan2(*(uv[q] - c).T[::-1]))]
        if rng.random() < 0.5:
            q[:] = q[::-1]
    alike = rng.random((30, 40)) < 0.8
    alike[np.arange(30)[:, None], quads] = True
    got = _kc.inside_counts(uv[:, 0].copy(), uv[:, 1].copy(), quads, alike, margin)
    assert got.tolist() == _inside_reference(uv, quads, alike, margin).tolist()


def test_homography_places_each_point_on_its_own_nearest_candidate():
    """A homography placing the points on candidates takes them; one placing two points
    nearest the same candidate, or one beyond its tolerance, or behind the camera, does
    not."""
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
    h = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]])
    uv = np.r_[q * 100 + [50, 40], [[300.0, 300.0]]]
    uv[4] += 3.0                                   # within 0.3 of its 70.7 px spacing
    far = uv.copy()
    far[4] = [150.0, 150.0]                        # the middle point's candidate gone
    shrunk = h.copy()
    shrunk[:2, :2] *= 0.02                         # every point nearest one candidate
    behind = h.copy()
    behind[2] = [0.0, 0.0, -1.0]
    hs = np.stack([h, shrunk, behind])
    near, ok = _kc.homography_places(q, hs, uv[:, 0].copy(), uv[:, 1].copy(), 0.3)
    assert ok.tolist() == [True, False, False]
    assert near[0].tolist() == [0, 1, 2, 3, 4]
    _, ok = _kc.homography_places(q, h[None], far[:, 0].copy(), far[:, 1].copy(), 0.3)
    assert not ok[0]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 50), st.integers(0, 300))
def test_largest_first_is_a_prefix_of_the_stable_sort(seed, k, m):
    """The k largest areas first (ties included, in index order): a prefix of the stable
    sort from the largest down, at least k long (or all)."""
    area = np.random.default_rng(seed).integers(0, 20, m).astype(float)   # many ties
    full = np.argsort(-area, kind="stable")
    got = _largest_first(area, k)
    assert len(got) >= min(k, m)
    assert got.tolist() == full[:len(got)].tolist()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_candidates_alike_the_corners_are_within_both_ratios_of_every_corner(seed):
    """A candidate is alike a quadrilateral's corners when its area is within the area ratio
    of every corner's (over its weight) and its appearance within the appearance ratio."""
    rng = np.random.default_rng(seed)
    area, app = rng.uniform(10, 200, 30), rng.uniform(20, 250, 30)
    quads = np.array([rng.choice(30, 4, replace=False) for _ in range(25)])
    w = rng.uniform(0.5, 2.0, 4)
    qa, qp = area[quads] / w, app[quads]
    want = (area[None] * 3.0 >= qa.max(axis=1)[:, None]) & \
        (area[None] <= 3.0 * qa.min(axis=1)[:, None]) & \
        (app[None] * 1.5 >= qp.max(axis=1)[:, None]) & (app[None] <= 1.5 * qp.min(axis=1)[:, None])
    counts, mask = _kc.corner_alike(quads, area, app, w, 3.0, 1.5, True)
    assert mask.tolist() == want.tolist() and counts.tolist() == want.sum(axis=1).tolist()
    assert _kc.corner_alike(quads, area, app, w, 3.0, 1.5, False)[1].shape == (0, 30)
