"""The LED cube's vision pipeline, and the blob table's rows.

Per image: choose the field (:func:`.fields.select_field`), detect blobs over it (or, in a
cluttered scene, measure each LED in a window: :mod:`.cube_windows`), label them
(:class:`.label.LedLabeller`), and report LEDs expected but not found. The table's columns
(:data:`CSV_COLUMNS`), its rows and files; ``vsvision extract`` itself is :mod:`.extract`.
"""

from __future__ import annotations

import csv
import os
import re
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path

import cv2
import numpy as np

from ..camera import CameraIntrinsics
from ..errors import InputError
from ..geometry import invert_pose
from ..io import write_csv_atomic
from ..target import LedCube
from .cube_windows import CubeWindows
from .cut_leds import measure_cut
from .detect import (
    MERGED,
    MISSING,
    OK,
    QUALITY_NAMES,
    SATURATED,
    Blobs,
    DetectorParams,
    auto_threshold,
    check_image,
    detect,
    field_stats,
    saturation_level,
)
from .fields import select_field
from .label import LedLabeller, solve_pose

CSV_COLUMNS = ("frame", "field", "t_s", "led_id", "track_id", "u_px", "v_px", "area_px",
               "peak", "quality")
#: The nominal timing of recorded fields without timestamps: a frame every 40 ms, the odd
#: field 20 ms after the even one (``t_s`` = mid-exposure).
FRAME_PERIOD_S = 0.04
FIELD_OFFSET_S = 0.02


def field_time_s(frame: int, field: str, frame_period_s: float = FRAME_PERIOD_S,
                 field_offset_s: float = FIELD_OFFSET_S) -> float:
    """A field's timestamp, s: ``frame · frame_period_s``, plus ``field_offset_s`` for an odd
    field (as ``vsvision render`` exposes them)."""
    return frame * frame_period_s + (field_offset_s if field == "odd" else 0.0)


@dataclass
class FieldResult:
    """What the pipeline measured in one image.

    Attributes
    ----------
    frame : index of the input image, from 0.
    field : ``even``, ``odd`` or ``frame``.
    blobs : the detected blobs (K).
    ids : (K,) LED id per blob, -1 unlabelled.
    missing : ids of LEDs expected but not found.
    image : (H, W) the image measured (the chosen field), px grid of the coordinates.
    track_ids : (K,) persistent track id per blob (default: the point id, -1 unlabelled).
    missing_quality : quality code written for the missing points (``missing`` or
        ``ambiguous``).
    held : (blobs, ids) of an acquisition this image made, to be confirmed by the next one of
        its field (nothing reported yet: :attr:`pending`); None otherwise.
    confirmed_previous : (blobs, ids) of the previous image of this field, its acquisition
        now confirmed (for a reader that reports it late).
    doubtful : ids of LEDs measured by their coverage alone with a shape the LED's ellipse
        explains poorly (half in front of a window's glare:
        :data:`.led_shape.LED_DOUBT_SHAPE_RMS`), their centres possibly up to ~1 px off.
    """

    frame: int
    field: str
    blobs: Blobs
    ids: np.ndarray
    missing: np.ndarray
    image: np.ndarray | None = None
    track_ids: np.ndarray | None = None
    missing_quality: int = MISSING
    held: tuple | None = None
    confirmed_previous: tuple | None = None
    doubtful: np.ndarray = dc_field(default_factory=lambda: np.empty(0, dtype=int))

    @property
    def pending(self) -> bool:
        """Whether the image acquired the target, to be confirmed by the next one."""
        return self.held is not None

    def led_uv(self, doubtful: bool = True) -> np.ndarray:
        """(8, 2) positions by LED id, px (NaN where not measured; and where
        :attr:`doubtful` unless ``doubtful``)."""
        out = np.full((8, 2), np.nan)
        lab = self.ids >= 0
        out[self.ids[lab]] = self.blobs.uv[lab]
        if not doubtful:
            out[self.doubtful] = np.nan
        return out


