"""Tracking the points of any target (a dot plate, an LED board, the cube) in real images.

Each point is measured in a window around its prediction with the window's own background and
threshold (:func:`.spot_measure.measure_at`): a dot on a dark plate a few pixels from the
plate's bright edge is measured on its dark surround. Predictions move each point at its image
velocity; a point lost is predicted from the others through the target's geometry (a homography
of a planar target, a pose of a non-planar one with intrinsics) and measured there again. A
measurement is accepted only if it looks like the point did (area, shape), lies where it was
predicted, and — with five or more points — fits the target's geometry with the others; a point
that jumps, merges with clutter or leaves the image is ``missing``, never given another point's
spot.

Quality of each point's row, in order of precedence (:data:`.detect.QUALITY_PRECEDENCE`):
``merged`` (its region holds another target point's prediction too), ``occluded`` (area below
``occluded_fraction`` of its reference), ``saturated``, ``blurred`` (elongation above
``blur_factor`` times its reference shape's), ``border`` (window clipped by the image edge),
``ok``. The reference area and shape are running averages over the point's ``ok`` frames and
its ``saturated`` ones otherwise ``ok`` and not grown by a quarter (a field's 3×2 px LED is
elongated by interlacing: its reference, not blur). A point cut by the
image's edge is reported at the centre of the whole disc of its reference area (scaled by
the points' common change of size) whose part in the image has the measured centroid (that
alone lies up to half a radius inward) — of the ellipse of that area and of its reference
shape, if that is elongated beyond :data:`._kernels_cut.ROUND_MAX_ELONG` (a dot seen
obliquely: its extent across the edge is not the disc's) — its elongation the cut's; a
point without a reference of its own takes the others' median area and shape. It is
``missing`` once less than ``occluded_fraction`` of it shows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..target import PointTarget
from . import _kernels_cut as _kc
from . import _kernels_motion as _km
from . import _kernels_track as _kt
from .detect import _TYPE_MAX, BLURRED, BORDER, MISSING, OCCLUDED, OK, SATURATED
from .motion_checks import jumped, plane_map
from .spot_measure import measure_at


@dataclass(frozen=True)
class PointTrackerParams:
    """Settings of point tracking.

    Attributes
    ----------
    min_contrast : float
        Grey levels a spot must rise above its surround by.
    search_px : float
        Base search radius around a prediction, px (grown by half the point's image speed).
    init_search_px : float
        Search radius around a seed position given by the user, px.
    max_area_factor : float
        A region larger than this times the point's reference area has merged with something.
    occluded_fraction : float
        A point whose area falls below this fraction of its reference is ``occluded``.
    blur_factor : float
        A point more elongated than this times its reference shape is ``blurred``.
    velocity_gain : float
        Weight of the newest displacement in the image velocity (0–1).
    coast_frames : int
        Frames a lost point is still searched for at its own extrapolated position.
    max_speed_px : float
        The largest image motion between two images expected before a point's velocity is
        known (the search radius it adds after a start; for wider dots 1.5 radii), px.
    coherence : float
        Largest departure of a point's motion from the others' common similarity motion, as a
        fraction of their spacing.
    fit_tol_px : float
        Largest residual of a point from the target's geometry fitted to the others, px.
    """

    min_contrast: float = 20.0
    search_px: float = 3.0
    init_search_px: float = 8.0
    max_area_factor: float = 2.5
    occluded_fraction: float = 0.5
    blur_factor: float = 1.5
    velocity_gain: float = 0.8
    coast_frames: int = 3
    max_speed_px: float = 16.0
    coherence: float = 0.25
    fit_tol_px: float = 2.5


@dataclass
class PointMeasurement:
    """One image's measurement of a target's N points (rows in the target's order).

    Attributes
    ----------
    uv : (N, 2) px (NaN: missing).
    area, peak : (N,) px², grey levels.
    quality : (N,) codes of :data:`.detect.QUALITY_NAMES`.
    """

    uv: np.ndarray
    area: np.ndarray
    peak: np.ndarray
    quality: np.ndarray

    @staticmethod
    def nothing(n: int) -> PointMeasurement:
        """N points, all missing."""
        return PointMeasurement(np.full((n, 2), np.nan), np.full(n, np.nan),
                                np.full(n, np.nan), np.full(n, MISSING, dtype=np.int8))


class PointTracker:
    """Window tracking of a target's N points with persistent ids.

    Parameters
    ----------
    target : the target model.
    cam : intrinsics of the images (optional: predicts the points of a non-planar target).
    params : tracking settings.

    Attributes
    ----------
    uv : (N, 2) last accepted positions, px (NaN: lost).
    vel : (N, 2) image velocities, px per image.
    ref_area : (N,) reference areas, px² (NaN: not yet measured).
    ref_shape : (N, 2) the reference ellipses' half-extents along u and v over the radius of
        the disc of their area (1, 1: round; :func:`._kernels_cut.shape_factors`).
    n_starts : how many times tracks were started (each start forgets the tracks before).
    """

    def __init__(self, target: PointTarget, cam=None,
                 params: PointTrackerParams | None = None) -> None:
        self.target, self.cam = target, cam
        self.params = params or PointTrackerParams()
        self.planar = target.is_planar
        self.q = target.plane_coords() if self.planar else None
        self.polarity = np.array(target.polarity)
        self._sign = np.where(self.polarity == "dark", -1.0, 1.0)
        p = self.params
        self._prm = np.array([p.search_px, p.max_speed_px, p.max_area_factor,
                              p.occluded_fraction, p.blur_factor, p.min_contrast, 0.0, 0.0,
                              p.coherence, p.fit_tol_px, p.velocity_gain,
                              p.coast_frames])              # as _kernels_track.PARAM_NAMES
        self.reset()
        self.n_starts = 0

    def reset(self) -> None:
        """Forget every track."""
        n = self.target.n_points
        self.uv = np.full((n, 2), np.nan)
        self.vel = np.zeros((n, 2))
        self.ref_area = np.full(n, np.nan)
        self.ref_contrast = np.full(n, np.nan)
        self.ref_elong = np.ones(n)
        self.ref_shape = np.ones((n, 2))
        self._vel_known = np.zeros(n, np.bool_)
        self._pred = np.full((n, 2), np.nan)
        self._spare = np.empty((n, 2))                 # (the next predictions' buffer)
        self._from_model = np.zeros(n, bool)
        self._lost_age = np.zeros(n, dtype=int)
        self._last_seen = np.full((n, n, 2), np.nan)   # (N, N, 2) all as each left the image
        self._shape: tuple[int, int] | None = None

    @property
    def n_tracked(self) -> int:
        """Points with a prediction for the next image."""
        return int(np.isfinite(self._pred[:, 0]).sum())

    @property
    def predicted(self) -> np.ndarray:
        """(N, 2) positions predicted for the next image, px (NaN: none)."""
        return self._pred.copy()

    def start(self, image: np.ndarray, uv: np.ndarray, search_px: float | None = None,
              noise_sigma: float = 0.0, velocity: np.ndarray | None = None,
              grow_to_px: np.ndarray | float | None = None) -> PointMeasurement:
        """Start tracks at approximate positions ``uv`` (N, 2) px (NaN rows: unknown) in
        ``image``: each spot is searched within ``search_px`` (default ``init_search_px``), in
        a window doubled until the spot fits (three times, or until its half-side reaches
        ``grow_to_px``, scalar or (N,) px). ``velocity`` (N, 2) px per image (NaN: unknown):
        the image velocities where known (two acquisitions in a row), else learnt later."""
        self.reset()
        self.n_starts += 1
        self._shape = image.shape
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        r = self.params.init_search_px if search_px is None else float(search_px)
        half = np.full((len(uv), 2), int(np.ceil(2 * r + 6)))
        m = measure_at(image, uv, half, self.polarity, r, self.params.min_contrast, noise_sigma)
        # a spot larger than its window (it runs out, or the window lies inside it): doubled
        grow = np.broadcast_to(0.0 if grow_to_px is None else grow_to_px, (len(uv),))
        for k in range(12):
            big = np.isfinite(uv[:, 0]) & (m["touches"] | ~np.isfinite(m["uv"][:, 0]))
            big &= (k < 3) | (half[:, 0] < grow)
            if not big.any():
                break
            half[big] *= 2
            mb = measure_at(image, uv[big], half[big], self.polarity[big], r,
                            self.params.min_contrast, noise_sigma)
            for key, val in mb.items():
                m[key][big] = val
        ok = np.isfinite(m["uv"][:, 0]) & ~m["touches"]
        # (a spot cut by the image's edge: placed at its disc's centre, no reference)
        cut = _kc.uncut_spots(m["uv"], m["area"], m["cov"], m["clipped"], ok, *image.shape)
        self.ref_area = np.where(ok & ~cut, m["area"], np.nan)
        self.ref_contrast = np.where(ok, m["contrast"], np.nan)
        self.ref_elong = np.where(ok & ~cut, np.maximum(m["elongation"], 1.0), 1.0)
        self.ref_shape = np.ones((len(uv), 2))
        for i in np.flatnonzero(ok & ~cut):
            self.ref_shape[i] = _kc.shape_factors(*m["cov"][i])
        self.uv = np.where(ok[:, None], m["uv"], np.nan)
        q = np.where(ok, OK, MISSING)
        q[ok & m["clipped"]] = BORDER
        q[ok & m["saturated"]] = SATURATED
        if velocity is not None:
            vel = np.asarray(velocity, dtype=float).reshape(-1, 2)
            known = ok & np.isfinite(vel).all(axis=1)
            self.vel[known] = vel[known]
            self._vel_known[:] = known
        self._predict_next()
        return PointMeasurement(self.uv.copy(), np.where(ok, m["area"], np.nan),
                                np.where(ok, m["peak"], np.nan), q.astype(np.int8))

    def step(self, image: np.ndarray, noise_sigma: float = 0.0) -> PointMeasurement:
        """Measure every predicted point in ``image`` and predict the next image.

        Each point is searched around its prediction within a radius that grows with its
        image speed, for positions from the geometry, for points lost and while its velocity
        is not yet known (``max_speed_px`` after a start). A spot is rejected when it lies
        farther than that from the prediction (a jump), when its region is smaller than a
        quarter of the point's reference area away from the image's edge (a sliver of
        something else: a plate's bright rim beside the dot), when its region is larger than
        ``max_area_factor`` times the point's reference area without covering another point's
        prediction (merged with clutter), when another point nearer its prediction has it, when
        the point's motion departs from the others' common similarity motion, and — with five
        or more points, when some innovation is large — when it does not fit the target's
        geometry with the others; a point found where the others' geometry placed it (coming
        into view, or back) must fit that geometry, fitted to four or more others without it,
        within ``fit_tol_px``, and so must a point not yet measured ``ok`` once (an LED coming
        into view merged with a lamp beside it). A point missed while others are measured gets
        a second look where the others' common motion (one point's translation) puts it (its
        own prediction may have met something else first: a plate's bright edge beside a dot,
        before its velocity is known). A spot partly merged (1.5× the point's area and 1.3×
        as drawn out: a blob alike passing by) is missing too, and so is a spot under half
        the point's area that moved unlike the others (:func:`._kernels_motion._small_coherent`).
        When every point is lost at once, the image is searched again as if no velocity were
        known (:func:`.motion_checks.jumped`). A point just lost coasts for ``coast_frames``
        images (one merged with clutter for up to 50) while others are measured, moved as
        they moved since the last image (their similarity); an image with no point measured
        ends every track (the pipeline then searches the whole image). Compiled
        (:mod:`._kernels_track`).
        """
        self._shape = image.shape
        pred = self._pred
        self._prm[6:8] = noise_sigma, _TYPE_MAX.get(image.dtype, np.inf)
        nxt = self._spare
        m, qual, fg, outcome = _kt.step_points(
            image, pred, self.uv, self.vel, self._vel_known, self._from_model, self._lost_age,
            self.ref_area, self.ref_contrast, self.ref_elong, self.ref_shape, self._last_seen,
            self._sign, self._prm, nxt)
        if outcome in (_kt.CHECK, _kt.ALL_LOST):
            found, good = fg[:, 0].copy(), fg[:, 1].copy()
            out = m, found, good, qual, outcome == _kt.CHECK
            if outcome == _kt.ALL_LOST:                      # (no point found: nothing to check)
                out = jumped(self, image, pred) or out
            m, found, good, qual, suspicious = out
            if suspicious:
                self._check(m, found, good, qual)
            outcome = _kt.finish_step(
                m, found, good, qual, pred, self.uv, self.vel, self._vel_known,
                self._from_model, self._lost_age, self.ref_area, self.ref_contrast,
                self.ref_elong, self.ref_shape, self._last_seen, self._prm, nxt, *image.shape)
        if outcome == _kt.UPDATED_PLACE:
            self._predict_next()                       # some predicted from the geometry
        else:
            # (the kernel cleared _from_model; the predictions' two buffers swap)
            self._pred, self._spare = nxt, pred
        # (rows of points not found: NaN, set by the kernel in its own array)
        return PointMeasurement(m[:, :2], m[:, 2], m[:, 3], qual)

    def _check(self, m: np.ndarray, found: np.ndarray, good: np.ndarray,
               qual: np.ndarray) -> None:
        """Drop (in place) the accepted spots that do not fit the target's geometry with the
        others, when some innovation is large: with five or more points, the worst first
        (:meth:`_consistent`); a point found where the others' geometry placed it, or one not
        yet measured ``ok`` (a first sighting merged with a lamp beside it stays
        unconfirmed), within ``fit_tol_px`` of that geometry fitted without it."""
        p = self.params
        placed = self._from_model | ~np.isfinite(self.ref_area)
        drop = good & ~self._consistent(m[:, :2], good) if good.sum() >= 5 else \
            np.zeros(len(good), bool)
        if placed.any():
            new = good & placed & ~drop
            if new.any() and (good & ~placed & ~drop).sum() >= 4:
                # a point found where the others' geometry placed it (coming into view,
                # or back) must fit that geometry, fitted without it, within fit_tol_px:
                # a neighbour's spot or clutter nearby would pull the next images' off
                fit = self.model(m[:, :2], good & ~placed & ~drop)
                if fit is not None:
                    res = np.hypot(*(fit - m[:, :2]).T)
                    drop |= new & ~(res <= p.fit_tol_px)
            elif new.any():
                # too few others to check it by: it must at least look like itself
                # (clutter where three points' affine map puts a fourth reads as an
                # occluded or blurred dot)
                drop |= new & ((qual == OCCLUDED) | (qual == BLURRED))
        if drop.any():
            good &= ~drop
            found &= ~drop
            qual[drop] = MISSING

    def _measure(self, image: np.ndarray, pred: np.ndarray, vel_known: np.ndarray) -> tuple:
        """The kernel's measurement (:func:`._kernels_track.track_points`) at ``pred``."""
        return _kt.track_points(image, pred, self.uv, self.vel, vel_known, self._from_model,
                                self._lost_age, self.ref_area, self.ref_contrast,
                                self.ref_elong, self.ref_shape, self._sign, self._prm)

    def measure_unknown_velocity(self, image: np.ndarray, pred: np.ndarray) -> tuple:
        """The kernel's measurement at ``pred`` (N, 2) px as if no point's velocity were
        known (each searched within the wider reach of a start); as the step's own
        measurement does, it clears the marks of points the target's geometry placed."""
        return self._measure(image, pred, np.zeros_like(self._vel_known))

    def forget(self, i: int) -> None:
        """Forget point ``i``'s track and reference (another spot taken for it): from the
        next image on it is predicted from the others' geometry, as a point lost."""
        self.uv[i] = np.nan
        self.ref_area[i] = self.ref_contrast[i] = np.nan
        self.ref_elong[i] = 1.0
        self.ref_shape[i] = 1.0
        self._vel_known[i] = False
        self.vel[i] = 0.0
        self._lost_age[i] = max(int(self._lost_age[i]), self.params.coast_frames + 1)
        self._last_seen[i] = np.nan
        self._predict_next()

    def _consistent(self, uv: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(N,) bool: False for points that do not fit the target's geometry fitted to the
        others (dropped worst first while five or more remain)."""
        keep = ok.copy()
        while keep.sum() >= 5:
            res = self._residuals(uv, keep)
            if res is None:
                break
            worst = int(np.nanargmax(np.where(keep, res, -np.inf)))
            span = np.ptp(uv[keep], axis=0).max()
            if res[worst] <= max(self.params.fit_tol_px, 0.02 * span):
                break
            keep[worst] = False
        return keep | ~ok

    def _residuals(self, uv: np.ndarray, keep: np.ndarray) -> np.ndarray | None:
        """(N,) distance of each point from the geometry fitted to the ``keep`` ones, px."""
        fit = self.model(uv, keep)
        return None if fit is None else np.hypot(*(fit - uv).T)

    def model(self, uv: np.ndarray, keep: np.ndarray,
               predict_only: bool = False) -> np.ndarray | None:
        """(N, 2) every point's image from the geometry fitted to the ``keep`` ones (a
        homography with 4+, an affine map with 3 — and, with ``predict_only``, a similarity
        with 2 — of a planar target; a pose of a non-planar target with intrinsics and 4+,
        NaN rows for the points it turns away); ``None`` when too few."""
        if self.planar:
            return plane_map(self.q, uv, keep, predict_only)
        k = np.flatnonzero(keep)
        if self.cam is None or len(k) < 4:
            return None
        from .label import solve_pose_points

        pose = solve_pose_points(self.target.points[k], uv[k], self.cam)
        if pose is None:
            return None
        out = self.cam.project_image(self.target.points_in_camera(pose))
        out[~self.target.visible(pose)] = np.nan        # facing away: nowhere to look
        return out

    def _predict_next(self) -> None:
        """Predictions for the next image: tracked points move on at their velocity; points
        just lost (coasting) move on as the tracked ones do (their similarity motion applied
        to where they coast); points lost longer are placed by the tracked ones' geometry
        (moved on at their velocity; with three, their motion since it left the image)."""
        tracked = np.isfinite(self.uv[:, 0])
        nxt = self.uv + self.vel
        self._from_model = np.zeros(len(nxt), bool)
        real = tracked & (self._lost_age == 0)
        if (~real).any() and real.sum() >= 2:
            lost = ~real
            coasting = lost & tracked
            if coasting.any():
                ax, ay, bx, by, zr, zi, den = _km._similarity(self.uv, nxt, real)
                if den > 1e-9:
                    for i in np.flatnonzero(coasting):
                        nxt[i] = _km._moved(self.uv[i, 0], self.uv[i, 1], ax, ay, bx, by,
                                            zr / den, zi / den)
                    lost = lost & ~coasting
                    self._from_model |= coasting
            fit = self.model(nxt, real, predict_only=True) if lost.any() else None
            if fit is not None and real.sum() == 3:
                # three tracked, one back from beyond the image's edge: their motion since it
                # left carries it (their plane's affine map misses it by the perspective)
                for i in np.flatnonzero(lost & np.isfinite(self._last_seen[:, :, 0]).any(1)):
                    at = self._last_seen[i]
                    carried = plane_map(at, nxt, real & np.isfinite(at[:, 0]))
                    fit[i] = fit[i] if carried is None else carried[i]
            if fit is not None:
                nxt[lost] = fit[lost]
                self._from_model |= lost & np.isfinite(fit[:, 0])
        if self._shape is not None:
            h, w = self._shape
            out = (nxt[:, 0] < -0.5) | (nxt[:, 1] < -0.5) | (nxt[:, 0] > w - 0.5) | \
                (nxt[:, 1] > h - 0.5)
            nxt[out] = np.nan                            # its centre left the image
        self._pred = nxt


__all__ = ["PointMeasurement", "PointTracker", "PointTrackerParams"]
