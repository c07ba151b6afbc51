"""Rigid-motion helpers on arrays: skew matrices, the screw exponential (eq. 6), poses; plane
homographies.

Poses are homogeneous ``(..., 4, 4)`` matrices named by their frames: ``world_from_cam`` maps
camera-frame coordinates to world coordinates. A velocity screw ``T = (vx, vy, vz, ωx, ωy, ωz)``
(m/s, rad/s) is the camera's velocity relative to the static scene, in the camera frame; a static
point then moves in the camera frame as ``dp/dt = -V - Ω × p`` (eq. 5).
"""

from __future__ import annotations

import numpy as np

from ._se3 import se3_entries


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[v]×`` of vectors ``(..., 3)`` → ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    if v.shape[-1] != 3:
        raise ValueError(f"skew expects shape (..., 3), got {v.shape}")
    k = np.zeros((*v.shape[:-1], 3, 3))
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    k[..., 0, 1], k[..., 0, 2] = -w, y
    k[..., 1, 0], k[..., 1, 2] = w, -x
    k[..., 2, 0], k[..., 2, 1] = -y, x
    return k


def _series(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A = sin θ/θ``, ``B = (1-cos θ)/θ²``, ``C = (θ - sin θ)/θ³``, stable near θ = 0."""
    theta = np.asarray(theta, dtype=float)
    t2 = theta * theta
    small = theta < 1e-4
    any_small = bool(small.any())
    ts = np.where(small, 1.0, theta) if any_small else theta
    sn = np.sin(ts)
    a = sn / ts
    b = (1 - np.cos(ts)) / (ts * ts)
    c = (ts - sn) / (ts * ts * ts)
    if any_small:
        a = np.where(small, 1 - t2 / 6, a)
        b = np.where(small, 0.5 - t2 / 24, b)
        c = np.where(small, 1 / 6 - t2 / 120, c)
    return a, b, c


def so3_exp(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from rotation vectors ``(..., 3)`` (rad), Rodrigues."""
    rotvec = np.asarray(rotvec, dtype=float)
    theta = np.linalg.norm(rotvec, axis=-1)
    a, b, _ = _series(theta)
    k = skew(rotvec)
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def se3_exp(screw: np.ndarray, dt: float | np.ndarray = 1.0) -> np.ndarray:
    """Exponential of a body twist held for ``dt`` seconds.

    Parameters
    ----------
    screw : (..., 6) array
        ``(vx, vy, vz, ωx, ωy, ωz)`` in m/s and rad/s, expressed in the moving (camera) frame.
    dt : float or (...) array, s.

    Returns
    -------
    (..., 4, 4) array
        ``prev_from_next``: the pose of the frame after ``dt`` in the frame before, so
        ``world_from_cam(t+dt) = world_from_cam(t) @ se3_exp(T, dt)``.
    """
    screw = np.asarray(screw, dtype=float)
    if screw.shape[-1] != 6:
        raise ValueError(f"screw must have shape (..., 6), got {screw.shape}")
    if screw.ndim == 1 and np.ndim(dt) == 0:
        from . import _jit  # one screw: the compiled kernel

        return _jit.se3_exp_pair(np.ascontiguousarray(screw), float(dt))[0]
    # arrays: the same entries, component-wise on (m,) arrays
    dt = np.asarray(dt, dtype=float)
    lead = np.broadcast_shapes(screw.shape[:-1], dt.shape)
    flat = np.broadcast_to(screw, (*lead, 6)).reshape(-1, 6) \
        * np.broadcast_to(dt, lead).reshape(-1, 1)
    w = [np.ascontiguousarray(flat[:, i]) for i in range(3, 6)]
    a, b, c = _series(np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]))
    e = se3_entries(*(np.ascontiguousarray(flat[:, i]) for i in range(3)), *w, a, b, c)
    out = np.empty((len(flat), 16))
    for i, col in enumerate((0, 1, 2, 4, 5, 6, 8, 9, 10, 3, 7, 11)):
        out[:, col] = e[i]
    out[:, 12:15] = 0.0
    out[:, 15] = 1.0
    return out.reshape(*lead, 4, 4)