class VisionPipeline:
    """Detection and labelling of LED blobs, image after image.

    Parameters
    ----------
    field_cam : intrinsics of the even field (as in ``calibration/camera.toml``).
    cube : the target model.
    field : ``auto``, ``even``, ``odd`` or ``frame`` (see :func:`.fields.select_field`).
    face : the cube side faced at cold start.
    detector : detection settings.
    gate_px : labelling gate, px.
    cold_start_tol_px : see :class:`.label.LedLabeller`.
    backoff : after a cold start that labels nothing, the next ones wait 1, 2, 4 … 32 images
        unless the number of blobs changes (``False``: a cold start in every image, as the
        closed loop of the paper's experiments does).
    mode : ``field``: whole-field detection in every image (the paper's black fields);
        ``windows``: each LED measured in its own window, the whole field searched only while
        nothing is tracked (:mod:`.cube_windows`: cluttered scenes); ``auto``: ``field`` until
        an image holds more than 12 blobs, or a whole-field search finds no cube (a lit
        background, a side of the cube above the detection threshold, LEDs blurred together),
        ``windows`` from then on.
    place_cut : move an LED that the cube's body cuts (seen past its silhouette, less than
        95 % of it showing) across the body's edge to where the pose fitted to the LEDs left
        whole projects it (:func:`.cut_leds.measure_cut`; ``False``: its centroid, as the
        paper's vision system measured it; either way an LED of which less than half shows
        is ``occluded``).
    """

    def __init__(self, field_cam: CameraIntrinsics, cube: LedCube, field: str = "auto",
                 face: str = "front", detector: DetectorParams | None = None,
                 gate_px: float = 8.0, cold_start_tol_px: float = 2.0,
                 mode: str = "auto", backoff: bool = True, place_cut: bool = False) -> None:
        if mode not in ("auto", "field", "windows"):
            raise ValueError(f"mode must be auto, field or windows, got {mode!r}")
        self.field_cam, self.cube, self.field = field_cam, cube, field
        self.face, self.detector, self.gate_px = face, detector or DetectorParams(), gate_px
        self.cold_start_tol_px = cold_start_tol_px
        self.mode, self.backoff = mode, bool(backoff)
        self.place_cut = bool(place_cut)
        self._cold: dict[str, list[int]] = {}          # parity -> [wait, backoff, n_blobs]
        self._labellers: dict[str, LedLabeller] = {}
        self._windows: dict[str, object] = {}

    def reset(self) -> None:
        """Forget the labelling state (the next image is a cold start)."""
        self._labellers.clear()
        self._windows.clear()
        self._cold.clear()

    def needs_full_field(self, parity: str) -> bool:
        """Whether the next image of field ``parity`` is searched whole (so that a renderer
        rendering only around the LEDs must render it all)."""
        if self.mode == "field":
            return True
        w, lab = self._windows.get(parity), self._labellers.get(parity)
        return w is None or lab is None or w.needs_full_field(lab)

    def process(self, image: np.ndarray, frame: int, source: str = "image",
                field: str | None = None) -> FieldResult:
        """Measure one input image (a field or an interlaced frame); ``field`` overrides the
        pipeline's field choice for this image (e.g. a file known to be an odd field)."""
        img, name, cam = select_field(image, field or self.field, self.field_cam, source)
        lab = self._labellers.get(name)
        if lab is None:
            lab = self._labellers[name] = LedLabeller(cam, self.cube, self.face, self.gate_px,
                                                      cold_start_tol_px=self.cold_start_tol_px)
        expected = lab.expected()
        confirmed, held, doubtful = None, None, np.empty(0, dtype=int)
        if self.mode == "windows":
            try:
                img = check_image(img)
            except InputError as exc:
                raise InputError(f"{source}: {exc}") from None
            win = self._windows.get(name)
            if win is None:
                win = self._windows[name] = CubeWindows(cam, self.cube, self.face)
            blobs, ids = win.measure(img, lab)
            confirmed, held, doubtful = win.confirmed, win.held, win.doubtful
            if confirmed is not None:
                confirmed = (measure_cut(*confirmed, self.cube, cam, self.place_cut,
                                         lab.cam_from_cube, by_area=False),
                             confirmed[1])
            if held is not None:
                held = (measure_cut(*held, self.cube, cam, self.place_cut,
                                    lab.cam_from_cube, by_area=False), held[1])
        else:
            try:
                blobs = detect(img, self.detector)
            except InputError as exc:
                raise InputError(f"{source}: {exc}") from None
            if self.mode == "auto" and len(blobs) > 12:
                return self._to_windows(image, frame, source, field)   # a cluttered scene
            cold = not lab.has_prior
            st = self._cold.setdefault(name, [0, 0, -1])
            if cold and self.backoff and st[0] > 0 and len(blobs) == st[2]:
                st[0] -= 1                             # backing off: the same blobs again
                ids = np.full(len(blobs), -1, dtype=int)
            else:
                ids = lab.update(blobs.uv, usable_blobs(blobs, lab.predicted, self.gate_px))
                if cold and not (ids >= 0).any() and self.mode == "auto" and \
                        hides_leds(img, blobs, self.detector):
                    # no cube found on a field the whole-field search may miss it in: each
                    # LED in a window of its own from now on
                    return self._to_windows(image, frame, source, field)
                if cold and not (ids >= 0).any():
                    st[1] = min(max(1, 2 * st[1]), 32)
                    st[0], st[2] = st[1], len(blobs)
                elif (ids >= 0).any():
                    st[0] = st[1] = 0
            blobs = unmerge_lone(blobs, ids, lab.cam_from_cube, self.cube, cam,
                                 2 * self.gate_px, saturation_level(img, self.detector))
        blobs = measure_cut(blobs, ids, self.cube, cam, self.place_cut, lab.cam_from_cube,
                            by_area=self.mode != "windows", hint_fitted=lab.pose_fresh)
        found = np.zeros(8, bool)
        found[ids[ids >= 0]] = True
        missing = np.flatnonzero(expected & ~found)
        return FieldResult(frame, name, blobs, ids, missing, img, held=held,
                           confirmed_previous=confirmed, doubtful=doubtful)


    def _to_windows(self, image, frame, source, field) -> FieldResult:
        """Auto mode meets a scene that is no black world: windows from now on, starting
        with this image."""
        self.mode = "windows"
        self.reset()
        return self.process(image, frame, source, field)


