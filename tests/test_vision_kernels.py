"""The compiled vision kernels against independent computations: OpenCV's connected
components, SciPy's assignment, numpy's order statistics and moment formulas."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.optimize import linear_sum_assignment

from vsvision.vision import _kernels as k
from vsvision.vision.detect import DetectorParams, auto_threshold, measure_windows
from vsvision.vision.label import assign


def _cv_boxes(mask: np.ndarray) -> list[tuple[int, ...]]:
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return sorted(tuple(int(v) for v in stats[i, :4]) for i in range(1, n))


@given(arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 90)),
              elements=st.sampled_from([0, 0, 0, 0, 10, 200, 255])),
       st.sampled_from([0.0, 5.0, 100.0, 254.5]))
def test_regions_are_opencvs_8_connected_components(img, t):
    """Runs crossing 32-pixel blocks, regions touching the border, single pixels, diagonal
    links: the same bounding boxes as cv2.connectedComponentsWithStats."""
    rowmax = img.max(axis=1)
    got = sorted(tuple(int(v) for v in b) for b in k.find_regions(img, t, rowmax))
    assert got == _cv_boxes(img > t)


def test_regions_on_a_wide_image_with_long_runs():
    img = np.zeros((5, 200), np.uint8)
    img[1, 30:170] = 90          # one run over five 32-pixel blocks
    img[2, 170] = 90             # diagonal neighbour of its end
    img[3, 64] = 90              # a lone pixel at a block start
    got = sorted(tuple(int(v) for v in b) for b in k.find_regions(img, 50.0, img.max(axis=1)))
    assert got == _cv_boxes(img > 50) == [(30, 1, 141, 2), (64, 3, 1, 1)]


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_regions_as_many_runs_as_a_row_holds(dtype):
    """Every other pixel above the threshold, in rows two apart: w // 2 separate regions per
    row (the most runs a row can hold), in each of the image types."""
    img = np.zeros((7, 301), dtype)
    img[[0, 3, 6], ::2] = 90
    got = sorted(tuple(int(v) for v in b) for b in k.find_regions(img, dtype(50), img.max(axis=1)))
    assert got == _cv_boxes(img > 50) and len(got) == 3 * 151


@given(st.lists(st.tuples(st.integers(0, 90), st.integers(0, 50), st.integers(1, 12),
                          st.integers(1, 12), st.integers(20, 250)), max_size=12),
       st.integers(0, 30))
def test_flat_regions_is_the_rule_it_states(boxes, med):
    """Filled rectangles over a flat level: the regions above it are flat exactly when each is
    spot-like by the candidates' rule and no two boxes are within a pixel's gap."""
    from vsvision.vision.candidates import CandidateParams

    img = np.full((64, 104), med, np.uint8)
    for x, y, w, h, v in boxes:
        img[y:y + h, x:x + w] = np.maximum(img[y:y + h, x:x + w], min(v + med, 255))
    p = CandidateParams()
    t = np.uint8(med + 10)
    got, flat = k.flat_regions(img, t, img.max(axis=1), float(med), p.min_area_px,
                               p.max_area_px, p.min_fill, p.min_contrast, p.max_candidates)
    ref = k.find_regions_area(img, t, img.max(axis=1))
    ref[:, 5] -= med
    assert np.array_equal(got, ref)
    x0, y0, x1, y1 = ref[:, 0], ref[:, 1], ref[:, 0] + ref[:, 2], ref[:, 1] + ref[:, 3]
    near = (x0[:, None] <= x1[None] + 1) & (x1[:, None] + 1 >= x0[None]) & \
        (y0[:, None] <= y1[None] + 1) & (y1[:, None] + 1 >= y0[None])
    np.fill_diagonal(near, False)
    area, bw, bh = ref[:, 4].astype(float), ref[:, 2], ref[:, 3]
    spot = (area >= p.min_area_px) & (area <= p.max_area_px) & (area >= p.min_fill * bw * bh) \
        & (np.maximum(bw, bh) <= 3 * np.minimum(bw, bh) + 2) & (ref[:, 5] >= p.min_contrast)
    assert flat == bool(spot.all() and not near.any())


@given(st.integers(0, 2 ** 32 - 1), st.integers(0, 8), st.integers(0, 8))
def test_tracks_continue_on_their_blobs_and_new_blobs_start_tracks(seed, m, n):
    """Tracks well apart, each moved by less than the gate or gone: a moved track keeps its
    id, a gone one ages (and ends after ``max_age``), a blob no track takes starts a track
    with the next id; ids stay unique."""
    from vsvision.vision._kernels_assign import continue_tracks

    rng = np.random.default_rng(seed)
    grid = rng.permutation(100)[: m + n]
    start = np.stack([grid % 10, grid // 10], 1) * 40.0 + 20.0
    uv, vel = start[:m], rng.normal(0, 1.0, (m, 2))
    ids, age = rng.permutation(50)[:m].astype(np.int64), rng.integers(0, 3, m)
    seen = rng.random(m) < 0.7
    cand = np.concatenate([uv[seen] + vel[seen] + rng.normal(0, 1.0, (seen.sum(), 2)),
                           start[m:]])
    order = rng.permutation(len(cand))
    cand = np.ascontiguousarray(cand[order])
    tid, uv2, vel2, ids2, age2, nxt = continue_tracks(uv, vel, ids, age, cand, 6.0, 16.0, 2, 50)
    src = np.concatenate([np.flatnonzero(seen), -1 - np.arange(n)])[order]
    for j, s_ in enumerate(src):
        assert tid[j] == (ids[s_] if s_ >= 0 else tid[j]) and (s_ >= 0 or tid[j] >= 50)
    assert len(set(tid.tolist())) == len(tid) and nxt == 50 + n
    kept = [i for i in range(m) if seen[i] or age[i] + 1 <= 2]
    assert ids2.tolist() == ids[kept].tolist() + sorted(t for t in tid.tolist() if t >= 50)
    assert (age2[: len(kept)] == np.where(seen, 0, age + 1)[kept]).all()
    assert (age2[len(kept):] == 0).all() and (vel2[len(kept):] == 0).all()
    blob = {s_: cand[j] for j, s_ in enumerate(src) if s_ >= 0}
    want = [blob[i] if seen[i] else uv[i] + vel[i] for i in kept]     # measured or predicted
    assert np.allclose(uv2[: len(kept)], np.reshape(want, (-1, 2)))


@given(st.integers(0, 9), st.integers(0, 12), st.integers(0, 2 ** 32 - 1),
       st.floats(0.5, 40.0))
def test_assignment_is_scipys_optimum(m, n, seed, gate):
    """Same number of pairs within the gate and the same total squared distance as SciPy's
    linear_sum_assignment on the gated costs; NaN rows and columns never assigned."""
    rng = np.random.default_rng(seed)
    pred, uv = rng.random((m, 2)) * 40, rng.random((n, 2)) * 40
    if m:
        pred[rng.integers(m)] = np.nan
    if n > 1:
        uv[rng.integers(n)] = np.nan
    got = assign(pred, uv, gate)
    assert got.shape == (m,)
    pairs = [(i, j) for i, j in enumerate(got) if j >= 0]
    assert len({j for _, j in pairs}) == len(pairs)
    d2 = ((pred[:, None] - uv[None]) ** 2).sum(axis=2)
    assert all(d2[i, j] <= gate ** 2 for i, j in pairs)
    big = 1e12
    cost = np.where(np.isfinite(d2) & (d2 <= gate ** 2), d2, big)
    if m and n:
        r, c = linear_sum_assignment(cost)
        ok = cost[r, c] < big
        assert len(pairs) == int(ok.sum())
        assert sum(d2[i, j] for i, j in pairs) == pytest.approx(cost[r, c][ok].sum(), abs=1e-9)
    else:
        assert not pairs


@given(arrays(np.uint8, st.tuples(st.integers(9, 60), st.integers(17, 300))))
def test_field_statistics_are_numpys_order_statistics(img):
    sub = img[::8, ::16].ravel()
    rows = img[4::16, :256].astype(np.int64)
    d = np.abs(np.diff(rows, axis=1)).ravel()
    rowmax, vmax, bg, mad = k.field_stats_u8(img)
    assert np.array_equal(rowmax, img.max(axis=1)) and vmax == img.max()
    assert bg == np.partition(sub, sub.size // 2)[sub.size // 2]
    assert mad == (np.partition(d, d.size // 2)[d.size // 2] if d.size else 0.0)
    # the other image types take numpy's path: same statistics
    for dt in (np.uint16, np.float32):
        assert auto_threshold(img.astype(dt), DetectorParams(min_contrast=0)) == \
            pytest.approx(auto_threshold(img, DetectorParams(min_contrast=0)))


def test_window_moments_are_the_weighted_mean_and_covariance(rng):
    """A flat window: weights are the excess over the ring's mean above the support level."""
    img = rng.normal(20, 1.0, (40, 50)).clip(0, 255).astype(np.float32)
    img[15:22, 18:27] += rng.uniform(30, 90, (7, 9)).astype(np.float32)
    uv, area, peak, contrast, cov = measure_windows(img, np.array([[14, 12]]), (13, 17),
                                                    None, 1.0, moments=True)
    win = img[12:25, 14:31].astype(float)
    ring = np.concatenate([win[0], win[-1], win[1:-1, 0], win[1:-1, -1]])
    w = win - ring.mean()
    level = max(0.015 * (win.max() - ring.mean()), 4.0)
    w[w <= level] = 0
    v, u = np.mgrid[:13, :17]
    cu, cv = (w * u).sum() / w.sum(), (w * v).sum() / w.sum()
    assert uv[0] == pytest.approx([14 + cu, 12 + cv], abs=1e-9)
    assert cov[0] == pytest.approx([(w * (u - cu) ** 2).sum() / w.sum(),
                                    (w * (v - cv) ** 2).sum() / w.sum(),
                                    (w * (u - cu) * (v - cv)).sum() / w.sum()], abs=1e-9)
    assert peak[0] == win.max() and contrast[0] == pytest.approx(win.max() - ring.mean())
    assert area[0] == np.count_nonzero(win > ring.mean() + 0.5 * contrast[0])


