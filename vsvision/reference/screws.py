"""Camera motions as desired velocity screws ``T*(t)`` and their exact integration.

Every motion gives ``screw(t)`` (n, 6) in the camera frame (m/s, rad/s) and
``start_from_cam(t)`` (n, 4, 4): the camera's pose at t in its pose at t = 0, integrated exactly
(closed form or SE(3) exponential, eq. 6), never by Euler steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import make_pose, se3_exp


@dataclass(frozen=True)
class ConstantScrew:
    """A constant screw ``screw`` = (vx, vy, vz, ωx, ωy, ωz), m/s and rad/s, camera frame."""

    screw: tuple[float, ...]

    def screw_at(self, t: np.ndarray) -> np.ndarray:
        """T*(t), (n, 6)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.tile(np.asarray(self.screw, dtype=float), (len(t), 1))

    def start_from_cam(self, t: np.ndarray) -> np.ndarray:
        """Pose at t in the start pose, (n, 4, 4) (eq. 6 via the SE(3) exponential)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return se3_exp(np.asarray(self.screw, dtype=float)[None, :], t)


@dataclass(frozen=True)
class Helix:
    """The paper's circular helix (section 3.2, with NOTES.md's errata).

    ``V = (-ωR sin ωt, ωR cos ωt, Vz)``, ``Ω = 0``: a circle of radius ``radius_m`` in the image
    plane at angular frequency ``angular_frequency_rad_s`` (not a camera rotation), while moving
    forward at ``vz_m_s``. The camera's position in its start frame is
    ``(R(cos ωt - 1), R sin ωt, Vz t)``.
    """

    radius_m: float = 0.03
    angular_frequency_rad_s: float = 4 * np.pi / 5
    vz_m_s: float = 0.02

    def screw_at(self, t: np.ndarray) -> np.ndarray:
        """T*(t), (n, 6)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w, r = self.angular_frequency_rad_s, self.radius_m
        out = np.zeros((len(t), 6))
        out[:, 0] = -w * r * np.sin(w * t)
        out[:, 1] = w * r * np.cos(w * t)
        out[:, 2] = self.vz_m_s
        return out

    def start_from_cam(self, t: np.ndarray) -> np.ndarray:
        """Pose at t in the start pose, (n, 4, 4) (closed form of eq. 8)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w, r = self.angular_frequency_rad_s, self.radius_m
        pos = np.stack([r * (np.cos(w * t) - 1), r * np.sin(w * t), self.vz_m_s * t], -1)
        return make_pose(np.broadcast_to(np.eye(3), (len(t), 3, 3)), pos)
