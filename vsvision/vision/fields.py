"""Interlaced frames and their fields, and field timestamps (the timing conventions of the README).

A frame of height 2H holds the even field (rows 0, 2, …) and the odd field (rows 1, 3, …). The
even field of frame k is exposed at ``t_k = k·frame_period_s``, the odd one ``field_offset_s``
(20 ms) later; a field's timestamp is its mid-exposure.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..camera import CameraIntrinsics
from ..errors import InputError

FieldName = Literal["even", "odd", "frame"]
FIELD_NAMES = ("even", "odd", "frame")


def field_rows(frame: np.ndarray, name: str) -> np.ndarray:
    """Field ``name`` (``even``: rows 0, 2, …; ``odd``: rows 1, 3, …) of an interlaced frame
    ``(2H, W)``, a contiguous copy ``(H, W)``."""
    return np.ascontiguousarray(frame[(0 if name == "even" else 1)::2])


def split_frame(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(even, odd)`` fields ``(H, W)`` of an interlaced frame ``(2H, W)`` (contiguous copies)."""
    if frame.ndim != 2 or frame.shape[0] % 2:
        raise InputError(f"an interlaced frame needs an even number of rows, got {frame.shape}")
    return field_rows(frame, "even"), field_rows(frame, "odd")


def interleave(even: np.ndarray, odd: np.ndarray) -> np.ndarray:
    """The interlaced frame ``(2H, W)`` of two fields ``(H, W)``."""
    if even.shape != odd.shape or even.dtype != odd.dtype:
        raise InputError(f"fields differ: {even.shape} {even.dtype} vs {odd.shape} {odd.dtype}")
    frame = np.empty((2 * even.shape[0], even.shape[1]), dtype=even.dtype)
    frame[0::2] = even
    frame[1::2] = odd
    return frame


#: A frame whose neighbouring rows differ by more than this times the rows two apart (the
#: same field's) is combed: its two fields were exposed at different times of a motion
#: (measured: 2.3 for a plate sweeping ~5 px per field, 0.5-0.8 for progressive images).
COMB_RATIO = 1.2


def comb_ratio(image: np.ndarray) -> float:
    """The mean absolute difference of neighbouring rows (of the two fields of an interlaced
    frame) over that of rows two apart (one field's), for an image (H, W), H >= 4: about 0.5-0.8
    for a progressive image, above :data:`COMB_RATIO` for a combed interlaced frame."""
    im = np.asarray(image, dtype=np.float32)
    if im.ndim != 2 or im.shape[0] < 4:
        return 0.0
    near = float(np.abs(im[1:-1] - im[:-2]).mean())
    far = float(np.abs(im[2:] - im[:-2]).mean())
    return near / far if far > 0 else 0.0


def field_time(frame_index: int | np.ndarray, field: FieldName, frame_period_s: float = 0.04,
               field_offset_s: float = 0.02) -> float | np.ndarray:
    """Timestamp (s) of a field: ``k·frame_period_s``, plus ``field_offset_s`` for the odd one.

    For ``"frame"`` (both fields together) the timestamp is the mean of the two fields'.
    """
    t = np.asarray(frame_index) * frame_period_s
    if field == "odd":
        t = t + field_offset_s
    elif field == "frame":
        t = t + field_offset_s / 2
    elif field != "even":
        raise InputError(f"field must be one of {FIELD_NAMES}, got {field!r}")
    return t if np.ndim(t) else float(t)


def select_field(image: np.ndarray, field: str, field_cam: CameraIntrinsics,
                 source: str = "image") -> tuple[np.ndarray, FieldName, CameraIntrinsics]:
    """Pick the image the pipeline measures in, and its intrinsics.

    Parameters
    ----------
    image : (h, w) grey image: a field (``field_cam.shape``) or an interlaced frame (twice as tall).
    field : ``auto``, ``even``, ``odd`` or ``frame``. ``auto``: a field is used as it is (as the
        even field), a frame is split and its even field used.
    field_cam : intrinsics of the even field (``calibration/camera.toml``).
    source : the file named in errors.

    Returns
    -------
    (image, field name, intrinsics of that image)
    """
    if field not in ("auto", *FIELD_NAMES):
        raise InputError(f"--field must be auto, even, odd or frame, got {field!r}")
    h, w = image.shape
    if (h, w) == field_cam.shape:
        if field == "frame":
            raise InputError(f"{source}: a {w}x{h} image is one field, not an interlaced frame")
        name: FieldName = "odd" if field == "odd" else "even"
        return image, name, field_cam if name == "even" else field_cam.other_field("even")
    if (h, w) == (2 * field_cam.height, field_cam.width):
        frame_cam = field_cam.frame_from_field("even")
        if field == "frame":
            return image, "frame", frame_cam
        name = "odd" if field == "odd" else "even"
        return field_rows(image, name), name, frame_cam.field(name)
    raise InputError(f"{source}: image size {w}x{h} matches neither the camera's field "
                     f"({field_cam.width}x{field_cam.height}) nor its frame "
                     f"({field_cam.width}x{2 * field_cam.height})")