def test_windows_must_lie_inside_the_image():
    img = np.zeros((20, 30), np.uint8)
    with pytest.raises(ValueError, match="inside the image"):
        measure_windows(img, np.array([[25, 0]]), (5, 7))
    with pytest.raises(ValueError, match="at least 3"):
        measure_windows(img, np.array([[0, 0]]), (2, 7))


def test_a_window_without_signal_is_nan():
    uv, area, peak, contrast = measure_windows(np.full((20, 30), 7, np.uint8),
                                               np.array([[3, 4]]), (9, 11))
    assert np.isnan(uv).all() and area[0] == 0 and contrast[0] == 0 and peak[0] == 7


def test_kernel_quality_codes_are_the_pipelines():
    from vsvision.vision import detect as d

    assert (k._OK, k._MERGED, k._BORDER, k._SATURATED, k._MISSING) == \
        (d.OK, d.MERGED, d.BORDER, d.SATURATED, d.MISSING)


# ---- the LED kernel (an LED over a structured background) --------------------------------
from vsvision.vision._kernels_led import led_centroids  # noqa: E402


def _led_over(background: np.ndarray, centre, radii, peak=230.0, ss=8):
    """An opaque elliptic LED (semi-axes ``radii`` px, level ``peak``) over ``background``
    (H, W): each pixel's coverage by ``ss``² subsamples, as the simulator composites it."""
    h, w = background.shape
    off = (np.arange(ss) + 0.5) / ss - 0.5
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    cov = np.zeros((h, w))
    for dy in off:
        for dx in off:
            q = ((xx + dx - centre[0]) / radii[0]) ** 2 + ((yy + dy - centre[1]) / radii[1]) ** 2
            cov += q <= 1.0
    cov /= ss * ss
    return background + cov * (peak - background)


