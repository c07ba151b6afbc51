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

from . import PlantWrapper


@dataclass
class FrameFaults:
    """The faults of one field: ``hidden`` (8,) LEDs not seen, ``spurious`` (K, 2) px
    reflections, ``noise_factor`` on the sensor's noise."""

    hidden: np.ndarray
    spurious: np.ndarray
    noise_factor: float = 1.0


class FaultyPlant(PlantWrapper):
    """A plant whose camera suffers the faults of ``settings`` (a ``FaultsSection``); works
    through the :class:`~vsvision.plant.Plant` members only.

    Attributes
    ----------
    extra_delay_s : the delivery delay drawn for the last field, s.
    frozen : the last field delivered was a frozen repeat of an earlier one.
    counts : how many of each fault were injected.
    """

    def __init__(self, plant, settings, rng: np.random.Generator) -> None:
        super().__init__(plant)
        self.f, self.rng = settings, rng
        self._delay_s = 0.0
        self._was_frozen = False
        self._frozen: np.ndarray | None = None
        self.counts = {"hidden": 0, "spurious": 0, "dropped": 0, "frozen": 0}

    @property
    def extra_delay_s(self) -> float:
        """The delivery delay drawn for the last field, s."""
        return self._delay_s

    @property
    def frozen(self) -> bool:
        """The last field delivered was a frozen repeat."""
        return self._was_frozen

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera (4, 4); no image is frozen."""
        self._frozen = None
        self.plant.reset(world_from_cam)

    def _in(self, interval, t: float) -> bool:
        return interval is not None and interval[0] <= t < interval[1]

    def measure(self, parity: str, faults: FrameFaults | None = None) -> np.ndarray | None:
        """The field's points (N, 2) px with the faults drawn for it, or None if it is lost
        (``faults`` from an outer wrapper are not combined: this wrapper draws its own)."""
        f, rng, t = self.f, self.rng, self.plant.time_s
        self._was_frozen = False
        self._delay_s = float(rng.uniform(0.0, f.jitter_s)) if f.jitter_s > 0 else 0.0
        if f.drop_frames > 0 and rng.random() < f.drop_frames:
            self.counts["dropped"] += 1
            return None
        if self._in(f.freeze, t):
            if self._frozen is not None:
                self.counts["frozen"] += 1
                self._was_frozen = True
                return self._frozen.copy()
        hidden = rng.random(8) < f.dropout if f.dropout > 0 else np.zeros(8, bool)
        for led, t0, t1 in f.occlusion:
            if t0 <= t < t1:
                hidden[int(led)] = True
        k = int(rng.poisson(f.spurious)) if f.spurious > 0 else 0
        cam = self.plant.field_camera(parity)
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
