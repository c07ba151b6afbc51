"""Automatic acquisition: find a planar target's points among the candidate blobs of an image.

Geometry alone cannot verify four coplanar points (a homography fits any quadrilateral), so a
hypothesis must also *look* like the target:

1. Hypotheses: each ordered pair of candidates alike in appearance is put on the target's two
   farthest-apart points; the similarity transform they define (in square pixels, when the
   intrinsics give the pixels' aspect) places the other points, and each is matched to one of
   its three nearest candidates within 30 % of the pair's distance. When the target gives
   ``radius_m``, the pair's distance must agree with its blobs' radii (the radius-to-spacing ratio;
   emitters loosely: ``emitter_size_factor``).
2. Checks: a homography fitted to all N points (residuals within ``fit_tol_px`` when N > 4) must
   keep every point in front (no fold) and not mirror the target (its seen side faces the
   camera); areas (against the homography's local scale and ``radius_m`` when given) must agree
   across points, and so must contrasts and surround levels (painted marks on one body) or peak
   brightness (emitters, whatever lies behind them); painted marks must not look far rounder
   than the homography's foreshortening draws them (``max_rounder_ratio``: four round blobs
   on a thin quadrilateral are no square seen steeply); points on a plate (the target's
   ``[body] kind = "plate"``), painted marks or emitters, must have plain plate between them,
   as their surround (a checkerboard's squares fit a square's geometry, not its plain plate; a
   lamp alike the LEDs, off their board, has other things between it and them); with intrinsics, the
   pose (OpenCV's SQPnP) must reproject the points and face them to the camera. The costlier
   checks run in score order and stop once no later hypothesis could matter.
3. Choice: the best-scoring set of candidates. **Symmetric targets** (a square's four rotations):
   the labelling that puts the target's +y axis most nearly down the image is taken; when two
   labellings are within ``upright_margin_deg`` of each other (the square seen turned by ~45°),
   or another set of candidates scores nearly as well (a second copy of the target, a distractor
   next to a point), the result is ``ambiguous``, never a guess.

The pipeline then confirms an acquisition by tracking it over the next frames
(:mod:`.point_pipeline`). Steps 1 and 2's cheap checks, and for four points the homographies
(closed form) and their checks, are compiled (:mod:`._kernels_acquire`); more points take the
least-squares path with OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import fit_homographies
from ..target import PointTarget
from . import _kernels_acquire as _ka
from .acquire_checks import OUTSHINE_RATIO, outshone, plain_between
from .acquire_target import _consts, _emitters, _plane_y
from .candidates import Candidates


@dataclass(frozen=True)
class AcquireParams:
    """Settings of acquisition.

    Attributes
    ----------
    match_fraction : float
        A predicted point takes the nearest candidate within this fraction of the basis pair's
        distance.
    max_area_ratio, max_contrast_ratio : float
        Largest spread (max/min) of the points' areas and contrasts.
    fit_tol_px : float
        Largest homography residual (N > 4) and reprojection error (with intrinsics), px, or
        2 % of the target's image span if larger.
    upright_margin_deg : float
        Symmetric labellings closer than this in uprightness are ambiguous.
    ambiguity_ratio : float
        Another candidate set scoring within this factor of the best makes the result ambiguous.
    min_mark_area_px : float
        Painted marks smaller than this, px² (a dot 1.3 px in radius), are not acquired
        unless the image's edge cuts them: a texture's specks look the same, and radius
        against spacing tells nothing at a pixel (seed such a target with ``--init``).
        Emitters' blobs (a field's 3×2 px LED) are kept.
    max_rounder_ratio : float
        Painted marks (discs, squares: isotropic second moments) must not look rounder than
        the hypothesis' view draws them out by more than this factor in elongation (the
        median over the points, with a pixel of blur allowed): four round blobs on a thin
        quadrilateral are no target seen steeply, whose marks the view would stretch alike.
    emitter_size_factor : float
        An emitter's blob may be up to this factor larger or smaller in radius than the
        image of its ``radius_m`` (the radius-to-spacing ratio, each blob's area against
        the disc's image there): a real LED's image is sized by its brightness and the
        exposure — bloom around a saturated core, a dim LED's few pixels — more than by its
        radius. 1: as painted marks (the simulator's LEDs, drawn at their size).
    """

    match_fraction: float = 0.3
    max_area_ratio: float = 3.0
    max_contrast_ratio: float = 2.5
    fit_tol_px: float = 2.0
    upright_margin_deg: float = 20.0
    ambiguity_ratio: float = 1.5
    min_mark_area_px: float = 5.0
    max_rounder_ratio: float = 1.8
    emitter_size_factor: float = 3.0


@dataclass
class Acquisition:
    """The result of one acquisition.

    Attributes
    ----------
    status : ``found``, ``ambiguous`` or ``none``.
    cand_of : (N,) candidate index of each target point (-1 where not found).
    score : the chosen hypothesis's score (lower is better; inf without one).
    reason : one line saying why when not found.
    n_hypotheses : hypotheses that passed every check (of those scoring low enough to count).
    cam_from_target : (4, 4) the pose found, where the search fits one (None otherwise).
    outshone : ``ambiguous`` because blobs far more salient than those found, alike each
        other and many enough, could be the target in a view this search did not place (a
        further search may).
    """

    status: str
    cand_of: np.ndarray
    score: float = np.inf
    reason: str = ""
    n_hypotheses: int = 0
    cam_from_target: np.ndarray | None = None
    outshone: bool = False


def _any_emitter(target: PointTarget) -> bool:
    """Whether some point of the target is an emitter (its blob's size and shape are its
    light's, not the view's)."""
    return any(k == "emitter" for k in target.kind)


def _shape_tol(target: PointTarget, p: AcquireParams) -> float:
    """The gate on marks rounder than the view draws them (log of ``max_rounder_ratio``);
    inf with emitters."""
    return np.inf if _any_emitter(target) else float(np.log(p.max_rounder_ratio))


def _size_factor(target: PointTarget, p: AcquireParams) -> float:
    """How much larger or smaller a blob's radius may be than its ``radius_m``'s image:
    ``p.emitter_size_factor`` for a target of emitters, else 1."""
    return float(p.emitter_size_factor) if _emitters(target) else 1.0


#: Scores (lower is better) within this of the best, beyond ``ambiguity_ratio`` times it,
#: are as good.
AMBIGUITY_MARGIN = 0.05


def acquire_planar(c: Candidates, target: PointTarget, cam=None,
                   params: AcquireParams | None = None,
                   image: np.ndarray | None = None) -> Acquisition:
    """Find a planar target's N points among candidates.

    Parameters
    ----------
    c : candidate blobs of the target's polarity.
    target : a planar target (N ≥ 4).
    cam : intrinsics of the image (optional; a stronger check when given).
    params : acquisition settings.
    image : (H, W) the image the candidates come from (optional): with it, points on a plate
        body must have plain plate between them (:func:`.acquire_checks.plain_between`).
    """
    p = params or AcquireParams()
    n = target.n_points
    none = np.full(n, -1)
    small = (c.area < p.min_mark_area_px) & ~c.clipped
    if small.any() and not _any_emitter(target):
        # (specks: no evidence; the search runs on the others, its indices mapped back)
        keep = np.flatnonzero(~small)
        acq = acquire_planar(c.subset(keep), target, cam, p, image)
        mapped = none.copy()
        got = acq.cand_of >= 0
        mapped[got] = keep[acq.cand_of[got]]
        acq.cand_of = mapped
        return acq
    k_ = _consts(target)
    q = k_.q
    if k_.on_a_line:
        return Acquisition("none", none, reason=f"the points of target '{target.name}' lie on "
                                                f"a line (all, or three of four): no "
                                                f"homography places them; give --init")
    if len(c) < n:
        return Acquisition("none", none, reason=f"{len(c)} candidate blobs for {n} points")
    w = k_.weights
    # image coordinates with square pixels when the intrinsics say how (a field: fy = fx/2)
    aspect = cam.fx / cam.fy if cam is not None else 1.0
    kk = min(3, len(c))
    if kk ** len(k_.others) > 27:       # with many points, the nearest candidate alone
        kk = 1
    cand = pair_hypotheses(c, target, p, aspect, kk)
    if n > 4:
        # a dense target in perspective: its four corners found first, their homography
        # places the others (a similarity of two points misses them by more than a spacing)
        from .acquire_corners import corner_hypotheses

        more = corner_hypotheses(c, target, p)
        if len(more):
            cand = np.concatenate([cand, more]) if len(cand) else more
    painted = all(k == "painted" for k in target.kind)
    margin = AMBIGUITY_MARGIN
    hyps = []
    if len(cand):
        # screened first, then in a canonical order (each hypothesis is made once: its basis
        # pair is its own)
        allh = _unique_rows(cand[_screen(cand, c, target, q, p)])
        if len(allh):
            if n == 4:                            # exact homographies, compiled
                ok, score, tilt, _ = _grade4(allh, c, target, q, p)
                fit = np.zeros(len(allh))
            else:                                 # least squares (OpenCV), then all at once
                ok, h, fit = _homographies(allh, c, q, p)
                ok, score, tilt = _grade(allh, h, ok, c, target, q, p)
            if image is not None and target.body.get("kind") == "plate" and \
                    ok.any():
                ok[ok] = plain_between(allh[ok], c, k_.rim, image)
            sc_all = (score + fit)[ok]
            rank = np.argsort(sc_all, kind="stable")
            best = np.inf
            # in score order: the costlier checks only add to a score (by at most 1), so a
            # hypothesis scoring above what could still be the best or make it ambiguous is
            # the last one to look at
            # (the labellings of one set of blobs that a rotation of the target into itself
            # relates have one pose check: the same pose, turned)
            rotations = target.plane_rotations() if cam is not None else []
            checked: dict[tuple, float | None] = {}
            for idx, sc, ti in zip(allh[ok][rank], sc_all[rank], tilt[ok][rank], strict=True):
                if sc > p.ambiguity_ratio * best + margin:
                    break
                if cam is None:
                    extra = 0.0
                else:
                    key = min(tuple(idx[perm].tolist()) for perm in rotations)
                    if key not in checked:
                        checked[key] = _pose_check(idx, c, target, cam, p)
                    extra = checked[key]
                if extra is not None:
                    hyps.append((float(sc) + extra, float(ti), idx))
                    best = min(best, float(sc) + extra)
    if not hyps:
        return Acquisition("none", none, reason="no arrangement of blobs looks like the target")
    if painted:
        sal = np.median(c.contrast[np.stack([h[2] for h in hyps])], axis=1)
        hyps = [h for h, s_ in zip(hyps, sal, strict=True)
                if s_ * OUTSHINE_RATIO >= sal.max()]
    hyps.sort(key=lambda t: t[0])
    best_set = frozenset(hyps[0][2].tolist())
    same = [h for h in hyps if frozenset(h[2].tolist()) == best_set]
    other = [h for h in hyps if frozenset(h[2].tolist()) != best_set]
    if other and other[0][0] <= p.ambiguity_ratio * hyps[0][0] + margin:
        return Acquisition("ambiguous", none, hyps[0][0],
                           "two sets of blobs look like the target", len(hyps))
    # symmetric labellings of the same blobs: the most upright one, if clearly so
    same.sort(key=lambda t: t[1])
    if len(same) > 1 and same[1][1] - same[0][1] < p.upright_margin_deg and \
            same[1][0] <= p.ambiguity_ratio * same[0][0] + margin:
        return Acquisition("ambiguous", none, same[0][0],
                           "a symmetric target seen turned between two of its labellings",
                           len(hyps))
    if painted and outshone(c, same[0][2], w):
        return Acquisition("ambiguous", none, same[0][0],
                           "blobs far more salient than those found could be the target",
                           len(hyps), outshone=True)
    return Acquisition("found", same[0][2], same[0][0], "", len(hyps))


def pair_hypotheses(c: Candidates, target: PointTarget, p: AcquireParams,
                    aspect: float = 1.0, kk: int = 3) -> np.ndarray:
    """Hypotheses (M, N) of a planar target among candidates ``c``: each pair alike put on
    its basis points, the others matched among the ``kk`` nearest candidates alike the pair
    (:func:`._kernels_acquire.pair_hypotheses`; ``aspect``: ``fx / fy``)."""
    k_ = _consts(target)
    q, a, b = k_.q, k_.a, k_.b
    return _ka.pair_hypotheses(
        np.ascontiguousarray(c.uv[:, 0]), np.ascontiguousarray(c.uv[:, 1]), float(aspect),
        c.area.astype(float), (c.peak if k_.emit else c.contrast).astype(float),
        c.background.astype(float), k_.emit, np.ascontiguousarray(q, dtype=float), a, b,
        k_.others, float(p.match_fraction), k_.r_m,
        float(np.hypot(*(q[b] - q[a]))),
        min(int(kk), len(c)), k_.weights, float(p.max_area_ratio), _size_factor(target, p),
        k_.reach_m)


def _screen(hyp: np.ndarray, c: Candidates, target: PointTarget, q: np.ndarray,
            p: AcquireParams) -> np.ndarray:
    """(M,) bool: the hypotheses ``hyp`` (M, N) that pass the cheap checks, all at once —
    distinct blobs, appearance alike, the points' order around their centre turning the same
    way in the image (not mirrored, not folded), and with ``radius_m`` the blobs' size against
    the image scale of the target (the blobs' mean area against the image's mean scale: the
    hull's area in the image over its area on the target). Compiled:
    :func:`._kernels_acquire.screen_hypotheses`."""
    k_ = _consts(target)
    emit = k_.emit
    return _ka.screen_hypotheses(
        np.ascontiguousarray(hyp, dtype=np.int64), np.ascontiguousarray(c.uv[:, 0]),
        np.ascontiguousarray(c.uv[:, 1]), c.area.astype(float),
        (c.peak if emit else c.contrast).astype(float), c.background.astype(float), emit,
        k_.order, k_.turn_q, k_.r2, k_.hull_q,
        float(p.max_area_ratio), float(p.max_contrast_ratio), k_.weights,
        _size_factor(target, p))


def _homographies(hyp: np.ndarray, c: Candidates, q: np.ndarray, p: AcquireParams
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The homographies (M, 3, 3) from the target's plane to the hypotheses' blobs (M, N),
    N > 4, by least squares (:func:`vsvision.geometry.fit_homographies`, all at once; four
    points take :func:`_grade4`'s closed form), whose residuals must stay within
    ``fit_tol_px`` (or 2 % of the image span). Returns (M,) bool
    fitted, the homographies, and (M,) the mean residual over its tolerance (a score term)."""
    uv = c.uv[hyp]                                             # (M, N, 2)
    n = hyp.shape[1]
    h = fit_homographies(q, uv)
    qh = np.c_[q, np.ones(n)]
    w = np.einsum("nj,mij->mni", qh, h)                        # (M, N, 3)
    front = (w[..., 2] > 0).all(axis=1) & np.isfinite(h).all(axis=(1, 2))
    wz = np.where(w[..., 2:] > 0, w[..., 2:], 1.0)
    res = np.hypot(*(w[..., :2] / wz - uv).transpose(2, 0, 1))  # (M, N)
    tol = np.maximum(p.fit_tol_px, 0.02 * np.ptp(uv, axis=1).max(axis=1))
    ok = front & (res.max(axis=1) <= tol)
    fit = np.where(ok, res.mean(axis=1) / tol, 0.0)
    return ok, np.where(ok[:, None, None], h, 0.0), fit


def _grade4(hyp: np.ndarray, c: Candidates, target: PointTarget, q: np.ndarray,
            p: AcquireParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The exact homographies and :func:`_grade` of four-point hypotheses (M, 4), compiled
    (:func:`._kernels_acquire.grade4`): (M,) passed, score, tilt (deg), and the (M, 3, 3)
    homographies."""
    sq = np.empty((3, 3))
    if not _ka._square_to_quad(q[:, 0].copy(), q[:, 1].copy(), sq):
        m = len(hyp)
        return np.zeros(m, bool), np.zeros(m), np.zeros(m), np.zeros((m, 3, 3))
    emit = _consts(target).emit
    return _ka.grade4(np.ascontiguousarray(hyp, dtype=np.int64),
                      np.ascontiguousarray(c.uv[:, 0]), np.ascontiguousarray(c.uv[:, 1]),
                      c.area.astype(float), (c.peak if emit else c.contrast).astype(float),
                      np.ascontiguousarray(q, dtype=float), np.linalg.inv(sq),
                      np.asarray(target.radius_m, dtype=float), q.mean(axis=0),
                      _plane_y(target, q), _consts(target).weights, _size_factor(target, p),
                      c.elongation.astype(float), _shape_tol(target, p))


def _grade(hyp: np.ndarray, h: np.ndarray, ok: np.ndarray, c: Candidates,
           target: PointTarget, q: np.ndarray, p: AcquireParams
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The homography checks of hypotheses (M, N) with homographies ``h`` (M, 3, 3), all at
    once: every point in front, unmirrored (the local Jacobian's determinant > 0) and, with
    ``radius_m``, each blob's area within [0.3, 3] of the disc's image there. Returns (M,) bool
    passed (and ``ok``), (M,) appearance score (lower is better), (M,) tilt from upright, deg."""
    qh = np.c_[q, np.ones(len(q))]
    hx, hy, hw = h[:, 0], h[:, 1], h[:, 2]
    px, py, pw = qh @ hx.T, qh @ hy.T, qh @ hw.T              # (N, M)
    ok = ok & (pw > 0).all(axis=0)
    pw = np.where(pw > 0, pw, 1.0)
    det = ((hx[:, 0] * pw - px * hw[:, 0]) * (hy[:, 1] * pw - py * hw[:, 1])
           - (hx[:, 1] * pw - px * hw[:, 1]) * (hy[:, 0] * pw - py * hw[:, 0])) / pw**4
    ok &= (det > 0).all(axis=0)                                # px² per m², per point
    area = c.area[hyp]
    tol = _shape_tol(target, p)
    if tol < np.inf:
        # round blobs where the view draws the marks out (the local Jacobian's entries)
        p2 = pw ** 2
        rounder = _ka.rounder_by_all((hx[:, 0] * pw - px * hw[:, 0]) / p2,
                                     (hx[:, 1] * pw - px * hw[:, 1]) / p2,
                                     (hy[:, 0] * pw - py * hw[:, 0]) / p2,
                                     (hy[:, 1] * pw - py * hw[:, 1]) / p2, area.T.copy(),
                                     c.elongation[hyp].T.astype(float))
        ok &= ~(np.median(rounder, axis=0) > tol)
    k_ = _consts(target)
    ct = c.peak[hyp] if k_.emit else c.contrast[hyp]
    score = np.log(area / k_.weights).std(axis=1) + \
        np.log(np.maximum(ct, 1e-9)).std(axis=1)
    r_m = target.radius_m
    if np.isfinite(r_m).all():
        f2 = _size_factor(target, p) ** 2
        ratio = (area.T / (np.pi * r_m[:, None] ** 2 * np.maximum(det, 1e-12))).T
        ok &= ((ratio >= 0.3 / f2) & (ratio <= 3.0 * f2)).all(axis=1)
        if f2 == 1.0:            # (emitters held loosely: a gate, no score: their sizes vary)
            lr = np.log(np.maximum(ratio, 1e-12))
            score = score + lr.std(axis=1) + 0.5 * np.abs(np.median(lr, axis=1))
    # uprightness: the image direction of the target's +y at its centre vs image down
    cq = q.mean(axis=0)
    e2 = _plane_y(target, q)
    ends = np.array([[cq[0], cq[1], 1.0], [cq[0] + 0.01 * e2[0], cq[1] + 0.01 * e2[1], 1.0]])
    ex, ey, ew = ends @ hx.T, ends @ hy.T, ends @ hw.T          # (2, M)
    ew = np.where(np.abs(ew) > 1e-12, ew, 1e-12)
    du = ex[1] / ew[1] - ex[0] / ew[0]
    dv = ey[1] / ew[1] - ey[0] / ew[0]
    tilt = np.degrees(np.abs(np.arctan2(du, dv)))
    return ok, score, tilt


def _pose_check(idx: np.ndarray, c: Candidates, target: PointTarget, cam,
                p: AcquireParams) -> float | None:
    """The intrinsics' check of a hypothesis (N,): the pose (SQPnP) must reproject its blobs
    within the fit tolerance and face every point to the camera; its score term (the mean
    reprojection error over the tolerance), or None if it fails. (IPPE, faster on a plane,
    returns the one pose of its two of least error: for a square seen nearly face on, often
    the one turned away.)"""
    uv = c.uv[idx]
    tol = max(p.fit_tol_px, 0.02 * float((uv.max(axis=0) - uv.min(axis=0)).max()))
    obj = np.ascontiguousarray(target.points, dtype=np.float64)
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, np.ascontiguousarray(uv, np.float64), cam.K,
                                      cam.dist_coeffs,
                                      flags=cv2.SOLVEPNP_SQPNP)
    except cv2.error:
        return None
    if not ok:
        return None
    rep, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist_coeffs)
    err = np.hypot(*(rep.reshape(-1, 2) - uv).T)
    if err.max() > tol:
        return None
    rot, _ = cv2.Rodrigues(rvec)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, np.ravel(tvec)
    if not target.visible(pose).all():
        return None
    return float(err.mean() / tol)


def _unique_rows(h: np.ndarray) -> np.ndarray:
    """The distinct rows of ``h`` (M, N) of non-negative indices, in lexicographic order
    (``np.unique(h, axis=0)``, without its structured view's cost: rows whose indices fit
    one 63-bit key are sorted as that key)."""
    if len(h) < 2:
        return h.copy()
    base = int(h.max()) + 1
    if h.min() >= 0 and base ** h.shape[1] < 2 ** 63:
        key = np.zeros(len(h), np.int64)
        for col in h.T.astype(np.int64):
            key = key * base + col
        order = np.argsort(key)             # (equal keys: equal rows, any one will do)
        ks = key[order]
        keep = np.ones(len(ks), bool)
        keep[1:] = ks[1:] != ks[:-1]
        return h[order[keep]]
    hs = h[np.lexsort(h.T[::-1])]
    keep = np.ones(len(hs), bool)
    keep[1:] = (hs[1:] != hs[:-1]).any(axis=1)
    return hs[keep]


__all__ = ["AcquireParams", "Acquisition", "acquire_planar"]
