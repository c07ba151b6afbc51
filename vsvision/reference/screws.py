"""Camera motions as desired velocity screws ``T*(t)`` and their exact integration.

Every motion (:class:`Motion`) gives ``screw_at(t)`` (n, 6) in the camera frame (m/s, rad/s) and
``start_from_cam(t)`` (n, 4, 4): the camera's pose at t in its pose at t = 0, integrated exactly
(closed form or SE(3) exponential, eq. 6), never by Euler steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..geometry import make_pose, se3_exp


@runtime_checkable
class Motion(Protocol):
    """A reference camera motion: what the plan, the features and the renderer use.

    ``screw_at(t)``: T*(t) (n, 6) at times ``t`` (n,) s, camera frame, m/s and rad/s.
    ``start_from_cam(t)``: the desired pose at ``t`` in the pose at t = 0, (n, 4, 4),
    integrated exactly (closed form or SE(3) exponential), never by Euler steps.
    """

    def screw_at(self, t: np.ndarray) -> np.ndarray:
        """T*(t), (n, 6)."""

    def start_from_cam(self, t: np.ndarray) -> np.ndarray:
        """The desired pose at t in the start pose, (n, 4, 4)."""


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
    """The paper's circular helix (section 3.2, with the errata in the README's Conventions).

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


def rotation_about_axis(omega_rad_s: float, axis: np.ndarray, point_m: np.ndarray) -> ConstantScrew:
    """Rotation at ``omega_rad_s`` about the axis ``axis`` (unit, camera frame) through the point
    ``point_m`` (camera frame, m), which stays fixed in the camera frame (eq. 11).

    ``Ω = ω r`` and ``V = -ω r̃ d`` (erratum: the text's ``V = ω r̃ d`` has the sign
    wrong), so that ``0 = -V - Ω × d``.
    """
    r = np.asarray(axis, dtype=float)
    r = r / np.linalg.norm(r)
    d = np.asarray(point_m, dtype=float)
    w = omega_rad_s * r
    v = -np.cross(w, d)
    return ConstantScrew(tuple(np.concatenate([v, w]).tolist()))


def sigmoid_blend(s: np.ndarray, tau_s: float, steepness: float = 10.0) -> np.ndarray:
    """γ(s) of eq. 9: 1 at s = 0, 0 at s = τ, a logistic curve rescaled to hit both ends
    exactly and antisymmetric about τ/2 (γ(τ/2 + a) = 1 - γ(τ/2 - a)).

    ``steepness`` is the logistic's slope over the whole transition (k·τ); 10 gives a smooth
    S whose middle half carries ~90 % of the change.
    """
    s = np.clip(np.asarray(s, dtype=float) / tau_s, 0.0, 1.0)
    k = steepness
    lo, hi = 1 / (1 + np.exp(k / 2)), 1 / (1 + np.exp(-k / 2))
    g = 1 / (1 + np.exp(k * (s - 0.5)))
    return (g - lo) / (hi - lo)


@dataclass(frozen=True)
class Sequence:
    """Constant-screw segments linked by the sigmoid blend of eq. 9.

    Each transition lasts ``blend_s`` and is centred on the junction, and γ is antisymmetric
    about its centre, so every segment keeps its total displacement (and rotation).

    Attributes
    ----------
    screws : the segments' screws, each (6,), m/s and rad/s, camera frame.
    durations_s : their durations, s.
    blend_s : τ, the duration of each transition, s.
    step_s : integration step of the pose (SE(3) exponential of the mid-step screw).
    """

    screws: tuple[tuple[float, ...], ...]
    durations_s: tuple[float, ...]
    blend_s: float = 1.6
    step_s: float = 0.001

    @property
    def junctions_s(self) -> np.ndarray:
        """Times of the junctions between segments, s."""
        return np.cumsum(self.durations_s)[:-1]

    @property
    def duration_s(self) -> float:
        """Total duration, s."""
        return float(np.sum(self.durations_s))

    def screw_at(self, t: np.ndarray) -> np.ndarray:
        """T*(t), (n, 6); zero after the last segment."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        scr = np.asarray(self.screws, dtype=float)
        edges = np.concatenate([[0.0], np.cumsum(self.durations_s)])
        idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(scr) - 1)
        out = scr[idx].copy()
        out[t >= edges[-1]] = 0.0
        half = self.blend_s / 2
        for j, tj in enumerate(self.junctions_s):
            m = np.abs(t - tj) < half
            if m.any():
                g = sigmoid_blend(t[m] - (tj - half), self.blend_s)[:, None]
                out[m] = g * scr[j] + (1 - g) * scr[j + 1]
        return out

    def start_from_cam(self, t: np.ndarray) -> np.ndarray:
        """Pose at t in the start pose, (n, 4, 4): products of SE(3) exponentials of the
        mid-step screw over ``step_s`` steps (exact where the screw is constant)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        grid, poses = self._grid()
        k = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 1)
        rest = t - grid[k]
        mid = self.screw_at(grid[k] + rest / 2)
        return poses[k] @ se3_exp(mid, rest)

    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        cached = _SEQ_CACHE.get(id(self))
        if cached is not None and cached[0] is self:
            return cached[1], cached[2]
        n = int(np.ceil(self.duration_s / self.step_s)) + 1
        grid = np.arange(n) * self.step_s
        steps = se3_exp(self.screw_at(grid[:-1] + self.step_s / 2), self.step_s)
        poses = np.empty((n, 4, 4))
        poses[0] = np.eye(4)
        for i in range(1, n):
            poses[i] = poses[i - 1] @ steps[i - 1]
        _SEQ_CACHE[id(self)] = (self, grid, poses)
        return grid, poses


_SEQ_CACHE: dict[int, tuple] = {}
