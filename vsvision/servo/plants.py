"""The two plants an experiment runs on (both implement :class:`vsvision.plant.Plant`).

``pybullet``: the PyBullet world renders the field and the vision pipeline measures it
(:class:`RenderedPlant`); ``analytic``: :class:`vsvision.plant.analytic.AnalyticPlant`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..vision.pipeline import VisionPipeline
from .setup import Setup

RENDERERS = ("pybullet", "analytic")


class RenderedPlant:
    """The PyBullet world seen through the vision pipeline.

    Attributes
    ----------
    world : :class:`vsvision.plant.pybullet_world.PyBulletWorld`.
    pipeline : :class:`vsvision.vision.pipeline.VisionPipeline` (one labeller per field).
    last_image : the last field rendered, (H, W) — with ``full_images``, the field rendered
        again at full fidelity (for a video: fast mode shows the scene around the LEDs only),
        its noise from a generator of its own so that the measured fields do not change.
    """

    def __init__(self, world, pipeline: VisionPipeline, full_images: bool = False) -> None:
        self.world, self.pipeline = world, pipeline
        self.full_images = full_images and world.fast
        self._image_noise = None
        if self.full_images:
            from ..plant.sensor import NoiseSource

            self._image_noise = NoiseSource(world.field_cams["even"].shape,
                                            world.rng.spawn(1)[0], world.sensor.noise_pool)
        self.last_image: np.ndarray | None = None
        self.extra_delay_s = 0.0          # delivered on time
        self.frozen = False
        self._frame = 0

    @property
    def time_s(self) -> float:
        """Plant time, s."""
        return self.world.time_s

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera (4, 4); the vision starts cold."""
        self.world.reset(world_from_cam)
        self.pipeline.reset()
        self._frame = 0

    def step(self, screw: np.ndarray, dt: float):
        """Apply the camera screw (6,) for ``dt`` s."""
        return self.world.step(screw, dt)

    @property
    def world_from_cam(self) -> np.ndarray:
        """True camera pose (4, 4)."""
        return self.world.world_from_cam

    def measure(self, parity: str, faults=None) -> np.ndarray:
        """Render field ``parity`` now and measure it: LED pixels (8, 2), NaN not found (or
        measured doubtfully: :attr:`vsvision.vision.pipeline.FieldResult.doubtful`).

        ``faults`` (:class:`vsvision.plant.faults.FrameFaults`) go into the image: hidden LEDs
        are not drawn, reflections are drawn as LED-sized spots, the noise is scaled."""
        # a field the pipeline searches whole is rendered whole, also in fast mode
        full = self.pipeline.mode == "windows" and self.pipeline.needs_full_field(parity)
        if faults is None:
            img = self.world.render_field(parity, full=full)
        else:
            img = self._faulty_field(parity, faults, full)
        self.last_image = img if not self.full_images else self.world.render_field(
            parity, hidden=None if faults is None else faults.hidden, full=True,
            noise=self._image_noise)
        res = self.pipeline.process(img, self._frame, source="rendered field", field=parity)
        self._frame += 1
        # (an LED measured doubtfully is no measurement for the loop: the controller predicts
        # it from the others, which place it better)
        return res.led_uv(doubtful=False)

    def field_camera(self, parity: str):
        """True intrinsics of field ``parity``."""
        return self.world.field_cams[parity]

    def close(self) -> None:
        """Release PyBullet."""
        self.world.close()

    def _faulty_field(self, parity: str, faults, full: bool = False) -> np.ndarray:
        from ..vision.synthetic import draw_spots

        sensor = self.world.sensor
        if faults.noise_factor != 1.0:
            from dataclasses import replace

            self.world.sensor = replace(sensor, read_noise=sensor.read_noise
                                        * faults.noise_factor, noise_pool=False)
        try:
            img = self.world.render_field(parity, hidden=faults.hidden, full=full)
        finally:
            self.world.sensor = sensor
        if len(faults.spurious):
            spots = draw_spots(img.shape, faults.spurious, (3.0, 2.0), sensor.led_peak, 0.0,
                               dtype=np.float32)
            top = np.iinfo(img.dtype).max if img.dtype.kind == "u" else np.inf
            img = np.clip(img.astype(np.float32) + spots, 0, top).astype(img.dtype)
        return img


def make_plant(setup: Setup, renderer: str, rng: np.random.Generator,
               full_images: bool = False):
    """The plant ``renderer`` (``pybullet`` or ``analytic``) of an experiment, wrapped in
    :class:`vsvision.plant.faults.FaultyPlant` when its ``[faults]`` inject any (their
    generator is drawn from ``rng``), then in
    :class:`vsvision.plant.measurement.MeasurementNoise` when ``[measurement]`` adds noise
    (its generator: :func:`vsvision.plant.measurement.measurement_rng`). ``full_images``:
    the rendered plant keeps full-fidelity images (:class:`RenderedPlant`)."""
    if renderer == "analytic":
        plant = setup.make_analytic(rng)
    elif renderer == "pybullet":
        world = setup.make_world(rng)
        # the black world: whole-field detection, as the paper's vision; a real scene: windows
        pipeline = VisionPipeline(setup.camera, setup.cube, field=setup.cfg.timing.field,
                                  face=setup.cfg.start.face,
                                  mode="windows" if setup.cfg.scene.active else "field",
                                  backoff=False)
        plant = RenderedPlant(world, pipeline, full_images)
    else:
        raise ConfigError(f"unknown renderer {renderer!r} (choose {' or '.join(RENDERERS)})")
    faults = setup.cfg.faults
    if faults.active:
        from ..plant.faults import FaultyPlant

        plant = FaultyPlant(plant, faults, np.random.default_rng(rng.integers(2 ** 63)))
    meas = setup.cfg.measurement
    if meas.active:
        from ..plant.measurement import MeasurementNoise, measurement_rng

        plant = MeasurementNoise(plant, meas.noise_px, measurement_rng(rng))
    return plant


def run_on_plant(setup: Setup, renderer: str, seed: int, plan=None, progress=False,
                 keep_images: bool = False, fast_path: bool = True, label: str = ""):
    """Make the plant ``renderer`` of ``setup`` seeded by ``seed`` (:func:`make_plant`), run
    the closed loop on it (:func:`vsvision.servo.loop.run_loop`, ``plan`` and ``fast_path`` as
    there) and
    close it, also when the loop fails; returns the :class:`~vsvision.servo.log.RunLog`
    and the (closed) plant."""
    from .loop import run_loop

    plant = make_plant(setup, renderer, np.random.default_rng(seed), full_images=keep_images)
    try:
        log = run_loop(setup, plant, plan, progress=progress, keep_images=keep_images,
                       fast_path=fast_path, label=label)
    finally:
        plant.close()
    return log, plant


__all__ = ["RENDERERS", "RenderedPlant", "make_plant", "run_on_plant"]
