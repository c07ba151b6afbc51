import numpy as np
import pytest

from vsvision.vision.candidates import CandidateParams, Candidates, find_candidates
from vsvision.vision.synthetic import draw_spots


def test_dots_are_found_beside_bright_areas_and_large_discs_are_not(rng):
    img = draw_spots((200, 300), [[50.3, 60.7], [250.2, 150.4]], 5.0, 200.0, 20.0, 1.0, rng)
    img[:, 150:] = 255                      # an over-exposed half
    img[100:200, 0:100] = np.maximum(img[100:200, 0:100], 0)
    big = draw_spots((200, 300), [[60.0, 150.0]], 30.0, 200.0, 0.0)
    img = np.maximum(img, big)
    c = find_candidates(img, "bright", noise_sigma=1.0)
    assert len(c) == 1                       # the dot on the dark side; not the big disc
    assert c.uv[0] == pytest.approx([50.3, 60.7], abs=0.05)
    assert c.area[0] == pytest.approx(np.pi * 25, rel=0.15)


def test_dark_dots_on_a_white_plate(rng):
    img = 230 - draw_spots((120, 160), [[40.4, 50.6], [120.0, 70.2]], 4.0, 200.0, 0.0, 1.0, rng)
    c = find_candidates(img.astype(np.uint8), "dark", noise_sigma=1.0)
    assert len(c) == 2
    got = c.uv[np.argsort(c.uv[:, 0])]
    assert got == pytest.approx(np.array([[40.4, 50.6], [120.0, 70.2]]), abs=0.05)
    assert len(find_candidates(img.astype(np.uint8), "bright", noise_sigma=1.0)) == 0


def test_settings_are_checked():
    with pytest.raises(ValueError, match="tophat_px"):
        CandidateParams(tophat_px=1)
    with pytest.raises(ValueError, match="polarity"):
        find_candidates(np.zeros((10, 10), np.uint8), "grey")


def test_two_leds_on_a_lit_strip_are_cut_apart_at_their_own_levels():
    """Two LEDs on a narrow lit strip (one region of the top-hat): cut at half and three
    quarters of the region's peak, the dimmer LED stays joined to the strip or is lost; a cut
    at 60 % of the peak separates it too."""
    img = np.full((120, 80), 50.0)
    img[10:110, 37:43] = 150.0                                 # the strip, 6 px wide
    yy, xx = np.mgrid[0:120, 0:80]
    for (u, v), level in (((40.0, 30.0), 230.0), ((40.0, 80.0), 170.0)):
        img[((xx - u) / 3.0) ** 2 + ((yy - v) / 2.0) ** 2 <= 1.0] = level
    img = img.astype(np.uint8)
    base = dict(tophat_px=15, min_contrast=25.0, min_area_px=1.0, max_area_px=120.0,
                min_fill=0.3, attempts=4, split=True)
    for fracs, want in (((0.5, 0.75), 1), ((0.5, 0.6, 0.75, 0.9), 2)):
        c = find_candidates(img, "bright", CandidateParams(**base, split_fractions=fracs), 1.0)
        found = [p for p in ((40.0, 30.0), (40.0, 80.0))
                 if len(c) and np.hypot(*(c.uv - p).T).min() < 1.0]
        assert len(found) == want, fracs


