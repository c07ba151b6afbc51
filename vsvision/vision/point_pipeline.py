"""The pipeline for any target, and for none: acquisition, tracking, back-off, unlabelled tracks.

:class:`PointPipeline` measures a target's points image after image: seeded by the user
(``--init``) or acquired automatically (:mod:`.acquire`) among the candidate blobs of a whole
field (:mod:`.candidates`; when that finds nothing, again with regions cut at fractions of
their peak, a looser match for a target seen steeply, a wider top-hat and the image averaged
down for dots seen close) — a planar target whole, a non-planar one face by face — then
tracked in windows (:mod:`.points`). An automatic acquisition is *tentative* until the points
are tracked over ``confirm_frames`` more images (all the points acquired but one, four at
least); the images of a rejected acquisition are reported as missing. Whole-field search
runs only while points are lost, with a back-off: after a failed search the next one waits
1, 2, 4 … up to ``max_backoff_frames`` images, or less when the image's set of blobs changes.

:class:`BlobTracks` is the mode without a target: every candidate blob with a ``track_id`` that
persists from image to image (nearest-neighbour assignment on velocity predictions).
"""

from __future__ import annotations

import copy

import numpy as np

from ..target import PointTarget
from .acquire import AcquireParams, Acquisition, acquire_planar
from .acquire_checks import outshining
from .acquire_target import _emitters
from .acquire_views import acquire_facets, acquire_partial
from .blob_tracks import BlobTracks
from .candidates import CandidateParams, Candidates, find_candidates
from .detect import (
    AMBIGUOUS,
    MISSING,
    Blobs,
    PointResult,
    check_image,
    noise_sigma,
)
from .motion_checks import (
    fixed_spots,
    moved_apart,
    places_lost_points,
    plausible_motion,
    stayed_put,
)
from .points import PointMeasurement, PointTracker, PointTrackerParams
from .search_looks import further_looks, perspective_view_checked

#: A whole-field search while some points are still tracked stands only if it puts their ids
#: within this distance of where they are tracked, px ...
TRACKED_AGREE_PX = 3.0
#: ... unless it places this many points or more (a homography over-determined by its
#: points: no set of clutter blobs fits it by chance) and twice as many as are measured:
#: then the few still measured have slipped onto other dots (the target jumped between two
#: images by more than half its points' spacing: a dropped frame, a cut in the recording).
OVERRULE_MIN_POINTS = 5
#: For this many images after an automatic acquisition of a planar target stands, a point
#: that stayed put since it was made while the others moved is forgotten, and predicted from
#: the others (:func:`.motion_checks.stayed_put`, their affine map): a lamp fixed in the
#: image, taken for an LED of a board that moved too slowly over the confirming images to
#: tell.
PROBATION_FRAMES = 100
#: ... and the same over the last this many images of a planar target's tracks (since they
#: started, if later): an LED that merged with a lamp alike as it passed it, and came out
#: following the lamp.
WATCH_FRAMES = 50
#: Both checks run in every this many images (a few images later than they could, at a
#: fraction of the cost).
WATCH_EVERY_FRAMES = 5
#: No acquisition takes a candidate within this of a spot that stayed put while the target
#: moved (the last 32 such spots), px.
FIXED_SPOT_PX = 3.0
#: A point lost this many images in a row while predicted inside the image makes whole-field
#: searches due (with the back-off): the others' geometry may be placing it off its dot.
LONG_LOST_FRAMES = 3


