"""Readers of recorded or rendered images: folders and files of images, videos, array stacks.

Every reader yields ``(source, image)`` pairs lazily, ``image`` a 2-D grey array (uint8, uint16
or float32; colour is converted to grey; a float image or stack in [0, 1] — its first image
with a pixel above 0 — is read as fractions of the 8-bit range, × 255, so that grey-level
settings mean the same). A file that cannot be read raises
:class:`~vsvision.errors.InputError` naming it, after the frames before it were yielded.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError, warn

#: The largest image a reader accepts, pixels (2^26: 8192 × 8192).
MAX_PIXELS = 1 << 26

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".gif", ".webm")
STACK_EXTS = (".npy", ".npz")


def to_grey(img: np.ndarray, source: str) -> np.ndarray:
    """A 2-D grey array from a grey, BGR or BGRA image of 8 or 16 bits (or float)."""
    if img.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        raise InputError(f"{source}: pixel type {img.dtype} not supported")
    if img.dtype == np.float64:
        img = img.astype(np.float32)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2 or img.size == 0:
        raise InputError(f"{source}: not a grey or colour image (shape {img.shape})")
    return np.ascontiguousarray(img)


def _unit_float(img: np.ndarray) -> bool | None:
    """Whether a float image's pixels lie in [0, 1] (None: all 0, or not float)."""
    if img.dtype.kind != "f":
        return None
    lo, hi = float(np.nanmin(img)), float(np.nanmax(img))
    if hi <= 0.0:
        return None
    return lo >= 0.0 and hi <= 1.0


class _UnitScale:
    """The scale of a stack's float images: decided on its first image with a pixel above 0
    (× 255 when in [0, 1]), then kept for every image of the stack."""

    def __init__(self) -> None:
        self.unit: bool | None = None

    def __call__(self, img: np.ndarray) -> np.ndarray:
        if self.unit is None:
            self.unit = _unit_float(img)
        return img * np.float32(255.0) if self.unit and img.dtype.kind == "f" else img


def _check_pixels(source: str, h: int, w: int) -> None:
    if h * w > MAX_PIXELS:
        raise InputError(f"{source}: image of {w}x{h} pixels, more than the {MAX_PIXELS} "
                         f"accepted")


def _header_size(path: Path) -> tuple[int, int] | None:
    """(height, width) from the file's header alone (Pillow reads no pixels), if it knows
    the format."""
    try:
        from PIL import Image

        Image.MAX_IMAGE_PIXELS = None          # the size is checked here, not by Pillow
        with Image.open(path) as im:
            w, h = im.size
        return int(h), int(w)
    except Exception:                          # not a format Pillow reads: OpenCV decides
        return None


def read_image(path: str | os.PathLike) -> np.ndarray:
    """One image file as a grey array; unreadable, truncated or oversized files (more than
    :data:`MAX_PIXELS`, checked from the header before decoding) raise :class:`InputError`."""
    path = Path(path)
    size = _header_size(path)
    if size is not None:
        _check_pixels(str(path), *size)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InputError(f"{path}: not a readable image (corrupt, truncated or unknown format)")
    if path.suffix.lower() in (".jpg", ".jpeg", ".png") and not _complete(path, data):
        raise InputError(f"{path}: truncated image file")
    return to_grey(_UnitScale()(img), str(path))


def _complete(path: Path, data: np.ndarray) -> bool:
    tail = data[-12:].tobytes()
    if path.suffix.lower() == ".png":
        return b"IEND" in tail
    return tail.rstrip(b"\x00").endswith(b"\xff\xd9")


def _natural_key(path: Path) -> list:
    """Sort key reading the runs of digits in a file name as numbers: ``img2.png`` before
    ``img10.png`` (recorders often write frame numbers without leading zeros)."""
    return [(0, int(t), t) if t.isdigit() else (1, 0, t)
            for t in re.split(r"(\d+)", path.name) if t]


def _folder_files(folder: Path) -> list[Path]:
    """The folder's image files in frame order (numbers in their names compared as numbers)."""
    try:
        files = sorted((p for p in folder.iterdir()
                        if p.suffix.lower() in IMAGE_EXTS and p.is_file()), key=_natural_key)
    except OSError as exc:
        raise InputError(f"{folder}: cannot list the folder: {exc.strerror or exc}") from None
    if not files:
        raise InputError(f"{folder}: folder holds no images ({', '.join(IMAGE_EXTS)})")
    return files


def _read_video(path: Path) -> Iterator[tuple[str, np.ndarray]]:
    # FFmpeg's own messages (e.g. "overread" on a truncated file) would reach the user's
    # terminal from C; what matters is said here, in one line
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: video cannot be opened")
    announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    try:
        k = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if k == 0:
                _check_pixels(str(path), *frame.shape[:2])
            yield f"{path}#{k}", to_grey(frame, f"{path}#{k}")
            k += 1
        if k == 0:
            raise InputError(f"{path}: video holds no readable frame")
        if announced > k:
            warn(f"{path}: {announced - k} of the {announced} frames the file announces could "
                 f"not be decoded (truncated or corrupt); {k} read")
    finally:
        cap.release()


