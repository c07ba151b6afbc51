"""The vision pipeline end to end, and ``vsvision extract``.

Per image: choose the field (:func:`.fields.select_field`), detect blobs over it, label them
(:class:`.label.LedLabeller`), and report LEDs expected but not found. ``extract`` writes one CSV
row per blob (and per missing LED), atomically, also when it stops at a bad input.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..camera import CameraIntrinsics
from ..errors import InputError
from ..io import write_bytes_atomic, write_csv_atomic
from ..target import LedCube, PointTarget
from .cube_windows import CubeWindows
from .detect import MERGED, MISSING, QUALITY_NAMES, Blobs, DetectorParams, check_image, detect
from .fields import select_field
from .label import LedLabeller
from .readers import count_images, iter_frames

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
    """

    frame: int
    field: str
    blobs: Blobs
    ids: np.ndarray
    missing: np.ndarray
    image: np.ndarray | None = None
    track_ids: np.ndarray | None = None
    missing_quality: int = MISSING

    def led_uv(self) -> np.ndarray:
        """(8, 2) positions by LED id, px (NaN where not measured)."""
        out = np.full((8, 2), np.nan)
        lab = self.ids >= 0
        out[self.ids[lab]] = self.blobs.uv[lab]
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
        an image holds more than 12 blobs, ``windows`` from then on.
    """

    def __init__(self, field_cam: CameraIntrinsics, cube: LedCube, field: str = "auto",
                 face: str = "front", detector: DetectorParams | None = None,
                 gate_px: float = 8.0, cold_start_tol_px: float = 2.0,
                 mode: str = "auto", backoff: bool = True) -> None:
        if mode not in ("auto", "field", "windows"):
            raise ValueError(f"mode must be auto, field or windows, got {mode!r}")
        self.field_cam, self.cube, self.field = field_cam, cube, field
        self.face, self.detector, self.gate_px = face, detector or DetectorParams(), gate_px
        self.cold_start_tol_px = cold_start_tol_px
        self.mode, self.backoff = mode, bool(backoff)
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
        if self.mode == "windows":
            try:
                img = check_image(img)
            except InputError as exc:
                raise InputError(f"{source}: {exc}") from None
            win = self._windows.get(name)
            if win is None:
                win = self._windows[name] = CubeWindows(cam, self.cube, self.face)
            blobs, ids = win.measure(img, lab)
        else:
            try:
                blobs = detect(img, self.detector)
            except InputError as exc:
                raise InputError(f"{source}: {exc}") from None
            if self.mode == "auto" and len(blobs) > 12:
                self.mode = "windows"                  # a cluttered scene: from now on
                self.reset()
                return self.process(image, frame, source, field)
            cold = not lab.has_prior
            st = self._cold.setdefault(name, [0, 0, -1])
            if cold and self.backoff and st[0] > 0 and len(blobs) == st[2]:
                st[0] -= 1                             # backing off: the same blobs again
                ids = np.full(len(blobs), -1, dtype=int)
            else:
                ids = lab.update(blobs.uv, usable_blobs(blobs, lab.predicted, self.gate_px))
                if cold and not (ids >= 0).any():
                    st[1] = min(max(1, 2 * st[1]), 32)
                    st[0], st[2] = st[1], len(blobs)
                elif (ids >= 0).any():
                    st[0] = st[1] = 0
        found = np.zeros(8, bool)
        found[ids[ids >= 0]] = True
        missing = np.flatnonzero(expected & ~found)
        return FieldResult(frame, name, blobs, ids, missing, img)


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


class _Adapter:
    """One image's measurement by whichever pipeline the input needs, as FieldResults."""

    def __init__(self, make: Callable[[CameraIntrinsics | None], object],
                 field_cam: CameraIntrinsics | None, field: str) -> None:
        self.make, self.field_cam, self.field = make, field_cam, field
        self.pipes: dict[str, object] = {}
        self.queues: dict[str, list] = {}

    def process(self, image: np.ndarray, frame: int, source: str, parity: str | None,
                stamp: float | None = None, stamps: dict | None = None) -> list[FieldResult]:
        if self.field_cam is not None:
            img, name, cam = select_field(image, parity or self.field, self.field_cam, source)
        else:
            img, name, cam = image, "frame", None
        if stamp is not None and stamps is not None:
            stamps[(frame, name)] = stamp
        pipe = self.pipes.get(name)
        if pipe is None:
            pipe = self.pipes[name] = self.make(cam)
        try:
            out = pipe.process(img, source=source)
        except InputError as exc:
            msg = str(exc)
            raise InputError(msg if msg.startswith(source) else f"{source}: {msg}") from None
        return self._wrap(pipe, out, frame, name, img)

    def flush(self) -> list[FieldResult]:
        out = []
        for name, pipe in self.pipes.items():
            out += self._wrap(pipe, pipe.flush(), None, name, None)
        return out

    def _wrap(self, pipe, results, frame, name, img) -> list[FieldResult]:
        """The pipe's final results as FieldResults: each takes the frame number and image of
        the oldest image of its field still waiting (a pipe may hold images back)."""
        q = self.queues.setdefault(name, [])
        if frame is not None:
            q.append((frame, img))
        out = []
        for r in results:
            f, im = q.pop(0)
            out.append(FieldResult(f, name, r.blobs, r.ids, r.missing, im, r.track_ids,
                                   r.missing_quality))
        return out


