"""The LED cube in cluttered images: windowed measurement and acquisition by a side's LEDs.

On the paper's black fields the whole-field detection finds only LEDs; in a real scene it finds
dozens of blobs (lamps, reflections, posters) and merges LEDs with bright areas behind them.
This mode measures each LED predicted by the labeller (:class:`.label.LedLabeller`) in a window
of its own with the window's background and threshold (:func:`.spot_measure.measure_at`), then
by its coverage over the background under it (:mod:`._kernels_led`; also an LED half in front
of an over-exposed window, if its coverage has an LED's area and shape), and looks at the whole
field only when no LED is tracked: the four LEDs of the side faced (``face``; the four sides
look alike, so which one is faced is a setting, as it was for WINDIS) are acquired among the
field's candidate blobs as a planar target (:func:`.acquire.acquire_planar`, with the
intrinsics' check), then labelled by the labeller's cold start and reported from the next field
on, once three or more of its four LEDs are found again where the labeller predicts them (an
acquisition not seen again is withdrawn, and the search backs off) — once the LEDs were
tracked, the side acquired is the one that faced the camera best at the last pose fitted; and
while fewer than four are tracked (too few for the labeller's pose to predict the others), an
acquisition that agrees with the LEDs tracked and predicted restarts the labelling. A whole-
field search runs only in a field announced beforehand (:meth:`CubeWindows.needs_full_field`: a
renderer of regions of interest renders that one whole); failed searches back off (1, 2, 4 … 32
fields).
"""

from __future__ import annotations

import numpy as np

from ..geometry import invert_pose
from ..target import FACE_NORMALS, PointTarget
from ._kernels import later_duplicates
from ._kernels_led import led_centroids
from .acquire import AcquireParams, acquire_planar
from .acquire_target import face_target
from .acquire_three import acquire_three
from .candidates import CandidateParams, find_candidates
from .detect import (
    BORDER,
    OK,
    SATURATED,
    Blobs,
    DetectorParams,
    _threshold,
    measure_windows,
    window_origins,
)
from .label import solve_pose
from .led_shape import LED_DOUBT_SHAPE_RMS, LED_TRACKED_SHAPE_RMS, led_like, moved_lines
from .motion_checks import DRIFT_WATCH_PX, departures, drifting
from .spot_measure import measure_at

#: Largest coverage error a background interpolation may leave on an LED pixel before the
#: pixel's coverage counts as unknown (and the LED's shape is fitted: :mod:`._kernels_led`).
LED_COVERAGE_TOL = 0.04
#: Largest move of a refined centroid from the one it starts from, px (a window measurement
#: pulled by a lit side next to the LED is off by about an LED radius).
REFINE_GATE_PX = 2.0
#: Largest reprojection error of a tracked LED from the cube's pose fitted to it and the
#: others (four or more), px.
RIGID_TOL_PX = 1.0
#: Largest move of a candidate's centroid re-measured as an LED, px (one merged with a bright
#: area beside the LED is off by up to an LED's width).
CANDIDATE_GATE_PX = 4.0
#: Least level of an LED tracked, as a fraction of the field's LEDs' median level (their
#: cores' plateaus, grey levels).
LED_LEVEL_RATIO = 0.6
#: Candidate search for LED images of a field (a few px² each).
LED_CANDIDATES = CandidateParams(tophat_px=15, min_contrast=25.0, min_area_px=1.0,
                                 max_area_px=120.0, min_fill=0.3, attempts=4,
                                 split=True, split_fractions=(0.5, 0.6, 0.75, 0.9),
                                 rank_by="peak", keep_touching=True)