GROWS = np.array([2.0, 1.2, 0.6])


def _measure(img, centre, radii, start_off=(0.4, -0.3)):
    org = np.array([[int(round(centre[0])) - 7, int(round(centre[1])) - 5]])
    start = np.array([[centre[0] + start_off[0], centre[1] + start_off[1]]])
    return led_centroids(img, org, 11, 15, start, np.array([radii]), 0.04, GROWS,
                         np.full((1, 3), np.nan))[0, :2]


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.6, 0.6), st.floats(0, 120),
       st.floats(0, 200))
def test_led_on_a_silhouette_over_a_straight_step(du, dv, angle, low, high):
    """The LED half over the cube's side and half over what is behind (a straight step
    through it, tilted up to 34° from the vertical, either side brighter, up to 30 levels below
    the LED): within 0.025 px while the step is within 6° of the vertical, 0.05 px within 17°,
    0.08 px beyond (measured: 0.022, 0.040, 0.058)."""
    c = (20.0 + du, 12.0 + dv)
    yy, xx = np.mgrid[0:25, 0:40].astype(float)
    side = (xx - c[0]) * np.cos(angle) + (yy - c[1]) * np.sin(angle) > 0.3
    img = _led_over(np.where(side, high, low), c, (2.9, 1.95))
    err = np.hypot(*(_measure(img, c, (2.9, 1.95)) - c))
    assert err < (0.025 if abs(angle) <= 0.1 else 0.05 if abs(angle) <= 0.3 else 0.08)


