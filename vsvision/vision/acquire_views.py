"""Acquisition of a target not seen whole as one plane, built on :func:`.acquire.acquire_planar`:
a planar target that the image's border cuts, by its part in view (:func:`acquire_partial`), and a
non-planar target, face by face (:func:`acquire_facets`)."""

from __future__ import annotations

import numpy as np

from ..geometry import fit_homographies
from ..target import PointTarget
from .acquire import AMBIGUITY_MARGIN, AcquireParams, Acquisition, _consts, acquire_planar
from .candidates import Candidates


def half_plane_subsets(q: np.ndarray, min_points: int, n_directions: int = 24
                       ) -> list[np.ndarray]:
    """The subsets of points ``q`` (N, 2) that a straight line cuts off (those on one side of
    it), of ``min_points`` to N - 1 points: an image border's preimage in a planar target's
    plane is a line, so these are the parts of it a camera sees with one border across it.
    Lines of ``n_directions`` directions; largest subsets first, each once (sorted indices)."""
    n = len(q)
    seen: set[tuple[int, ...]] = set()
    out: list[np.ndarray] = []
    span = float(np.ptp(q, axis=0).max()) or 1.0
    for th in np.arange(n_directions) * (2 * np.pi / n_directions):
        proj = q @ np.array([np.cos(th), np.sin(th)])
        order = np.argsort(proj, kind="stable")
        for m in range(min_points, n):
            if proj[order[m]] - proj[order[m - 1]] <= 1e-6 * span:
                continue                       # the line would pass through a point
            key = tuple(sorted(order[:m].tolist()))
            if key not in seen:
                seen.add(key)
                out.append(np.array(key, dtype=int))
    out.sort(key=len, reverse=True)
    return out


def _part(target: PointTarget, idx: np.ndarray) -> PointTarget:
    """The points ``idx`` of ``target`` as a target of their own, made once and kept on the
    target (with what acquisition derives from it)."""
    parts = target.__dict__.get("_parts")
    if parts is None:
        parts = {}
        object.__setattr__(target, "_parts", parts)
    key = tuple(int(i) for i in idx)
    if key not in parts:
        parts[key] = target.subset(idx, f"{target.name} part")
    return parts[key]


