"""Centroid noise added after the measurement, as a wrapper around any plant
(``[measurement]`` of an experiment).

The same on every plant: the wrapped plant measures (the rendered plant through the vision
pipeline, the analytic one by projection, either with its faults), then independent Gaussian
noise of standard deviation ``(σu, σv)`` px is added to every measured point. A study that
sweeps this noise therefore acts on whichever plant it runs on.
"""

from __future__ import annotations

import numpy as np

from . import PlantWrapper

#: Noise is drawn in blocks of this many fields (one draw per field, the same stream).
BLOCK = 64


def measurement_rng(rng: np.random.Generator) -> np.random.Generator:
    """The generator of a run's ``[measurement]`` noise: the first child spawned from the run's
    generator ``rng`` (spawning leaves ``rng``'s own stream as it is)."""
    return rng.spawn(1)[0]


def noise_stream(rng: np.random.Generator, n: int, n_points: int,
                 sigma_px: np.ndarray) -> np.ndarray:
    """The first ``n`` noise draws (n, n_points, 2) px of a :class:`MeasurementNoise` fed by
    ``rng`` with standard deviations ``sigma_px`` (2,): what the wrapper adds to its first
    ``n`` measurements (the vectorised studies draw them so)."""
    return rng.standard_normal((n, n_points, 2)) * np.asarray(sigma_px, dtype=float)


class MeasurementNoise(PlantWrapper):
    """A plant whose measurements (N, 2) px get Gaussian noise ``sigma_px`` = (σu, σv) px.

    A field the wrapped plant reports as a frozen repeat of the previous one
    (:attr:`vsvision.plant.Plant.frozen`) gets the same noise as that one: the noise belongs
    to the image, so a repeated image stays a repeat.

    Parameters
    ----------
    plant : any :class:`vsvision.plant.Plant`.  sigma_px : (σu, σv) >= 0, px.
    rng : the noise's own seeded generator.
    """

    def __init__(self, plant, sigma_px, rng: np.random.Generator) -> None:
        super().__init__(plant)
        self.rng = rng
        self.sigma_px = np.asarray(sigma_px, dtype=float)
        if self.sigma_px.shape != (2,) or not (self.sigma_px >= 0).all():
            raise ValueError(f"sigma_px must be two values >= 0, got {sigma_px!r}")
        self._block = np.zeros((0, 0, 2))
        self._i = 0
        self._last_out: np.ndarray | None = None

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera (the noise stream goes on)."""
        self._last_out = None
        self.plant.reset(world_from_cam)

    def _draw(self, n_points: int) -> np.ndarray:
        if self._i >= len(self._block) or self._block.shape[1] != n_points:
            self._block = noise_stream(self.rng, BLOCK, n_points, self.sigma_px)
            self._i = 0
        self._i += 1
        return self._block[self._i - 1]

    def measure(self, parity: str, faults=None) -> np.ndarray | None:
        """The wrapped plant's measurement (N, 2) px plus noise (NaN stays NaN); None if the
        field was lost."""
        uv = self.plant.measure(parity, faults)
        if uv is None:
            return None
        noise = self._draw(len(uv))
        if self.plant.frozen and self._last_out is not None:
            return self._last_out.copy()
        self._last_out = uv + noise
        return self._last_out.copy()


__all__ = ["BLOCK", "MeasurementNoise", "measurement_rng", "noise_stream"]