class CubeWindows:
    """Windowed measurement of one field parity's LEDs (the labeller ``lab`` keeps the ids).

    Parameters
    ----------
    cam : the field's intrinsics.  cube : the LED cube.  face : the side faced at acquisition.
    max_backoff_frames : the longest wait between failed acquisitions, fields.
    """

    def __init__(self, cam, cube, face: str, max_backoff_frames: int = 32) -> None:
        self.cam, self.cube, self.face = cam, cube, face
        self.facet = face_target(cube, face)
        self.max_backoff = int(max_backoff_frames)
        self._wait = self._backoff = 0
        self._sigma: float | None = None
        self._n_labelled = 0
        self._last_pose: np.ndarray | None = None
        self._pred_before = np.full((cube.n_leds, 2), np.nan)
        self._level = np.nan
        self._pending = False
        self._held: tuple[Blobs, np.ndarray] | None = None
        n1, n2 = cube.led_faces()[:, 0], cube.led_faces()[:, 1]
        self._edge_dir = np.cross(n1, n2)
        self._edge_axes = (np.abs(n1) + np.abs(n2) > 0.5).astype(float)
        self.confirmed: tuple[Blobs, np.ndarray] | None = None
        self.n_searches = 0
        self.doubtful = np.empty(0, dtype=int)   # (ids measured doubtfully: LED_DOUBT_SHAPE_RMS)

    def needs_full_field(self, lab) -> bool:
        """Whether the next field is searched whole (fewer than four LEDs tracked — too few
        for the labeller's pose to predict the others — and no back-off wait)."""
        return (not lab.has_prior or self._n_labelled < 4) and self._wait <= 0

    @property
    def held(self) -> tuple[Blobs, np.ndarray] | None:
        """The blobs and ids of an acquisition the last field made, to confirm in the next
        one; None when it made none."""
        return self._held if self._pending else None

    def measure(self, img: np.ndarray, lab) -> tuple[Blobs, np.ndarray]:
        """Blobs measured in ``img`` and the labeller's ids for them (none in a field that
        acquires the cube: :attr:`confirmed` then holds its blobs and ids once the next field
        confirms them, for a reader that may report them late)."""
        self.confirmed: tuple[Blobs, np.ndarray] | None = None
        self.doubtful = np.empty(0, dtype=int)
        whole = self.needs_full_field(lab)
        if self._sigma is None or whole:
            # the noise, from a field seen whole (a renderer of regions of interest leaves the
            # rest black: estimating it there would make fast mode measure otherwise)
            self._sigma = float(_threshold(img, _DET)[1])
        # the whole field is searched only in a field announced as searched whole
        # (:meth:`needs_full_field`, before it is measured): a renderer rendering only
        # around the LEDs renders that one whole
        if not whole and self._wait > 0:
            self._wait -= 1
        none = (Blobs(), np.empty(0, dtype=int))
        out = none
        if lab.has_prior:
            out = self._track(img, lab)
            if self._pending:
                # a fresh acquisition is reported once three or more of its four LEDs are
                # found again, where the labeller predicts them, in the next field (one may be
                # half in front of an over-exposed window there)
                self._pending = False
                if int((out[1] >= 0).sum()) < 3:
                    lab.reset()
                    self._fail()
                    out = none
                else:
                    self.confirmed = self._held
            elif whole and int((out[1] >= 0).sum()) < 4:
                out = self._acquire(img, lab, restart=True, keep=out) or out
        elif whole:
            got = self._acquire(img, lab, restart=False)
            # (four LEDs labelled; three when the acquisition found three, the fourth in glare)
            if got is not None and int((got[1] >= 0).sum()) >= min(4, len(got[1])):
                self._pending = True               # confirmed (and reported) next field
                self._held = got
        self._n_labelled = 4 if self._pending else int((out[1] >= 0).sum())
        return out

    def _track(self, img: np.ndarray, lab) -> tuple[Blobs, np.ndarray]:
        """Each LED the labeller predicts, measured in its own window, then labelled."""
        pred = lab.predicted
        self._pred_before = pred.copy()
        idx = np.flatnonzero(np.isfinite(pred[:, 0]))
        z = self._led_px()
        half = np.tile([int(np.ceil(z[0] + 5)), int(np.ceil(z[1] + 4))], (len(idx), 1))
        m = measure_at(img, pred[idx], half, "bright", 3.0 + 0.5 * z.max(), 20.0, self._sigma)
        if lab.cam_from_cube is not None:
            self._last_pose = lab.cam_from_cube.copy()
        ok = np.isfinite(m["uv"][:, 0]) & ~m["touches"] & \
            (m["area"] <= 6.0 * np.pi * z[0] * z[1] + 6)
        q = np.where(m["saturated"], SATURATED, np.where(m["clipped"], BORDER, OK))
        # every LED measured by its coverage from its prediction (once, for both uses below)
        at = pred[idx]
        radii, edges = self._radii(idx, lab), self._edges(idx, lab, at)
        org, _ = window_origins(at, _WIN, img.shape)
        from_pred = led_centroids(img, org, _WIN[0], _WIN[1], at, radii, LED_COVERAGE_TOL,
                                  _GROWS_FROM_PREDICTION, edges, np.full(len(idx), self._level))
        # the LEDs' common motion away from their predictions (a jolt of the camera): the
        # median displacement of those that look like LEDs within twice the gate, when two or
        # more agree; each LED is then gated around its prediction moved by it
        disp = from_pred[:, :2] - at
        like = led_like(from_pred, radii, LED_TRACKED_SHAPE_RMS)
        alike = np.isfinite(disp[:, 0]) & (np.hypot(*disp.T) <= 2 * REFINE_GATE_PX) & like
        shift = np.median(disp[alike], axis=0) if alike.sum() >= 2 else np.zeros(2)
        near = np.isfinite(from_pred[:, 0]) & \
            (np.hypot(*(disp - shift).T) <= REFINE_GATE_PX)
        # an LED whose window runs into something wider (half in front of an over-exposed
        # window) is measured by its coverage alone, if it looks like one
        good = ~ok & near & like
        doubt = good & (from_pred[:, 4] > LED_DOUBT_SHAPE_RMS)
        m["uv"][good] = from_pred[good, :2]
        m["peak"][good] = from_pred[good, 3]
        ok |= good
        # the cube's LEDs shine alike: a spot at well under their level (the LEDs measured in
        # this field, or those of the fields before when fewer than three are) is something
        # else — a window's frame behind an LED lost in front of the window's glare — and
        # followed, it would lead the LED's track away
        level = m["peak"]                   # (the spot's brightest pixel, or the LED's core)
        ref = float(np.median(level[ok])) if ok.sum() >= 3 else self._level
        if np.isfinite(ref):
            ok &= level >= LED_LEVEL_RATIO * ref
            if ok.sum() >= 3:
                self._level = float(np.median(level[ok]))
        sel = np.flatnonzero(ok)
        uv = self._refine(img, m["uv"][sel], radii[sel],      # the lines, with the LEDs
                          moved_lines(edges[sel], m["uv"][sel] - at[sel]))   # as measured
        uv = np.where(near[sel, None], from_pred[sel, :2], uv)
        keep = self._rigid(idx[sel], uv, lab)
        sel, uv = sel[keep], uv[keep]
        self.doubtful = idx[sel[doubt[sel]]]
        blobs = Blobs(uv, m["area"][sel], m["peak"][sel], q[sel].astype(np.int8))
        return blobs, lab.update(blobs.uv, always_model=True)

    def _rigid(self, ids: np.ndarray, uv: np.ndarray, lab) -> np.ndarray:
        """(M,) bool: the LEDs ``ids`` measured at ``uv`` (M, 2) px that stand together as the
        cube's. With four or more, the pose fitted to them (from the last one) must reproject
        each within :data:`RIGID_TOL_PX`, or the LED whose motion departs most from the
        others' is dropped (found again where the pose of the others carries it). That pose
        follows one LED's error, so from :data:`.motion_checks.DRIFT_WATCH_PX` of residual
        on, an LED sliding off the motion the pose predicts (onto a bright square beside
        it: :func:`.motion_checks.drifting`) is dropped too, and one found again must lie
        where the others' pose predicts it (within ``RIGID_TOL_PX`` of their offset)."""
        keep = np.ones(len(ids), bool)
        prior = lab.cam_from_cube
        if len(ids) < 4 or prior is None:
            return keep
        pose = solve_pose(ids, uv, self.cube, self.cam, guess=prior)
        if pose is None:
            return keep
        rep = self.cam.project_image(self.cube.points_in_camera(pose)[ids])
        res = np.hypot(*(rep - uv).T).max()
        prev = lab.uv[ids]
        had = np.isfinite(prev[:, 0])
        if res <= DRIFT_WATCH_PX or had.sum() < 3:
            return keep
        new = ~had & np.isfinite(lab.predicted[ids, 0])
        if new.any():
            # found again: where the others' pose predicts it, as they are where predicted
            off = uv - lab.predicted[ids]
            keep[new] = np.hypot(*(off[new] - np.median(off[had], axis=0)).T) <= RIGID_TOL_PX
            if not keep.all():
                return keep
        if res <= RIGID_TOL_PX:
            if had.sum() >= 4:
                motion = lab.motion
                step = uv - prev - (motion[ids] if motion is not None else 0.0)
                keep[had] = ~drifting(step[had])
            return keep
        inn = np.full(len(ids), -np.inf)
        inn[had] = departures(uv[had] - prev[had])
        keep[int(np.argmax(inn))] = False
        return keep

    def _acquire(self, img: np.ndarray, lab, restart: bool,
                 keep: tuple[Blobs, np.ndarray] | None = None
                 ) -> tuple[Blobs, np.ndarray] | None:
        """The side's four LEDs found among the field's candidates and labelled afresh
        (``restart``: the labeller's tracks are replaced, if the LEDs still tracked, ``keep``,
        are where the acquisition puts their ids); at a cold start (not ``restart``) that
        finds no side of four, three of its LEDs with the fourth in glare
        (:func:`.acquire_three.acquire_three`, labelled by that acquisition's pose); None
        when not found."""
        c = find_candidates(img, "bright", LED_CANDIDATES, self._sigma)
        self.n_searches += 1
        if len(c):
            # a candidate's centroid and area are pulled off an LED by a bright area it
            # touches (a poster's, a lit side's): re-measured by the LED's coverage, as tracked
            c = self._refine_candidates(img, c)
        face = self._face_now()
        facet = self.facet if face == self.face else face_target(self.cube, face)
        acq = acquire_planar(c, facet, self.cam, _ACQ)
        got = None
        if acq.status == "found":
            got = self._take(img, lab, c, acq, facet, face, restart, keep)
            if restart or got is None or int((got[1] >= 0).sum()) >= 4:
                return got
        elif restart:
            self._fail()
            return None
        # a cold acquisition that found no side of four: one LED of the side may be hidden by
        # glare at least as bright as itself (no candidate marks it)
        three = acquire_three(c, facet, self.cam, img)
        if three.status == "found":
            return self._take(img, lab, c, three, facet, face, False, None)
        if got is None:
            self._fail()
        return got

    def _take(self, img: np.ndarray, lab, c, acq, facet: PointTarget, face: str,
              restart: bool, keep: tuple[Blobs, np.ndarray] | None
              ) -> tuple[Blobs, np.ndarray] | None:
        """The LEDs acquisition ``acq`` found among candidates ``c`` (of side ``face``,
        ``facet``), labelled (see :meth:`_acquire`); None if they are not where the LEDs
        still tracked, ``keep``, are."""
        seen = acq.cand_of >= 0
        sel, facet_ids = acq.cand_of[seen], facet.ids[seen]
        if keep is not None:
            # the LEDs still tracked must be where the acquisition puts their ids, and those
            # just lost near their predictions (a distractor beside a lost LED is no LED)
            kb, kid = keep
            at = dict(zip(facet_ids.tolist(), c.uv[sel], strict=True))
            for i, p in zip(kid.tolist(), kb.uv, strict=True):
                if i >= 0 and (i not in at or np.hypot(*(at[i] - p)) > 1.5):
                    return None
            for i, p in at.items():
                q = self._pred_before[i]
                if np.isfinite(q[0]) and np.hypot(*(q - p)) > 4.0:
                    return None
        self._backoff = self._wait = 0
        q = np.where(c.saturated[sel], SATURATED, np.where(c.clipped[sel], BORDER, OK))
        blobs = Blobs(self._refine(img, c.uv[sel], self._radii(facet_ids, None)), c.area[sel],
                      c.peak[sel], q.astype(np.int8))
        if not seen.all():
            # three LEDs: labelled by the acquisition itself, posed by its pose
            return blobs, lab.start(facet_ids, blobs.uv, acq.cam_from_target)
        if restart:
            # LEDs still tracked where the acquisition puts them: the cube moves on as it did
            lab.reset(keep_velocity=keep is not None)
        lab.face = face                        # the cold start labels the side acquired
        try:
            ids = lab.update(blobs.uv)
        finally:
            lab.face = self.face
        return blobs, ids

    def _fail(self) -> None:
        """A failed search (or an acquisition not confirmed): back off (1, 2, 4 … fields)."""
        self._backoff = min(max(1, 2 * self._backoff), self.max_backoff)
        self._wait = self._backoff

    def _face_now(self) -> str:
        """The side to acquire: the one set (``face``) until the LEDs were tracked, then the one
        that faced the camera best at the last pose the labeller fitted (after losing the cube
        around an edge, the side then in view)."""
        pose = self._last_pose
        if pose is None:
            return self.face
        cam_in_cube = invert_pose(pose)[:3, 3]
        half = self.cube.edge_m / 2
        best, best_cos = self.face, -np.inf
        for name, n in FACE_NORMALS.items():
            d = cam_in_cube - n * half
            cos = float(n @ d / max(np.linalg.norm(d), 1e-12))
            if cos > best_cos:
                best, best_cos = name, cos
        return best

    def _refine(self, img: np.ndarray, uv: np.ndarray, radii: np.ndarray,
                edges: np.ndarray | None = None) -> np.ndarray:
        """Centroids (M, 2) px re-measured from ``uv`` (M, 2) px, LED image semi-axes ``radii``
        (M, 2) px: first as the black world's tracker measures them (ring background, with the
        step model of an LED on the cube's silhouette: :func:`.detect.measure_windows`) where
        that agrees within :data:`REFINE_GATE_PX`, then with the background interpolated pixel
        by pixel under the LED (:func:`._kernels_led.led_centroids`: a room behind the
        silhouette is no step) where that agrees as well. ``edges`` (M, 3): the image lines of
        the cube's edges the LEDs sit on (see :meth:`_edges`). (A tracked LED's measurement
        from its prediction, where within the gate, then stands in: :meth:`_track`.)"""
        if not len(uv):
            return uv
        if edges is None:
            edges = np.full((len(uv), 3), np.nan)
        org, _ = window_origins(uv, _WIN, img.shape)
        ref = measure_windows(img, org, _WIN, None, self._sigma)[0]
        ok = np.isfinite(ref[:, 0]) & (np.hypot(*(ref - uv).T) <= REFINE_GATE_PX)
        first = np.where(ok[:, None], ref, uv)
        fine = led_centroids(img, org, _WIN[0], _WIN[1], first, radii, LED_COVERAGE_TOL,
                             _GROWS, edges, np.full(len(uv), self._level))[:, :2]
        ok = np.isfinite(fine[:, 0]) & (np.hypot(*(fine - first).T) <= REFINE_GATE_PX)
        return np.where(ok[:, None], fine, first)

    def _refine_candidates(self, img: np.ndarray, c):
        """Candidates with centroids and areas re-measured as LEDs at the nominal distance
        (:func:`._kernels_led.led_centroids` from each), where that stays within the gate;
        two that then fall within 1 px of each other (pieces of one LED) are one, the first."""
        org, _ = window_origins(c.uv, _WIN, img.shape)
        radii = np.tile(self._led_px(), (len(c.uv), 1))
        fine = led_centroids(img, org, _WIN[0], _WIN[1], c.uv, radii, LED_COVERAGE_TOL,
                             _GROWS_FROM_PREDICTION, np.full((len(c.uv), 3), np.nan),
                             np.full(len(c.uv), self._level))
        ok = np.isfinite(fine[:, 0]) & (np.hypot(*(fine[:, :2] - c.uv).T) <= CANDIDATE_GATE_PX)
        c.uv = np.where(ok[:, None], fine[:, :2], c.uv)
        # (the area with the pixels of unknown coverage as the fitted ellipse covers them: an
        # LED half over a window is as large as the others)
        c.area = np.where(ok, np.maximum(fine[:, 5], 1.0), c.area)
        c.peak = np.where(ok, fine[:, 3], c.peak)             # the LED's own level
        if c.touching is not None and c.touching.any():
            # a spot run into something wider is a candidate only as an LED measured so
            # (an LED half over a window: part of its coverage unknown, counted as the
            # ellipse fitted to the rest covers it)
            c = c.subset(~c.touching | (ok & led_like(fine, radii, area_col=5)))
        dup = later_duplicates(np.ascontiguousarray(c.uv), 1.0)
        return c.subset(~dup) if dup.any() else c

    def _edges(self, ids: np.ndarray, lab, at: np.ndarray | None = None) -> np.ndarray:
        """Image lines (M, 3) ``a·u + b·v + c`` (px, unit normal) of the cube's edges LEDs
        ``ids`` sit on, at the labeller's last pose (NaN rows without one): the background
        changes across an edge (a side and the room behind it, or two sides lit otherwise).
        With ``at`` (M, 2) px, where the LEDs are in this field (predicted or measured), each
        line moves with its LED from where the last pose shows it (the pose is the previous
        field's: the cube has moved since, by 2 px in a fast helix field)."""
        out = np.full((len(ids), 3), np.nan)
        pose = None if lab is None else lab.cam_from_cube
        if pose is None or not len(ids):
            return out
        ids = np.asarray(ids, dtype=int)
        e = self._edge_dir[ids]                             # (M, 3) along each LED's edge
        on = self._edge_axes[ids]          # the two axes its edge is at ±half the side along
        edge = self.cube.points[ids] * (1 - on) + \
            on * np.sign(self.cube.points[ids]) * (self.cube.edge_m / 2)
        pts = np.stack([edge - 0.02 * e, edge + 0.02 * e]) @ pose[:3, :3].T + pose[:3, 3]
        front = (pts[..., 2] > 0.05).all(axis=0)
        uv = self.cam.project_image(np.where(front[None, :, None], pts, 1.0))   # (2, M, 2)
        du, dv = (uv[1] - uv[0]).T
        norm = np.hypot(du, dv)
        ok = front & (norm > 1e-6)
        a, b = dv / np.where(ok, norm, 1.0), -du / np.where(ok, norm, 1.0)
        out[ok] = np.stack([a, b, -(a * uv[0, :, 0] + b * uv[0, :, 1])], axis=1)[ok]
        if at is not None:
            led = self.cam.project_image(self.cube.points[ids] @ pose[:3, :3].T + pose[:3, 3])
            out = moved_lines(out, np.asarray(at, dtype=float) - led)
        return out

    def _radii(self, ids: np.ndarray, lab) -> np.ndarray:
        """Image semi-axes (M, 2) px of LEDs ``ids``: at their depths in the labeller's last
        pose, or at the nominal distance without one."""
        pose = None if lab is None else lab.cam_from_cube
        if pose is None:
            return np.tile(self._led_px(), (len(ids), 1))
        z = np.maximum(self.cube.points_in_camera(pose)[np.asarray(ids, dtype=int), 2], 0.05)
        r = self.cube.led_radius_m
        return np.stack([self.cam.fx * r / z, self.cam.fy * r / z], axis=1)

    def _led_px(self) -> np.ndarray:
        """Rough LED image semi-axes (u, v) px at the nominal 0.675 m distance."""
        z = 0.675
        r = self.cube.led_radius_m
        return np.array([self.cam.fx * r / z, self.cam.fy * r / z])


#: Support margins of the passes of :func:`._kernels_led.led_centroids`, px: from a measured
#: centroid, and from a prediction (up to ~2 px off).
_GROWS = np.array([1.2, 0.6])
_GROWS_FROM_PREDICTION = np.array([2.0, 1.2, 0.6])
#: The window (rows, columns) an LED is measured in, px.
_WIN = (11, 15)


_DET = DetectorParams()
_ACQ = AcquireParams(fit_tol_px=1.5, emitter_size_factor=1.0)   # (rendered LEDs: their size)
__all__ = ["LED_CANDIDATES", "CubeWindows", "face_target"]
