import cv2
import numpy as np

from vsvision.files.target import parse_target
from vsvision.vision.acquire import AcquireParams, _consts
from vsvision.vision.acquire_corners import _corners, corner_hypotheses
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
