"""Labelling ("sorting", as the paper calls it): assign blobs to the cube's LED ids 0–7.

* Cold start, with no prior: from the image geometry alone, given which side of the cube the
  camera faces (a setting: the four sides look alike, as they did to WINDIS) and an upright camera
  (the cube's vertical edges appear as columns of two LEDs). Facing one side, its four LEDs come in
  the paper's per-view order X1 (upper right), X2 (upper left), X3 (lower right), X4 (lower left);
  with 5–6 LEDs, two sides are in view and the wider one is the side faced.
* With a prediction: a one-to-one nearest assignment (Hungarian, gated), which rejects spurious
  blobs (reflections) and reports LEDs not found.
* :class:`LedLabeller` chains frames: it estimates the cube's pose from the labelled LEDs
  (OpenCV's solvePnP), projects all eight LEDs with their visibility, and so keeps ids across
  changes of the visible set while the camera passes around an edge of the cube.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera import CameraIntrinsics
from ..errors import ConfigError
from ..geometry import invert_pose, make_pose, rotation_angle, transform_points
from ..target import FACES, LedCube
from . import _kernels as _k


def face_order(uv: np.ndarray) -> np.ndarray:
    """The paper's per-view order of four LED images.

    Parameters
    ----------
    uv : (4, 2) pixel positions.

    Returns
    -------
    (4,) indices into ``uv``: X1 upper right, X2 upper left, X3 lower right, X4 lower left.
    """
    uv = np.asarray(uv, dtype=float)
    if uv.shape != (4, 2):
        raise ValueError(f"face_order expects (4, 2) positions, got {uv.shape}")
    by_v = np.argsort(uv[:, 1], kind="stable")
    upper, lower = by_v[:2], by_v[2:]
    upper = upper[np.argsort(-uv[upper, 0], kind="stable")]
    lower = lower[np.argsort(-uv[lower, 0], kind="stable")]
    return np.concatenate([upper, lower])


def _columns(uv: np.ndarray) -> list[list[int]]:
    """Group LED images into columns (one vertical cube edge each), left to right: from the
    leftmost image not yet grouped, the nearest in u of those not yet grouped that lie more
    nearly above or below it (|du| < 0.35 |dv|) joins it (compiled:
    :func:`._kernels_assign.columns`)."""
    cols = _k.columns(np.ascontiguousarray(uv, dtype=np.float64))
    return [[int(a)] if b < 0 else [int(a), int(b)] for a, b in cols]


def _edge_columns(cube: LedCube, cam: CameraIntrinsics, face: str,
                  yaw_rad: float) -> list[np.ndarray]:
    """Ids of the LEDs on each visible vertical edge, left to right, from a nominal view."""
    cam_from_cube = invert_pose(cube.nominal_view(face, yaw_rad=yaw_rad))
    vis = cube.visible(cam_from_cube)
    uv = cam.project(cube.points_in_camera(cam_from_cube))
    pts = cube.points
    edges: dict[tuple, list[int]] = {}
    for i in np.flatnonzero(vis):
        edges.setdefault((np.sign(pts[i, 0]), np.sign(pts[i, 2])), []).append(int(i))
    cols = [np.array(sorted(v, key=lambda k: pts[k, 1])) for v in edges.values()]
    cols.sort(key=lambda c: uv[c, 0].mean())
    return cols


def cold_start(uv: np.ndarray, face: str, cube: LedCube, cam: CameraIntrinsics) -> np.ndarray:
    """Label LED images with no prior, from the geometry of what is visible.

    Parameters
    ----------
    uv : (K, 2) pixel positions of the blobs (spurious blobs make the result unreliable).
    face : the side the camera faces, one of ``front, right, back, left``.
    cube : the target model.
    cam : intrinsics (only used for a nominal view's left-to-right order).

    Returns
    -------
    (K,) LED ids, -1 where a blob cannot be labelled.
    """
    if face not in FACES:
        raise ConfigError(f"face must be one of {', '.join(FACES)}, got {face!r}")
    uv = np.asarray(uv, dtype=float)
    ids = np.full(len(uv), -1, dtype=int)
    if len(uv) < 2:
        return ids
    cols = _columns(uv)
    if len(cols) == 2:
        edges = _edge_columns(cube, cam, face, 0.0)
    elif len(cols) == 3:
        w_left = uv[cols[1], 0].mean() - uv[cols[0], 0].mean()
        w_right = uv[cols[2], 0].mean() - uv[cols[1], 0].mean()
        # The side faced is the wider one; the other side is the neighbour on that side.
        edges = _edge_columns(cube, cam, face, 0.6 if w_left > w_right else -0.6)
    else:
        return ids
    if len(edges) != len(cols):
        return ids
    v_mid = np.median(uv[:, 1])
    for col, edge in zip(cols, edges, strict=True):
        col = sorted(col, key=lambda k: uv[k, 1])          # upper first
        if len(col) == 2 and len(edge) == 2:
            ids[col[0]], ids[col[1]] = edge[0], edge[1]
        elif len(col) == 1 and len(edge) == 2:
            ids[col[0]] = edge[0] if uv[col[0], 1] < v_mid else edge[1]
    return ids


def assign(predicted: np.ndarray, uv: np.ndarray, gate_px: float) -> np.ndarray:
    """One-to-one nearest assignment of blobs to predicted LED positions: the assignment of
    least total squared distance among those that pair the most predictions with blobs within
    the gate (the Hungarian method on gated squared distances, compiled).

    Parameters
    ----------
    predicted : (M, 2) predicted positions, px (NaN rows are not expected).
    uv : (K, 2) measured blob positions, px.
    gate_px : largest accepted distance, px.

    Returns
    -------
    (M,) index of the blob assigned to each prediction, -1 where none is within the gate.
    """
    predicted = np.ascontiguousarray(predicted, dtype=float).reshape(-1, 2)
    uv = np.ascontiguousarray(uv, dtype=float).reshape(-1, 2)
    return _k.assign(predicted, uv, float(gate_px))


def solve_pose(ids: np.ndarray, uv: np.ndarray, cube: LedCube, cam: CameraIntrinsics,
               refine: bool = False, guess: np.ndarray | None = None) -> np.ndarray | None:
    """The cube's pose ``cam_from_cube`` (4, 4) from LEDs ``ids`` (M,) seen at ``uv`` (M, 2) px,
    M >= 4: SQPnP (the global minimum), or Levenberg–Marquardt from ``guess`` (4, 4) — which
    keeps a track on one branch where four coplanar LEDs allow two nearly equal fits — and
    optionally refined by Levenberg–Marquardt; ``None`` if the fit fails or puts the cube
    behind the camera."""
    return solve_pose_points(cube.points[np.asarray(ids, dtype=int)], uv, cam, refine, guess)


def solve_pose_points(obj: np.ndarray, uv: np.ndarray, cam: CameraIntrinsics,
                      refine: bool = False, guess: np.ndarray | None = None
                      ) -> np.ndarray | None:
    """The pose ``cam_from_target`` (4, 4) of points ``obj`` (M, 3) m (target frame) seen at
    ``uv`` (M, 2) px, M >= 4 (M = 3 from a ``guess``: three points fit the pose exactly, the
    solution nearest the guess), as :func:`solve_pose` fits it; ``None`` if the fit fails or puts
    the target behind the camera. With a lens' distortion in ``cam``, ``uv`` are image pixels
    (as measured)."""
    obj = np.ascontiguousarray(obj, dtype=np.float64)
    img = np.ascontiguousarray(uv, dtype=np.float64)
    if len(obj) < (3 if guess is not None else 4):
        return None
    dist = cam.dist_coeffs                      # measured pixels carry the lens' distortion
    try:
        if guess is not None:
            rvec0, _ = cv2.Rodrigues(np.asarray(guess, dtype=np.float64)[:3, :3])
            tvec0 = np.asarray(guess, dtype=np.float64)[:3, 3].reshape(3, 1).copy()
            ok, rvec, tvec = cv2.solvePnP(obj, img, cam.K, dist, rvec0, tvec0, True,
                                          flags=cv2.SOLVEPNP_ITERATIVE)
        else:
            ok, rvec, tvec = cv2.solvePnP(obj, img, cam.K, dist, flags=cv2.SOLVEPNP_SQPNP)
        if ok and refine:
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, cam.K, dist, rvec, tvec)
    except cv2.error:
        return None
    if not ok:
        return None
    rot, _ = cv2.Rodrigues(rvec)
    pose = make_pose(rot, np.asarray(tvec).ravel())
    if pose[2, 3] <= 0:
        return None
    return pose


#: Largest change of the cube's pose from one frame to the next that a three-LED fit may make
#: (m, rad): beyond it the exact fit has jumped to another of its solutions.
THREE_POINT_MAX_STEP = (0.03, 0.1)


def _near_pose(pose: np.ndarray, prior: np.ndarray) -> bool:
    """Whether ``pose`` (4, 4) is within :data:`THREE_POINT_MAX_STEP` of ``prior`` (4, 4)."""
    d = invert_pose(prior) @ pose
    return bool(np.linalg.norm(d[:3, 3]) <= THREE_POINT_MAX_STEP[0]
                and rotation_angle(d[:3, :3]) <= THREE_POINT_MAX_STEP[1])


class LedLabeller:
    """Labels LED blobs frame after frame, keeping ids across changes of the visible set.

    Parameters
    ----------
    cam : intrinsics of the images labelled (one field's, usually).
    cube : the target model.
    face : the side faced at cold start.
    gate_px : largest distance between a prediction and its blob, px.
    min_facing_cos : LEDs seen more obliquely than this are not expected.
    coast_frames : frames a lost LED is still predicted (at its last image velocity).
    cold_start_tol_px : largest reprojection error of the pose fit that checks a cold start,
        px (raise it when the intrinsics are only roughly known, e.g. before calibration).

    Attributes
    ----------
    uv : (8, 2) last labelled positions, px (NaN: not seen).
    predicted : (8, 2) positions predicted for the next frame, px (NaN: not expected).
    cam_from_cube : (4, 4) last pose estimate, or None.
    """

    def __init__(self, cam: CameraIntrinsics, cube: LedCube, face: str = "front",
                 gate_px: float = 8.0, min_facing_cos: float = 0.0,
                 coast_frames: int = 5, cold_start_tol_px: float = 2.0) -> None:
        if face not in FACES:
            raise ConfigError(f"face must be one of {', '.join(FACES)}, got {face!r}")
        self.cam, self.cube, self.face = cam, cube, face
        self.gate_px = float(gate_px)
        self.min_facing_cos = float(min_facing_cos)
        self.coast_frames = int(coast_frames)
        self.cold_start_tol_px = float(cold_start_tol_px)
        self.reset()

    def reset(self, keep_velocity: bool = False) -> None:
        """Forget everything: the next frame is a cold start (``keep_velocity``: the LEDs'
        image velocities stay, for a restart on LEDs that kept moving as they were)."""
        self.uv = np.full((8, 2), np.nan)
        self.predicted = np.full((8, 2), np.nan)
        self.cam_from_cube: np.ndarray | None = None
        self._expected = np.zeros(8, bool)
        self._expected_model = np.zeros(8, bool)
        if not keep_velocity or not hasattr(self, "_vel"):
            self._vel = np.zeros((8, 2))
        self._age = np.zeros(8, dtype=int)
        self._fresh_pose = False          # cam_from_cube was fitted in the last frame
        self._motion: np.ndarray | None = None   # (8, 2) px: the LEDs' image motion to come

    @property
    def has_prior(self) -> bool:
        """Whether the next frame is labelled from a prediction."""
        return bool(np.isfinite(self.predicted).all(axis=1).any())

    def start(self, ids: np.ndarray, uv: np.ndarray, cam_from_cube: np.ndarray) -> np.ndarray:
        """Track LEDs ``ids`` (M,) seen at ``uv`` (M, 2) px afresh, the cube at pose
        ``cam_from_cube`` (4, 4) (an acquisition's: three LEDs fit a pose only from one);
        the others are predicted where that pose shows them. Returns ``ids``."""
        ids = np.asarray(ids, dtype=int)
        self.reset()
        self.uv[ids] = np.asarray(uv, dtype=float).reshape(-1, 2)
        model = self._model(np.asarray(cam_from_cube, dtype=float), None)
        self._predict(np.full((8, 2), np.nan), model)
        return ids

    @property
    def pose_fresh(self) -> bool:
        """Whether :attr:`cam_from_cube` was fitted to the LEDs of the last frame labelled."""
        return self._fresh_pose

    @property
    def motion(self) -> np.ndarray | None:
        """(8, 2) px: the LEDs' image motion from the last frame to the next that the cube's
        last two poses predict (None without them)."""
        return None if self._motion is None else self._motion.copy()

    def expected(self) -> np.ndarray:
        """(8,) bool: the LEDs predicted to be visible in the next frame (a blob is searched
        for a few more, about to appear, but their absence is no loss)."""
        return self._expected.copy()

    def update(self, uv: np.ndarray, usable: np.ndarray | None = None,
               always_model: bool = False) -> np.ndarray:
        """Label one frame's blobs and predict the next frame.

        Tracked LEDs are assigned to their predictions; when blobs are left over or expected
        LEDs are missing, the cube's pose is estimated from the labelled LEDs (SQPnP) and the
        leftovers are assigned to the projections of the LEDs not yet tracked.

        Parameters
        ----------
        uv : (K, 2) blob positions, px.
        usable : (K,) bool, blobs that may be labelled (e.g. not merged); default all.
        always_model : fit the pose in every frame (a windowed measurement has no leftover
            blobs to announce the LEDs about to appear; the pose predicts them).

        Returns
        -------
        (K,) LED ids, -1 for spurious or unusable blobs.
        """
        uv = np.ascontiguousarray(uv, dtype=float).reshape(-1, 2)
        usable = np.ones(len(uv), bool) if usable is None else np.asarray(usable, bool)
        prev = self.uv
        fresh, self._fresh_pose = self._fresh_pose, False
        has_prior = self.has_prior
        if has_prior:
            ids, self.uv, n_left, lost = _k.label_tracked(self.predicted, uv, usable,
                                                          self.gate_px, self._expected)
        else:
            ids = np.full(len(uv), -1, dtype=np.int64)
            ids[usable] = self._robust_cold_start(uv[usable], self.cold_start_tol_px)
            self.uv = np.full((8, 2), np.nan)
            self.uv[ids[ids >= 0]] = uv[ids >= 0]
            n_left, lost = int(np.count_nonzero(usable & (ids < 0))), False
        cand = np.flatnonzero(usable)
        model = None
        if n_left or lost or not has_prior or always_model:
            model = self._model(self.cam_from_cube, None) if fresh else self._model(None, prev)
            left = cand[ids[cand] < 0]
            if model is not None and len(left):
                proj, vis = model
                free = vis & ~np.isfinite(self.uv[:, 0])
                cand_pred = np.where(free[:, None], proj, np.nan)
                blob_of = assign(cand_pred, uv[left], self.gate_px / 2)
                hit = blob_of >= 0
                ids[left[blob_of[hit]]] = np.flatnonzero(hit)
                self.uv[np.flatnonzero(hit)] = uv[left[blob_of[hit]]]
        if has_prior and len(cand) >= 4 and int(np.count_nonzero(ids >= 0)) < 4:
            # too few tracked to fit a pose: re-acquire from the geometry if that labels more
            fresh = np.full(len(uv), -1, dtype=int)
            fresh[cand] = self._robust_cold_start(uv[cand], self.cold_start_tol_px)
            agree = all(fresh[i] == ids[i] for i in np.flatnonzero(ids >= 0))
            if (fresh >= 0).sum() >= 4 and agree:
                ids = fresh
                self.uv = np.full((8, 2), np.nan)
                self.uv[ids[ids >= 0]] = uv[ids >= 0]
                model = self._model()
        self._predict(prev, model)
        return ids

    def _robust_cold_start(self, uv: np.ndarray, max_err_px: float = 2.0) -> np.ndarray:
        """Cold start checked by a pose fit: the labelling is kept only if the cube, posed by
        SQPnP on the labelled blobs, reprojects onto them within ``max_err_px``. Spurious blobs
        are found by dropping up to two blobs at a time."""
        from itertools import combinations

        k = len(uv)
        if k < 2:
            return np.full(k, -1, dtype=int)
        # each blob dropped removes at most one column: with more columns than 3 plus the
        # blobs that may be dropped, no subset can be one or two sides of the cube
        if len(_columns(uv)) > 3 + max(0, min(2, k - 4)):
            return np.full(k, -1, dtype=int)
        for drop in range(0, min(2, k - 4) + 1):
            if k - drop > 6:
                continue          # two sides show six LEDs at most: columns of one or two
            best, best_err = None, np.inf
            for gone in combinations(range(k), drop):
                keep = np.array([i for i in range(k) if i not in gone], dtype=np.int64)
                ids = np.full(k, -1, dtype=int)
                ids[keep] = cold_start(uv[keep], self.face, self.cube, self.cam)
                lab = np.flatnonzero(ids >= 0)
                if len(lab) < 4 or len(np.unique(ids[lab])) != len(lab):
                    continue
                pose = self._solve_pose(ids[lab], uv[lab])
                if pose is None:
                    continue
                err = np.linalg.norm(self.cam.project_image(transform_points(
                    pose, self.cube.points[ids[lab]])) - uv[lab], axis=1).max()
                # of the labellings that fit, the best-fitting one (a reflection may fit a
                # wrong labelling within the tolerance, never as well as the LEDs themselves)
                if err <= max_err_px and err < best_err and self._plausible(pose, ids[lab]):
                    best, best_err = ids, err
            if best is not None:
                return best
        return np.full(k, -1, dtype=int)

    def _plausible(self, cam_from_cube: np.ndarray, ids: np.ndarray) -> bool:
        """A cold-start pose must see the LEDs it labels (on sides facing the camera) and be
        upright (the camera's y axis within 60° of the cube's): four coplanar points also fit
        a mirrored, upside-down labelling."""
        if not self.cube.visible(cam_from_cube)[ids].all():
            return False
        down = invert_pose(cam_from_cube)[:3, 1]          # camera y in the cube frame
        return bool(down[1] > 0.5)

    def _model(self, prior: np.ndarray | None = None, prev: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray] | None:
        """Projections (8, 2) and predicted visibility (8,) from a pose fitted to the labelled
        LEDs; ``None`` with fewer than 3 of them, or with 3 and no pose of the frame before
        (three LEDs fit a pose exactly, up to four ways: the one nearest the last pose is
        followed, so that an LED lost for a few frames is predicted where the cube carries it
        rather than coasting at its own last velocity). ``prior`` (4, 4): the pose fitted in
        the frame before; ``prev`` (8, 2) px: the LEDs labelled in the frame before, when no
        pose was fitted to them there (with either, the LEDs' motion to the next frame is
        extrapolated)."""
        seen = np.flatnonzero(np.isfinite(self.uv[:, 0]))
        pose = None
        self._motion = None
        if len(seen) >= 4:
            pose = self._solve_pose(seen, self.uv[seen])
        elif len(seen) == 3 and prev is not None:
            # no pose was fitted in the frame before (its LEDs were all tracked): from them
            had = np.flatnonzero(np.isfinite(prev[:, 0]))
            prior = self._solve_pose(had, prev[had]) if len(had) >= 4 else None
        if len(seen) == 3 and prior is not None:
            pose = solve_pose(seen, self.uv[seen], self.cube, self.cam, guess=prior)
            if pose is not None and not _near_pose(pose, prior):
                pose = None
        self.cam_from_cube = pose
        self._fresh_pose = pose is not None
        if pose is None:
            return None
        pts = transform_points(pose, self.cube.points)
        proj = self.cam.project_image(pts)
        if prior is not None:
            # the LEDs' image motion to the next frame, the cube moving on as it did since
            # the frame before
            nxt = transform_points(pose @ invert_pose(prior) @ pose, self.cube.points)
            if (nxt[:, 2] > 0).all():
                self._motion = self.cam.project_image(nxt) - proj
        inside = self.cam.in_image(proj, 1.0) & (pts[:, 2] > 0)
        cos = self.cube.facing_cos(invert_pose(pose))
        self._expected_model = inside & (cos > self.min_facing_cos)
        return proj, inside & (cos > self.min_facing_cos - 0.1)

    def _predict(self, prev: np.ndarray, model: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Predicted positions for the next frame: labelled LEDs move on at their image
        velocity; LEDs just lost coast on for ``coast_frames``; with a fresh pose, the LEDs it
        shows in view (about to appear, or lost) are added where it shows them, moved on as
        the cube moved since the frame before (or by the median velocity of those tracked)."""
        pred, coast = _k.predict_next(self.uv, prev, self.predicted, self._vel, self._age,
                                      self.coast_frames)
        if model is not None:
            proj, vis = model
            add = vis & ~np.isfinite(self.uv[:, 0])
            # the pose is this frame's: the LEDs it adds move on as the cube does (or as
            # those tracked do, without the pose of the frame before)
            if self._motion is not None:
                step = self._motion[add]
            else:
                moving = np.isfinite(self.uv[:, 0]) & np.isfinite(prev[:, 0])
                step = np.median(self._vel[moving], axis=0) if moving.any() else np.zeros(2)
            pred[add] = proj[add] + step
            self._vel[add] = step                 # (not the velocity it had when last seen)
            self._expected = self._expected_model
        else:
            self._expected = np.isfinite(self.uv[:, 0]) | coast
        self.predicted = pred

    def _solve_pose(self, ids: np.ndarray, uv: np.ndarray) -> np.ndarray | None:
        """``cam_from_cube`` (4, 4) fitted to LEDs ``ids`` seen at ``uv`` (see
        :func:`solve_pose`)."""
        return solve_pose(ids, uv, self.cube, self.cam)
