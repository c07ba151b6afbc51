"""Fault injection, as a wrapper around any plant (``[faults]`` of an experiment, or
``vsvision run --fault NAME=VALUE``).

Per field the wrapper draws, from its own seeded generator: LEDs not seen (``dropout``, per LED
and field; ``occlusion`` of one LED over an interval), reflections (``spurious``: a Poisson
number of bright blobs per field), a lost field (``drop_frames``), an extra delivery delay
(``jitter_s``, uniform in [0, jitter_s]), a frozen image (``freeze``: the field of the
interval's start delivered again), and bursts of image noise (``noise_burst``). The rendered
plant puts them in the image, before the vision pipeline (LEDs not drawn, spots drawn, noise
added); the analytic plant applies their effect to its measurement (a reflection within the
labelling gate of an LED is taken for it; elsewhere it is rejected).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class FrameFaults:
    """The faults of one field: ``hidden`` (8,) LEDs not seen, ``spurious`` (K, 2) px
    reflections, ``noise_factor`` on the sensor's noise."""

    hidden: np.ndarray
    spurious: np.ndarray
    noise_factor: float = 1.0


class FaultyPlant:
    """A plant whose camera suffers the faults of ``settings`` (a ``FaultsSection``).

    Attributes
    ----------
    extra_delay_s : the delivery delay drawn for the last field, s.
    frozen : the last field delivered was a frozen repeat of an earlier one.
    counts : how many of each fault were injected.
    """

    def __init__(self, plant, settings, rng: np.random.Generator) -> None:
        self.plant, self.f, self.rng = plant, settings, rng
        self.extra_delay_s = 0.0
        self.frozen = False
        self._frozen: np.ndarray | None = None
        self.counts = {"hidden": 0, "spurious": 0, "dropped": 0, "frozen": 0}

    # the Plant members, passed through
    @property
    def time_s(self) -> float:
        return self.plant.time_s

    @property
    def world_from_cam(self) -> np.ndarray:
        return self.plant.world_from_cam

    def reset(self, world_from_cam: np.ndarray) -> None:
        self._frozen = None
        self.plant.reset(world_from_cam)

    def step(self, screw: np.ndarray, dt: float):
        return self.plant.step(screw, dt)

    def close(self) -> None:
        getattr(self.plant, "close", lambda: None)()

    @property
    def last_image(self):
        return getattr(self.plant, "last_image", None)

    def _in(self, interval, t: float) -> bool:
        return interval is not None and interval[0] <= t < interval[1]

    def measure(self, parity: str) -> np.ndarray | None:
        """The field's LED pixels (8, 2) with the faults drawn for it, or None if it is lost."""
        f, rng, t = self.f, self.rng, self.plant.time_s
        self.frozen = False
        self.extra_delay_s = float(rng.uniform(0.0, f.jitter_s)) if f.jitter_s > 0 else 0.0
        if f.drop_frames > 0 and rng.random() < f.drop_frames:
            self.counts["dropped"] += 1
            return None
        if self._in(f.freeze, t):
            if self._frozen is not None:
                self.counts["frozen"] += 1
                self.frozen = True
                return self._frozen.copy()
        hidden = rng.random(8) < f.dropout if f.dropout > 0 else np.zeros(8, bool)
        for led, t0, t1 in f.occlusion:
            if t0 <= t < t1:
                hidden[int(led)] = True
        k = int(rng.poisson(f.spurious)) if f.spurious > 0 else 0
        cam = self.plant.field_cams[parity] if hasattr(self.plant, "field_cams") else \
            self.plant.world.field_cams[parity]
        spur = rng.uniform((0, 0), (cam.width - 1, cam.height - 1), (k, 2))
        burst = f.noise_burst
        factor = burst[2] if burst is not None and burst[0] <= t < burst[1] else 1.0
        self.counts["hidden"] += int(hidden.sum())
        self.counts["spurious"] += k
        uv = self.plant.measure(parity, FrameFaults(hidden, spur, factor))
        # the first field of a freeze interval is the one delivered again
        self._frozen = uv.copy() if self._in(f.freeze, t) else None
        return uv


__all__ = ["FaultyPlant", "FrameFaults"]
