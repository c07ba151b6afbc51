"""What acquisition derives from a target alone: its plane coordinates, basis pair, turning
order, hull, rim and area weights (computed once per target and kept on it), and its radii;
and the LED cube's side as a planar target of its own."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..target import FACE_NORMALS, PointTarget
from .acquire_checks import rim_order


def face_target(cube, face: str) -> PointTarget:
    """The four LEDs of side ``face`` as a planar target (their ids kept)."""
    ids = cube.face_leds(face)
    n = FACE_NORMALS[face]
    normals = np.full((4, 2, 3), np.nan)
    normals[:, 0] = n
    return PointTarget(f"{face} side", ids, cube.points[ids].copy(), normals,
                       np.full(4, cube.led_radius_m), ("emitter",) * 4, ("bright",) * 4,
                       {"kind": "none"})


def _emitters(target: PointTarget) -> bool:
    return all(k == "emitter" for k in target.kind)



def _median_radius(target: PointTarget, all_given: bool = False) -> float:
    """The median of the points' ``radius_m``, m: NaN when none is given (or, with
    ``all_given``, when one is not)."""
    r = np.asarray(target.radius_m, dtype=float)
    if not np.isfinite(r).any() or (all_given and not np.isfinite(r).all()):
        return np.nan
    return float(np.nanmedian(r))


def _basis(q: np.ndarray) -> tuple[int, int]:
    d = np.linalg.norm(q[:, None] - q[None], axis=2)
    a, b = np.unravel_index(int(np.argmax(d)), d.shape)
    return int(a), int(b)


@dataclass(frozen=True)
class _TargetConsts:
    """What acquisition derives from a planar target alone (computed once per target)."""

    q: np.ndarray                   # (N, 2) plane coordinates, m
    on_a_line: bool                 # all points, or three of four: no homography fits them
    a: int                          # the basis pair: the two farthest-apart points
    b: int
    others: np.ndarray              # the other points' indices
    emit: bool
    r_m: float                      # the median radius, m (NaN: not given)
    r2: float                       # the median radius squared, m² (NaN unless all given)
    weights: np.ndarray             # (N,) :func:`_area_weights`
    order: np.ndarray               # (N,) the points in angular order about their centre
    turn_q: np.ndarray              # (N,) the turn at each point in that order (sign, or 0)
    hull_q: float                   # the hull's area, m²
    rim: np.ndarray                 # (R,) the points on the hull's edges, in angular order
    reach_m: np.ndarray             # (N,) a similarity's prediction of each point is matched
    #                                 within this of it, m (beyond 4 points: its nearest
    #                                 neighbour's distance; inf for 4)


def _consts(target: PointTarget) -> _TargetConsts:
    """The target's :class:`_TargetConsts`, cached on the (frozen) target."""
    cached = target.__dict__.get("_acquire_consts")
    if cached is not None:
        return cached
    q = np.ascontiguousarray(target.plane_coords(), dtype=float)
    n = len(q)
    span = np.linalg.svd(q - q.mean(axis=0), compute_uv=False)
    a, b = _basis(q)
    order = np.argsort(np.arctan2(*(q - q.mean(axis=0)).T[::-1]))
    qq = q[order]
    nxt = np.r_[np.arange(1, n), 0]                            # the next point around
    e = qq[nxt] - qq
    en_q = e[nxt]
    cross = e[:, 0] * en_q[:, 1] - e[:, 1] * en_q[:, 0]
    # collinear points (a row of a grid) make no turn: exactly 0, not a rounding error's sign
    scale2 = float(np.max(np.abs(e))) ** 2
    turn_q = np.where(np.abs(cross) > 1e-6 * scale2, np.sign(cross), 0.0)
    hull_q = 0.5 * abs(float((qq[:, 0] * qq[nxt, 1] - qq[nxt, 0] * qq[:, 1]).sum()))
    on_a_line = bool(span[-1] <= 1e-3 * span[0])
    if n == 4 and not on_a_line:
        # three of four points on a line: their four-point homography is undetermined
        for i in range(4):
            t = np.delete(q, i, axis=0)
            d1, d2 = t[1] - t[0], t[2] - t[0]
            if abs(d1[0] * d2[1] - d1[1] * d2[0]) <= 1e-3 * span[0] ** 2:
                on_a_line = True
    out = _TargetConsts(
        q, on_a_line, a, b,
        np.array([k for k in range(n) if k not in (a, b)]), _emitters(target),
        _median_radius(target), _median_radius(target, all_given=True) ** 2,
        _area_weights(target), order.astype(np.int64), turn_q.astype(float), hull_q,
        rim_order(q, order).astype(np.int64), _reach(q))
    object.__setattr__(target, "_acquire_consts", out)
    return out



def _reach(q: np.ndarray) -> np.ndarray:
    """(N,) how far from its prediction by a basis pair's similarity a point of a target of
    plane coordinates ``q`` (N, 2) m is matched, m: for more than four points, its nearest
    neighbour's distance (a dense target: a blob farther off is a neighbour's as likely, and
    a wider reach matches any blob; in perspective its corners place it instead); inf for
    four."""
    if len(q) <= 4:
        return np.full(len(q), np.inf)
    d = np.linalg.norm(q[:, None] - q[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return np.ascontiguousarray(d.min(axis=1))


def _area_weights(target: PointTarget) -> np.ndarray:
    """(N,) each point's squared radius over the median's, 1 where a radius is unknown: the
    areas of dots of different sizes are compared as at one size."""
    r = np.asarray(target.radius_m, dtype=float)
    if not np.isfinite(r).any():
        return np.ones(len(r))
    w = (r / np.nanmedian(r)) ** 2
    return np.ascontiguousarray(np.where(np.isfinite(w), w, 1.0))


def _plane_y(target: PointTarget, q: np.ndarray) -> np.ndarray:
    """The target frame's +y in the plane coordinates (2,), unit."""
    e1, e2 = target.plane_axes()
    v = np.array([e1[1], e2[1]])
    nv = np.linalg.norm(v)
    return v / nv if nv > 1e-9 else np.array([0.0, 1.0])
