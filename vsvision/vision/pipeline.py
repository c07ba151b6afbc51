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
from ..target import LedCube
from .detect import MERGED, MISSING, QUALITY_NAMES, Blobs, DetectorParams, detect
from .fields import select_field
from .label import LedLabeller
from .readers import count_images, iter_frames

CSV_COLUMNS = ("frame", "field", "t_s", "led_id", "u_px", "v_px", "area_px", "peak",
               "quality")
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
    """

    frame: int
    field: str
    blobs: Blobs
    ids: np.ndarray
    missing: np.ndarray
    image: np.ndarray | None = None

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
    """

    def __init__(self, field_cam: CameraIntrinsics, cube: LedCube, field: str = "auto",
                 face: str = "front", detector: DetectorParams | None = None,
                 gate_px: float = 8.0, cold_start_tol_px: float = 2.0) -> None:
        self.field_cam, self.cube, self.field = field_cam, cube, field
        self.face, self.detector, self.gate_px = face, detector or DetectorParams(), gate_px
        self.cold_start_tol_px = cold_start_tol_px
        self._labellers: dict[str, LedLabeller] = {}

    def reset(self) -> None:
        """Forget the labelling state (the next image is a cold start)."""
        self._labellers.clear()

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
        try:
            blobs = detect(img, self.detector)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None
        ids = lab.update(blobs.uv, usable_blobs(blobs, lab.predicted, self.gate_px))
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
    # Python numbers format several times faster than numpy scalars
    rows = [(res.frame, res.field, t, i, f"{u:.4f}", f"{v:.4f}", f"{a:g}", f"{p:g}",
             QUALITY_NAMES[q]) for i, (u, v), a, p, q in zip(
                 res.ids.tolist(), b.uv.tolist(), b.area.tolist(), b.peak.tolist(),
                 b.quality.tolist(), strict=True)]
    rows += [(res.frame, res.field, t, i, "", "", "", "", QUALITY_NAMES[MISSING])
             for i in res.missing.tolist()]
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


def extract(inputs: list[str | os.PathLike], out_csv: str | os.PathLike,
            field_cam: CameraIntrinsics, cube: LedCube, field: str = "auto", face: str = "front",
            overlay_dir: str | os.PathLike | None = None, detector: DetectorParams | None = None,
            progress=True,
            on_result: Callable[[FieldResult], None] | None = None,
            frame_period_s: float = FRAME_PERIOD_S, topic: str | None = None) -> int:
    """Run the pipeline over recorded images and write the blob table.

    Parameters
    ----------
    inputs : folders, image files, videos or ``.npy``/``.npz`` stacks (see :mod:`.readers`).
        Files named as ``vsvision render`` writes fields (``fNNNNNN_even.png``,
        ``fNNNNNN_odd.png``) keep their frame number and parity; with ``field`` even or odd,
        only those fields are measured.
    out_csv : the CSV file written (columns :data:`CSV_COLUMNS`; coordinates in the field's own
        pixel grid).
    field_cam, cube : the camera's even-field intrinsics and the target model.
    field, face, detector : see :class:`VisionPipeline`.
    overlay_dir : if given, each measured field is written there as ``fNNNNNN_<field>.png``
        (NNNNNN its frame number) with centroids and ids drawn.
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
        At the first bad input; the CSV then holds every image before it.
    """
    from ..progress import progress_bar

    pipe = VisionPipeline(field_cam, cube, field, face, detector)
    rows: list[tuple] = []
    n_done = 0
    total = count_images(list(inputs))
    bar = progress_bar(total, "extract", "img",
                       progress if progress == "always" or (total or 0) >= 50 else False)
    ov = Path(overlay_dir) if overlay_dir is not None else None
    try:
        for k, (source, img, stamp) in enumerate(iter_frames(list(inputs), topic)):
            frame, parity = named_field(source, k)
            if parity is not None and field in ("even", "odd") and parity != field:
                bar.update(1)
                continue
            res = pipe.process(img, frame, source, parity if field == "auto" else None)
            rows.extend(result_rows(res, stamp if stamp is not None else field_time_s(
                res.frame, res.field, frame_period_s, frame_period_s / 2)))
            if ov is not None:
                ok, png = cv2.imencode(".png", draw_overlay(res.image, res))
                if not ok:
                    raise InputError(f"{source}: cannot encode the overlay image")
                write_bytes_atomic(ov / f"f{res.frame:06d}_{res.field}.png", png.tobytes())
            if on_result is not None:
                on_result(res)
            n_done = k + 1
            bar.update(1)
    finally:
        bar.close()
        write_csv(out_csv, rows)
    return n_done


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
