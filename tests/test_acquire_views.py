import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_acquire import _cands  # candidates of one appearance at given places

from vsvision.geometry import invert_pose, look_at
from vsvision.vision.acquire import acquire_planar
from vsvision.vision.acquire_views import acquire_partial, half_plane_subsets


@given(st.integers(5, 12), st.integers(0, 2**31 - 1))
def test_the_parts_a_line_cuts_off_are_each_on_one_side_of_a_line(n, seed):
    """Every part :func:`half_plane_subsets` gives is separated from the rest by a line (some
    direction orders all its points before the others'), of the sizes asked, and given once."""
    q = np.random.default_rng(seed).uniform(-1, 1, (n, 2))
    parts = half_plane_subsets(q, 4)
    assert len({tuple(p) for p in parts}) == len(parts) and parts
    th = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
    proj = q @ np.stack([np.cos(th), np.sin(th)])              # (N, directions)
    for p in parts:
        assert 4 <= len(p) < n
        rest = np.setdiff1d(np.arange(n), p)
        assert (proj[p].max(axis=0) < proj[rest].min(axis=0)).any()


def _board():
    from vsvision.files.target import parse_target

    pts = [[x, y, 0.0] for y in (-0.04, 0.04) for x in (-0.06, -0.02, 0.02, 0.06)]
    pts[3] = [0.07, 0.0, 0.0]
    return parse_target({"name": "board", "polarity": "bright", "points": [
        {"id": i, "xyz_m": p, "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.003,
         "kind": "emitter"} for i, p in enumerate(pts)]}, "board")


@pytest.mark.parametrize("cam_x", [0.1, -0.1])
def test_a_board_cut_by_the_image_border_is_found_by_its_part_in_view(cam384, rng, cam_x):
    """The 8-LED board seen with its left (or right) column beyond the image's edge, among
    clutter blobs: not found whole; its part in view is, each LED with its own id and the
    others -1 — and the same blobs moved to the image's middle (where the rest would show)
    are no view of it."""
    board = _board()
    pose = invert_pose(look_at(np.array([cam_x, 0.0, -0.35]), np.array([cam_x, 0, 0]),
                               np.array([0.0, 1.0, 0.0])))
    uv, _ = board.image(pose, cam384)
    inside = (uv[:, 0] > 3) & (uv[:, 0] < 380)
    assert 5 <= inside.sum() < 8
    clutter = rng.uniform([0, 0], [384, 288], (25, 2))
    blobs = np.vstack([uv[inside] + rng.normal(0, 0.05, (inside.sum(), 2)), clutter])
    area = np.pi * (0.003 * 450 / 0.35) ** 2
    c = _cands(blobs, area=area, contrast=230.0, bg=20.0)
    assert acquire_planar(c, board, cam384).status == "none"
    acq = acquire_partial(c, board, (288, 384), cam384)
    assert acq.status == "found", acq.reason
    want = np.where(inside, np.cumsum(inside) - 1, -1)
    assert (acq.cand_of == want).all()
    shift = np.array([192.0, 144.0]) - uv[inside].mean(axis=0)
    moved = _cands(np.vstack([uv[inside] + shift, clutter]), area=area, contrast=230.0,
                   bg=20.0)
    assert acquire_partial(moved, board, (288, 384), cam384).status != "found"