#: A field whose background (its median grey level) is above this is no black world.
LIT_BACKGROUND = 20.0


def hides_leds(img: np.ndarray, blobs: Blobs, detector: DetectorParams) -> bool:
    """Whether a whole-field search of ``img`` that found ``blobs`` and no cube may have
    missed one that windows would find: a lit background (median above
    :data:`LIT_BACKGROUND`: large bright areas hold the threshold above the LEDs), a surface
    above the threshold (more pixels above it than the blobs and one blob too large hold: a
    side of the cube lifted above it by a camera's gain or gamma, or the LEDs' peak lowered
    by defocus), or two or more blobs, all ``merged`` (LEDs smeared by motion blur)."""
    if len(blobs) >= 2 and (blobs.quality == MERGED).all():
        return True
    if field_stats(img)[2] > LIT_BACKGROUND:
        return True
    t = auto_threshold(img, detector)[0]
    return t is not None and \
        int(np.count_nonzero(img > t)) > float(blobs.area.sum()) + detector.max_area_px


def unmerge_lone(blobs: Blobs, ids: np.ndarray, cam_from_cube: np.ndarray | None,
                 cube: LedCube, cam: CameraIntrinsics, near_px: float, saturation: float
                 ) -> Blobs:
    """``blobs`` with the labelled blobs that detection flagged ``merged`` for their size or
    shape alone — no other LED of the cube in view (or nearly) at ``cam_from_cube`` (4, 4) within
    ``near_px`` of it: an LED nearer the camera than the others — flagged as one LED
    (``saturated`` at a peak of ``saturation`` or more, else ``ok``); the pose fitted to the
    labelled LEDs (four or more) or else ``cam_from_cube``. A copy; ``blobs`` itself when
    there is none (or no pose). A blob within 10 px of the image's edge stays as it is
    (its ``border`` is not known here)."""
    ids = np.asarray(ids)
    k = np.flatnonzero((ids >= 0) & (blobs.quality == MERGED))
    if not len(k):
        return blobs
    lab = np.flatnonzero(ids >= 0)
    if len(lab) >= 4:         # the pose of this image (the labeller's may be many frames old)
        fit = solve_pose(ids[lab], blobs.uv[lab], cube, cam)
        cam_from_cube = cam_from_cube if fit is None else fit
    if cam_from_cube is None:
        return blobs
    pts = cube.points_in_camera(cam_from_cube)
    proj = cam.project_image(pts)
    # in view, or nearly: an LED just past the silhouette may still show beside another
    vis = (pts[:, 2] > 0) & (cube.facing_cos(invert_pose(cam_from_cube)) > -0.2)
    quality = blobs.quality.copy()
    for i in k.tolist():
        u, v = blobs.uv[i]
        if not (10 <= u <= cam.width - 11 and 10 <= v <= cam.height - 11):
            continue
        other = vis & (np.arange(len(proj)) != ids[i])
        if (np.linalg.norm(proj[other] - blobs.uv[i], axis=1) < near_px).any():
            continue
        quality[i] = SATURATED if blobs.peak[i] >= saturation else OK
    if (quality == blobs.quality).all():
        return blobs
    return Blobs(blobs.uv, blobs.area, blobs.peak, quality)


