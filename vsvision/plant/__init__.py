"""Plants: what the control loop drives and what the camera sees.

A plant takes a camera-frame velocity screw, moves, and measures the LEDs' image positions.
:class:`Plant` is the narrow interface the control loop uses. Two implementations ship: the
PyBullet world seen through the vision pipeline (:class:`vsvision.servo.plants.RenderedPlant`
over :mod:`.pybullet_world`, the only module importing pybullet) and the analytic plant
(:mod:`.analytic`: exact kinematics, projected LEDs plus a noise model); wrappers add one
effect each (:mod:`.faults`, :mod:`.measurement`). A real robot and camera implement the same
members.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ..camera import CameraIntrinsics
    from .faults import FrameFaults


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


@runtime_checkable
class Plant(Protocol):
    """The interface between the control loop and a robot carrying a camera: everything the
    loop, the fault wrapper and the commands use, and nothing else. A real robot and camera
    implement these members; :class:`PlantWrapper` passes them through for wrappers that add
    one effect (faults, measurement noise).

    Poses are ``(4, 4)`` world-from-frame matrices (m); screws are camera-frame
    ``(vx, vy, vz, ωx, ωy, ωz)`` in m/s and rad/s; image points are ``(N, 2)`` px.

    Attributes
    ----------
    time_s : plant time, s (0 at :meth:`reset`).
    extra_delay_s : the delivery delay of the last field beyond the loop's latency, s (0 for
        a plant that delivers on time).
    last_image : the last field measured, (H, W), or None where the plant has no image.
    frozen : the last field delivered repeats an earlier one (a frozen camera).
    """

    time_s: float
    extra_delay_s: float
    last_image: np.ndarray | None
    frozen: bool

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera at ``world_from_cam`` (time restarts at 0)."""

    def step(self, screw: np.ndarray, dt: float) -> StepReport:
        """Apply the camera screw ``screw`` (6,) for ``dt`` seconds."""

    @property
    def world_from_cam(self) -> np.ndarray:
        """True camera pose now."""

    def field_camera(self, parity: str) -> CameraIntrinsics:
        """The true intrinsics of field ``parity`` (``even``/``odd``): its pixel grid."""

    def measure(self, parity: str, faults: FrameFaults | None = None) -> np.ndarray | None:
        """Target point image positions (N, 2) px in the grid of field ``parity``, exposed now
        (mid-exposure at the current time), NaN for points not measured; None if the field
        was lost. ``faults`` (:class:`vsvision.plant.faults.FrameFaults`): what to put into
        this field (points hidden, reflections, noise factor)."""

    def close(self) -> None:
        """Release what the plant holds (a simulator, a camera); idempotent."""


class PlantWrapper:
    """A plant around another (``plant``), passing every :class:`Plant` member through;
    subclasses override what their one effect changes."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    @property
    def time_s(self) -> float:
        """Plant time, s."""
        return self.plant.time_s

    @property
    def world_from_cam(self) -> np.ndarray:
        """True camera pose (4, 4)."""
        return self.plant.world_from_cam

    @property
    def extra_delay_s(self) -> float:
        """The last field's extra delivery delay, s."""
        return self.plant.extra_delay_s

    @property
    def last_image(self) -> np.ndarray | None:
        """The last field measured (H, W), or None."""
        return self.plant.last_image

    @property
    def frozen(self) -> bool:
        """The last field repeats an earlier one."""
        return self.plant.frozen

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera (4, 4)."""
        self.plant.reset(world_from_cam)

    def step(self, screw: np.ndarray, dt: float) -> StepReport:
        """Apply the camera screw (6,) for ``dt`` s."""
        return self.plant.step(screw, dt)

    def field_camera(self, parity: str) -> CameraIntrinsics:
        """True intrinsics of field ``parity``."""
        return self.plant.field_camera(parity)

    def measure(self, parity: str, faults: FrameFaults | None = None) -> np.ndarray | None:
        """The wrapped plant's measurement (N, 2) px, or None."""
        return self.plant.measure(parity, faults)

    def close(self) -> None:
        """Close the wrapped plant."""
        self.plant.close()


__all__ = ["Plant", "PlantWrapper", "StepReport"]
