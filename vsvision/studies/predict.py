"""Linear predictions the studies compare with: how pixel noise maps into each velocity
component through L̂⁺ and the delayed closed loop, and the stability limit of the gain.

The loop per screw mode: ``x_{k+1} = x_k + Δt·T_k``, ``T_k = -λ (x_{k-d} + ν_{k-d})`` with
``ν = L̂⁺ n`` the measurement noise seen in screw units and ``d`` the latency in samples.
"""

from __future__ import annotations

import numpy as np


def closed_loop_noise_gain(gain_per_sample: float, delay_samples: int,
                           n: int = 4000) -> float:
    """``Σ h_k²`` of the transfer from ``ν`` to ``T/λ`` (impulse response, ``n`` samples); inf
    when the loop is unstable."""
    g, d = float(gain_per_sample), int(delay_samples)
    x = np.zeros(n + d + 2)
    nu = np.zeros(n + d + 2)
    nu[0] = 1.0
    h = np.zeros(n)
    for k in range(n):
        y = (x[k - d] + nu[k - d]) if k - d >= 0 else 0.0
        h[k] = -y
        x[k + 1] = x[k] - g * y
        if abs(x[k + 1]) > 1e6:
            return float("inf")
    return float((h * h).sum())


def stability_limit(delay_samples: int, tol: float = 1e-4) -> float:
    """Largest per-sample gain for which ``z^{d+1} - z^d + g`` has all roots inside the unit
    circle (the discrete integrator with a ``d``-sample delay): 2 for d = 0, 1 for d = 1,
    ~0.618 for d = 2, ~0.445 for d = 3."""
    d = int(delay_samples)

    def stable(g: float) -> bool:
        coeffs = np.zeros(d + 2)
        coeffs[0], coeffs[1], coeffs[-1] = 1.0, -1.0, g
        if d == 0:
            coeffs = np.array([1.0, g - 1.0])
        return bool(np.abs(np.roots(coeffs)).max() < 1.0)

    lo, hi = 0.0, 2.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def predicted_velocity_mae(pinv: np.ndarray, weights: np.ndarray, sigma_px: tuple[float, float],
                           gain_per_s: float, dt: float, delay_samples: int) -> np.ndarray:
    """Predicted mean absolute velocity error (6,) from pixel noise alone, in m/s and rad/s.

    Parameters
    ----------
    pinv : (n, 6, 16) L̂⁺ along the run (pixel units).  weights : (n, 8) feature weights
        (features with weight 0 contribute no noise).
    sigma_px : (σu, σv) independent Gaussian noise per coordinate, px.
    gain_per_s : λ.  dt : sample period, s.  delay_samples : latency in samples.

    Returns
    -------
    ``√(2/π)·λ·√(mean_k Σ_j P_ij² σ_j² · Σ h²)`` per component (the MAE of a zero-mean
    Gaussian of that variance).
    """
    var_px = np.tile(np.asarray(sigma_px, dtype=float) ** 2, 8)            # (16,)
    used = np.repeat(np.asarray(weights) > 0, 2, axis=-1)                   # (n, 16)
    var_nu = np.einsum("nij,nj->ni", np.asarray(pinv) ** 2, var_px * used)  # (n, 6)
    h2 = closed_loop_noise_gain(gain_per_s * dt, delay_samples)
    return np.sqrt(2 / np.pi) * gain_per_s * np.sqrt(var_nu.mean(axis=0) * h2)


__all__ = ["closed_loop_noise_gain", "predicted_velocity_mae", "stability_limit"]