class _CubeStep:
    """The cube's pipeline (one field parity) behind the generic interface."""

    def __init__(self, cam: CameraIntrinsics, cube: LedCube, face: str,
                 detector: DetectorParams | None) -> None:
        self.pipe = VisionPipeline(cam, cube, "even", face, detector)

    def process(self, img: np.ndarray, source: str = "image") -> list:
        return [self.pipe.process(img, 0, source, "even")]

    def flush(self) -> list:
        return []


def parse_init(text: str, target: PointTarget) -> np.ndarray:
    """Seed positions ``(N, 2)`` px (NaN rows: not given) in the target's point order, from
    ``"u,v;u,v;…"`` (every point, in id order) or a CSV file with columns ``led_id,u_px,v_px``
    (a subset of the ids)."""
    n = target.n_points
    out = np.full((n, 2), np.nan)
    try:
        is_file = Path(text).is_file()
    except (OSError, ValueError):                  # too long, or a NUL: not a file name
        is_file = False
    if text.lower().endswith(".csv") or is_file:
        path = Path(text)
        try:
            with path.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
        except FileNotFoundError:
            raise InputError(f"--init {text}: file not found") from None
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise InputError(f"--init {text}: cannot read: {exc}") from None
        if not rows or not {"led_id", "u_px", "v_px"} <= set(rows[0]):
            raise InputError(f"--init {text}: needs columns led_id,u_px,v_px")
        for r in rows:
            try:
                i, u, v = int(r["led_id"]), float(r["u_px"]), float(r["v_px"])
            except (TypeError, ValueError):
                raise InputError(f"--init {text}: bad row {dict(r)}") from None
            hit = np.flatnonzero(target.ids == i)
            if not len(hit):
                raise InputError(f"--init {text}: target '{target.name}' has no point id {i}")
            if not (np.isfinite(u) and np.isfinite(v)):
                raise InputError(f"--init {text}: point {i} is not finite")
            out[hit[0]] = (u, v)
        return out
    parts = [p for p in text.replace(" ", "").split(";") if p]
    if len(parts) != n:
        raise InputError(f"--init {text!r}: {len(parts)} points given, target '{target.name}' "
                         f"has {n} (u,v;u,v;... in id order)")
    for k, p in enumerate(parts):
        try:
            u, v = (float(x) for x in p.split(","))
        except ValueError:
            raise InputError(f"--init: {p!r} is not u,v") from None
        if not (np.isfinite(u) and np.isfinite(v)):
            raise InputError(f"--init: {p!r} is not finite")
        out[k] = (u, v)
    return out


def _check_init(init: np.ndarray, shape: tuple[int, int], source: str) -> None:
    h, w = shape
    bad = np.isfinite(init[:, 0]) & ((init[:, 0] < -0.5) | (init[:, 1] < -0.5) |
                                     (init[:, 0] > w - 0.5) | (init[:, 1] > h - 0.5))
    if bad.any():
        u, v = init[np.flatnonzero(bad)[0]]
        raise InputError(f"--init: ({u:g}, {v:g}) lies outside {source} ({w}x{h})")


