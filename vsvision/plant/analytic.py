"""The analytic plant: exact camera kinematics and projected LEDs with a noise model.

For fast studies: no robot model and no rendering. The commanded screw, held over a step, moves
the camera exactly (SE(3) exponential, eq. 6), after a velocity saturation like the gantry's —
each linear component of the camera's velocity in the world frame (the prismatic axes) at most
``max_linear_m_s``, each angular component at most ``max_angular_rad_s``, the screw scaled
uniformly. A measurement is the exact projection (eq. 7) of the LEDs in view (on a side facing
the camera, inside the image by ``margin_px``) plus independent Gaussian noise of standard
deviation ``noise_px = (σu, σv)`` per coordinate, drawn from the seeded generator; with a
camera file's ``[distortion]``, the projection is distorted as the lens shows it.
"""

from __future__ import annotations

import numpy as np

from ..camera import CameraIntrinsics
from ..files.experiment import AnalyticSection
from ..geometry import invert_pose
from ..target import LedCube
from . import StepReport
from .measurement import noise_stream

#: The report of a step within the limits (shared; callers only read reports).
_UNSATURATED = StepReport()


class AnalyticPlant:
    """A camera moved exactly, measuring projected LEDs with noise (implements
    :class:`vsvision.plant.Plant`).

    Parameters
    ----------
    cube : the LED cube.  world_from_cube : (4, 4) its pose.
    field_cam : true intrinsics of the even field (the odd field's are derived).
    rng : seeded generator of the measurement noise.
    noise_px : (σu, σv) standard deviations, px.
    max_linear_m_s, max_angular_rad_s : velocity limits (inf: none).
    margin_px : an LED nearer the border than this is not measured.
    """

    def __init__(self, cube: LedCube, world_from_cube: np.ndarray, field_cam: CameraIntrinsics,
                 rng: np.random.Generator,
                 noise_px: tuple[float, float] = tuple(AnalyticSection().noise_px),
                 max_linear_m_s: float = np.inf, max_angular_rad_s: float = np.inf,
                 margin_px: float = 2.0) -> None:
        self.cube = cube
        self.world_from_cube = np.asarray(world_from_cube, dtype=float)
        self.field_cams = {"even": field_cam, "odd": field_cam.other_field("even")}
        self.rng = rng
        self.noise_px = np.asarray(noise_px, dtype=float)
        if self.noise_px.shape != (2,) or (self.noise_px < 0).any():
            raise ValueError(f"noise_px must be two values >= 0, got {noise_px!r}")
        self.max_linear_m_s = float(max_linear_m_s)
        self.max_angular_rad_s = float(max_angular_rad_s)
        self.margin_px = float(margin_px)
        self.gate_px = 8.0          # the labelling gate a reflection must fall in to be taken
        self._noise_block = np.zeros((0, 8, 2))
        self._noise_i = 0
        self._inv_limits = (1 / self.max_linear_m_s,) * 3 + (1 / self.max_angular_rad_s,) * 3
        self.time_s = 0.0
        self.extra_delay_s = 0.0          # delivered on time
        self.last_image = None            # no image: projected points
        self.frozen = False
        self._cube_from_world = invert_pose(self.world_from_cube)
        self.reset(self.world_from_cube @ np.diag([1.0, 1.0, 1.0, 1.0]))

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera at ``world_from_cam`` (4, 4); time restarts at 0."""
        self._pose = np.array(world_from_cam, dtype=float)     # updated in place by step()
        # kept alongside the pose so that a measurement needs no inversion
        self._cube_from_cam = self._cube_from_world @ self._pose
        self._cam_from_cube = invert_pose(self._cube_from_cam)
        self.time_s = 0.0

    @property
    def world_from_cam(self) -> np.ndarray:
        """True camera pose (4, 4) (a copy: the plant updates its own in place)."""
        return self._pose.copy()

    def step(self, screw: np.ndarray, dt: float) -> StepReport:
        """Hold the camera screw (6,) (m/s, rad/s, camera frame) for ``dt`` s."""
        from ._analytic_kernel import analytic_step

        scale = analytic_step(self._pose, self._cube_from_cam, self._cam_from_cube,
                                   np.ascontiguousarray(screw, dtype=float), float(dt),
                                   self._inv_limits[0], self._inv_limits[3])
        self.time_s += dt
        return _UNSATURATED if scale == 1.0 else StepReport(velocity_saturated=True, scale=scale)

    @property
    def inv_limits(self) -> tuple[float, ...]:
        """1 / the velocity limits (6,): three linear (world frame, s/m), three angular
        (camera frame, s/rad); 0 where unlimited."""
        return self._inv_limits

    def field_camera(self, parity: str) -> CameraIntrinsics:
        """True intrinsics of field ``parity``."""
        return self.field_cams[parity]

    def close(self) -> None:
        """Nothing to release."""

    def _noise(self) -> np.ndarray:
        """The next (8, 2) noise draw, px: drawn in blocks (the same stream as one draw per
        call, so the batch path can reproduce it)."""
        i = self._noise_i
        if i >= len(self._noise_block):
            self._noise_block = noise_stream(self.rng, 64, 8, self.noise_px)
            i = 0
        self._noise_i = i + 1
        return self._noise_block[i]

    def measure(self, parity: str, faults=None) -> np.ndarray:
        """Projected LEDs (8, 2) px with noise in field ``parity``'s grid; NaN out of view.

        ``faults`` (:class:`vsvision.plant.faults.FrameFaults`): hidden LEDs are NaN, the
        noise is scaled, and a reflection within ``gate_px`` of an LED's image replaces it.
        """
        cam = self.field_cams[parity]
        if cam.distortion is None:
            uv, vis = self.cube.image(self._cam_from_cube, cam, self.margin_px,
                                      cube_from_cam=self._cube_from_cam)
        else:                                   # where the lens shows them
            uv, vis = self.cube.image(self._cam_from_cube, cam, -1e6,
                                      cube_from_cam=self._cube_from_cam)
            uv = cam.distort_pixels(uv)
            vis = vis & cam.in_image(uv, self.margin_px)
        noise = self._noise()
        if faults is not None:
            noise = noise * faults.noise_factor
            for p in faults.spurious:
                d = np.linalg.norm(uv - p, axis=1)
                i = int(np.nanargmin(d)) if np.isfinite(d).any() else -1
                if i >= 0 and vis[i] and d[i] < self.gate_px:
                    uv[i] = p
            vis = vis & ~faults.hidden
        return np.where(vis[:, None], uv + noise, np.nan)


__all__ = ["AnalyticPlant"]
