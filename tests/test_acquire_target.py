import pytest

from vsvision.files.target import parse_target
from vsvision.vision.acquire import AcquireParams, _size_factor
from vsvision.vision.acquire_target import _basis, _consts, _median_radius


def _target(pts, kind="painted", radius=0.004):
    body = {"kind": "plate", "size_m": [0.3, 0.3, 0.005]}
    doc = {"name": "t", "polarity": "bright", "body": body,
           "points": [{"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]],
                       "radius_m": radius, "kind": kind} for i, (x, y) in enumerate(pts)]}
    return parse_target(doc, "t")


def test_the_basis_pair_is_the_two_farthest_points_and_constants_are_kept():
    t = _target([[0, 0], [0.1, 0], [0.1, 0.06], [0.0, 0.06], [0.05, 0.02]])
    a, b = _basis(t.plane_coords())
    assert {a, b} in ({0, 2}, {1, 3})
    k = _consts(t)
    assert k is _consts(t)                          # computed once, kept on the target
    assert not k.on_a_line
    assert sorted(k.others.tolist() + [k.a, k.b]) == list(range(5))
    rect = _consts(_target([[0, 0], [0.1, 0], [0.1, 0.06], [0.0, 0.06]]))
    assert rect.hull_q == pytest.approx(0.006)      # m², the points in turning order


def test_three_of_four_points_on_a_line_are_no_homography():
    assert _consts(_target([[0, 0], [0.05, 0], [0.1, 0], [0.0, 0.06]])).on_a_line


def test_emitters_are_held_to_their_radius_loosely_painted_marks_exactly():
    sq = [[0, 0], [0.1, 0], [0.1, 0.1], [0.0, 0.1]]
    p = AcquireParams()
    assert _size_factor(_target(sq, "emitter"), p) == p.emitter_size_factor > 1.0
    assert _size_factor(_target(sq, "painted"), p) == 1.0
    assert _size_factor(_target(sq, "emitter"), AcquireParams(emitter_size_factor=1.0)) == 1.0
    assert _median_radius(_target(sq, radius=0.003)) == pytest.approx(0.003)