def se3_exp_pair(screw: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`se3_exp` of one screw (6,) held ``dt`` s and its inverse (``next_from_prev``),
    both (4, 4), from one evaluation (the inverse of ``[R t]`` is ``[Rᵀ, -Rᵀt]``)."""
    from . import _jit

    return _jit.se3_exp_pair(np.ascontiguousarray(screw, dtype=float), float(dt))


def se3_log(prev_from_next: np.ndarray, dt: float | np.ndarray = 1.0) -> np.ndarray:
    """The constant body twist that moves a frame by ``prev_from_next`` in ``dt`` seconds: the
    inverse of :func:`se3_exp` (rotation angles below π).

    Parameters
    ----------
    prev_from_next : (..., 4, 4) relative poses.
    dt : float or (...) array, s (> 0).

    Returns
    -------
    (..., 6) screws ``(vx, vy, vz, ωx, ωy, ωz)``, m/s and rad/s, in the moving frame.
    """
    from scipy.spatial.transform import Rotation

    m = np.asarray(prev_from_next, dtype=float)
    if m.shape[-2:] != (4, 4):
        raise ValueError(f"se3_log expects (..., 4, 4) poses, got {m.shape}")
    lead = m.shape[:-2]
    w = Rotation.from_matrix(m[..., :3, :3].reshape(-1, 3, 3)).as_rotvec().reshape(*lead, 3)
    theta = np.linalg.norm(w, axis=-1)
    a, b, _ = _series(theta)
    k = skew(w)
    # V⁻¹ = I - K/2 + (1/θ²)(1 - A/(2B)) K², with the limit 1/12 at θ → 0
    small = theta < 1e-4
    ts = np.where(small, 1.0, theta)
    d = np.where(small, 1.0 / 12.0 + theta ** 2 / 720.0, (1 - a / (2 * b)) / ts ** 2)
    vinv = np.eye(3) - 0.5 * k + d[..., None, None] * (k @ k)
    v = np.einsum("...ij,...j->...i", vinv, m[..., :3, 3])
    dt = np.asarray(dt, dtype=float)[..., None]
    return np.concatenate([v, w], axis=-1) / dt


def move_points(points_cam: np.ndarray, screw: np.ndarray, dt: float) -> np.ndarray:
    """Camera-frame coordinates of static points after the camera moves with ``screw`` for ``dt``.

    The closed-form solution of eq. 5 (the paper's eq. 6):
    ``p(t) = R(-ωΔt)·p0 - (∫₀^Δt R(-ωs) ds)·V``.

    Parameters
    ----------
    points_cam : (N, 3) array, m, camera frame at t0.
    screw : (6,) array, m/s and rad/s, camera frame.
    dt : float, s.

    Returns
    -------
    (N, 3) array, m, camera frame at ``t0 + dt``.
    """
    next_from_prev = invert_pose(se3_exp(screw, dt))
    return transform_points(next_from_prev, points_cam)


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Homogeneous pose ``(..., 4, 4)`` from rotation ``(..., 3, 3)``, translation ``(..., 3)``."""
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    out = np.zeros((*rotation.shape[:-2], 4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def invert_pose(a_from_b: np.ndarray) -> np.ndarray:
    """``b_from_a`` from ``a_from_b``; ``(..., 4, 4)``."""
    a_from_b = np.asarray(a_from_b, dtype=float)
    rt = np.swapaxes(a_from_b[..., :3, :3], -1, -2)
    return make_pose(rt, -np.einsum("...ij,...j->...i", rt, a_from_b[..., :3, 3]))


def transform_points(a_from_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Points ``(N, 3)`` in frame b → frame a, with ``a_from_b`` ``(4, 4)``.

    Batched: ``a_from_b`` ``(..., 4, 4)`` with points ``(..., N, 3)``.
    """
    a_from_b = np.asarray(a_from_b, dtype=float)
    points_b = np.asarray(points_b, dtype=float)
    return (np.einsum("...ij,...nj->...ni", a_from_b[..., :3, :3], points_b)
            + a_from_b[..., None, :3, 3])


def look_at(eye: np.ndarray, target: np.ndarray, down: np.ndarray) -> np.ndarray:
    """``world_from_cam`` of a camera at ``eye`` looking at ``target`` with image-down ≈ ``down``.

    All arguments (3,) in world coordinates (m). Camera z is forward, y down, x = y × z (right).
    """
    eye, target, down = (np.asarray(a, dtype=float) for a in (eye, target, down))
    z = target - eye
    nz = np.linalg.norm(z)
    if nz == 0:
        raise ValueError("look_at: eye and target coincide")
    z /= nz
    y = down - np.dot(down, z) * z
    ny = np.linalg.norm(y)
    if ny < 1e-9:
        raise ValueError("look_at: 'down' is parallel to the viewing direction")
    y /= ny
    x = np.cross(y, z)
    return make_pose(np.stack([x, y, z], -1), eye)


def pose_to_xyzquat(pose: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` → ``(..., 7)``: ``x, y, z`` (m) then quaternion ``qx, qy, qz, qw``."""
    from scipy.spatial.transform import Rotation

    pose = np.asarray(pose, dtype=float)
    flat = pose.reshape(-1, 4, 4)
    q = Rotation.from_matrix(flat[:, :3, :3]).as_quat()
    return np.concatenate([flat[:, :3, 3], q], -1).reshape(*pose.shape[:-2], 7)


def xyzquat_to_pose(xyzquat: np.ndarray) -> np.ndarray:
    """``(..., 7)`` (``x, y, z, qx, qy, qz, qw``) → ``(..., 4, 4)``."""
    from scipy.spatial.transform import Rotation

    a = np.asarray(xyzquat, dtype=float)
    flat = a.reshape(-1, 7)
    rot = Rotation.from_quat(flat[:, 3:]).as_matrix()
    return make_pose(rot, flat[:, :3]).reshape(*a.shape[:-1], 4, 4)


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (rad, fixed axes x, y, z) → rotation matrix (3, 3):
    ``Rz(yaw)·Ry(pitch)·Rx(roll)``."""
    r, p, y = rpy
    rz, ry, rx = (so3_exp(np.array(v, dtype=float)) for v in ([0, 0, y], [0, p, 0], [r, 0, 0]))
    return rz @ ry @ rx


def matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rpy_to_matrix`: (3, 3) → roll, pitch, yaw (3,) rad (SciPy's
    extrinsic ``xyz`` Euler angles)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(rot, dtype=float)).as_euler("xyz")


def rotation_angle(rot: np.ndarray) -> np.ndarray:
    """Angle (rad) of rotation matrices ``(..., 3, 3)``."""
    rot = np.asarray(rot, dtype=float)
    c = (np.trace(rot, axis1=-2, axis2=-1) - 1) / 2
    return np.arccos(np.clip(c, -1.0, 1.0))


def fit_homographies(q: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Least-squares homographies (M, 3, 3) from plane points ``q`` (N, 2) to each set of image
    points ``uv`` (M, N, 2), N >= 4, all at once (``(u, v, 1) ~ H (x, y, 1)``): the normalised
    direct linear transform (both point sets moved to their centroid and scaled to a mean
    distance of sqrt 2; the null
    vector of least squares), scaled so that h[2, 2] = 1 where it can be (NaN where a set
    is degenerate)."""
    def norm(x):
        c = x.mean(axis=-2, keepdims=True)
        d = np.sqrt(((x - c) ** 2).sum(axis=-1)).mean(axis=-1)
        sc = np.sqrt(2.0) / np.where(d > 1e-12, d, 1.0)
        t = np.zeros(x.shape[:-2] + (3, 3))
        t[..., 0, 0] = t[..., 1, 1] = sc
        t[..., 0, 2] = -sc * c[..., 0, 0]
        t[..., 1, 2] = -sc * c[..., 0, 1]
        t[..., 2, 2] = 1.0
        return (x - c) * sc[..., None, None], t

    m, n = uv.shape[:2]
    qn, tq = norm(np.asarray(q, float))
    un, tu = norm(np.asarray(uv, float))
    a = np.zeros((m, 2 * n, 9))
    x, y = qn[:, 0], qn[:, 1]
    u, v = un[..., 0], un[..., 1]
    a[:, 0::2, 0], a[:, 0::2, 1], a[:, 0::2, 2] = x, y, 1.0
    a[:, 0::2, 6], a[:, 0::2, 7], a[:, 0::2, 8] = -u * x, -u * y, -u
    a[:, 1::2, 3], a[:, 1::2, 4], a[:, 1::2, 5] = x, y, 1.0
    a[:, 1::2, 6], a[:, 1::2, 7], a[:, 1::2, 8] = -v * x, -v * y, -v
    # the least-squares null vector: the eigenvector of AᵀA (9 x 9) of least eigenvalue
    hn = np.linalg.eigh(np.einsum("mki,mkj->mij", a, a))[1][:, :, 0].reshape(m, 3, 3)
    h = np.linalg.inv(tu) @ hn @ tq
    s = h[:, 2:3, 2:3]
    return h / np.where(np.abs(s) > 1e-12, s, np.nan)


def plane_image(q: np.ndarray, uv: np.ndarray, keep: np.ndarray,
                predict_only: bool = False) -> np.ndarray | None:
    """The image (N, 2) px of plane points ``q`` (N, 2) m under the map fitted to the points
    ``keep`` (N,) bool, whose images are ``uv`` (N, 2) px: a homography with four or more
    (least squares), the affine map with three, and with ``predict_only`` the similarity of
    two; None when too few, degenerate, or when it puts a point behind the camera."""
    k = np.flatnonzero(keep)
    q1 = np.column_stack([q, np.ones(len(q))])
    if len(k) >= 4:
        import cv2

        h, _ = cv2.findHomography(q[k], uv[k], 0)
        if h is None:
            return None
        w = q1 @ h.T
        if (w[:, 2] <= 1e-9).any() or (w[k, 2] <= 0).any():
            return None
        return w[:, :2] / w[:, 2:]
    if len(k) == 3:                              # the affine map, exactly
        try:
            a = np.linalg.solve(q1[k], uv[k])
        except np.linalg.LinAlgError:
            return None
        return q1 @ a
    if len(k) == 2 and predict_only:             # a similarity: a prediction only
        qa, qb = q[k, 0] + 1j * q[k, 1]
        ua, ub = uv[k, 0] + 1j * uv[k, 1]
        if abs(qb - qa) < 1e-12:
            return None
        z = (ub - ua) / (qb - qa)
        p = ua + z * (q[:, 0] + 1j * q[:, 1] - qa)
        return np.stack([p.real, p.imag], 1)
    return None
