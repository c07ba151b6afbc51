"""Pinhole camera intrinsics, projection (eq. 7) and interlaced-field geometry.

Conventions (README): camera frame x right, y down, z forward; pixel u right, v down; pixel
centres at integer coordinates. ``u = u0 + fx·x/z``, ``v = v0 + fy·y/z``.

An interlaced frame of height 2H has two fields of height H. The even field holds frame rows
0, 2, …: ``fy_field = fy_frame/2``, ``v0_even = v0_frame/2``; the odd field holds rows 1, 3, …:
``v0_odd = (v0_frame - 1)/2 = v0_even - 1/2``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np

from .errors import ConfigError

Parity = Literal["even", "odd"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one image grid.

    Attributes
    ----------
    fx, fy : float
        Focal lengths in px (``Fx``, ``Fy`` of eq. 7).
    u0, v0 : float
        Principal point in px (pixel centres at integer coordinates).
    width, height : int
        Image size in px.
    """

    fx: float
    fy: float
    u0: float
    v0: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "u0", "v0"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise ConfigError(f"camera '{name}' must be a finite number, got {val!r}")
            object.__setattr__(self, name, float(val))
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"camera '{name}' must be > 0 px, got {getattr(self, name)}")
        for name in ("width", "height"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int) or not 0 < val <= 100_000:
                raise ConfigError(f"camera '{name}' must be a whole number of px in 1..100000, "
                                  f"got {val!r}")
        # arrays used on every projection (not fields: replace() recomputes them)
        for name, val in (("_f", (self.fx, self.fy)), ("_c", (self.u0, self.v0)),
                          ("_hi", (self.width - 0.5, self.height - 0.5))):
            arr = np.array(val)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def K(self) -> np.ndarray:
        """Camera matrix, (3, 3), px."""
        return np.array([[self.fx, 0.0, self.u0], [0.0, self.fy, self.v0], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)`` in px, as numpy orders it."""
        return (self.height, self.width)

    @property
    def focal_ratio(self) -> float:
        """``fx / fy`` (the paper's focal factor, ≈ 1.5 for a field)."""
        return self.fx / self.fy

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project camera-frame points to pixels (eq. 7).

        Parameters
        ----------
        points_cam : (..., 3) array, m, camera frame.

        Returns
        -------
        (..., 2) array, px. Points with ``z <= 0`` give NaN.
        """
        p = points_cam
        if type(p) is np.ndarray and p.ndim == 2 and p.shape[1] == 3 and p.dtype == float:
            z = p[:, 2:]                        # a few points: the same maths, fewer calls
            if (z > 0).all():
                return p[:, :2] / z * self._f + self._c
        return self.normalized_to_pixels(project_normalized(points_cam))

    @property
    def principal_point(self) -> np.ndarray:
        """(u0, v0) px, (2,)."""
        return self._c.copy()

    def pixels_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels ``(..., 2)`` → normalised coordinates ``(x/z, y/z)`` ``(..., 2)``."""
        uv = np.asarray(uv, dtype=float)
        if uv.ndim >= 3 and uv.shape[-1] == 2:          # batches (..., N, 2): one pass over N·2
            k = uv.shape[-2]
            flat = uv.reshape(*uv.shape[:-2], 2 * k)
            return ((flat - np.tile(self._c, k)) / np.tile(self._f, k)).reshape(uv.shape)
        return (uv - self._c) / self._f

    def normalized_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Normalised coordinates ``(..., 2)`` → pixels ``(..., 2)``."""
        xy = np.asarray(xy, dtype=float)
        if xy.ndim >= 3 and xy.shape[-1] == 2:          # batches (..., N, 2): one pass over N·2
            k = xy.shape[-2]
            flat = xy.reshape(*xy.shape[:-2], 2 * k)
            return (flat * np.tile(self._f, k) + np.tile(self._c, k)).reshape(xy.shape)
        return xy * self._f + self._c

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Whether pixels ``(..., 2)`` lie inside the image by ``margin_px``; ``(...)`` bool."""
        uv = np.asarray(uv, dtype=float)
        lo = -0.5 + margin_px                      # NaN compares False: outside
        ok = (uv >= lo) & (uv <= self._hi - margin_px)
        return ok[..., 0] & ok[..., 1]

    # ---- interlaced fields -------------------------------------------------------------
    def field(self, parity: Parity) -> CameraIntrinsics:
        """Intrinsics of one field of this (full interlaced frame) camera."""
        if parity == "even":
            v0 = self.v0 / 2.0
        elif parity == "odd":
            v0 = (self.v0 - 1.0) / 2.0
        else:
            raise ConfigError(f"field parity must be 'even' or 'odd', got {parity!r}")
        return replace(self, fy=self.fy / 2.0, v0=v0, height=self.height // 2)

    def frame_from_field(self, parity: Parity = "even") -> CameraIntrinsics:
        """Intrinsics of the full interlaced frame, given these are those of field ``parity``."""
        if parity == "even":
            v0 = 2.0 * self.v0
        elif parity == "odd":
            v0 = 2.0 * self.v0 + 1.0
        else:
            raise ConfigError(f"field parity must be 'even' or 'odd', got {parity!r}")
        return replace(self, fy=2.0 * self.fy, v0=v0, height=2 * self.height)

    def other_field(self, parity: Parity = "even") -> CameraIntrinsics:
        """Intrinsics of the other field of the same frame, given these are of field ``parity``."""
        other: Parity = "odd" if parity == "even" else "even"
        return self.frame_from_field(parity).field(other)

    def perturbed(self, dfx_rel: float = 0.0, dfy_rel: float = 0.0, du0_px: float = 0.0,
                  dv0_px: float = 0.0) -> CameraIntrinsics:
        """A mis-calibrated copy.

        ``fx·(1+dfx_rel)``, ``fy·(1+dfy_rel)``, ``u0+du0_px``, ``v0+dv0_px``.
        """
        return replace(self, fx=self.fx * (1 + dfx_rel), fy=self.fy * (1 + dfy_rel),
                       u0=self.u0 + du0_px, v0=self.v0 + dv0_px)

    def to_dict(self) -> dict:
        """Mapping with the camera-file keys ``fx, fy, u0, v0, width, height``."""
        return asdict(self)


def project_normalized(points_cam: np.ndarray) -> np.ndarray:
    """Camera-frame points ``(..., 3)`` (m) → normalised ``(x/z, y/z)`` ``(..., 2)``.

    Points with ``z <= 0`` give NaN.
    """
    p = np.asarray(points_cam, dtype=float)
    if p.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3), got {p.shape}")
    z = p[..., 2:]
    if (z > 0).all():                       # the usual case: a plain division
        return p[..., :2] / z
    return np.divide(p[..., :2], z, out=np.full(p.shape[:-1] + (2,), np.nan), where=z > 0)