def usable_blobs(blobs: Blobs, predicted: np.ndarray, gate_px: float) -> np.ndarray:
    """(K,) bool: the blobs the labeller may use. Merged-flagged blobs are left out, unless
    exactly one LED is predicted within ``2·gate_px`` of it (a lone LED flagged for its size,
    e.g. one nearer the camera than the others)."""
    usable = blobs.quality != MERGED
    if usable.all() or not np.isfinite(predicted).any():
        return usable
    for i in np.flatnonzero(~usable):
        d = np.linalg.norm(predicted - blobs.uv[i], axis=1)
        usable[i] = int(np.count_nonzero(d < 2 * gate_px)) == 1
    return usable


def result_rows(res: FieldResult, t_s: float | None = None) -> list[tuple]:
    """CSV rows (see :data:`CSV_COLUMNS`) of one image's result: blobs, then missing LEDs;
    ``t_s`` its timestamp (default :func:`field_time_s` of its frame and field)."""
    b = res.blobs
    t = f"{field_time_s(res.frame, res.field) if t_s is None else t_s:.6f}"
    tid = res.ids if res.track_ids is None else res.track_ids
    # Python numbers format several times faster than numpy scalars
    rows = [(res.frame, res.field, t, i, k, f"{u:.4f}", f"{v:.4f}", f"{a:g}", f"{p:g}",
             QUALITY_NAMES[q]) for i, k, (u, v), a, p, q in zip(
                 res.ids.tolist(), tid.tolist(), b.uv.tolist(), b.area.tolist(),
                 b.peak.tolist(), b.quality.tolist(), strict=True)]
    mq = QUALITY_NAMES[res.missing_quality]
    rows += [(res.frame, res.field, t, i, i, "", "", "", "", mq) for i in res.missing.tolist()]
    return rows


def draw_overlay(image: np.ndarray, res: FieldResult) -> np.ndarray:
    """An 8-bit colour copy of ``image`` with centroids (green: labelled, red: not) and ids."""
    img = image
    if img.dtype != np.uint8:
        hi = float(img.max()) or 1.0
        img = np.clip(img.astype(np.float32) * (255.0 / hi), 0, 255).astype(np.uint8)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    for i, (u, v) in zip(res.ids, res.blobs.uv, strict=True):
        col = (0, 255, 0) if i >= 0 else (0, 0, 255)
        c = (int(round(u)), int(round(v)))
        cv2.drawMarker(out, c, col, cv2.MARKER_CROSS, 7, 1)
        if i >= 0:
            cv2.putText(out, str(i), (c[0] + 5, c[1] - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1)
    return out


def write_csv(path: str | os.PathLike, rows: list[tuple]) -> None:
    """Write extraction rows with the :data:`CSV_COLUMNS` header, atomically."""
    write_csv_atomic(path, CSV_COLUMNS, rows)


_FIELD_NAME = re.compile(r"f(\d+)_(even|odd)\.[A-Za-z0-9]+$")


def named_field(source: str, index: int) -> tuple[int, str | None]:
    """Frame number and parity of a field file named as ``vsvision render`` names them
    (``fNNNNNN_even.png``); otherwise the input's index and no parity."""
    m = _FIELD_NAME.search(source)
    return (int(m.group(1)), m.group(2)) if m else (index, None)


def read_extracted(path: str | os.PathLike) -> list[dict]:
    """Read an extraction CSV back as a list of row dicts (strings), checking its header."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
                raise InputError(f"{path}: not an extraction CSV (header {reader.fieldnames})")
            return list(reader)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
