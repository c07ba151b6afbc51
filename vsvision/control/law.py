"""The image-space tracking law (eq. 4) with its task function (eq. 1), feature weights,
and command saturation.

``T = -λ·L̂⁺·(s - s*(t)) + L̂⁺·ds*/dt`` — the regulation of ``e = s - s*(t)`` at the rate
``de/dt = -λ·e`` (eq. 3), with the reference's own motion fed forward. With feature weights
``w`` (one per point) the pseudo-inverse is the weighted one, ``L̂⁺ = (W L̂)⁺ W`` with
``W = diag(√w)`` over the two rows of each point, so a point fading out (``w → 0``) leaves the
command continuously. Pure functions on arrays, vectorised over leading batch dimensions.
"""

from __future__ import annotations

import numpy as np

#: A singular value below this fraction of the largest counts as zero (rank loss).
RANK_RTOL = 1e-9


def smoothstep(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``3u² - 2u³`` of ``u = clip((x - lo)/(hi - lo), 0, 1)``: a C¹ ramp from 0 at ``lo`` to
    1 at ``hi`` (a step at ``lo`` if ``hi <= lo``)."""
    x = np.asarray(x, dtype=float)
    if hi <= lo:
        return (x >= lo).astype(float)
    u = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def border_margin_px(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """Distance of pixels ``uv`` (..., N, 2) to the nearest image border, px (..., N);
    negative outside, NaN for NaN pixels."""
    uv = np.asarray(uv, dtype=float)
    return np.minimum(uv, (width - 1.0, height - 1.0) - uv).min(axis=-1)


def feature_weights(facing_cos: np.ndarray, margin_px: np.ndarray,
                    facing_ramp: tuple[float, float], border_ramp_px: tuple[float, float]
                    ) -> np.ndarray:
    """Weights in [0, 1] of point features, ramping in as their side turns to face the camera
    and as they move away from the image border.

    Parameters
    ----------
    facing_cos : (..., N) cosine of the LED's best side to the camera (see
        :meth:`vsvision.target.LedCube.facing_cos`).
    margin_px : (..., N) distance to the image border, px.
    facing_ramp : (lo, hi) cosines: weight 0 below ``lo``, 1 above ``hi``.
    border_ramp_px : (lo, hi) px from the border: 0 below ``lo``, 1 beyond ``hi``.

    Returns
    -------
    (..., N) weights, the product of the two C¹ ramps (0 for NaN inputs).
    """
    w = smoothstep(facing_cos, *facing_ramp) * smoothstep(margin_px, *border_ramp_px)
    return np.where(np.isfinite(w), w, 0.0)


def weighted_pinv(L: np.ndarray, weights: np.ndarray, damping: float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted pseudo-inverse ``(W L)⁺ W`` of a stacked interaction matrix, optionally damped.

    Parameters
    ----------
    L : (..., 2N, 6) interaction matrix (rows x1, y1, x2, y2, …).
    weights : (..., N) per-point weights >= 0.
    damping : μ, in the units of L's singular values: each singular value σ of ``W L`` is
        inverted as ``σ/(σ² + μ²)`` (damped least squares, Levenberg–Marquardt): directions
        the features hardly see (σ ≪ μ) are not driven; 0: the plain pseudo-inverse.

    Returns
    -------
    pinv : (..., 6, 2N).
    cond : (...) condition number of ``W L`` (inf when rank deficient).
    rank : (...) int, numerical rank of ``W L`` (6 needed to control all six axes).
    """
    (pinv,), cond, rank = weighted_pinvs(L, weights, (damping,))
    return pinv, cond, rank


