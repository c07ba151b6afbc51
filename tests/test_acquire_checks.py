import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.vision.acquire_checks import outshining, outshone, rim_order, scene_level
from vsvision.vision.candidates import Candidates


def _cands(uv, area, contrast):
    n = len(uv)
    return Candidates(np.asarray(uv, float), np.asarray(area, float), np.full(n, 200.0),
                      np.asarray(contrast, float), np.ones(n), np.full(n, 20.0),
                      np.zeros(n, bool), np.zeros(n, bool))


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 7), st.integers(3, 7), st.floats(-3.0, 3.0))
def test_the_rim_of_a_grid_is_its_border_in_turning_order(nx, ny, turn):
    """A grid's rim is its border's points (2 nx + 2 ny - 4 of them), inner ones left out, in
    angular order about the centre, whatever the grid's orientation."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    q = np.stack([i.ravel(), j.ravel()], 1) * 0.03
    c, s = np.cos(turn), np.sin(turn)
    q = (q - q.mean(axis=0)) @ np.array([[c, -s], [s, c]]).T
    order = np.argsort(np.arctan2(q[:, 1], q[:, 0]))
    rim = rim_order(q, order)
    border = (i.ravel() % (nx - 1) == 0) | (j.ravel() % (ny - 1) == 0)
    assert sorted(rim.tolist()) == sorted(np.flatnonzero(border).tolist())
    angles = np.arctan2(q[rim, 1], q[rim, 0])
    assert (np.diff(angles) > 0).all()


def test_a_faint_set_is_outshone_by_many_bright_blobs_alike():
    faint = [[10, 10], [20, 10], [20, 20], [10, 20]]
    bright = [[100, 100], [180, 100], [180, 180], [100, 180]]
    c = _cands(faint + bright, [6, 6, 7, 6, 150, 160, 140, 170], [30, 28, 32, 31, 200, 210,
                                                                   190, 205])
    assert outshone(c, np.arange(4), np.ones(4))                 # the specks: outshone
    assert not outshone(c, np.arange(4, 8), np.ones(4))          # the dots: not
    # two bright blobs (a lamp, a label) are too few to be the target: not outshone
    c2 = _cands(faint + bright[:2], [6, 6, 7, 6, 150, 160], [30, 28, 32, 31, 200, 210])
    assert not outshone(c2, np.arange(4), np.ones(4))
    # bright blobs unlike each other (areas 20x apart) are no second view of the target
    c3 = _cands(faint + bright, [6, 6, 7, 6, 10, 400, 40, 3000], [30, 28, 32, 31, 200, 210,
                                                                  190, 205])
    assert not outshone(c3, np.arange(4), np.ones(4))


def test_specks_are_outshone_by_three_dots_far_larger_and_as_bright():
    """Four specks of a poster's print (8-40 px²) fit a small plate; three of the plate's dots
    in view (the fourth cut by the image's edge), 4x larger or more and at least as
    contrasted: the specks are outshone. Dots larger but fainter, or only two, do not."""
    specks = [[40, 256], [69, 257], [83, 276], [41, 280]]
    dots = [[100, 89], [228, 87], [101, 175]]
    c = _cands(specks + dots, [30, 8, 39, 16, 128, 127, 195], [160, 128, 122, 155, 211, 197,
                                                                209])
    assert outshone(c, np.arange(4), np.ones(4))
    faint = _cands(specks + dots, [30, 8, 39, 16, 128, 127, 195], [160, 128, 122, 155, 90,
                                                                    95, 100])
    assert not outshone(faint, np.arange(4), np.ones(4))
    two = _cands(specks + dots[:2], [30, 8, 39, 16, 128, 127], [160, 128, 122, 155, 211, 197])
    assert not outshone(two, np.arange(4), np.ones(4))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.5), st.integers(40, 700))
def test_emitters_outshine_most_of_the_scene_or_nearly_its_brightest(seed, lit, width):
    """The level an emitter's blob must reach: the scene's 90th percentile, or 0.8 of its
    brightest areas (the 99.9th percentile) where something brighter (a clipped window, a
    fraction ``lit`` of the image) covers more than a tenth of it; blobs below it are left
    out, the others kept in their order."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 150, (300, width)).astype(np.uint8)
    img[:, : int(lit * width)] = 255
    level = scene_level(img)
    step = max(1, int(np.sqrt(img.size / 20000)))
    p90, p999 = np.quantile(img[::step, ::step], [0.9, 0.999], method="lower")
    assert level == min(float(p90), 0.8 * float(p999))
    assert level < 255
    peaks = np.array([level + 1, level - 1, level, 255.0])
    c = Candidates(np.zeros((4, 2)), np.ones(4), peaks, np.ones(4), np.ones(4), np.zeros(4),
                   np.zeros(4, bool), np.zeros(4, bool))
    assert outshining(c, img).peak.tolist() == [level + 1, level, 255.0]
    memo = {}                           # (an image's searches share its level, and say why)
    assert outshining(c, img, memo).peak.tolist() == [level + 1, level, 255.0]
    assert memo["scene_level"] == level and "1 blobs dimmer" in memo["dimmer"]
