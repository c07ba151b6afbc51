"""The rendered plant: PyBullet fields through the real vision pipeline."""

import numpy as np

from vsvision.files.experiment import load_experiment
from vsvision.servo.plants import RenderedPlant, make_plant
from vsvision.servo.setup import build_setup


def test_rendered_plant_measures_the_leds_it_renders():
    cfg, path = load_experiment("cube_edge")
    setup = build_setup(cfg, path)
    plant = make_plant(setup, "pybullet", np.random.default_rng(0))
    assert isinstance(plant, RenderedPlant)
    try:
        plant.reset(setup.world_from_cam0)
        uv = plant.measure("even")
        truth, vis = plant.world.led_truth("even")
        assert vis.sum() == 4 and np.isfinite(uv[vis]).all() and np.isnan(uv[~vis]).all()
        assert np.abs(uv[vis] - truth[vis]).max() < 0.1
        assert plant.last_image.shape == (256, 512)
        plant.step(np.array([0.02, 0, 0, 0, 0, 0]), 0.04)
        assert plant.time_s > 0
        uv2 = plant.measure("odd")
        t2, v2 = plant.world.led_truth("odd")
        assert np.abs(uv2[v2] - t2[v2]).max() < 0.1
        # a reset starts the vision cold again (labels from the geometry)
        plant.reset(setup.world_from_cam0)
        np.testing.assert_allclose(plant.measure("even")[vis], uv[vis], atol=0.1)
    finally:
        plant.close()


def test_run_on_plant_closes_the_world_also_when_the_loop_fails(monkeypatch):
    import pytest

    from vsvision.servo import loop, plants

    cfg, path = load_experiment("helix", {"timing.duration_s": 0.4})
    setup = build_setup(cfg, path)
    log, plant = plants.run_on_plant(setup, "pybullet", 0)
    assert log.n == 11 and plant.world.cid is None
    made = []
    real_make = plants.make_plant
    monkeypatch.setattr(plants, "make_plant",
                        lambda *a, **k: made.append(real_make(*a, **k)) or made[-1])

    def interrupted(setup, plant, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(loop, "run_loop", interrupted)
    with pytest.raises(KeyboardInterrupt):
        plants.run_on_plant(setup, "pybullet", 0)
    assert made and made[0].world.cid is None
