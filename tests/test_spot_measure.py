"""The window measurement of one spot near each prediction (:mod:`vsvision.vision.spot_measure`)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.vision import _kernels_skirt as _ks
from vsvision.vision.spot_measure import measure_at
from vsvision.vision.synthetic import draw_spots


def test_a_dot_beside_a_bright_edge_is_measured_on_its_own_surround(rng):
    """A dot 3 px from an over-exposed edge: the window's own background and threshold."""
    errs = []
    for _ in range(20):
        c = np.array([100.0, 60.0]) + rng.uniform(-0.5, 0.5, 2)
        img = draw_spots((120, 200), [c], 6.0, 200.0, 15.0, 1.0, rng).astype(np.float32)
        img[:, int(c[0]) + 9:] = 255.0
        m = measure_at(img, [c + [1.5, -1.5]], np.array([[14, 14]]), "bright", 5.0, 20.0, 1.0)
        errs.append(m["uv"][0] - c)
        assert m["background"][0] == pytest.approx(15.0, abs=3)
        assert m["other"][0]                   # the edge is another region in the window
    assert np.sqrt(np.mean(np.square(errs))) < 0.03


def test_the_point_s_own_contrast_picks_the_nearest_spot_not_the_brightest(rng):
    img = draw_spots((80, 120), [[40.0, 40.0]], 4.0, 100.0, 0.0, 1.0, rng)
    img = np.maximum(img, draw_spots((80, 120), [[55.0, 40.0]], 4.0, 250.0, 0.0))
    args = (img, [[42.0, 40.0]], np.array([[20, 12]]), "bright", 12.0, 20.0, 1.0)
    assert measure_at(*args, ref_contrast=np.array([100.0]))["uv"][0] == pytest.approx(
        [40.0, 40.0], abs=0.05)
    # without it, half the brightest contrast in reach decides
    assert measure_at(*args)["uv"][0] == pytest.approx([55.0, 40.0], abs=0.05)


def test_a_point_in_a_shadow_is_measured_down_to_a_quarter_of_its_contrast(rng):
    """A dot whose light dims to 45 % of its reference contrast (a shadow falls on it) is
    still seeded and measured (it was not: the seed level was half the reference); below a
    quarter of it, it is no spot."""
    c = np.array([40.3, 39.6])
    for level, found in ((90.0, True), (40.0, False)):
        img = draw_spots((80, 80), [c], 6.0, level, 10.0, 1.0, rng)
        m = measure_at(img, [c + [3.0, -2.0]], np.array([[16, 16]]), "bright", 8.0, 20.0, 1.0,
                       ref_contrast=np.array([200.0]))
        assert np.isfinite(m["uv"][0, 0]) == found
        if found:
            assert m["uv"][0] == pytest.approx(c, abs=0.05)


def test_dark_points_and_saturation(rng):
    img = 220 - draw_spots((60, 60), [[30.0, 30.0]], 5.0, 220.0, 0.0, 0.0)
    m = measure_at(img.astype(np.uint8), [[31.0, 29.0]], np.array([[12, 12]]), "dark", 4.0)
    assert m["uv"][0] == pytest.approx([30.0, 30.0], abs=0.02) and m["saturated"][0]


def test_a_large_measurement_in_two_threads_is_the_one_thread_one(rng, monkeypatch):
    """Many spots (a whole image's candidates) are measured half in a second thread: the same
    numbers as one call, in order, also in a forked process (which has not the thread)."""
    import multiprocessing

    import vsvision.vision.spot_measure as pts

    uv = np.c_[rng.uniform(10, 390, 60), rng.uniform(10, 290, 60)]
    img = draw_spots((300, 400), uv, 3.0, 180.0, 20.0, 2.0, rng)
    args = (img, uv + rng.uniform(-1, 1, uv.shape), np.full((60, 2), 7), "bright", 4.0, 20.0,
            2.0)
    monkeypatch.setattr(pts, "PARALLEL_MIN", 10 ** 9)
    one = measure_at(*args)
    monkeypatch.setattr(pts, "PARALLEL_MIN", 8)
    monkeypatch.setattr(pts._ts, "SPLIT", pts._ts.ThreadSplit())    # (split, whatever before)
    two = measure_at(*args)
    assert np.isfinite(one["uv"][:, 0]).sum() >= 50
    for k in one:
        np.testing.assert_array_equal(one[k], two[k])
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        forked = pool.apply(_measure_uv, args)
    np.testing.assert_array_equal(forked, one["uv"])