def extract(inputs: list[str | os.PathLike], out_csv: str | os.PathLike,
            field_cam: CameraIntrinsics, cube: LedCube | None = None, field: str = "auto",
            face: str = "front", overlay_dir: str | os.PathLike | None = None,
            detector: DetectorParams | None = None, progress=True,
            on_result: Callable[[FieldResult], None] | None = None,
            frame_period_s: float = FRAME_PERIOD_S, topic: str | None = None,
            target: PointTarget | str | None = None, init: str | None = None) -> int:
    """Run the pipeline over recorded images and write the blob table.

    Parameters
    ----------
    inputs : folders, image files, videos, ``.npy``/``.npz`` stacks or ROS bags (see
        :mod:`.readers`). Files named as ``vsvision render`` writes fields
        (``fNNNNNN_even.png``, ``fNNNNNN_odd.png``) keep their frame number and parity; with
        ``field`` even or odd, only those fields are measured.
    out_csv : the CSV file written (columns :data:`CSV_COLUMNS`; coordinates in the measured
        image's own pixel grid).
    field_cam : the camera's even-field intrinsics.
    cube : the LED cube (default: the embedded one), for images of the camera's size without
        ``target``.
    target : a :class:`~vsvision.target.PointTarget`, ``"none"`` (unlabelled blobs with track
        ids), or ``None``: the cube when the images match the camera's field or frame,
        unlabelled blobs otherwise (with one warning). Images matching neither are progressive
        frames (``field`` = ``frame``), measured without intrinsics.
    init : seed positions of the target's points in the first image (see :func:`parse_init`);
        without it, the target is acquired automatically.
    field, face, detector : see :class:`VisionPipeline`.
    overlay_dir : if given, each measured image is written there as ``fNNNNNN_<field>.png``
        with centroids and ids drawn.
    progress : show a progress bar (on a terminal, for inputs of 50 images or more).
    frame_period_s : the frames' period, s (``t_s`` = frame · period, odd fields half a period
        later; a ROS bag's images carry their own header stamps).
    topic : a ROS bag's image topic (needed where it has several).
    on_result : called with each image's result.

    Returns
    -------
    The number of images processed.

    Raises
    ------
    InputError
        At the first bad input (the CSV then holds every image before it), or when a target is
        never found in the whole input (the CSV is written, with its missing rows).
    """
    from ..errors import warn
    from ..progress import progress_bar
    from ..target import cube_from_target
    from .point_pipeline import BlobTracks, PointPipeline

    rows: list[tuple] = []
    n_done = 0
    total = count_images(list(inputs))
    bar = progress_bar(total, "extract", "img",
                       progress if progress == "always" or (total or 0) >= 50 else False)
    ov = Path(overlay_dir) if overlay_dir is not None else None
    seeds = parse_init(init, target) if init is not None and isinstance(target, PointTarget) \
        else None
    if init is not None and seeds is None:
        raise InputError("--init needs --target FILE (the points it seeds)")
    adapter: _Adapter | None = None
    stamps: dict[tuple[int, str], float] = {}
    fails: list[int] = []
    n_found = 0

    def make(shape: tuple[int, int], source: str) -> _Adapter:
        fits = shape in (field_cam.shape, (2 * field_cam.height, field_cam.width))
        if target is None or (isinstance(target, PointTarget) and seeds is None
                              and fits and cube_from_target(target) is not None):
            the_cube = cube if target is None else cube_from_target(target)
            if fits:
                from ..files.target import load_cube

                c = the_cube or load_cube()
                return _Adapter(lambda cam: _CubeStep(cam, c, face, detector), field_cam, field)
            warn(f"{source}: {shape[1]}x{shape[0]} images match neither the camera's field "
                 f"nor its frame: unlabelled blobs with track ids (give --target FILE)")
            return _Adapter(lambda cam: BlobTracks(), None, field)
        if isinstance(target, str):
            if target != "none":
                raise InputError(f"--target: {target!r} is neither a target file nor 'none'")
            return _Adapter(lambda cam: BlobTracks(), field_cam if fits else None, field)
        if seeds is not None:
            img_shape = shape if not fits or shape == field_cam.shape or field == "frame" \
                else (shape[0] // 2, shape[1])
            _check_init(seeds, img_shape, source)
        if not target.is_planar and not fits:
            raise InputError(f"{source}: target '{target.name}' is not planar: tracking it needs "
                             f"the intrinsics of these {shape[1]}x{shape[0]} images (--camera)")
        return _Adapter(lambda cam: PointPipeline(target, cam, seeds), field_cam if fits
                        else None, field)

    def emit(res: FieldResult) -> None:
        nonlocal n_found
        t = stamps.pop((res.frame, res.field), None)
        rows.extend(result_rows(res, t if t is not None else field_time_s(
            res.frame, "odd" if res.field == "odd" else "even", frame_period_s,
            frame_period_s / 2)))
        labelled = bool((res.ids >= 0).any())
        n_found += labelled
        if isinstance(target, PointTarget):
            if not labelled:
                fails.append(res.frame)
            elif fails:
                _warn_fails(fails)
        if ov is not None and res.image is not None:
            ok, png = cv2.imencode(".png", draw_overlay(res.image, res))
            if not ok:
                raise InputError(f"cannot encode the overlay image of frame {res.frame}")
            write_bytes_atomic(ov / f"f{res.frame:06d}_{res.field}.png", png.tobytes())
        if on_result is not None:
            on_result(res)

    try:
        for k, (source, img, stamp) in enumerate(iter_frames(list(inputs), topic)):
            frame, parity = named_field(source, k)
            if parity is not None and field in ("even", "odd") and parity != field:
                bar.update(1)
                continue
            if adapter is None:
                adapter = make(img.shape, source)
            got = adapter.process(img, frame, source, parity if field == "auto" else None,
                                  stamp, stamps)
            for res in got:
                emit(res)
            n_done = k + 1
            bar.update(1)
        if adapter is not None:
            for res in adapter.flush():
                emit(res)
    finally:
        bar.close()
        write_csv(out_csv, rows)
    if fails:
        _warn_fails(fails)
    if isinstance(target, PointTarget) and n_done and not n_found:
        raise InputError(f"target '{target.name}' not found in any of the {n_done} images "
                         f"({out_csv} written with missing rows)")
    return n_done


def _warn_fails(frames: list[int]) -> None:
    from ..errors import warn

    a, b = frames[0], frames[-1]
    span = f"frame {a}" if a == b else f"frames {a}-{b}"
    warn(f"{span}: target not found ({len(frames)} image(s) with missing rows)")
    frames.clear()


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
