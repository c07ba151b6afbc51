import os

import numpy as np
import pytest

from vsvision.files.camera import default_camera
from vsvision.files.target import load_cube


@pytest.fixture
def cam():
    return default_camera()


@pytest.fixture
def cube():
    return load_cube()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


from hypothesis import settings  # noqa: E402

# Shared machines are noisy: property tests are judged on their properties, never on time.
# In CI (the CI variable set) the examples are drawn from a fixed seed, the same on every run;
# elsewhere they are new each run (and a failure found is replayed from .hypothesis/).
settings.register_profile("vsvision", deadline=None)
settings.register_profile("vsvision-ci", deadline=None, derandomize=True,
                          database=None)
settings.load_profile("vsvision-ci" if os.environ.get("CI") else "vsvision")


@pytest.fixture(scope="session")
def plate():
    """The embedded 4-dot plate, on a 13.5 cm plate (dots 7 mm from its edges)."""
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource

    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    doc["body"]["size_m"] = [0.135, 0.135, 0.005]
    return parse_target(doc, "dot_plate.toml")


@pytest.fixture(scope="session")
def cam384():
    """A 384x288 progressive camera, as many lab cameras."""
    from vsvision.camera import CameraIntrinsics

    return CameraIntrinsics(fx=450.0, fy=450.0, u0=191.5, v0=143.5, width=384, height=288)


@pytest.fixture(scope="session")
def sweep(plate, cam384):
    """60 frames of the plate in clutter, swinging by up to ~15 px per frame (seed 3)."""
    from vsvision.vision.synthetic import planar_sequence

    return list(planar_sequence(plate, cam384, np.random.default_rng(3), 60, "sweep"))


@pytest.fixture(scope="session")
def helix_start_field():
    """The even field the helix's camera sees at its start, black world, a full PyBullet
    render (read noise σ = 1, world seed 0)."""
    from vsvision.files.experiment import load_experiment
    from vsvision.servo.setup import build_setup

    cfg, path = load_experiment("helix")
    world = build_setup(cfg, path).make_world(np.random.default_rng(0))
    try:
        return world.render_field("even", full=True)
    finally:
        world.close()
