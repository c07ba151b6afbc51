import numpy as np

from vsvision.vision.detect import MISSING
from vsvision.vision.synthetic import draw_spots, random_layout
from vsvision.vision.track import track, track_windows

SHAPE = (256, 512)


def test_window_tracking_accuracy_with_prediction_error(rng):
    errs = []
    for _ in range(40):
        truth = random_layout(rng, 8, SHAPE, 30)
        img = draw_spots(SHAPE, truth, (3.0, 2.0), 220, 0, 2.0, rng)
        pred = truth + rng.uniform(-2.5, 2.5, truth.shape)
        b = track_windows(img, pred, noise_sigma=1.5)
        assert (b.quality != MISSING).all()
        errs.extend(np.linalg.norm(b.uv - truth, axis=1))
    errs = np.array(errs)
    assert np.sqrt(np.mean(errs**2)) <= 0.015 and errs.max() <= 0.05


def test_lost_led_is_reported_and_recovered_by_fallback(rng):
    truth = random_layout(rng, 8, SHAPE, 40)
    img = draw_spots(SHAPE, truth, 3.0, 220, 0, 2.0, rng)
    pred = truth.copy()
    pred[0] += [30.0, 0.0]            # window misses LED 0 entirely
    b = track_windows(img, pred)
    assert b.quality[0] == MISSING and np.isnan(b.uv[0]).all()
    pred[1] += [6.0, 0.0]             # far off in its window, found by the fallback detection
    b = track(img, pred, gate_px=8.0)
    assert np.linalg.norm(b.uv[1] - truth[1]) < 0.05
    assert b.quality[0] == MISSING     # nothing within the gate of its prediction


def test_missing_spot_and_nan_prediction(rng):
    img = draw_spots(SHAPE, np.array([[100.0, 100.0]]), 3.0, 220, 0, 2.0, rng)
    b = track_windows(img, np.array([[300.0, 100.0], [np.nan, np.nan], [100.4, 99.6]]))
    assert list(b.quality[:2]) == [MISSING, MISSING]
    assert np.linalg.norm(b.uv[2] - [100, 100]) < 0.05
