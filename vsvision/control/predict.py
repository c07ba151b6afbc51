"""Latency compensation: estimating the features *now* from a measurement exposed ``δ`` ago.

Two predictors, both switchable in an experiment (``controller.latency_compensation``):

- :class:`KalmanPredictor`: a filterpy Kalman filter per feature (LED), state
  ``(u, du/dt, v, dv/dt)`` in px and px/s, constant-velocity model driven by white acceleration;
  updated with each measurement at its exposure time, then predicted across the latency.
- :func:`predict_from_commands`: the measured points back-projected with the depth estimate,
  moved exactly (eq. 6) by the screws commanded since the exposure, and re-projected — a Smith
  predictor that needs no model of the image motion.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..camera import CameraIntrinsics
from ..geometry import move_points


class KalmanPredictor:
    """A bank of independent filterpy Kalman filters, one per LED.

    Parameters
    ----------
    n : number of features (LEDs).
    accel_px_s2 : standard deviation of the white acceleration of the image motion, px/s².
    meas_px : standard deviation of a centroid measurement, px.
    reset_after_s : a feature unmeasured for longer is re-initialised at its next measurement.

    Attributes
    ----------
    filters : list of ``filterpy.kalman.KalmanFilter`` (dim_x=4, dim_z=2).
    t_s : (n,) time of each filter's state, s (NaN: not initialised).
    """

    def __init__(self, n: int = 8, accel_px_s2: float = 200.0, meas_px: float = 0.05,
                 reset_after_s: float = 0.2) -> None:
        from filterpy.kalman import KalmanFilter

        self.n, self.accel, self.meas_px = n, float(accel_px_s2), float(meas_px)
        self.reset_after_s = float(reset_after_s)
        self.filters = []
        for _ in range(n):
            kf = KalmanFilter(dim_x=4, dim_z=2)
            kf.H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
            kf.R = np.eye(2) * self.meas_px ** 2
            self.filters.append(kf)
        self.t_s = np.full(n, np.nan)
        self._fq: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Transition F and process noise Q over ``dt`` s (cached)."""
        key = round(dt, 9)
        fq = self._fq.get(key)
        if fq is None:
            from filterpy.common import Q_discrete_white_noise

            f1 = np.array([[1.0, dt], [0.0, 1.0]])
            f = np.kron(np.eye(2), f1)
            q = Q_discrete_white_noise(2, dt=dt, var=self.accel ** 2, block_size=2)
            fq = self._fq[key] = (f, q)
        return fq

    def update(self, t_s: float, uv: np.ndarray) -> None:
        """Fuse the measurement ``uv`` (n, 2) px (NaN: not measured) exposed at ``t_s``."""
        uv = np.asarray(uv, dtype=float)
        for i, kf in enumerate(self.filters):
            z = uv[i]
            if not np.isfinite(z).all():
                continue
            age = t_s - self.t_s[i]
            if not age <= self.reset_after_s:                  # also NaN: first measurement
                kf.x = np.array([z[0], 0.0, z[1], 0.0])
                kf.P = np.diag([self.meas_px ** 2, 1e4, self.meas_px ** 2, 1e4])
            else:
                if age > 0:
                    f, q = self._model(age)
                    kf.predict(F=f, Q=q)
                kf.update(z)
            self.t_s[i] = t_s

    def predict(self, t_s: float, max_age_s: float) -> np.ndarray:
        """Features predicted at ``t_s`` (n, 2) px; NaN for features never measured or last
        measured more than ``max_age_s`` before ``t_s``. The filters' states are not changed."""
        out = np.full((self.n, 2), np.nan)
        for i, kf in enumerate(self.filters):
            age = t_s - self.t_s[i]
            if not age <= max_age_s:
                continue
            x = kf.x if age <= 0 else self._model(age)[0] @ kf.x
            out[i] = x[0], x[2]
        return out


def predict_from_commands(uv: np.ndarray, depth_m: np.ndarray, cam: CameraIntrinsics,
                          screws: Sequence[np.ndarray], durations_s: Sequence[float]
                          ) -> np.ndarray:
    """Features after the camera moved with the commanded screws since their exposure.

    Parameters
    ----------
    uv : (N, 2) measured pixels (NaN allowed).  depth_m : (N,) depth estimates, m.
    cam : intrinsics the controller believes.
    screws : sequence of (6,) camera screws applied one after the other, m/s and rad/s.
    durations_s : how long each was held, s.

    Returns
    -------
    (N, 2) predicted pixels.
    """
    xy = cam.pixels_to_normalized(np.asarray(uv, dtype=float))
    z = np.asarray(depth_m, dtype=float)[:, None]
    pts = np.concatenate([xy * z, z], axis=1)
    for screw, dt in zip(screws, durations_s, strict=True):
        if dt > 0:
            pts = move_points(pts, np.asarray(screw, dtype=float), float(dt))
    return cam.project(pts)


__all__ = ["KalmanPredictor", "predict_from_commands"]
