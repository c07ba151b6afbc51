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


def test_the_closed_loop_in_a_cluttered_room_acquires_from_the_image_and_tracks():
    """backdrop = lab: the pipeline switches to windows, acquires the front side's LEDs from
    the first (whole) field alone, and keeps all four through 2 s of the helix."""
    import numpy as np

    from vsvision.files.experiment import load_experiment
    from vsvision.servo.plants import make_plant, run_on_plant
    from vsvision.servo.setup import build_setup

    cfg, path = load_experiment("helix", {"timing.duration_s": 2.0, "scene.backdrop": "lab"})
    setup = build_setup(cfg, path)
    plant = make_plant(setup, "pybullet", np.random.default_rng(0))
    try:
        assert plant.pipeline.mode == "windows"
        assert plant.pipeline.needs_full_field("even")      # nothing tracked yet
    finally:
        plant.close()
    log, _ = run_on_plant(setup, "pybullet", 0)
    seen = np.isfinite(log.s_meas[..., 0])[:, :4]
    assert seen[2:].mean() > 0.97
    err = np.hypot(*(log.s_meas[3:, :4] - log.s_true[1:-2, :4]).transpose(2, 0, 1))
    assert np.nanmedian(err) < 0.3                        # measured, not predicted


def test_the_closed_loop_keeps_leds_half_in_front_of_over_exposed_windows():
    """backdrop = windows (scene seed 1): the LEDs sit half in front of over-exposed windows,
    measured by their coverage alone. A jolt of the start moves them 2-3 px off their
    predictions at once (their common motion is taken out before each is gated), and the side
    acquired again while some are tracked keeps the LEDs' velocities: all four through 2 s
    (the loop stopped safely at 0.9 s, every LED lost)."""
    import numpy as np

    from vsvision.files.experiment import load_experiment
    from vsvision.servo.plants import run_on_plant
    from vsvision.servo.setup import build_setup

    cfg, path = load_experiment("helix", {"timing.duration_s": 2.0, "scene.backdrop": "windows",
                                          "scene.seed": 1})
    log, _ = run_on_plant(build_setup(cfg, path), "pybullet", 0)
    seen = np.isfinite(log.s_meas[..., 0])[:, :4]
    assert len(seen) >= 50 and seen[2:].mean() > 0.9