def _npz_member(path: Path, zf, name: str) -> Iterator[np.ndarray]:
    """The frames (H, W) of an .npz member read one at a time from the archive's stream (a
    small archive can hold a huge array of zeros: it is never loaded whole)."""
    from numpy.lib import format as npformat

    with zf.open(name) as fh:
        version = npformat.read_magic(fh)
        read_header = npformat.read_array_header_1_0 if version == (1, 0) else \
            npformat.read_array_header_2_0
        shape, fortran, dtype = read_header(fh)
        if dtype.hasobject:
            raise InputError(f"{path}: array '{name}' holds Python objects")
        if fortran:
            raise InputError(f"{path}: array '{name}' is in Fortran order")
        shape = (1, *shape) if len(shape) == 2 else shape
        if len(shape) != 3:
            raise InputError(f"{path}: stack must be shaped (frames, H, W), got {shape}")
        _check_pixels(f"{path}#0", shape[1], shape[2])
        per = shape[1] * shape[2] * dtype.itemsize
        for _ in range(shape[0]):
            buf = fh.read(per)
            if len(buf) < per:
                raise InputError(f"{path}: array '{name}' ends early (truncated archive)")
            yield np.frombuffer(buf, dtype=dtype).reshape(shape[1], shape[2])


def _read_stack(path: Path) -> Iterator[tuple[str, np.ndarray]]:
    import zipfile

    if path.suffix.lower() == ".npz":
        try:
            zf = zipfile.ZipFile(path)
        except (OSError, zipfile.BadZipFile) as exc:
            raise InputError(f"{path}: not a readable .npz archive: {exc}") from None
        with zf:
            names = [n for n in zf.namelist() if n.endswith(".npy")]
            if not names:
                raise InputError(f"{path}: empty .npz archive")
            key = next((f"{k}.npy" for k in ("frames", "images", "fields")
                        if f"{k}.npy" in names), names[0])
            try:
                scale = _UnitScale()
                for k, frame in enumerate(_npz_member(path, zf, key)):
                    yield f"{path}#{k}", to_grey(scale(np.array(frame)), f"{path}#{k}")
            except InputError:
                raise
            except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
                raise InputError(f"{path}: array '{key[:-4]}' unreadable: {exc}") from None
        return
    try:
        # .npy: memory-mapped, so a long recording is read field by field, never all at once
        arr = np.load(path, allow_pickle=False, mmap_mode="r")
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"{path}: not a readable numpy file: {exc or 'empty file'}") from None
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3:
        raise InputError(f"{path}: stack must be shaped (frames, H, W), got {arr.shape}")
    _check_pixels(f"{path}#0", arr.shape[1], arr.shape[2])
    scale = _UnitScale()
    for k in range(arr.shape[0]):
        yield f"{path}#{k}", to_grey(scale(np.asarray(arr[k])), f"{path}#{k}")


def iter_images(inputs: list[str | os.PathLike]) -> Iterator[tuple[str, np.ndarray]]:
    """Yield ``(source, grey image)`` for every image of the inputs, in order (see
    :func:`iter_frames`)."""
    for source, img, _ in iter_frames(inputs):
        yield source, img


def iter_frames(inputs: list[str | os.PathLike], topic: str | None = None
                ) -> Iterator[tuple[str, np.ndarray, float | None]]:
    """Yield ``(source, grey image, t_s)`` for every image of the inputs, in order; ``t_s``
    the image's own timestamp where the input has one (a ROS bag), else None.

    Parameters
    ----------
    inputs : folders of images, image files, video files, ``.npy``/``.npz`` stacks shaped
        ``(frames, H, W)``, or ROS bags (:mod:`.bags`; ``topic`` their image topic).

    Raises
    ------
    InputError
        A missing input, an empty folder, an unreadable file; images of different sizes.
    """
    from .bags import is_bag, iter_bag  # rosbags itself loads only for a bag

    if not inputs:
        raise InputError("no input given")
    shape = None
    for item in inputs:
        path = Path(item)
        if not path.exists():
            raise InputError(f"{path}: no such file or folder")
        if not (path.is_dir() or path.is_file()):
            raise InputError(f"{path}: not a regular file or a folder (a pipe or a device)")
        if is_bag(path):
            stamped: Iterator[tuple[str, np.ndarray, float | None]] = iter_bag(path, topic)
        else:
            stamped = ((s, i, None) for s, i in _plain(path))
        for source, img, t_s in stamped:
            if shape is None:
                shape = img.shape
            elif img.shape != shape:
                raise InputError(f"{source}: image size {img.shape[1]}x{img.shape[0]} differs "
                                 f"from the first image's {shape[1]}x{shape[0]}")
            yield source, img, t_s


def _plain(path: Path) -> Iterator[tuple[str, np.ndarray]]:
    """The images of one input that is not a bag."""
    if path.is_dir():
        yield from ((str(p), read_image(p)) for p in _folder_files(path))
    elif path.suffix.lower() in STACK_EXTS:
        yield from _read_stack(path)
    elif path.suffix.lower() in VIDEO_EXTS:
        yield from _read_video(path)
    elif path.suffix.lower() in IMAGE_EXTS:
        yield str(path), read_image(path)
    else:
        raise InputError(f"{path}: unknown input type (an image, video, .npy/.npz stack, ROS "
                         f"bag or folder)")


def count_images(inputs: list[str | os.PathLike]) -> int | None:
    """Number of images the inputs hold, when cheap to know (else ``None``; a bad input is
    the reader's to report)."""
    try:
        return _count_images(inputs)
    except Exception:
        return None


def _count_images(inputs: list[str | os.PathLike]) -> int | None:
    total = 0
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            total += sum(1 for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTS)
        elif path.suffix.lower() == ".npy" and path.is_file():
            try:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError):
                return None
            total += arr.shape[0] if arr.ndim == 3 else 1
        elif path.suffix.lower() in IMAGE_EXTS:
            total += 1
        else:
            return None
    return total