def _measure_uv(*args):
    import vsvision.vision.spot_measure as pts

    pts.PARALLEL_MIN = 8
    pts._ts.SPLIT = pts._ts.ThreadSplit()
    return measure_at(*args)["uv"]


def _lit_disc(rng, c, grad, blur_px=0.0):
    """A white disc of 7 px radius on a dark plate, both lit by light growing by ``grad`` (2,)
    per pixel across the image (vignetting, a lamp to one side), optionally defocused."""
    import cv2

    img = draw_spots((80, 80), [c], 7.0, 180.0, 20.0, 0.0).astype(np.float64)
    if blur_px:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    yy, xx = np.mgrid[0:80, 0:80]
    img *= 1.0 + grad[0] * (xx - 40) + grad[1] * (yy - 40)
    return np.clip(img + rng.normal(0, 1.0, img.shape), 0, 255).astype(np.uint8)


def test_a_lit_plateau_s_light_gradient_does_not_pull_its_centre(rng):
    """A dot's plateau lit 1 % brighter per pixel to one side: its intensity centroid leaned
    0.11 px that way (R²/4 times the gradient); the coverage over the plateau's plane does
    not. A defocused dot (no plateau: its dome is no light gradient) keeps its intensity
    centroid, unbiased without a gradient."""
    errs, blurred = [], []
    for _ in range(12):
        c = np.array([40.0, 40.0]) + rng.uniform(-0.5, 0.5, 2)
        th = rng.uniform(0, 2 * np.pi)
        g = 0.01 * np.array([np.cos(th), np.sin(th)])
        m = measure_at(_lit_disc(rng, c, g), [c + 1.0], np.array([[16, 16]]), "bright", 5.0,
                       20.0, 1.0)
        errs.append(m["uv"][0] - c)
        m = measure_at(_lit_disc(rng, c, np.zeros(2), 2.0), [c + 1.0], np.array([[16, 16]]),
                       "bright", 5.0, 20.0, 1.0)
        blurred.append(m["uv"][0] - c)
    assert np.sqrt(np.mean(np.square(errs))) < 0.03             # 0.109 px before, now 0.014
    assert np.sqrt(np.mean(np.square(blurred))) < 0.03          # 0.022 px, as before


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31), gw=st.integers(3, 62), gh=st.integers(3, 40),
       other=st.booleans(), sigma=st.sampled_from([0.0, 1.0, 4.0]))
def test_the_skirt_grown_on_bit_masks_is_the_pixel_by_pixel_one(seed, gw, gh, other, sigma):
    """Any region (mark 1) and other regions (mark 3) in a box: the same two rings."""
    rng = np.random.default_rng(seed)
    img = 40.0 + rng.integers(0, 30, (gh + 4, gw + 4))    # (ties: the rule's ≥)
    mark = np.zeros((gh + 4, gw + 4), np.int8)
    box = mark[2:2 + gh, 2:2 + gw]
    box[rng.random((gh, gw)) < rng.uniform(0.05, 0.4)] = 1
    if other:
        box[(rng.random((gh, gw)) < rng.uniform(0.05, 0.3)) & (box == 0)] = 3
    rows = np.zeros((2 * gh, 2), np.int64)
    for r in range(gh):
        rows[r, 0] = sum(1 << j for j in np.flatnonzero(box[r] == 1))
        rows[r, 1] = sum(1 << j for j in np.flatnonzero(box[r] == 3))
    floor, rise = 4.0 * sigma, 2.0 * sigma + 1.0
    for sign, bg in ((1.0, 40.0), (-1.0, -70.0)):          # (signed levels: bg + 0..30)
        want = mark.copy()
        _ks.skirt_raster(img, want, 2, 2 + gw, 2, 2 + gh, 1, 1, sign, bg, floor, rise, other)
        got = rows.copy()
        _ks.skirt_bits(img, got, 2, 2 + gw, 2, 2 + gh, 1, 1, sign, bg, floor, rise, other)
        ring = got[gh:, 0] | got[gh:, 1]
        bits = np.array([[(int(v) >> j) & 1 for j in range(gw)] for v in ring], bool)
        assert np.array_equal(bits, want[2:2 + gh, 2:2 + gw] == 2)
        assert not (got[gh:, 0] & got[gh:, 1]).any()          # (the rings are apart)
