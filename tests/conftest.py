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
settings.register_profile("vsvision", deadline=None)
settings.load_profile("vsvision")
