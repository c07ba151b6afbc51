import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.errors import InputError
from vsvision.vision.detect import (
    BORDER,
    MERGED,
    OK,
    SATURATED,
    DetectorParams,
    auto_threshold,
    detect,
    field_stats,
    measure_windows,
    noise_sigma,
)
from vsvision.vision.synthetic import draw_spots, random_layout

SHAPE = (256, 512)


def nearest_errors(found, truth):
    d = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2)
    return d.min(axis=1), d.argmin(axis=1)


@pytest.mark.parametrize("radii", [3.0, (3.0, 2.0)], ids=["disc-r3", "field-ellipse-3x2"])
def test_subpixel_accuracy_on_noisy_antialiased_spots(radii, rng):
    """The detection bound: all 8 found, none spurious, RMS <= 0.015 px, max <= 0.05 px."""
    errs = []
    for _ in range(40):
        truth = random_layout(rng, 8, SHAPE, 30)
        img = draw_spots(SHAPE, truth, [radii] * 8 if np.ndim(radii) else radii, 220, 0, 2.0, rng)
        blobs = detect(img)
        assert len(blobs) == 8
        d, which = nearest_errors(blobs.uv, truth)
        assert len(set(which)) == 8
        assert (blobs.quality == OK).all()
        errs.extend(d)
    errs = np.array(errs)
    assert np.sqrt(np.mean(errs**2)) <= 0.015
    assert errs.max() <= 0.05


def test_noise_free_centroid_equals_the_pixel_grid_centroid(rng):
    """Without noise, the window centroid is the intensity centroid of the spot's own pixels;
    that differs from the true centre only by the sampling ('pixel locking') error of small
    spots, a few thousandths of a pixel."""
    truth = random_layout(rng, 8, SHAPE, 30)
    img = draw_spots(SHAPE, truth, (3.0, 2.0), 220, 0, 0.0, dtype=np.float32)
    blobs = detect(img, DetectorParams(min_contrast=1))
    v, u = np.mgrid[: SHAPE[0], : SHAPE[1]]
    for c, got in zip(truth, blobs.uv[nearest_errors(blobs.uv, truth)[1].argsort()], strict=True):
        m = (np.abs(u - c[0]) < 6) & (np.abs(v - c[1]) < 6)
        grid = np.array([(img * u * m).sum(), (img * v * m).sum()]) / (img * m).sum()
        assert np.linalg.norm(got - grid) < 3e-3        # the support cut-off
        assert np.linalg.norm(got - c) < 0.015


def test_spurious_and_missing(rng):
    truth = random_layout(rng, 7, SHAPE, 40)
    img = draw_spots(SHAPE, truth, 3.0, 220, 0, 2.0, rng)
    assert len(detect(img)) == 7
    # a small speck and a long streak (reflection on an edge) are rejected as not LED-like
    img[10, 10] = 255
    img[200:203, 20:80] = 200
    blobs = detect(img)
    assert len(blobs) == 7


def test_merged_blobs_are_flagged(rng):
    truth = np.array([[100.0, 60.0], [300.0, 60.0], [100.0, 200.0], [300.0, 200.0],
                      [200.0, 128.0], [205.6, 128.3]])
    img = draw_spots(SHAPE, truth, 3.0, 220, 0, 2.0, rng)
    blobs = detect(img)
    assert len(blobs) == 5
    merged = blobs.quality == MERGED
    assert merged.sum() == 1
    assert np.linalg.norm(blobs.uv[merged][0] - [202.8, 128.15]) < 0.5
    # vertical merge in a field (3x2 ellipses): caught by its area
    truth2 = np.array([[100.0, 60.0], [300.0, 60.0], [100.0, 200.0], [200.0, 128.0],
                       [200.2, 131.8]])
    blobs = detect(draw_spots(SHAPE, truth2, (3.0, 2.0), 220, 0, 2.0, rng))
    assert (blobs.quality == MERGED).sum() == 1 and len(blobs) == 4


