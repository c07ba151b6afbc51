"""Plants: what the control loop drives and what the camera sees.

A plant takes a camera-frame velocity screw, moves, and measures the LEDs' image positions.
:class:`Plant` is the narrow interface the control loop uses. Two implementations ship: the
PyBullet world seen through the vision pipeline (:class:`vsvision.experiment.plants.RenderedPlant`
over :mod:`.pybullet_world`, the only module importing pybullet) and the analytic plant
(:mod:`.analytic`: exact kinematics, projected LEDs plus a noise model). A real robot and camera
implement the same four members.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class StepReport:
    """What happened during one plant step.

    Attributes
    ----------
    velocity_saturated : a joint velocity limit scaled the command down.
    position_limited : a joint reached a position limit (it was stopped there).
    scale : the factor applied to the command by velocity saturation (1: none).
    """

    velocity_saturated: bool = False
    position_limited: bool = False
    scale: float = 1.0


class Plant(Protocol):
    """The interface between the control loop and a robot carrying a camera.

    Poses are ``(4, 4)`` world-from-frame matrices (m); screws are camera-frame
    ``(vx, vy, vz, ωx, ωy, ωz)`` in m/s and rad/s.
    """

    time_s: float

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera at ``world_from_cam`` (time restarts at 0)."""

    def step(self, screw: np.ndarray, dt: float) -> StepReport:
        """Apply the camera screw ``screw`` (6,) for ``dt`` seconds."""

    @property
    def world_from_cam(self) -> np.ndarray:
        """True camera pose now."""

    def measure(self, parity: str) -> np.ndarray:
        """LED image positions (8, 2) px in the grid of field ``parity`` (``even``/``odd``),
        exposed now (mid-exposure at the current time), NaN for LEDs not measured."""
