import numpy as np
import pytest

from vsvision.camera import CameraIntrinsics
from vsvision.plant.sensor import NoiseSource, SensorModel, composite_leds, finish, led_coverage

CAM = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256)


def test_coverage_integrates_ellipse_area():
    uv = np.array([[20.3, 15.7]])
    radii = np.array([[3.0, 2.0]])
    cov = led_coverage(uv, radii, np.array([[10, 8]]), 16, 20, 32)
    assert cov.sum() == pytest.approx(np.pi * 6, rel=2e-3)
    v, u = np.mgrid[:16, :20]
    c = np.array([(cov[0] * u).sum(), (cov[0] * v).sum()]) / cov[0].sum() + [10, 8]
    assert c == pytest.approx(uv[0], abs=0.01)


def test_led_composited_over_scene_and_hidden_by_depth():
    sensor = SensorModel(led_peak=200.0)
    scene = np.full((256, 512), 50.0, np.float32)
    pts = np.array([[0.0, 0.0, 0.8], [0.1, 0.05, 0.8]])
    depth = np.full((256, 512), 5.0, np.float32)
    depth[:, 300:] = 0.5                    # something nearer hides the second LED
    img = scene.copy()
    composite_leds(img, CAM, pts[None], 0.004, sensor, depth)
    assert img.max() == pytest.approx(200.0)          # "over": the LED replaces the scene
    u2, v2 = CAM.project(pts[1:])[0]
    assert (img[int(v2) - 3: int(v2) + 4, int(u2) - 3: int(u2) + 4] == 50).all()


def test_finish_noise_is_seeded_and_saturates():
    sensor = SensorModel(read_noise=2.0, saturation=255.0)
    img = np.full((256, 512), 300.0, np.float32)
    img[:, :10] = 10.0
    a = finish(img, sensor, NoiseSource((256, 512), np.random.default_rng(1)))
    b = finish(img, sensor, NoiseSource((256, 512), np.random.default_rng(1)))
    assert (a == b).all() and a.dtype == np.uint8
    assert a[:, 20:].min() == 255
    assert 1.5 < a[:, :10].std() < 2.5
    c = finish(img, SensorModel(read_noise=2.0, bit_depth=16, saturation=4095.0),
               NoiseSource((256, 512), np.random.default_rng(1), pool=False))
    assert c.dtype == np.uint16


def test_shot_noise_grows_with_signal():
    sensor = SensorModel(read_noise=0.0, shot_gain=1.0)
    img = np.full((256, 512), 100.0, np.float32)
    out = finish(img, sensor, NoiseSource((256, 512), np.random.default_rng(3), pool=False))
    assert out.std() == pytest.approx(10.0, rel=0.05)


def test_blur_and_bloom_keep_the_centroid():
    pts = np.array([[0.02, -0.01, 0.7]])
    uv = CAM.project(pts)[0]
    for sensor in (SensorModel(blur_sigma_px=1.0), SensorModel(led_peak=600.0, bloom_fraction=0.3)):
        img = np.zeros((256, 512), np.float32)
        composite_leds(img, CAM, pts[None], 0.004, sensor, None)
        v, u = np.mgrid[:256, :512]
        c = np.array([(img * u).sum(), (img * v).sum()]) / img.sum()
        assert c == pytest.approx(uv, abs=0.02)


def test_motion_blur_spreads_the_led_along_its_path_without_clipping():
    """A spot moving 6 px during the exposure keeps its full energy and its mid-exposure
    centroid."""
    sensor = SensorModel(motion_blur_samples=16)
    start = np.array([0.0, 0.0, 0.8])
    shift = np.array([6 * 0.8 / CAM.fx, 0.0, 0.0])
    taus = (np.arange(16) + 0.5) / 16 - 0.5
    centres = np.stack([[start + t * shift] for t in taus])            # (16, 1, 3)
    blurred = np.zeros((256, 512), np.float32)
    composite_leds(blurred, CAM, centres, 0.004, sensor, None)
    still = np.zeros((256, 512), np.float32)
    composite_leds(still, CAM, start[None, None], 0.004, SensorModel(), None)
    assert blurred.sum() == pytest.approx(still.sum(), rel=5e-3)   # supersampling: ~0.3 %
    v, u = np.mgrid[:256, :512]
    c = np.array([(blurred * u).sum(), (blurred * v).sum()]) / blurred.sum()
    assert c == pytest.approx(CAM.project(start[None])[0], abs=0.02)
    width = [np.ptp(np.flatnonzero(img.sum(axis=0))) for img in (blurred, still)]
    assert width[0] > width[1] + 4