def weighted_pinvs(L: np.ndarray, weights: np.ndarray, dampings: tuple[float, ...]
                   ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """:func:`weighted_pinv` for several dampings from one SVD: a list of (..., 6, 2N)
    pseudo-inverses (one per damping), the condition number and the rank."""
    L = np.asarray(L, dtype=float)
    w = np.repeat(np.sqrt(np.clip(np.asarray(weights, dtype=float), 0.0, None)), 2, axis=-1)
    if L.shape[-2] != w.shape[-1] or L.shape[-1] != 6:
        raise ValueError(f"weighted_pinv: L must be (..., 2N, 6) and weights (..., N), got "
                         f"{L.shape} and {np.shape(weights)}")
    a = L * w[..., :, None]
    u, sv, vt = np.linalg.svd(a, full_matrices=False)       # a = u diag(sv) vt
    smax = sv[..., :1]
    keep = sv > RANK_RTOL * np.maximum(smax, 1e-300)
    out = []
    for mu in dampings:
        inv = np.where(keep, sv / np.where(keep, sv * sv + mu * mu, 1.0), 0.0)
        out.append(np.einsum("...ji,...j,...kj->...ik", vt, inv, u) * w[..., None, :])
    rank = keep.sum(axis=-1)
    with np.errstate(divide="ignore"):
        cond = np.where(rank == 6, sv[..., 0] / np.where(keep, sv, np.inf).min(axis=-1), np.inf)
    return out, cond, rank


def tracking_law(pinv: np.ndarray, error_px: np.ndarray, ds_ref_px_s: np.ndarray,
                 gain_per_s: float, feed_forward: bool = True,
                 pinv_ff: np.ndarray | None = None) -> np.ndarray:
    """The tracking law of eq. 4.

    Parameters
    ----------
    pinv : (..., 6, 2N) ``L̂⁺`` (weighted, pixel units) applied to the error.
    pinv_ff : (..., 6, 2N) the one applied to ``ds*/dt`` (default ``pinv``; a damped
        ``pinv`` would lose part of the reference's own motion).
    error_px : (..., 2N) ``s - s*(t)``, px (entries of zero-weight points are ignored; NaN
        allowed there).
    ds_ref_px_s : (..., 2N) ``ds*/dt``, px/s.
    gain_per_s : λ, 1/s (a gain per sample is ``λ·Δt``).
    feed_forward : include ``L̂⁺·ds*/dt``.

    Returns
    -------
    (..., 6) camera screw (vx, vy, vz, ωx, ωy, ωz), m/s and rad/s, camera frame.
    """
    e = np.where(np.isfinite(error_px), error_px, 0.0)
    t = -gain_per_s * (pinv @ e[..., None])[..., 0]
    if feed_forward:
        d = np.where(np.isfinite(ds_ref_px_s), ds_ref_px_s, 0.0)
        t = t + ((pinv if pinv_ff is None else pinv_ff) @ d[..., None])[..., 0]
    return t


def saturate(screw: np.ndarray, max_linear_m_s: float, max_angular_rad_s: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Scale a screw (..., 6) down uniformly (direction kept) so that no linear component
    exceeds ``max_linear_m_s`` and no angular one ``max_angular_rad_s``.

    Returns
    -------
    screw : (..., 6) the saturated screw.  scale : (...) factor applied (1: unchanged).
    """
    screw = np.asarray(screw, dtype=float)
    if screw.ndim == 1:                         # one screw: on floats
        vx, vy, vz, wx, wy, wz = screw.tolist()
        ratio = max(max(abs(vx), abs(vy), abs(vz)) / max_linear_m_s,
                    max(abs(wx), abs(wy), abs(wz)) / max_angular_rad_s)
        if ratio <= 1.0:
            return screw, np.float64(1.0)
        return screw / ratio, np.float64(1.0 / ratio)
    a = np.abs(screw)
    ratio = np.maximum(a[..., :3].max(axis=-1) / max_linear_m_s,
                       a[..., 3:].max(axis=-1) / max_angular_rad_s)
    scale = 1.0 / np.maximum(ratio, 1.0)
    return screw * scale[..., None], scale


__all__ = ["border_margin_px", "feature_weights", "saturate", "smoothstep", "tracking_law",
           "weighted_pinv", "weighted_pinvs"]
