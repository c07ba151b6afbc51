"""The further looks of a whole-field search: their order, and the perspective's looser match
held to sets large in the image."""

import numpy as np

from vsvision.vision.acquire import AcquireParams, Acquisition
from vsvision.vision.candidates import CandidateParams, Candidates
from vsvision.vision.search_looks import (
    BIG_TOPHAT_PX,
    DOWNSCALES,
    PERSPECTIVE_MATCH_FRACTION,
    STEEP_MATCH_FRACTION,
    further_looks,
    perspective_view_checked,
)


def test_the_looks_come_in_order_the_wide_ones_last():
    looks, n_usual = further_looks(CandidateParams(), AcquireParams())
    assert looks[0] == (CandidateParams(split=True), None)               # the cut regions
    assert looks[1][0] is None and looks[1][1].match_fraction == STEEP_MATCH_FRACTION
    assert looks[2][0].split and looks[2][1].match_fraction == PERSPECTIVE_MATCH_FRACTION
    assert [lk[0].tophat_px for lk in looks[3:5]] == [BIG_TOPHAT_PX] * 2
    assert n_usual == 5
    wide = looks[n_usual::2]
    assert [lk[0].downscale for lk in wide] == list(DOWNSCALES)
    assert all(lk[0] is None and lk[1].match_fraction == PERSPECTIVE_MATCH_FRACTION
               for lk in looks[n_usual + 1::2])
    # settings that already are what a look would make skip it
    looks2, n2 = further_looks(CandidateParams(split=True),
                               AcquireParams(match_fraction=STEEP_MATCH_FRACTION))
    assert n2 == 3 and looks2[0][1].match_fraction == PERSPECTIVE_MATCH_FRACTION


def _cands(uv):
    uv = np.asarray(uv, float)
    k = len(uv)
    z = np.ones(k)
    return Candidates(uv, 20 * z, 200 * z, 150 * z, z, 30 * z, np.zeros(k, bool),
                      np.zeros(k, bool))


def test_a_set_small_in_the_image_is_no_view_in_perspective():
    """Found with the perspective's looser match, a set spanning 42 px of a 384 px image is
    none; spanning 170 px, it stands; found with the usual match, it stands however small."""
    small = _cands([[60, 230], [90, 231], [93, 259], [61, 262]])
    large = _cands([[60, 100], [200, 110], [210, 190], [70, 200]])
    found = Acquisition("found", np.arange(4), 0.1, "", 1)
    persp = AcquireParams(match_fraction=PERSPECTIVE_MATCH_FRACTION, max_area_ratio=5.0)
    out = perspective_view_checked(found, small, persp, (288, 384))
    assert out.status == "none" and (out.cand_of == -1).all()
    assert perspective_view_checked(found, large, persp, (288, 384)).status == "found"
    assert perspective_view_checked(found, small, None, (288, 384)).status == "found"
    assert perspective_view_checked(found, small, AcquireParams(), (288, 384)).status == "found"


def test_a_view_in_perspective_has_its_near_dots_larger(plate):
    """Four blobs where a plate seen in strong perspective puts its dots, 200 px across: with
    areas as the view's local scale makes them (the near ones 4x the far ones) the set
    stands; with the same areas swapped (far dots large: clutter) it is none."""
    from vsvision.vision.acquire_target import _consts

    q = _consts(plate).q
    h = np.array([[1500.0, 0.0, 190.0], [0.0, 1500.0, 140.0], [4.0, 0.0, 1.0]])
    w = q @ h[2, :2] + h[2, 2]
    uv = (np.c_[q, np.ones(4)] @ h[:2].T) / w[:, None]
    scale = abs(np.linalg.det(h)) / np.abs(w) ** 3
    area = 60.0 * scale / scale.min()
    assert area.max() / area.min() > 3.0
    found = Acquisition("found", np.arange(4), 0.1, "", 1)
    persp = AcquireParams(match_fraction=PERSPECTIVE_MATCH_FRACTION, max_area_ratio=5.0)

    def cands(a):
        c = _cands(uv)
        c.area = np.asarray(a, float)
        return c

    assert np.ptp(uv, axis=0).max() > 100
    assert perspective_view_checked(found, cands(area), persp, (288, 384), plate).status == "found"
    swapped = np.sort(area)[::-1][np.argsort(np.argsort(area))]     # largest where smallest
    out = perspective_view_checked(found, cands(swapped), persp, (288, 384), plate)
    assert out.status == "none" and "perspective" in out.reason