def test_led_over_a_textured_room_behind_the_silhouette():
    """Behind the silhouette a room whose texture varies along rows and columns, edges under
    the LED included: the background interpolated under it, or the LED's shape fitted where
    it cannot be — 0.05 px RMS over 200 placements (the ring's mean or a step model: 0.2 px)."""
    rng = np.random.default_rng(4)
    errs, naive = [], []
    for _ in range(200):
        c = (20.0 + rng.uniform(-0.5, 0.5), 12.0 + rng.uniform(-0.5, 0.5))
        _, xx = np.mgrid[0:25, 0:40].astype(float)
        # a room of rectangles (levels 10–190) right of a vertical silhouette at the LED
        room = np.full((25, 40), rng.uniform(10, 190))
        for _ in range(4):
            y0, x0 = rng.integers(0, 25), rng.integers(15, 40)
            room[y0:y0 + rng.integers(2, 12), x0:x0 + rng.integers(2, 20)] = rng.uniform(10, 190)
        bg = np.where(xx < c[0] + rng.uniform(-0.4, 0.4), 50.0, room)
        img = _led_over(bg, c, (2.9, 1.95))
        errs.append(_measure(img, c, (2.9, 1.95)) - c)
        org = np.array([[int(round(c[0])) - 7, int(round(c[1])) - 5]])
        naive.append(measure_windows(img, org, (11, 15), None, 0.5)[0][0] - c)
    errs, naive = np.array(errs), np.array(naive)
    rms = np.sqrt(np.nanmean((errs ** 2).sum(1)))
    assert np.isfinite(errs).all() and rms < 0.05
    assert np.sqrt(np.nanmean((naive ** 2).sum(1))) > 3 * rms


def test_led_in_the_black_world_is_its_centroid():
    """Nothing behind the LED: the coverage centroid (within 0.01 px)."""
    c = (20.3, 11.8)
    img = _led_over(np.zeros((25, 40)), c, (2.9, 1.95))
    assert np.hypot(*(_measure(img, c, (2.9, 1.95)) - c)) < 0.01




def test_with_a_silhouette_line_pixels_take_their_own_sides_background():
    """Behind the silhouette a bright vertical strip (shaded downwards) under the LED's right
    half, the room beyond it as dark as the cube's side: a row's ends (the side, the room)
    agree better than a column's and would put the side's level under the strip; given the
    silhouette's line, the rows end on their own side only, and the strip's columns give its
    level. (Without the line, the four ends' patch, exact for a background that is a sum of
    a function of u and one of v, recovers it as well.)"""
    errs = {"line": [], "none": []}
    for du in np.linspace(-0.4, 0.4, 9):
        c = (20.0 + du, 11.9)
        yy, xx = np.mgrid[0:25, 0:40].astype(float)
        strip = (xx > c[0] + 0.5) & (xx < c[0] + 2.5)          # lit, shaded downwards
        room = np.where(strip, 150.0 + 3.0 * (yy - c[1]), 50.0)
        img = _led_over(np.where(xx < c[0], 50.0, room), c, (2.9, 1.95))
        org = np.array([[int(round(c[0])) - 7, 7]])
        start = np.array([[c[0] + 0.3, c[1] - 0.2]])
        for name, lines in (("line", np.array([[1.0, 0.0, -c[0]]])),
                            ("none", np.full((1, 3), np.nan))):
            got = led_centroids(img, org, 11, 15, start, np.array([[2.9, 1.95]]), 0.04, GROWS,
                                lines)[0, :2]
            errs[name].append(np.hypot(*(got - c)))
    assert max(errs["line"]) < 0.05
    assert max(errs["none"]) < 0.05


def test_an_led_on_the_silhouette_before_a_stripe_as_tall_as_itself():
    """Behind the silhouette, under the LED, a poster's bright stripe (120 or 175 on 15) no
    taller than the LED's support, closed by the cube's side: its columns' ends lie above
    and below the stripe and read the dark surround, its rows' single ends the stripe — their
    coverages disagree, the pixel's background is unknown and the LED's shape is fitted there
    (the columns' background took the stripe for LED: 0.18 px RMS, 0.47 px at worst)."""
    errs = []
    for du in np.linspace(-0.4, 0.4, 5):
        for dv in np.linspace(-0.4, 0.4, 5):
            for band in (120.0, 175.0):
                for sil in (1.5, 2.5):
                    c = (20.0 + du, 12.0 + dv)
                    yy, xx = np.mgrid[0:25, 0:40].astype(float)
                    room = np.where(np.abs(yy - 12.0) <= 2.0, band, 15.0)
                    img = _led_over(np.where(xx < c[0] + sil, room, 50.0), c, (2.9, 1.95))
                    org = np.array([[int(round(c[0])) - 7, int(round(c[1])) - 5]])
                    start = np.array([[c[0] + 0.4, c[1] - 0.3]])
                    got = led_centroids(img, org, 11, 15, start, np.array([[2.9, 1.95]]), 0.04,
                                        GROWS, np.array([[1.0, 0.0, -(c[0] + sil)]]))[0, :2]
                    errs.append(np.hypot(*(got - c)))
    assert np.sqrt(np.mean(np.square(errs))) < 0.1 and max(errs) < 0.25


