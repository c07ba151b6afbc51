"""Centroid noise added after the measurement, on either plant (``[measurement]``)."""

import numpy as np
import pytest

from vsvision.files.experiment import load_experiment
from vsvision.plant.faults import FaultyPlant
from vsvision.plant.measurement import MeasurementNoise, measurement_rng, noise_stream
from vsvision.servo.plants import make_plant
from vsvision.servo.setup import build_setup


def _setup(**ov):
    cfg, path = load_experiment("helix", ov)
    return build_setup(cfg, path)


def test_noise_has_the_set_deviation_per_axis_and_keeps_nan():
    setup = _setup(**{"analytic.noise_px": [0.0, 0.0], "measurement.noise_px": [0.3, 0.05]})
    clean = make_plant(_setup(**{"analytic.noise_px": [0.0, 0.0]}), "analytic",
                       np.random.default_rng(1))
    noisy = make_plant(setup, "analytic", np.random.default_rng(1))
    assert isinstance(noisy, MeasurementNoise)
    clean.reset(setup.world_from_cam0)
    noisy.reset(setup.world_from_cam0)
    d = np.stack([noisy.measure("even") - clean.measure("even") for _ in range(400)])
    seen = np.isfinite(d).all(axis=(0, 2))
    assert seen.sum() == 4 and np.isnan(d[:, ~seen]).all()      # out of view stays NaN
    sd = d[:, seen].reshape(-1, 2).std(axis=0)
    assert sd == pytest.approx([0.3, 0.05], rel=0.08)


def test_the_stream_is_the_runs_child_generator():
    """The analytic plant's own stream is untouched; the wrapper's is noise_stream's."""
    sigma = np.array([0.1, 0.2])
    ref = noise_stream(measurement_rng(np.random.default_rng(7)), 70, 8, sigma)
    plant = make_plant(_setup(**{"analytic.noise_px": [0.0, 0.0],
                                 "measurement.noise_px": sigma.tolist()}), "analytic",
                       np.random.default_rng(7))
    base = make_plant(_setup(**{"analytic.noise_px": [0.0, 0.0]}), "analytic",
                      np.random.default_rng(7))
    got = np.stack([plant.measure("even") - base.measure("even") for _ in range(70)])
    seen = np.isfinite(got[0]).all(axis=1)
    np.testing.assert_allclose(got[:, seen], ref[:, seen], atol=1e-12)


def test_a_frozen_field_keeps_its_noise():
    setup = _setup(**{"faults.freeze": [0.0, 10.0], "measurement.noise_px": [0.2, 0.2]})
    plant = make_plant(setup, "analytic", np.random.default_rng(3))
    assert isinstance(plant, MeasurementNoise) and isinstance(plant.plant, FaultyPlant)
    plant.reset(setup.world_from_cam0)
    a = plant.measure("even")
    b = plant.measure("even")
    assert plant.frozen and np.array_equal(a, b, equal_nan=True)   # the loop sees a repeat


def test_measurement_noise_acts_on_the_rendered_plant():
    """The same setting moves the rendered pipeline's output (it is added after it)."""
    ov = {"timing.duration_s": 1.0, "sensor.fast": True}
    plain = make_plant(_setup(**ov), "pybullet", np.random.default_rng(0))
    noisy = make_plant(_setup(**ov, **{"measurement.noise_px": [0.0, 0.5]}), "pybullet",
                       np.random.default_rng(0))
    try:
        setup = _setup(**ov)
        plain.reset(setup.world_from_cam0)
        noisy.reset(setup.world_from_cam0)
        d = np.stack([noisy.measure("even") - plain.measure("even") for _ in range(40)])
    finally:
        plain.close()
        noisy.close()
    seen = np.isfinite(d).all(axis=(0, 2))
    sd = d[:, seen].reshape(-1, 2).std(axis=0)
    assert sd[0] < 0.05 and 0.35 < sd[1] < 0.65


@pytest.mark.parametrize("bad", [[-0.1, 0.0], [0.0, float("nan")], [1.0]])
def test_bad_noise_settings_name_the_key(bad):
    from vsvision.errors import ConfigError

    with pytest.raises(ConfigError, match="measurement"):
        load_experiment("helix", {"measurement.noise_px": bad})
