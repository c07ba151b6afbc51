"""``vsvision extract``: any input, any target (or none), measured image after image into the
blob table (:data:`.pipeline.CSV_COLUMNS`).

The pipeline is chosen by the first image: the LED cube's (:class:`.pipeline.VisionPipeline`)
for images of the camera's size without another target, a target's own
(:class:`.point_pipeline.PointPipeline`), or unlabelled blobs with track ids
(:class:`.point_pipeline.BlobTracks`); an image of another size is a progressive frame,
measured without intrinsics. The CSV is written atomically, also when a bad input stops it.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from ..camera import CameraIntrinsics
from ..errors import InputError
from ..io import write_bytes_atomic
from ..target import LedCube, PointTarget
from .detect import DetectorParams
from .fields import COMB_RATIO, comb_ratio, field_rows, select_field
from .pipeline import (
    FRAME_PERIOD_S,
    FieldResult,
    VisionPipeline,
    draw_overlay,
    field_time_s,
    named_field,
    result_rows,
    write_csv,
)
from .readers import count_images, iter_frames


class _Adapter:
    """One image's measurement by whichever pipeline the input needs, as FieldResults."""

    def __init__(self, make: Callable[[CameraIntrinsics | None], object],
                 field_cam: CameraIntrinsics | None, field: str, stills: bool = False) -> None:
        self.make, self.field_cam, self.field, self.stills = make, field_cam, field, stills
        self.pipes: dict[str, object] = {}
        self.queues: dict[str, list] = {}

    def process(self, image: np.ndarray, frame: int, source: str, parity: str | None,
                stamp: float | None = None, stamps: dict | None = None,
                named: str | None = None) -> list[FieldResult]:
        """``parity``: the field the image is taken as (None: the adapter's ``field``);
        ``named``: the field its file is named as, if any (such a file is one field)."""
        if self.field_cam is not None:
            img, name, cam = select_field(image, parity or self.field, self.field_cam, source)
        elif named is not None:
            img, name, cam = image, named, None              # a field, as its name says
        elif self.field in ("even", "odd"):
            # an interlaced frame of another camera: the field asked for, in its own grid
            name = self.field
            img, cam = field_rows(image, name), None
        else:
            img, name, cam = image, "frame", None
        if stamp is not None and stamps is not None:
            stamps[(frame, name)] = stamp
        pipe = self.pipes.get(name)
        if pipe is None or self.stills:          # (stills: each image on its own)
            pipe = self.pipes[name] = self.make(cam)
        try:
            out = pipe.process(img, source=source)
            if self.stills:
                out += pipe.flush()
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
                 detector: DetectorParams | None, stills: bool = False) -> None:
        self.pipe = VisionPipeline(cam, cube, "even", face, detector, place_cut=True)
        self._held = None
        self.stills = stills            # a held acquisition stands unconfirmed at the end

    def process(self, img: np.ndarray, source: str = "image") -> list:
        """Results ready after ``img``: an image that acquires the cube waits for the next
        one's confirmation, then is reported with its LEDs (or without, if not confirmed)."""
        res = self.pipe.process(img, 0, source, "even")
        out = []
        if self._held is not None:
            if res.confirmed_previous is not None:
                self._held.blobs, self._held.ids = res.confirmed_previous
                self._held.missing = np.empty(0, dtype=int)
            out.append(self._held)
            self._held = None
        if res.pending:
            self._held = res
        else:
            out.append(res)
        return [self._all_missing(r) for r in out]

    def flush(self) -> list:
        held, self._held = self._held, None
        if held is not None and self.stills:
            held.blobs, held.ids = held.held
            held.missing = np.empty(0, dtype=int)
        return [] if held is None else [self._all_missing(held)]

    def _all_missing(self, res):
        """An image without the cube (none of its LEDs labelled, none expected): every LED
        a missing row, as for any target."""
        if not len(res.missing) and not (res.ids >= 0).any():
            res.missing = np.arange(self.pipe.cube.n_leds)
        return res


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
            target: PointTarget | str | None = None, init: str | None = None,
            stills: bool = False) -> int:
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
        unlabelled blobs otherwise (with one warning). Images matching neither are measured
        without intrinsics: as progressive frames, or with ``field`` even or odd as interlaced
        frames whose field is measured (in its own pixel grid; a file named as a field is one).
    init : seed positions of the target's points in the first image (see :func:`parse_init`);
        without it, the target is acquired automatically.
    stills : the images are no sequence (calibration shots, a folder of views): each is
        measured on its own, its acquisition standing without the next images' confirmation
        and nothing tracked from one to the next (not with ``init``).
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
    if init is not None and stills:
        raise InputError("--init seeds tracks through a sequence: not with --stills")
    adapter: _Adapter | None = None
    stamps: dict[tuple[int, str], float] = {}
    fails: dict[str, list[int]] = {}         # per field parity: a run of images without it
    n_found = 0
    n_seen, combed = 0, False
    watch = isinstance(target, PointTarget)        # runs of images without it are reported

    def make(shape: tuple[int, int], source: str, named: str | None) -> _Adapter:
        nonlocal watch
        fits = shape in (field_cam.shape, (2 * field_cam.height, field_cam.width))
        if target is None or (isinstance(target, PointTarget) and seeds is None
                              and fits and cube_from_target(target) is not None):
            the_cube = cube if target is None else cube_from_target(target)
            if fits:
                from ..files.target import load_cube

                c = the_cube or load_cube()
                watch = True
                return _Adapter(lambda cam: _CubeStep(cam, c, face, detector, stills),
                                field_cam, field, stills)
            warn(f"{source}: {shape[1]}x{shape[0]} images match neither the camera's field "
                 f"nor its frame: unlabelled blobs with track ids (give --target FILE)")
            return _Adapter(lambda cam: BlobTracks(), None, field, stills)
        if isinstance(target, str):
            if target != "none":
                raise InputError(f"--target: {target!r} is neither a target file nor 'none'")
            return _Adapter(lambda cam: BlobTracks(), field_cam if fits else None, field,
                            stills)
        if seeds is not None:
            if not fits:
                split = field in ("even", "odd") and named is None
            else:
                split = shape != field_cam.shape and field != "frame"
            img_shape = (shape[0] // 2, shape[1]) if split else shape
            _check_init(seeds, img_shape, source)
        if not target.is_planar and not fits:
            raise InputError(f"{source}: target '{target.name}' is not planar: tracking it needs "
                             f"the intrinsics of these {shape[1]}x{shape[0]} images (--camera)")
        return _Adapter(lambda cam: PointPipeline(target, cam, seeds,
                                                  confirm_frames=0 if stills else 2),
                        field_cam if fits else None, field, stills)

    def emit(res: FieldResult) -> None:
        nonlocal n_found
        t = stamps.pop((res.frame, res.field), None)
        rows.extend(result_rows(res, t if t is not None else field_time_s(
            res.frame, "odd" if res.field == "odd" else "even", frame_period_s,
            frame_period_s / 2)))
        labelled = bool((res.ids >= 0).any())
        n_found += labelled
        if watch:
            if not labelled:
                fails.setdefault(res.field, []).append(res.frame)
            elif fails.get(res.field):
                _warn_fails(fails[res.field], res.field)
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
                adapter = make(img.shape, source, parity)
            if adapter.field_cam is None and field == "auto" and parity is None and \
                    not combed and (n_seen < 5 or n_seen % 100 == 0):
                # a frame of another camera, taken as progressive: one line if it is combed
                if comb_ratio(img) > COMB_RATIO:
                    combed = True
                    warn(f"{source}: the image looks interlaced (its neighbouring rows differ "
                         f"more than its alternate ones: two fields exposed apart), measured "
                         f"as a progressive frame: give --field even or odd")
            n_seen += 1
            got = adapter.process(img, frame, source, parity if field == "auto" else None,
                                  stamp, stamps, parity)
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
    for name, run in fails.items():
        if run:
            _warn_fails(run, name)
    withdrawn = sum(getattr(p, "n_withdrawn", 0) for p in
                    (adapter.pipes.values() if adapter is not None else ()))
    if withdrawn and 4 * withdrawn >= n_done and not stills:     # (one in four images)
        warn(f"{withdrawn} acquisition(s) not confirmed by the next images: if the images "
             f"are no sequence (separate views), give --stills")
    if isinstance(target, PointTarget) and n_done and not n_found:
        why = {getattr(p, "last_status", "") for p in adapter.pipes.values()} - {""}
        raise InputError(f"target '{target.name}' not found in any of the {n_done} images "
                         f"({out_csv} written with missing rows)"
                         + (f"; last search: {'; '.join(sorted(why))}" if why else ""))
    return n_done


def _warn_fails(frames: list[int], field: str = "frame") -> None:
    from ..errors import warn

    a, b = frames[0], frames[-1]
    span = f"frame {a}" if a == b else f"frames {a}-{b}"
    if field in ("even", "odd"):
        span = f"{field} field{'s' if a != b else ''} of {span}"
    warn(f"{span}: target not found ({len(frames)} image(s) with missing rows)")
    frames.clear()


__all__ = ["extract", "parse_init"]