def acquire_partial(c: Candidates, target: PointTarget, shape: tuple[int, int], cam=None,
                    params: AcquireParams | None = None,
                    image: np.ndarray | None = None) -> Acquisition:
    """Find a planar target of five or more points that an image border cuts: its part on one
    side of a line (:func:`half_plane_subsets`, more than half its points, four at least) found
    among the candidates as a target of its own (:func:`acquire_planar`), and kept only if the
    homography fitted to it puts every other point outside the image (``shape`` (H, W)) or
    within a blob's radius of its edge — a part that a dot inside the image would have to
    extend is no view of the target (nor is a symmetric labelling of the part that puts the
    rest inside). The largest part found wins; two different labellings as large make the
    result ``ambiguous``.

    Returns
    -------
    Acquisition whose ``cand_of`` (N,) is -1 for the points out of view.
    """
    p = params or AcquireParams()
    n = target.n_points
    none = np.full(n, -1)
    if n < 5 or not target.is_planar:
        return Acquisition("none", none, reason="a partial view needs a planar target of five "
                                                "or more points")
    q = _consts(target).q
    h, w = shape
    best: list[tuple[int, float, np.ndarray]] = []
    subsets = target.__dict__.get("_half_plane_subsets")
    if subsets is None:
        subsets = half_plane_subsets(q, max(4, n // 2 + 1))
        object.__setattr__(target, "_half_plane_subsets", subsets)
    for idx in subsets:
        if best and len(idx) < best[0][0]:
            break                              # the largest part is found: no smaller one
        if len(c) < len(idx):
            continue
        a = acquire_planar(c, _part(target, idx), cam, p, image)
        if a.status != "found":
            continue
        uv = c.uv[a.cand_of]
        hom = fit_homographies(q[idx], uv[None])[0]
        if not np.isfinite(hom).all():
            continue
        rest = np.setdiff1d(np.arange(n), idx)
        pr = np.c_[q[rest], np.ones(len(rest))] @ hom.T
        if (pr[:, 2] <= 0).any():
            continue
        pr = pr[:, :2] / pr[:, 2:]
        r = float(np.sqrt(np.median(c.area[a.cand_of]) / np.pi))
        inside = (pr[:, 0] > r - 0.5) & (pr[:, 0] < w - 0.5 - r) & \
            (pr[:, 1] > r - 0.5) & (pr[:, 1] < h - 0.5 - r)
        if inside.any():
            continue
        cand_of = none.copy()
        cand_of[idx] = a.cand_of
        best.append((len(idx), a.score, cand_of))
    if not best:
        return Acquisition("none", none, reason="no part of the target cut by the image's "
                                                "border looks like it")
    best.sort(key=lambda t: t[1])
    first = best[0]
    for other in best[1:]:
        if not np.array_equal(other[2], first[2]) and \
                other[1] <= p.ambiguity_ratio * first[1] + AMBIGUITY_MARGIN:
            return Acquisition("ambiguous", none, first[1],
                               "two parts of the target look alike at the image's border",
                               len(best))
    return Acquisition("found", first[2], first[1], "", len(best))


def acquire_facets(c: Candidates, target: PointTarget, cam,
                   params: AcquireParams | None = None,
                   image: np.ndarray | None = None) -> Acquisition:
    """Find a non-planar target's points among candidates, face by face.

    Each planar face of the target (:meth:`.PointTarget.facets`, four or more coplanar points)
    is searched for as a planar target (:func:`acquire_planar`, with the intrinsics); a face
    found gives the target's pose (SQPnP on its points), which places every other point: those
    it shows facing the camera, inside the image, take the nearest candidate within
    ``max(fit_tol_px, 1.5 radii)``. The labelling with the most points wins; another face's
    labelling as good and different (a symmetric body: its faces alike, the points beyond them
    too) makes the result ``ambiguous``.

    Parameters
    ----------
    c : candidate blobs.  target : a non-planar target with at least one face.
    cam : intrinsics of the image (required: a pose places the other points).
    params, image : as :func:`acquire_planar`.

    Returns
    -------
    Acquisition whose ``cand_of`` (N,) is -1 for points not seen (beyond the faces found).
    """
    from .label import solve_pose_points

    p = params or AcquireParams()
    n = target.n_points
    none = np.full(n, -1)
    faces = target.facets()
    if not faces:
        return Acquisition("none", none, reason=f"target '{target.name}' has no face of four "
                                                  f"or more coplanar points: give --init")
    results = []                     # (points labelled, score, cand_of)
    ambiguous = False
    for k, (idx, normal) in enumerate(faces):
        face = target.subset(idx, f"{target.name} face {k}", normal)
        a = acquire_planar(c, face, cam, p, image)
        if a.status == "ambiguous":
            ambiguous = True
        if a.status != "found":
            continue
        cand_of = none.copy()
        cand_of[idx] = a.cand_of
        pose = solve_pose_points(target.points[idx], c.uv[a.cand_of], cam)
        if pose is None:
            continue
        uv = cam.project_image(target.points_in_camera(pose))
        seen = target.visible(pose) & cam.in_image(uv, 0.0)
        rad = np.sqrt(np.median(c.area[a.cand_of]) / np.pi)
        tol = max(p.fit_tol_px, 1.5 * rad)
        free = np.ones(len(c), bool)
        free[a.cand_of] = False
        for i in np.flatnonzero(seen & (cand_of < 0)):
            d = np.hypot(*(c.uv - uv[i]).T)
            d[~free] = np.inf
            j = int(np.argmin(d))
            if d[j] <= tol:
                cand_of[i], free[j] = j, False
        results.append((int((cand_of >= 0).sum()), a.score, cand_of))
    if not results:
        if ambiguous:
            return Acquisition("ambiguous", none, reason="two sets of blobs look like a face "
                                                         "of the target")
        return Acquisition("none", none, reason="no arrangement of blobs looks like a face of "
                                                "the target")
    results.sort(key=lambda r: (-r[0], r[1]))
    best = results[0]
    for other in results[1:]:
        if other[0] == best[0] and not np.array_equal(other[2], best[2]) and \
                other[1] <= p.ambiguity_ratio * best[1] + AMBIGUITY_MARGIN:
            return Acquisition("ambiguous", none, best[1],
                               "two faces of the target look alike with their points",
                               len(results))
    return Acquisition("found", best[2], best[1], "", len(results))


__all__ = ["acquire_facets", "acquire_partial", "half_plane_subsets"]
