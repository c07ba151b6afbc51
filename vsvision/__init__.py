"""vsvision: image-based visual servoing that tracks camera trajectories in image space.

Reproduces Berry, Martinet & Gallice, *Visual feedback in camera motion generation*, on a real
pixel pipeline. ``import vsvision as vs`` is light: every name below is imported on first use
(OpenCV, PyBullet, numba and matplotlib load only where they are used).

- camera and target: :class:`CameraIntrinsics`, :func:`load_camera`, :func:`default_camera`,
  :class:`LedCube`, :func:`load_cube`;
- control: :func:`interaction_matrix`, :func:`interaction_matrix_px`, :func:`tracking_law`,
  :func:`weighted_pinv`, :func:`feature_weights`, :func:`saturate`;
- references: :class:`ConstantScrew`, :class:`Helix`, :class:`Sequence`,
  :func:`rotation_about_axis`, :func:`feature_reference`;
- plants: :class:`Plant`, :class:`PlantWrapper`, :class:`StepReport`, :class:`AnalyticPlant`,
  :class:`RenderedPlant`, :class:`FaultyPlant`, :class:`MeasurementNoise`, :func:`make_plant`;
- vision: :class:`VisionPipeline`;
- experiments: :func:`load_experiment`, :func:`load_setup`, :class:`Controller`,
  :class:`StepRecord`, :func:`run_loop`, :func:`run_experiment`, :func:`run_metrics`;
- studies: :class:`RunSpec`, :func:`run_study`, :func:`run_named`;
- errors: :class:`VsvisionError`, :class:`ConfigError`, :class:`InputError`,
  :class:`SafeStop`.
"""

from __future__ import annotations

from importlib import import_module

from ._version import __version__

_LAZY = {
    "CameraIntrinsics": "camera", "load_camera": "files.camera",
    "default_camera": "files.camera", "LedCube": "target", "load_cube": "files.target",
    "interaction_matrix": "control.interaction", "interaction_matrix_px": "control.interaction",
    "tracking_law": "control.law", "weighted_pinv": "control.law",
    "feature_weights": "control.law", "saturate": "control.law",
    "ConstantScrew": "reference.screws", "Helix": "reference.screws",
    "Sequence": "reference.screws", "rotation_about_axis": "reference.screws",
    "feature_reference": "reference.features",
    "Plant": "plant", "PlantWrapper": "plant", "StepReport": "plant",
    "AnalyticPlant": "plant.analytic", "FaultyPlant": "plant.faults",
    "MeasurementNoise": "plant.measurement",
    "RenderedPlant": "servo.plants", "make_plant": "servo.plants",
    "VisionPipeline": "vision.pipeline",
    "load_experiment": "files.experiment", "load_setup": "servo.setup",
    "Controller": "servo.api", "StepRecord": "servo.api", "run_loop": "servo.loop",
    "run_metrics": "servo.metrics", "run_experiment": "app.run",
    "RunSpec": "studies.runner", "run_study": "studies.runner", "run_named": "studies.named",
    "VsvisionError": "errors", "ConfigError": "errors", "InputError": "errors",
    "SafeStop": "errors",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vsvision' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = ["__version__", *_LAZY]