def test_border_and_saturated_flags(rng):
    truth = np.array([[1.5, 100.0], [300.0, 100.0], [200.0, 50.0]])
    img = draw_spots(SHAPE, truth, 3.0, 300, 0, 0.0)     # clipped at 255: saturated
    blobs = detect(img)
    q = {tuple(np.round(u)): k for u, k in zip(blobs.uv, blobs.quality, strict=True)}
    assert BORDER in q.values()
    assert SATURATED in q.values()


def test_16_bit_and_float_images(rng):
    truth = random_layout(rng, 8, SHAPE, 30)
    img16 = draw_spots(SHAPE, truth, 3.0, 220 * 256, 0, 2.0 * 256, rng, dtype=np.uint16)
    d, _ = nearest_errors(detect(img16).uv, truth)
    assert d.max() < 0.05
    imgf = img16.astype(np.float32) / 65535
    assert len(detect(imgf, DetectorParams(min_contrast=0.05))) == 8


def test_flat_image_has_no_blobs():
    assert len(detect(np.full(SHAPE, 40, np.uint8))) == 0


def test_bad_images():
    with pytest.raises(InputError):
        detect(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputError):
        detect(np.zeros((4, 4), np.int32))
    bad = np.zeros((40, 50), np.float32)
    bad[3, 4] = np.nan
    with pytest.raises(InputError, match="NaN"):
        detect(bad)
    with pytest.raises(InputError, match="empty"):
        detect(np.zeros((0, 5), np.float64))


def test_fixed_threshold_and_windows(rng):
    truth = np.array([[50.3, 40.7]])
    img = draw_spots((100, 100), truth, 3.0, 200, 10, 0.0)
    blobs = detect(img, DetectorParams(threshold=100))
    assert blobs.uv[0] == pytest.approx(truth[0], abs=0.01)
    uv, area, peak, contrast = measure_windows(img, np.array([[42, 33]]), (15, 17))
    assert uv[0] == pytest.approx(truth[0], abs=0.01)
    assert peak[0] == 210 and contrast[0] == pytest.approx(200)
    assert 20 < area[0] < 35


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), h=st.integers(1, 300), w=st.integers(1, 600),
       dtype=st.sampled_from(["uint8", "uint16", "float32"]), spread=st.integers(0, 255))
def test_the_noise_alone_is_the_field_statistics_noise(seed, h, w, dtype, spread):
    """Any image size and type: the noise estimate the point pipeline takes per image is
    field_stats' to the last bit, and robust (a median): noise of σ 4 reads about 4."""
    rng = np.random.default_rng(seed)
    img = (rng.integers(0, spread + 1, (h, w)) + 100).astype(dtype)
    assert noise_sigma(img) == field_stats(img)[3]


def test_the_noise_of_gaussian_noise_is_its_sigma(rng):
    img = np.clip(rng.normal(60.0, 4.0, (288, 384)), 0, 255).astype(np.uint8)
    img[100:140, 100:300] = 255                          # (a bright area: no noise)
    assert noise_sigma(img) == pytest.approx(4.0, rel=0.3)


@pytest.mark.parametrize(("effect", "within_px"),
                         [("over_exposed", 0.5), ("gamma", 0.5), ("defocus", 1.0)])
def test_leds_on_a_side_above_the_threshold_are_found_over_its_level(effect, within_px,
                                                                      helix_start_field):
    """A real PyBullet render of the helix's start through a camera's gain of 2.5, a gamma of
    0.5 or a defocus of σ = 2 px: the cube's grey side is above the automatic threshold, the
    LEDs in one region with it, too large to be a blob. The threshold taken again over the
    side's level finds the four LEDs, each within 0.5 px of where the untouched render puts
    them (1 px defocused: blurred half over the side, half over the black)."""
    from vsvision.vision.synthetic import camera_effect

    raw = helix_start_field
    ref = detect(raw)
    assert len(ref) == 4
    img = camera_effect(raw, effect, np.random.default_rng(1))
    t, _ = auto_threshold(img, DetectorParams())
    assert np.count_nonzero(img > t) > 2000                  # the side, above the threshold
    got = detect(img)
    assert len(got) == 4
    d = np.linalg.norm(got.uv[:, None] - ref.uv[None], axis=2).min(axis=1)
    assert d.max() < within_px
