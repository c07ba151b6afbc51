import numpy as np
import pytest

from vsvision.vision.synthetic import CAMERA_EFFECTS, camera_effect, draw_spots


def _spots():
    return draw_spots((120, 160), [[50.3, 40.2], [110.7, 80.4]], 6.0, 200.0, 20.0)


@pytest.mark.parametrize("effect", sorted(CAMERA_EFFECTS))
def test_each_camera_effect_changes_the_image_and_keeps_its_type(effect):
    img = _spots()
    out = camera_effect(img, effect, np.random.default_rng(0))
    assert out.dtype == np.uint8 and out.shape == img.shape
    assert (out != img).any()


def test_camera_effects_do_what_they_say():
    img = _spots()
    rng = np.random.default_rng(0)
    assert camera_effect(img, "over_exposed", rng).max() == 255            # clipped
    assert camera_effect(img, "under_exposed", rng).max() < 0.5 * img.max()
    assert camera_effect(img, "gamma", rng)[0, 0] > img[0, 0]              # dark lifted
    v = camera_effect(np.full((100, 200), 200, np.uint8), "vignetting", rng)
    assert v[50, 100] == 200 and v[0, 0] < 120                             # corners darker
    blur = camera_effect(img, "motion_blur", rng, 9)
    row = blur[40].astype(float)
    assert (row > 25).sum() > (img[40] > 25).sum() + 6                     # smeared along u
    col = blur[:, 50].astype(float)
    assert (col > 25).sum() <= (img[:, 50] > 25).sum() + 1                 # not along v
    noisy = camera_effect(img, "noise", rng, 5.0).astype(float) - img
    assert 4.0 < noisy[img == 20].std() < 6.0
    q10, q90 = (camera_effect(img, "jpeg", rng, q) for q in (10, 90))
    assert np.abs(q10.astype(float) - img).mean() > np.abs(q90.astype(float) - img).mean()


def test_camera_effects_are_reproducible_and_unknown_ones_refused():
    img = _spots()
    a = camera_effect(img, "noise", np.random.default_rng(7))
    b = camera_effect(img, "noise", np.random.default_rng(7))
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="unknown camera effect 'fog'"):
        camera_effect(img, "fog", np.random.default_rng(0))


def test_spots_are_centred_where_drawn():
    c = np.array([[40.37, 30.81]])
    img = draw_spots((64, 80), c, (4.0, 2.5), 200.0, 0.0).astype(float)
    yy, xx = np.mgrid[0:64, 0:80]
    assert (img * xx).sum() / img.sum() == pytest.approx(c[0, 0], abs=0.01)
    assert (img * yy).sum() / img.sum() == pytest.approx(c[0, 1], abs=0.01)


def test_a_shadow_edge_dims_the_left_side_only():
    from vsvision.vision.synthetic import shadow_edge

    img = np.full((20, 100), 200, np.uint8)
    out = shadow_edge(img, 50.0, 0.45, 3.0)
    assert out.dtype == np.uint8 and out.shape == img.shape
    assert out[5, 10] == 90 and out[5, 90] == 200 and 90 < out[5, 50] < 200
    assert (np.diff(out[5].astype(int)) >= 0).all()


def test_an_occluding_bar_covers_its_width():
    """A bar turned 0 or 0.3 rad from the vertical, its left edge at a fractional column: each
    row's covered fraction sums to its width across the row (1/cos of the turn), and pixels away
    from its edges are the bar's level or the scene's."""
    from vsvision.vision.synthetic import occluding_bar

    img = np.full((40, 80), 200, np.uint8)
    for angle in (0.0, 0.3):
        out = occluding_bar(img, 30.3, 9.0, angle_rad=angle, level=20.0).astype(float)
        cover = (200.0 - out) / 180.0
        assert cover[20].sum() == pytest.approx(9.0 / np.cos(angle), abs=0.05)
        assert out[20].min() == 20.0 and out[20].max() == 200.0


def test_leds_have_a_saturated_core_in_a_bloom_centred_where_drawn():
    from vsvision.vision.synthetic import add_leds

    img = add_leds(np.full((60, 80), 30, np.uint8), [[40.3, 30.7]], 3.0, 4.0, 90.0)
    assert img.dtype == np.uint8 and img[31, 40] == 255
    assert 30 < img[31, 48] < img[31, 45] < 255         # the bloom falls off
    w = np.clip(img.astype(float) - 30, 0, None)
    yy, xx = np.mgrid[0:60, 0:80]
    assert (w * xx).sum() / w.sum() == pytest.approx(40.3, abs=0.05)
    assert (w * yy).sum() / w.sum() == pytest.approx(30.7, abs=0.05)
