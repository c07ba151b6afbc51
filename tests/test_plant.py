"""The Plant protocol: every plant the package ships passes the same conformance checks."""

import numpy as np
import pytest

from vsvision.camera import CameraIntrinsics
from vsvision.files.experiment import load_experiment
from vsvision.plant import Plant, PlantWrapper, StepReport
from vsvision.servo.plants import make_plant
from vsvision.servo.setup import build_setup

KINDS = {
    "analytic": ("analytic", {}),
    "pybullet": ("pybullet", {"sensor.fast": True}),
    "faults(analytic)": ("analytic", {"faults.dropout": 0.5, "faults.jitter_s": 0.02}),
    "faults(pybullet)": ("pybullet", {"sensor.fast": True, "faults.spurious": 1.0}),
    "measurement(analytic)": ("analytic", {"measurement.noise_px": [0.1, 0.1]}),
    "measurement(faults(analytic))": ("analytic", {"measurement.noise_px": [0.1, 0.1],
                                                   "faults.freeze": [0.0, 1.0]}),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_plant_conforms(kind):
    renderer, ov = KINDS[kind]
    cfg, path = load_experiment("helix", ov)
    setup = build_setup(cfg, path)
    plant = make_plant(setup, renderer, np.random.default_rng(0))
    try:
        assert isinstance(plant, Plant)
        assert isinstance(plant, PlantWrapper) == ("(" in kind)
        plant.reset(setup.world_from_cam0)
        assert plant.time_s == 0.0
        np.testing.assert_allclose(plant.world_from_cam, setup.world_from_cam0, atol=1e-9)
        for parity in ("even", "odd"):
            cam = plant.field_camera(parity)
            assert isinstance(cam, CameraIntrinsics) and (cam.width, cam.height) == (512, 256)
        seen = 0
        for _ in range(5):
            uv = plant.measure("even")
            assert uv is None or (uv.shape == (8, 2) and uv.dtype == float)
            seen += uv is not None and int(np.isfinite(uv).all(axis=1).sum())
            assert isinstance(plant.extra_delay_s, float) and plant.extra_delay_s >= 0
            assert isinstance(plant.frozen, bool)
            img = plant.last_image
            assert img is None if renderer == "analytic" else img.shape == (256, 512)
        assert seen > 0
        rep = plant.step(np.array([0.01, 0, 0, 0, 0, 0.0]), 0.04)
        assert isinstance(rep, StepReport) and plant.time_s == pytest.approx(0.04)
        assert plant.world_from_cam[:3, 3] != pytest.approx(setup.world_from_cam0[:3, 3])
    finally:
        plant.close()
    plant.close()                                              # idempotent


def test_a_plant_of_ones_own_runs_the_loop():
    """The loop needs nothing beyond the protocol: a minimal plant written here runs it."""
    from vsvision.servo.loop import run_loop

    cfg, path = load_experiment("helix", {"timing.duration_s": 1.0,
                                          "controller.intrinsics": "camera.toml"})
    setup = build_setup(cfg, path)
    inner = make_plant(setup, "analytic", np.random.default_rng(0))

    class Mine:                                  # delegates by hand: no PlantWrapper
        extra_delay_s, last_image, frozen = 0.0, None, False

        @property
        def time_s(self):
            return inner.time_s

        @property
        def world_from_cam(self):
            return inner.world_from_cam

        def reset(self, pose):
            inner.reset(pose)

        def step(self, screw, dt):
            return inner.step(screw, dt)

        def field_camera(self, parity):
            return inner.field_camera(parity)

        def measure(self, parity, faults=None):
            return inner.measure(parity)

        def close(self):
            pass

    mine = Mine()
    assert isinstance(mine, Plant)
    log = run_loop(setup, mine, progress=False)
    assert log.status == "completed" and log.n == 26