class PointPipeline:
    """Acquisition and tracking of one target's points.

    Parameters
    ----------
    target : the target model.
    cam : intrinsics of the images (``None`` when unknown: planar targets only).
    init : (N, 2) seed positions in the first image, px (NaN rows: unknown), or ``None`` for
        automatic acquisition.
    tracker, candidates, acquire : settings.
    confirm_frames : images an automatic acquisition must be tracked over before it stands.
    max_backoff_frames : the longest wait between failed whole-field searches, images.
    """

    def __init__(self, target: PointTarget, cam=None, init: np.ndarray | None = None,
                 tracker: PointTrackerParams | None = None,
                 candidates: CandidateParams | None = None,
                 acquire: AcquireParams | None = None, confirm_frames: int = 2,
                 max_backoff_frames: int = 32) -> None:
        if not target.is_planar and cam is None:
            from ..errors import InputError

            raise InputError(f"target '{target.name}' is not planar: tracking it needs the "
                             f"camera's intrinsics for these images (--camera FILE)")
        self.target, self.cam = target, cam
        self.tracker = PointTracker(target, cam, tracker)
        # (emitters' blooms join: their regions are cut again for the LEDs beside one)
        self.cand_params = candidates or CandidateParams(crowded="emitter" in target.kind)
        self.acq_params = acquire or AcquireParams()
        # the further looks of a search that finds nothing (:mod:`.search_looks`)
        self._further_looks, self._n_usual_looks = further_looks(self.cand_params,
                                                                 self.acq_params)
        self.confirm_frames = int(confirm_frames)
        self.max_backoff = int(max_backoff_frames)
        self.init = None if init is None else np.asarray(init, dtype=float).reshape(-1, 2)
        self.polarities = sorted(set(target.polarity))
        self._emitters = _emitters(target)
        self._wait = 0
        self._backoff = 0
        self._last_cands: np.ndarray | None = None     # (K, 2) of the last failed search
        self._cands: Candidates | None = None
        self._tentative = 0                # images left to confirm an acquisition
        self._pending: list[PointResult] = []
        self._acq_uv: np.ndarray | None = None    # (N, 2) a tentative acquisition's last
        self._acq_first: np.ndarray | None = None  # and first positions
        self._probation = 0                # images left to watch an acquisition's points
        self._watch: list[tuple[int, np.ndarray]] = []   # the last images' tracks, positions
        self._fixed = np.empty((0, 2))     # (K, 2) px: spots that stayed put, taken for points
        self._n_watched = 0
        self._shadow: PointTracker | None = None   # the tracks a tentative acquisition replaced
        self._shadow_results: list[PointResult] = []
        self._lost_inside = np.zeros(target.n_points, int)   # images lost, predicted inside
        self._memo: dict = {}
        self.n_searches = 0
        self.n_withdrawn = 0               # acquisitions the next images did not confirm
        self._n_acquired = target.n_points
        self.ever_found = False
        self.last_status = ""

    # -- one image ---------------------------------------------------------------------------
    def process(self, image: np.ndarray, source: str = "image") -> list[PointResult]:
        """Measure one image (``source`` names it in errors); returns the results that are
        final (an automatic acquisition's first images are held back until it is confirmed or
        rejected)."""
        image = check_image(image)
        sigma = noise_sigma(image)
        self._memo = {}          # this image's top-hats and candidates (:func:`find_candidates`)
        tr = self.tracker
        n = self.target.n_points
        if self.init is not None:
            # (the user's seeds may be dots of any size: the windows grow to a quarter image)
            meas = tr.start(image, self.init, noise_sigma=sigma, grow_to_px=min(image.shape) / 4)
            self.init = None
            return self._emit(self._result(meas))
        meas = tr.step(image, sigma) if tr.n_tracked else PointMeasurement.nothing(n)
        if self._tentative:
            if self._shadow is not None:
                # the tracks the acquisition replaced go on alongside, in case it is rejected
                held = self._shadow.step(image, sigma) if self._shadow.n_tracked else \
                    PointMeasurement.nothing(n)
                self._shadow_results.append(self._result(held))
            tracked = self._confirms(meas)
            if not tracked or not self._plausible(meas):
                # not tracked into this image: the velocities not yet known (a dense target
                # moving fast, a lattice moving by nearly its spacing, meets its neighbours'
                # dots first) or just learnt from a motion that changes (a robot starting
                # and slowing down); found again here, as a plausible motion from the last
                # image, the target is confirmed, the two images giving the velocities.
                # Tracked, but not as a plausible motion: a point may have taken another
                # spot on the way (no velocity known yet); found again plausibly, the search
                # stands (else the tracks: a motion in perspective no similarity describes)
                again = self._acquire_again(image, sigma)
                if again is None and not tracked:
                    return self._reject(self._result(meas))
                meas = meas if again is None else again
            self._acq_uv = meas.uv.copy()
            self._tentative -= 1
            res = self._result(meas)
            if self._tentative == 0:
                if moved_apart(self._acq_first, meas.uv):
                    return self._reject(res)   # (a point did not move with the others)
                self._shadow = None
                # (the others' image motion maps a plane's points only)
                self._probation = PROBATION_FRAMES if self.target.is_planar else 0
                return self._emit(res)
            self._pending.append(res)
            return []
        self._watch_still(meas)
        lost = ~np.isfinite(meas.uv[:, 0])
        inside = np.isfinite(self.tracker.predicted[:, 0])
        self._lost_inside = np.where(lost & inside, self._lost_inside + 1, 0)
        if lost.any():
            # a search when (nearly) everything is lost, or when half the points acquired
            # or fewer are measured: those left may have slipped onto the wrong dots (a
            # lattice of dots jumping by more than its spacing between two images), and the
            # others' places that two or three points predict drift off in perspective; and
            # when a point predicted in the image stays lost (the others' geometry missing it)
            if tr.n_tracked < 3 or 2 * (n - lost.sum()) <= self._n_acquired or \
                    (self._lost_inside >= LONG_LOST_FRAMES).any():
                if self._search_due(image, sigma):
                    acq = self._acquire(image, sigma, meas)
                    if acq is not None:
                        return acq
            elif self._wait > 0:
                # partial loss: the tracker's geometry already predicts the lost points, no
                # search (nor the blob set's check) is needed; the back-off counts on
                self._wait -= 1
        return self._emit(self._result(meas))

    def flush(self) -> list[PointResult]:
        """At the end of the input: a tentative acquisition still held back stands as it is."""
        out, self._pending = self._pending, []
        return out

    # -- internals ---------------------------------------------------------------------------
    def _acquire(self, image: np.ndarray, sigma: float,
                 meas: PointMeasurement) -> list[PointResult] | None:
        c = self._cands if self._cands is not None else self._find(image, sigma)
        self._cands = None
        c, acq = self._look(c, image, sigma)
        if acq.status == "found":
            # the points still tracked must be where the acquisition puts their ids (a set of
            # clutter blobs alike elsewhere is no view of the target: ids never jump)
            tracked = np.isfinite(meas.uv[:, 0]) & (acq.cand_of >= 0)
            off = np.hypot(*(c.uv[acq.cand_of[tracked]] - meas.uv[tracked]).T)
            n_placed = int((acq.cand_of >= 0).sum())
            overrules = n_placed >= max(OVERRULE_MIN_POINTS,
                                        2 * np.count_nonzero(np.isfinite(meas.uv[:, 0])))
            if (off > TRACKED_AGREE_PX).any() and not overrules:
                acq = Acquisition("none", np.full(len(acq.cand_of), -1),
                                  reason="the blobs found are not where the points still "
                                         "tracked are")
            elif not overrules and not places_lost_points(self.tracker, c, acq.cand_of,
                                                          meas.uv):
                acq = Acquisition("none", np.full(len(acq.cand_of), -1),
                                  reason="the blobs found are not where the points still "
                                         "tracked place the others")
        self.last_status = acq.status if acq.status == "found" else f"{acq.status}: {acq.reason}" \
            + self._memo.get("dimmer", "")
        if acq.status != "found":
            self._last_cands = c.uv
            self._fail_count()
            if np.isfinite(meas.uv[:, 0]).any():
                return None                # the points still tracked stand
            res = self._result(meas)
            if acq.status == "ambiguous":
                res.missing_quality = AMBIGUOUS
            return self._emit(res)
        self._backoff, self._wait = 0, 0
        seen = acq.cand_of >= 0
        self._n_acquired = int(seen.sum())
        seeds = c.placed(acq.cand_of)
        self._acq_uv = self._acq_first = seeds
        held = self._result(meas) if np.isfinite(meas.uv[:, 0]).any() else None
        if held is not None and self.confirm_frames > 0:
            # points still tracked: their tracks are kept aside until the acquisition stands
            self._shadow, self._shadow_results = copy.deepcopy(self.tracker), [held]
        meas = self.tracker.start(image, seeds, search_px=2.0, noise_sigma=sigma,
                                  grow_to_px=c.grow_to(acq.cand_of))
        res = self._result(meas)
        if self.confirm_frames <= 0:
            return self._emit(res)
        self._tentative = self.confirm_frames
        self._pending = [res]
        return []

    def _acquire_again(self, image: np.ndarray, sigma: float) -> PointMeasurement | None:
        """The target searched for again in an image after an acquisition, not yet
        confirmed; the tracks restarted there with the velocities the last image's positions
        and these give, if it places as many points, every one moved as a similarity of at
        most :data:`.motion_checks.AGAIN_MAX_TURN_DEG` and a scale change of at most
        :data:`.motion_checks.AGAIN_MAX_SCALE` moves it (within
        :data:`.motion_checks.AGAIN_FIT_PX`); else ``None``."""
        first = self._acq_uv
        if first is None:
            return None
        c, acq = self._look(self._find(image, sigma), image, sigma)
        if acq.status != "found":
            return None
        seen = acq.cand_of >= 0
        if int(seen.sum()) < self._n_acquired:
            return None
        uv = c.placed(acq.cand_of)
        both = seen & np.isfinite(first[:, 0])
        if both.sum() < 3 or not plausible_motion(first[both], uv[both]):
            return None
        meas = self.tracker.start(image, uv, search_px=2.0, noise_sigma=sigma,
                                  velocity=uv - first, grow_to_px=c.grow_to(acq.cand_of))
        return meas if self._confirms(meas) else None

    def _watch_still(self, meas: PointMeasurement) -> None:
        """A planar target's point that stayed put while the others moved, since the acquisition
        (:data:`PROBATION_FRAMES`) or over the last :data:`WATCH_FRAMES` images, is forgotten
        and made missing in ``meas`` (in place; all four of an acquisition two of which stayed
        put so since it, :func:`.fixed_spots`), its spot kept from later searches."""
        tr = self.tracker
        k = None
        self._n_watched += 1
        due = self._n_watched % WATCH_EVERY_FRAMES == 0
        still = []                 # (the points still since the acquisition, when it fired)
        if self._probation > 0:
            self._probation -= 1
            if due:
                k = stayed_put(self._acq_first, meas.uv, affine=True)
                still = [] if k is None else fixed_spots(self._acq_first, meas.uv)
        if self.target.is_planar:
            self._watch.append((tr.n_starts, meas.uv.copy()))
            if len(self._watch) > WATCH_FRAMES:
                started, then = self._watch.pop(0)
                if k is None and due and started == tr.n_starts:
                    k = stayed_put(then, meas.uv, affine=True)
        if k is not None:
            # (a spot fixed in the image: no point; two of four: none of the ids to trust)
            whole = self._n_acquired <= 4 and len(still) > 1
            drop = np.arange(len(meas.uv)) if whole else [k]
            self._fixed = np.r_[self._fixed, meas.uv[still if whole else [k]]][-32:]
            for j in drop:
                tr.forget(j)
            meas.uv[drop], meas.area[drop], meas.peak[drop] = np.nan, np.nan, np.nan
            meas.quality[drop] = MISSING

    def _plausible(self, meas: PointMeasurement) -> bool:
        """Whether the points ``meas`` tracks a tentative acquisition's last positions into
        moved as a plausible similarity (:func:`.motion_checks.plausible_motion`; fewer than
        three points: yes)."""
        first = self._acq_uv
        both = np.isfinite(meas.uv[:, 0]) & np.isfinite(first[:, 0])
        return both.sum() < 3 or plausible_motion(first[both], meas.uv[both])

    def _confirms(self, meas: PointMeasurement) -> bool:
        """Whether ``meas`` tracks a tentative acquisition on: all the points acquired but
        one, four at least."""
        return np.count_nonzero(np.isfinite(meas.uv[:, 0])) >= max(4, self._n_acquired - 1)

    def _look(self, c: Candidates, image: np.ndarray, sigma: float
              ) -> tuple[Candidates, Acquisition]:
        """One whole-field search: the target among candidates ``c``, then the further looks
        while it is not found (or outshone); the candidates and acquisition that stand."""
        self.n_searches += 1
        acq = self._search(c, image, partial=True)
        for i, (cand_params, acq_params) in enumerate(self._further_looks):
            # the downscaled looks follow an ambiguous one too (specks on the rims of dots
            # wider than the element fit a target without radius_m)
            wide = i >= self._n_usual_looks
            if acq.status in (("found",) if wide else ("found", "ambiguous")) and \
                    not acq.outshone:
                break
            if cand_params is not None and wide and \
                    min(image.shape) < 2 * cand_params.downscale * cand_params.tophat_px:
                break                   # (none of the downscaled looks fits this image)
            ci = c if cand_params is None else self._find(image, sigma, cand_params)
            ai = self._search(ci, image, acq_params)
            ai = perspective_view_checked(ai, ci, acq_params, image.shape, self.target)
            stands = ai.status == "found" and not ai.outshone if wide else \
                ai.status != "none" and not ai.outshone
            if stands or (ai.status != "none" and acq.status == "none"):
                c, acq = ci, ai
        return c, acq

    def _search(self, c: Candidates, image: np.ndarray, params: AcquireParams | None = None,
                partial: bool = False):
        """The target among candidates ``c``; ``partial``: if it is not found whole, the part
        of a planar one of five or more points that the image's border cuts
        (:func:`.acquire_views.acquire_partial`)."""
        params = params or self.acq_params
        if not self.target.is_planar:
            return acquire_facets(c, self.target, self.cam, params, image)
        acq = acquire_planar(c, self.target, self.cam, params, image)
        if partial and acq.status == "none" and self.target.n_points >= 5:
            # a target an image border cuts: the part in view, if the rest lies beyond it
            part = acquire_partial(c, self.target, image.shape, self.cam, params, image)
            if part.status != "none":
                return part
        return acq

    def _reject(self, res: PointResult) -> list[PointResult]:
        """An acquisition not confirmed: its images become missing rows, or, where it was
        made while points were tracked, those points' tracks go on as if it had not been."""
        self.n_withdrawn += 1
        if self._shadow is not None:
            out = self._shadow_results
            self.tracker = self._shadow
        else:
            none = PointMeasurement.nothing(self.target.n_points)
            out = [self._result(none) for _ in range(len(self._pending) + 1)]
            self.tracker.reset()
        self._shadow, self._shadow_results = None, []
        self._pending, self._tentative = [], 0
        self.last_status = "none: an acquisition was not confirmed by the next images"
        self._last_cands = None
        self._fail_count()
        return out

    def _emit(self, res: PointResult) -> list[PointResult]:
        out, self._pending = self._pending + [res], []
        if len(res.ids) and (res.ids >= 0).any():
            self.ever_found = True
        return out

    def _find(self, image: np.ndarray, sigma: float,
              params: CandidateParams | None = None) -> Candidates:
        params = params or self.cand_params
        key = ("candidates", params)
        if key not in self._memo:
            # (a target of emitters: among the blobs that outshine most of the scene; none
            # where a spot stayed put while the target moved)
            self._memo[key] = Candidates.concat([
                outshining(c, image, self._memo) if self._emitters and pol == "bright" else c
                for pol in self.polarities
                for c in [find_candidates(image, pol, params, sigma, self._memo)]
            ]).away_from(self._fixed, FIXED_SPOT_PX)
        return self._memo[key]

    def _search_due(self, image: np.ndarray, sigma: float) -> bool:
        """Whether a whole-field search runs now: not while backing off, unless the image's
        blob set changed (half the target's number of blobs, at least 2, new or gone)."""
        self._cands = None
        if self._wait <= 0:
            return True
        self._wait -= 1
        if self._last_cands is None:
            return False
        c = self._find(image, sigma)
        old = self._last_cands
        if len(c) and len(old):
            d = np.hypot(*(c.uv[:, None] - old[None]).transpose(2, 0, 1))
            changed = int((d.min(axis=1) > 4.0).sum() + (d.min(axis=0) > 4.0).sum())
        else:
            changed = len(c) + len(old)
        if changed >= max(2, self.target.n_points // 2):
            self._cands = c
            return True
        return False

    def _fail_count(self) -> None:
        self._backoff = min(max(1, 2 * self._backoff), self.max_backoff)
        self._wait = self._backoff

    def _result(self, meas: PointMeasurement) -> PointResult:
        found = np.isfinite(meas.uv[:, 0])
        ids = self.target.ids[found]
        blobs = Blobs(meas.uv[found], meas.area[found], meas.peak[found],
                      meas.quality[found].astype(np.int8))
        return PointResult(blobs, ids.astype(int), ids.astype(int), self.target.ids[~found])


__all__ = ["BlobTracks", "PointPipeline", "PointResult"]