def test_emitters_are_ranked_by_brightness_when_candidates_are_capped():
    """Many high-contrast dim spots and a few bright LEDs on a bright panel (low contrast):
    capped by contrast, the LEDs are cut; ranked by peak, they are kept."""
    rng = np.random.default_rng(3)
    img = np.full((200, 300), 20.0)
    img[120:180, 20:280] = 170.0                               # a lit panel
    yy, xx = np.mgrid[0:200, 0:300]
    dim = [(float(u), float(v)) for u in range(15, 290, 12) for v in range(12, 100, 12)]
    for u, v in dim:
        img[((xx - u) / 2.0) ** 2 + ((yy - v) / 2.0) ** 2 <= 1.0] = 120.0   # contrast 100
    leds = [(60.0, 150.0), (150.0, 150.0), (240.0, 150.0)]
    for u, v in leds:
        img[((xx - u) / 2.5) ** 2 + ((yy - v) / 2.0) ** 2 <= 1.0] = 230.0   # contrast 60
    img = (img + rng.normal(0, 1, img.shape)).clip(0, 255).astype(np.uint8)
    base = dict(tophat_px=15, min_contrast=25.0, min_area_px=1.0, max_area_px=120.0,
                min_fill=0.3, max_candidates=len(dim) // 2)
    for rank, want in (("contrast", 0), ("peak", 3)):
        c = find_candidates(img, "bright", CandidateParams(**base, rank_by=rank), 1.0)
        assert sum(np.hypot(*(c.uv - p).T).min() < 1.0 for p in leds) == want, rank
    with pytest.raises(ValueError, match="rank_by"):
        CandidateParams(rank_by="size")


def test_a_spot_run_into_a_wider_area_is_kept_flagged_when_asked():
    """An LED half on a bright panel: its region runs out of its window, so it is no candidate
    — unless ``keep_touching``, where it is kept at its region's centre, flagged."""
    img = np.full((60, 80), 40.0)
    img[:, 42:] = 250.0                                          # a saturating panel
    yy, xx = np.mgrid[0:60, 0:80]
    img[((xx - 41.0) / 3.0) ** 2 + ((yy - 30.0) / 2.0) ** 2 <= 1.0] = 230.0
    img = img.astype(np.uint8)
    base = dict(tophat_px=15, min_contrast=25.0, min_area_px=1.0, max_area_px=120.0,
                min_fill=0.3, attempts=4, split=True)
    plain = find_candidates(img, "bright", CandidateParams(**base), 1.0)
    assert not len(plain) or np.hypot(*(plain.uv - (41.0, 30.0)).T).min() > 3
    kept = find_candidates(img, "bright", CandidateParams(**base, keep_touching=True), 1.0)
    j = int(np.argmin(np.hypot(*(kept.uv - (41.0, 30.0)).T)))
    assert np.hypot(*(kept.uv[j] - (41.0, 30.0))) < 3 and kept.touching[j]
    assert plain.touching is None


def _same(a, b):
    assert len(a) == len(b)
    for name in ("uv", "area", "peak", "contrast", "background", "saturated", "clipped"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_the_flat_fields_shortcut_finds_what_the_top_hat_finds(rng):
    """Bright spots on a dark, flat field (and on a gentle gradient that stays under the
    threshold), two spots close by: without the top-hat, the same candidates, measured alike;
    a field with something wide (an over-exposed area, a large disc) takes the top-hat:
    exactly its candidates."""
    from vsvision.vision.synthetic import random_layout

    fast = CandidateParams(flat_shortcut=True)
    for k in range(20):
        uv = random_layout(rng, 8, (256, 512), 30)
        img = draw_spots((256, 512), uv, rng.uniform(2.0, 6.0), 220.0, 5.0, 2.0, rng)
        if k % 2:
            img = np.clip(img + np.linspace(0, 6, 512)[None], 0, 255).astype(np.uint8)
        a, b = find_candidates(img, "bright"), find_candidates(img, "bright", fast)
        assert len(b) == len(a) == 8
        ia, ib = np.lexsort(a.uv.T), np.lexsort(b.uv.T)
        # (a region cut otherwise seeds the measurement elsewhere in the spot: within 0.005 px)
        assert b.uv[ib] == pytest.approx(a.uv[ia], abs=5e-3)
        assert b.area[ib] == pytest.approx(a.area[ia], rel=0.02)
    img = draw_spots((256, 512), [[100.3, 60.7], [300.2, 150.4]], 4.0, 200.0, 5.0, 1.0, rng)
    lit = img.copy()
    lit[150:, 400:] = 255                             # an over-exposed corner
    big = np.maximum(img, draw_spots((256, 512), [[200.0, 200.0]], 30.0, 200.0, 0.0)
                     .astype(img.dtype))
    pair = draw_spots((256, 512), [[100.0, 60.0], [108.5, 60.0]], 4.0, 200.0, 5.0, 1.0, rng)
    for field in (lit, big, pair):
        _same(find_candidates(field, "bright", fast), find_candidates(field, "bright"))


@pytest.mark.parametrize("rank_by", ["contrast", "peak"])
def test_a_flat_fields_compiled_search_is_its_regions_measured_and_ranked(rng, rank_by):
    """On a dark, flat field the compiled search gives what its pieces give: each region of
    the field (above its median plus the level) measured from its box's centre
    (:func:`measure_at`), the whole ones within the area limit kept, ranked (stable) by
    contrast or peak, over fields of 1 to 40 spots of several sizes, 8- and
    16-bit."""
    from vsvision.vision import _kernels as _k
    from vsvision.vision.detect import field_stats
    from vsvision.vision.spot_measure import measure_at
    from vsvision.vision.synthetic import random_layout

    p = CandidateParams(flat_shortcut=True, rank_by=rank_by)
    n_flat = 0
    for k in range(30):
        n = int(rng.integers(1, 41))
        img = draw_spots((256, 512), random_layout(rng, n, (256, 512), 14),
                         rng.uniform(1.0, 5.0, n), float(rng.uniform(60.0, 255.0)), 8.0, 2.0, rng)
        if k % 3 == 0:
            img = img.astype(np.uint16) * 250
        got = find_candidates(img, "bright", p)
        rowmax, _, med, sigma = field_stats(img)
        level = max(p.min_contrast * 0.5, 6.0 * sigma)
        st, flat = _k.flat_regions(img, img.dtype.type(med + level), rowmax, float(med),
                                   p.min_area_px, p.max_area_px, p.min_fill, p.min_contrast,
                                   p.max_candidates)
        if not flat:
            continue
        n_flat += 1
        side = np.maximum(st[:, 2], st[:, 3])
        m = measure_at(img, st[:, :2] + (st[:, 2:4] - 1) / 2.0,
                       np.stack([side // 2 + 4] * 2, 1), "bright", side / 2.0 + 0.5,
                       p.min_contrast, sigma, attempts=p.attempts)
        ok = np.flatnonzero(np.isfinite(m["uv"][:, 0]) & ~m["touches"] &
                            (m["area"] <= p.max_area_px))
        order = ok[np.argsort(-m[rank_by][ok], kind="stable")]
        order = order[~_k.later_duplicates(np.ascontiguousarray(m["uv"][order]), 1.0)]
        assert len(got) == len(order)
        for name in ("uv", "area", "peak", "contrast", "elongation", "background",
                     "saturated", "clipped"):
            np.testing.assert_array_equal(getattr(got, name), m[name][order], err_msg=name)
    assert n_flat >= 20


def test_searches_sharing_a_memo_find_what_each_finds_alone(rng):
    """One image searched with several settings in turn (both polarities, split or not, two
    elements, a contrast that keeps the threshold but loses a dim dot), sharing one memo:
    each gets exactly the candidates it finds alone; a memo is per image: a new image with
    its own memo gets its own."""
    from dataclasses import replace

    img = draw_spots((200, 300), [[50.3, 60.7], [250.2, 150.4], [150.0, 40.0]], 4.0, 200.0,
                     20.0, 2.0, rng)
    img = np.maximum(img, draw_spots((200, 300), [[30.0, 170.0]], 4.0, 22.0, 20.0))  # a dim dot
    img[120:, 140:] = 240                            # a bright area a dot touches
    img = np.clip(img - draw_spots((200, 300), [[80.0, 150.0]], 5.0, 150.0, 0.0), 0, 255
                  ).astype(np.uint8)                 # a dark dot
    p = CandidateParams()
    settings = [("bright", p), ("bright", replace(p, split=True)), ("dark", p),
                ("bright", replace(p, tophat_px=61, split=True)),
                ("bright", replace(p, split=True, min_contrast=24.0)), ("bright", p)]
    for image in (img, img[::-1].copy()):
        memo: dict = {}
        for pol, params in settings:
            _same(find_candidates(image, pol, params, 2.0, memo),
                  find_candidates(image, pol, params, 2.0))
        assert len(memo) >= 4


def test_two_leds_whose_blooms_touch_are_two_candidates():
    """Two LEDs 18 px apart whose blooms join above the threshold: one region of the top-hat,
    spot-like, whose measurement finds one LED; cut again at fractions of its peak
    (``crowded``), the other is a candidate too, and each is measured as itself."""
    from vsvision.vision.synthetic import add_leds

    rng = np.random.default_rng(1)
    img = (np.full((120, 200), 40.0) + rng.normal(0, 1.5, (120, 200))).astype(np.uint8)
    leds = np.array([[90.3, 60.2], [108.1, 58.7]])
    img = add_leds(img, leds, 3.5, 4.0)
    assert len(find_candidates(img, "bright", noise_sigma=1.5)) == 1
    c = find_candidates(img, "bright", CandidateParams(crowded=True), noise_sigma=1.5)
    assert len(c) == 2
    got = c.uv[np.argsort(c.uv[:, 0])]
    assert got == pytest.approx(leds, abs=0.1)
    assert c.area[0] == pytest.approx(c.area[1], rel=0.1)


def test_dots_wider_than_any_element_are_found_on_the_image_averaged_down(rng):
    """Discs 60 and 90 px in radius (a camera of many pixels, close): no element of the
    usual width finds them; averaged down 4x (element 164 px) they are found and measured
    on the image itself, as precisely as small dots; a dot of the usual size is kept too."""
    centres = np.array([[200.3, 180.7], [560.6, 400.2], [900.1, 200.9]])
    img = draw_spots((640, 1100), centres[:2], np.array([[60.0, 60.0], [90.0, 90.0]]), 200.0,
                     20.0, 1.5, rng)
    img = np.maximum(img, draw_spots((640, 1100), centres[2:], 5.0, 200.0, 20.0))
    usual = find_candidates(img, "bright", noise_sigma=1.5)
    assert not (np.hypot(*(usual.uv[:, None] - centres[None, :2]).T) < 3).any()
    c = find_candidates(img, "bright", CandidateParams(downscale=4, max_area_px=30000.0),
                        noise_sigma=1.5)
    assert len(c) == 3
    got = c.uv[np.argsort(c.uv[:, 0])]
    assert got == pytest.approx(centres, abs=0.05)
    area = c.area[np.argsort(c.uv[:, 0])]
    assert area == pytest.approx(np.pi * np.array([60.0, 90.0, 5.0]) ** 2, rel=0.1)
    with pytest.raises(ValueError, match="downscale"):
        CandidateParams(downscale=0)


def test_candidates_join_keep_away_from_spots_and_place_an_acquisition():
    """Two searches' candidates joined in turn; those within a radius of given spots left
    out (in their order, nothing else changed); an acquisition's indices give its points'
    positions (NaN where none) and window reach (twice the radii plus 8 px)."""
    def cands(uv, area):
        n = len(uv)
        return Candidates(np.asarray(uv, float), np.asarray(area, float), np.full(n, 200.0),
                          np.full(n, 50.0), np.ones(n), np.zeros(n), np.zeros(n, bool),
                          np.zeros(n, bool))

    a, b = cands([[10, 10], [50, 50]], [12.0, 20.0]), cands([[100, 20]], [30.0])
    both = Candidates.concat([a, b])
    assert both.uv.tolist() == [[10, 10], [50, 50], [100, 20]]
    assert Candidates.concat([a]) is a
    kept = both.away_from(np.array([[51.0, 52.0], [300.0, 300.0]]), 3.0)
    assert kept.uv.tolist() == [[10, 10], [100, 20]] and kept.area.tolist() == [12.0, 30.0]
    assert both.away_from(np.array([[51.0, 53.0]]), 3.0) is both     # (3.16 px: kept)
    assert both.away_from(np.empty((0, 2)), 3.0) is both
    at = both.placed(np.array([2, -1, 0]))
    assert at[0].tolist() == [100, 20] and np.isnan(at[1]).all() and at[2].tolist() == [10, 10]
    reach = both.grow_to(np.array([2, -1]))
    assert reach == pytest.approx([2 * np.sqrt(30.0 / np.pi) + 8.0, 8.0])