def test_a_background_of_stripes_crossing_a_band():
    """Behind the LED a poster's horizontal stripes (15 and 170, 2 rows each) crossed by a
    brighter vertical band (+50) under the LED's left half: no direction's ends tell the
    background (the columns' ends lie on two stripes alike, the rows' on the band and off it);
    all four ends and their corners do (row + column interpolation - their bilinear overlap).
    Over 9 placements: within 0.05 px."""
    errs = []
    for du in np.linspace(-0.4, 0.4, 9):
        c = (20.0 + du, 11.9)
        yy, xx = np.mgrid[0:25, 0:40].astype(float)
        stripes = np.where((yy // 2) % 2 == 0, 15.0, 170.0)
        band = np.where((xx > c[0] - 4.0) & (xx < c[0] - 0.5), 50.0, 0.0)
        img = _led_over(stripes + band, c, (3.5, 2.3))
        got = _measure(img, c, (3.5, 2.3))
        errs.append(np.hypot(*(got - c)))
    assert max(errs) < 0.05


@given(arrays(np.float64, st.tuples(st.integers(0, 30), st.just(2)),
              elements=st.floats(0, 20).map(lambda x: round(x * 2) / 2)))
def test_later_duplicates_are_numpys_pairwise_check(uv):
    """A point within the radius of an earlier one (duplicate or not) is a duplicate."""
    got = k.later_duplicates(np.ascontiguousarray(uv), 1.0)
    if len(uv) < 2:
        assert not got.any()
        return
    d = np.hypot(*(uv[:, None] - uv[None]).transpose(2, 0, 1))
    assert np.array_equal(got, np.triu(d < 1.0, 1).any(axis=0))


def test_an_led_half_in_front_of_an_over_exposed_window():
    """The LED (230) half over the cube's side (50), half over a saturated window (255): on the
    window's side it darkens the pixels it covers; its level is its core's plateau, not the
    window's. Over 40 placements (read noise 1): median error 0.046 px, 90 % within 0.11 px
    (bounds 0.06, 0.15), levels within 10 of the LED's, coverage an ellipse's (RMS ≤ 0.15)."""
    rng = np.random.default_rng(11)
    errs, levels, rms = [], [], []
    for _ in range(40):
        c = (20.0 + rng.uniform(-0.5, 0.5), 12.0 + rng.uniform(-0.5, 0.5))
        xx = np.mgrid[0:25, 0:40][1].astype(float)
        edge = c[0] + rng.uniform(-0.3, 0.3)
        img = _led_over(np.where(xx < edge, 50.0, 255.0), c, (2.9, 1.95), peak=230.0)
        img = np.clip(img + rng.normal(0, 1.0, img.shape), 0, 255).round().astype(np.uint8)
        org = np.array([[int(round(c[0])) - 7, int(round(c[1])) - 5]])
        start = np.array([[c[0] + 0.3, c[1] - 0.2]])
        out = led_centroids(img, org, 11, 15, start, np.array([[2.9, 1.95]]), 0.04, GROWS,
                            np.array([[1.0, 0.0, -edge]]))[0]
        errs.append(np.hypot(*(out[:2] - c)))
        levels.append(out[3])
        rms.append(out[4])
    assert np.median(errs) < 0.06 and np.percentile(errs, 90) < 0.15
    assert np.all(np.abs(np.array(levels) - 230.0) <= 10.0) and max(rms) <= 0.15


def test_an_leds_area_counts_its_unknown_pixels_as_the_fitted_ellipse_does():
    """The LED's right half over a room with an edge under the LED (dark above, bright below:
    no pair of ends tells the background there, those pixels' coverage is unknown): column 2
    (the known coverage) falls short of the LED's area, column 5 (unknown pixels counted as the
    fitted ellipse covers them) holds the whole ellipse's, within 5 %."""
    radii = (2.9, 1.95)
    full = np.pi * radii[0] * radii[1]
    for du in (-0.3, 0.0, 0.3):
        c = (20.2 + du, 11.9)
        yy, xx = np.mgrid[0:25, 0:40].astype(float)
        img = _led_over(np.where(xx < c[0], 50.0, np.where(yy < c[1], 20.0, 200.0)), c, radii)
        org = np.array([[int(round(c[0])) - 7, int(round(c[1])) - 5]])
        out = led_centroids(img, org, 11, 15, np.array([[c[0] + 0.3, c[1] - 0.2]]),
                            np.array([radii]), 0.04, GROWS, np.full((1, 3), np.nan))[0]
        assert out[2] < 0.9 * full
        assert out[5] == pytest.approx(full, rel=0.05)
        assert np.hypot(*(out[:2] - c)) < 0.1


def _crossed_stripes_error(seed: int) -> float:
    rng = np.random.default_rng(seed)
    f = np.repeat(rng.uniform(10, 90, 14), 3)[:40]
    g = np.repeat(rng.uniform(0, 90, 9), 3)[:25]
    c = (20.0 + rng.uniform(-0.5, 0.5), 12.0 + rng.uniform(-0.5, 0.5))
    img = _led_over(g[:, None] + f[None, :], c, (3.2, 2.1))
    return float(np.hypot(*(_measure(img, c, (3.2, 2.1)) - c)))


@settings(max_examples=40)
@given(st.integers(0, 2**31 - 1))
def test_an_led_over_any_background_of_crossed_stripes(seed):
    """Backgrounds that are a sum of a function of u and one of v (random stripes 3 px wide,
    0–90 and 10–90 grey levels) under an LED at a random sub-pixel place: within 0.25 px
    (the worst of 4000 seeds: 0.23 px; their distribution: the next test)."""
    assert _crossed_stripes_error(seed) < 0.25


def test_leds_over_crossed_stripes_are_within_a_tenth_of_a_pixel_mostly():
    """The same over seeds 0-999: median 0.007 px, 99 % within 0.03 px (0.026 and 0.099 px
    with a coverage ramp one pixel wide as the LED's pixel model, and a pass that cannot fit
    falling back to the centroid with the unknown pixels uncovered)."""
    errs = np.array([_crossed_stripes_error(s) for s in range(1000)])
    assert np.median(errs) < 0.012 and np.percentile(errs, 99) < 0.05


def _led_in_glare(rng, shape=(25, 40), at=(20.0, 12.0)):
    """An LED (230, semi-axes 2.9 x 1.95 px, centre within 0.5 px of ``at``) in front of a
    saturated window (255) beginning 1.5 px left of its centre, the window's softer edge (247)
    running 2.6 px below it, the cube's side (50) to the left; read noise 1. Returns the
    8-bit image (``shape``), the LED's centre and the window's edge (its u, px)."""
    c = (at[0] + rng.uniform(-0.5, 0.5), at[1] + rng.uniform(-0.5, 0.5))
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    edge = c[0] - 1.5
    bg = np.where(xx < edge, 50.0, 255.0)
    bg = np.where((xx >= edge) & (np.abs(yy - (c[1] + 2.6)) < 1.0), 247.0, bg)
    img = _led_over(bg, c, (2.9, 1.95), peak=230.0)
    img = np.clip(img + rng.normal(0, 1.0, img.shape), 0, 255).round().astype(np.uint8)
    return img, c, edge


def test_an_led_in_a_window_s_glare_is_read_at_the_leds_level():
    """The LED (230) in front of a saturated window (255) whose softer edge (247) runs just
    below it, measured from 1.5 px below its centre: the core's brightest plateau is the
    glare's edge (the centroid 0.2 px off, 0.47 px at worst); given the LEDs' level, the
    plateau nearest it is the LED's. Over 20 placements (read noise 1)."""
    rng = np.random.default_rng(5)
    errs, levels = {}, {}
    for lev in (None, 230.0):
        errs[lev], levels[lev] = [], []
        for _ in range(20):
            img, c, edge = _led_in_glare(rng)
            org = np.array([[int(round(c[0])) - 7, int(round(c[1])) - 5]])
            args = (img, org, 11, 15, np.array([[c[0] + 0.3, c[1] + 1.5]]),
                    np.array([[2.9, 1.95]]), 0.04, GROWS, np.array([[1.0, 0.0, -edge]]))
            out = (led_centroids(*args) if lev is None else
                   led_centroids(*args, np.array([lev])))[0]
            errs[lev].append(np.hypot(*(out[:2] - c)))
            levels[lev].append(out[3])
    assert np.median(errs[None]) > 0.1                  # (what the level fixes)
    assert np.median(errs[230.0]) < 0.06 and max(errs[230.0]) < 0.15
    assert np.all(np.abs(np.array(levels[230.0]) - 230.0) <= 3.0)


def test_an_led_over_a_window_s_edge_beside_the_silhouette():
    """The LED (230) mostly over the room, left of the cube's silhouette (the cube's side, 50,
    to its right), where an over-exposed window's top edge (a wall at 72 above, a soft band,
    then 255) runs across under it: no column's ends tell the background (one on the wall, one
    in the window) and every row's right end lies across the silhouette; the row's left end,
    flat beyond it, does. Over 20 placements (read noise 1): median 0.017 px, 90 % within
    0.034 px (0.68 and 1.05 px when those pixels' coverage was left unknown)."""
    rng = np.random.default_rng(8)
    errs = []
    for _ in range(20):
        c = (20.0 + rng.uniform(-0.5, 0.5), 12.0 + rng.uniform(-0.5, 0.5))
        yy, xx = np.mgrid[0:25, 0:40].astype(float)
        edge = c[0] + 1.6                                   # the silhouette, right of centre
        top = c[1] + rng.uniform(-0.8, 0.4)                 # the window's edge under the LED
        room = np.where(yy < top, 72.0, np.where(yy < top + 1.0, 150.0, 255.0))
        img = _led_over(np.where(xx < edge, room, 50.0), c, (2.9, 1.95))
        img = np.clip(img + rng.normal(0, 1.0, img.shape), 0, 255).round().astype(np.uint8)
        org = np.array([[int(round(c[0])) - 7, int(round(c[1])) - 5]])
        out = led_centroids(img, org, 11, 15, np.array([[c[0] + 0.3, c[1] - 0.2]]),
                            np.array([[2.9, 1.95]]), 0.04, GROWS,
                            np.array([[1.0, 0.0, -edge]]), np.array([230.0]))[0]
        errs.append(np.hypot(*(out[:2] - c)))
    errs = np.nan_to_num(np.array(errs), nan=9.0)
    assert np.median(errs) < 0.05 and np.percentile(errs, 90) < 0.1


@settings(max_examples=60)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(2.0, 4.0), st.floats(1.3, 3.0))
def test_the_led_s_pixel_model_is_its_coverage(du, dv, rx, ry):
    """The LED's pixel coverage model (:func:`._kernels_led_fit._model`: box-filtered edges over
    2 × 2 sub-squares) against the coverage by 32² subsamples, on every pixel of the window:
    within 0.03 (a ramp one pixel's extent wide over the whole pixel is up to 0.12 off on the
    rim's diagonals)."""
    from vsvision.vision._kernels_led_fit import _model

    c = (7.0 + du, 5.0 + dv)
    exact = (_led_over(np.zeros((11, 15)), c, (rx, ry), peak=1.0, ss=32))
    model = np.array([[_model(x, y, c[0], c[1], rx, ry)[0] for x in range(15)]
                      for y in range(11)])
    assert np.abs(model - exact).max() < 0.03


def test_an_led_fitted_to_few_known_pixels_is_where_its_rim_puts_it(rng):
    """The LED's ellipse fitted (:func:`._kernels_led_fit._fit`) to the coverage of its middle
    three rows only (its top and bottom rows unknown: an edge of the room under them): within
    0.03 px of its centre at 200 random sub-pixel places (0.08 px with the ramp model)."""
    from vsvision.vision._kernels_led_fit import _fit

    rx, ry = 2.93, 1.96
    yy, xx = np.mgrid[0:11, 0:15]
    worst = 0.0
    for _ in range(200):
        u, v = 7.0 + rng.uniform(-0.5, 0.5), 5.0 + rng.uniform(-0.5, 0.5)
        cov = _led_over(np.zeros((11, 15)), (u, v), (rx, ry), peak=1.0, ss=16)
        sup = ((xx - u) / (rx + 0.6)) ** 2 + ((yy - v) / (ry + 0.6)) ** 2 <= 1
        fitset = ((xx - u) / (rx + 1.6)) ** 2 + ((yy - v) / (ry + 1.6)) ** 2 <= 1
        known = ~sup | (np.abs(yy - round(v)) <= 1)
        fu, fv = _fit(np.where(sup, cov, 0.0), known, fitset, u + 0.2, v - 0.2, rx, ry)
        worst = max(worst, abs(fu - u), abs(fv - v))
    assert worst < 0.03


#: A rendered field's window (`posters` room, scene seed 0, the helix's start at rest, read noise
#: σ 1): LED 1 centred 1.9 px outside the cube's left silhouette (u = 9.33 in this window), the
#: poster's squares behind: a dark one behind the LED's upper half, a bright one 2 px wide
#: standing against the silhouette above it, hidden from the support's ends. Truth: the LED's
#: centre at (7.4838, 5.2177), semi-axes (2.943, 1.962) px.
_POSTER_WINDOW = np.array([
    [123, 148, 155, 155, 156, 154, 146, 106, 57, 33, 51, 49, 50, 51, 49],
    [78, 64, 59, 58, 60, 59, 65, 87, 113, 127, 49, 50, 51, 50, 50],
    [56, 22, 12, 13, 13, 13, 28, 78, 142, 168, 50, 50, 51, 49, 51],
    [56, 19, 11, 11, 10, 12, 30, 112, 162, 171, 50, 50, 49, 49, 49],
    [56, 18, 13, 11, 12, 84, 218, 230, 229, 225, 104, 50, 51, 50, 49],
    [60, 26, 19, 20, 20, 214, 229, 231, 229, 230, 204, 51, 50, 50, 51],
    [101, 107, 106, 109, 110, 192, 232, 230, 230, 230, 163, 51, 50, 49, 50],
    [128, 165, 169, 172, 171, 171, 187, 183, 161, 100, 53, 50, 49, 50, 50],
    [131, 170, 175, 176, 177, 174, 163, 109, 43, 15, 50, 49, 50, 50, 51],
    [129, 169, 174, 174, 177, 175, 161, 110, 45, 14, 49, 50, 51, 48, 50],
    [130, 163, 169, 169, 168, 167, 156, 108, 49, 21, 50, 50, 51, 48, 50]], dtype=np.uint8)


def test_an_led_by_a_bright_square_hidden_against_the_silhouette():
    """The pixels between the bright square and the silhouette straddle the silhouette and read
    as coverage (0.67) from the row's ends, dark and the cube's, where the LED has none: 0.25 px
    off without the ellipse's outliers dropped, within 0.05 px with."""
    truth = np.array([7.4838, 5.2177])
    line = np.array([[1.0, 1.675e-4, -9.3339]])
    out = led_centroids(_POSTER_WINDOW, np.array([[0, 0]]), 11, 15,
                        np.array([[7.4842, 5.1879]]), np.array([[2.9435, 1.9623]]), 0.04, GROWS,
                        line, np.array([np.nan]))[0]
    assert np.hypot(*(out[:2] - truth)) < 0.05


def test_outlier_pixels_are_dropped_from_the_led_s_fit():
    """The exact coverage of an LED with two pixels above it reading 0.67 (a bright feature
    taken for coverage): fitted with them, the LED is pulled 0.09 px upwards; without
    them (:func:`._kernels_led_fit._without_outliers`), within 0.01 px. An LED without outliers is
    left where it is."""
    from vsvision.vision._kernels_led_fit import _fit, _without_outliers

    rx, ry = 2.94, 1.96
    yy, xx = np.mgrid[0:11, 0:15]
    u, v = 7.48, 5.22
    cov = _led_over(np.zeros((11, 15)), (u, v), (rx, ry), peak=1.0, ss=16)
    sup = ((xx - u) / (rx + 0.6)) ** 2 + ((yy - v) / (ry + 0.6)) ** 2 <= 1
    fitset = ((xx - u) / (rx + 1.6)) ** 2 + ((yy - v) / (ry + 1.6)) ** 2 <= 1
    cov = np.where(sup, cov, 0.0)
    known = np.ones((11, 15), bool)
    clean = _without_outliers(cov, known.copy(), sup, fitset.copy(), u, v, rx, ry, 0.6)
    assert clean == (u, v)
    bad = cov.copy()
    bad[3, 8] = bad[3, 9] = 0.67                    # (sup there: the ellipse grown by 0.6)
    assert sup[3, 8] and sup[3, 9]
    fu, fv = _fit(bad, known, fitset, u, v, rx, ry)
    assert fv < v - 0.08
    gu, gv = _without_outliers(bad, known.copy(), sup, fitset.copy(), fu, fv, rx, ry, 0.6)
    assert np.hypot(gu - u, gv - v) < 0.01
