"""Pinhole camera intrinsics, projection (eq. 7) and interlaced-field geometry.

Conventions (README): camera frame x right, y down, z forward; pixel u right, v down; pixel
centres at integer coordinates. ``u = u0 + fx·x/z``, ``v = v0 + fy·y/z``.

A lens may add distortion (:class:`LensDistortion`, OpenCV's model on normalised coordinates:
radial ``k1, k2, k3``, tangential ``p1, p2``). :meth:`CameraIntrinsics.project` stays the
pinhole model of eq. 7 (the features the control law uses); the pixels an image shows are
``distort_pixels`` of those, and measured pixels go back by ``undistort_pixels``. The
coefficients act on normalised coordinates, so both fields and the frame share them.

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

#: Newton iterations of :meth:`LensDistortion.undistort` (converged to 1e-12 well before).
UNDISTORT_ITERATIONS = 12


@dataclass(frozen=True)
class LensDistortion:
    """Lens distortion in OpenCV's model (dimensionless coefficients on normalised
    coordinates ``x = X/Z, y = Y/Z``)::

        r² = x² + y²,  g = 1 + k1·r² + k2·r⁴ + k3·r⁶
        x_d = x·g + 2·p1·x·y + p2·(r² + 2x²),  y_d = y·g + p1·(r² + 2y²) + 2·p2·x·y

    The model is inverted (:meth:`undistort`) where it is monotone, i.e. inside the radius
    where a barrel distortion folds back; a lens used within its field of view always is.
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "p1", "p2", "k3"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise ConfigError(f"distortion '{name}' must be a finite number, got {val!r}")
            object.__setattr__(self, name, float(val))

    @property
    def coeffs(self) -> np.ndarray:
        """OpenCV's ``distCoeffs`` (k1, k2, p1, p2, k3), (5,)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def is_zero(self) -> bool:
        """All coefficients zero: the pinhole model."""
        return not any((self.k1, self.k2, self.p1, self.p2, self.k3))

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised pinhole coordinates ``(..., 2)`` → distorted ``(..., 2)``."""
        xy = np.asarray(xy, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        g = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * g + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * g + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def undistort(self, xy_d: np.ndarray) -> np.ndarray:
        """Distorted normalised coordinates ``(..., 2)`` → pinhole ``(..., 2)`` (Newton's
        method on :meth:`distort`, from the distorted point; NaN stays NaN)."""
        xy_d = np.asarray(xy_d, dtype=float)
        xd, yd = xy_d[..., 0], xy_d[..., 1]
        x, y = xd.copy(), yd.copy()
        k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            for _ in range(UNDISTORT_ITERATIONS):
                r2 = x * x + y * y
                g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                dg = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)           # dg/d(r²)
                fx = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
                fy = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
                # the Jacobian [[a, b], [b, d]] of the model (symmetric)
                a = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
                b = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
                d = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
                det = a * d - b * b
                x = x - (d * fx - b * fy) / det
                y = y - (a * fy - b * fx) / det
        return np.stack([x, y], axis=-1)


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
    distortion : LensDistortion or None
        The lens' distortion (``None``: a pinhole camera; all-zero coefficients become None).
    """

    fx: float
    fy: float
    u0: float
    v0: float
    width: int
    height: int
    distortion: LensDistortion | None = None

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
        if self.distortion is not None:
            if not isinstance(self.distortion, LensDistortion):
                raise ConfigError(f"camera 'distortion' must be a LensDistortion, got "
                                  f"{self.distortion!r}")
            if self.distortion.is_zero:
                object.__setattr__(self, "distortion", None)
            else:
                self._check_monotone()
        # arrays used on every projection (not fields: replace() recomputes them)
        for name, val in (("_f", (self.fx, self.fy)), ("_c", (self.u0, self.v0)),
                          ("_hi", (self.width - 0.5, self.height - 0.5))):
            arr = np.array(val)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def _check_monotone(self) -> None:
        """The radial model must not fold back before the image's corners (it would have no
        inverse there): ``d(r·g)/dr > 0`` up to the pinhole radius the corners show."""
        d = self.distortion
        corner = max(math.hypot((x - self.u0) / self.fx, (y - self.v0) / self.fy)
                     for x in (-0.5, self.width - 0.5) for y in (-0.5, self.height - 0.5))
        r = np.linspace(0.0, 3.0 * corner + 1e-9, 3001)
        r2 = r * r
        rho = r * (1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3)))
        slope = np.diff(rho)
        fold = np.flatnonzero(slope <= 0)
        if len(fold) and rho[fold[0]] < 1.02 * corner:
            raise ConfigError(f"camera distortion (k1={d.k1:g}, k2={d.k2:g}, k3={d.k3:g}) folds "
                              f"back inside the image (at normalised radius {r[fold[0]]:.3f} "
                              f"< the corners' {corner:.3f}): not a lens' model")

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
    def dist_coeffs(self) -> np.ndarray | None:
        """OpenCV's ``distCoeffs`` (5,), or None for a pinhole camera."""
        return None if self.distortion is None else self.distortion.coeffs

    def pinhole(self) -> CameraIntrinsics:
        """The same intrinsics without the lens' distortion."""
        return self if self.distortion is None else replace(self, distortion=None)

    def distort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Pinhole pixels ``(..., 2)`` (eq. 7) → the pixels the image shows ``(..., 2)``
        (a copy when there is no distortion)."""
        if self.distortion is None:
            return np.array(uv, dtype=float)
        return self.normalized_to_pixels(
            self.distortion.distort(self.pixels_to_normalized(uv)))

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Image pixels ``(..., 2)`` → pinhole pixels ``(..., 2)`` (the inverse of
        :meth:`distort_pixels`; a copy when there is no distortion)."""
        if self.distortion is None:
            return np.array(uv, dtype=float)
        return self.normalized_to_pixels(
            self.distortion.undistort(self.pixels_to_normalized(uv)))

    def project_image(self, points_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` m → the pixels the image shows them at ``(..., 2)``
        (eq. 7 then the lens' distortion)."""
        uv = self.project(points_cam)
        return uv if self.distortion is None else self.distort_pixels(uv)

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
        """Mapping with the camera-file keys ``fx, fy, u0, v0, width, height`` (and
        ``distortion``, a mapping of its coefficients, when there is one)."""
        out = {k: getattr(self, k) for k in ("fx", "fy", "u0", "v0", "width", "height")}
        if self.distortion is not None:
            out["distortion"] = asdict(self.distortion)
        return out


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
