"""ROS bags as image sources (the ``rosbags`` library, pure Python; imported here only).

A ROS 1 ``.bag`` file, a rosbag2 folder (``metadata.yaml`` beside its ``.db3`` or ``.mcap``
files) or one of those files: the messages of one image topic (``sensor_msgs/Image`` in
``mono8``, ``mono16`` of either byte order, ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` — rows may
be padded beyond ``step`` — or ``sensor_msgs/CompressedImage`` in JPEG or PNG) become grey
images, timestamped by their headers (the receive time, with one warning, where a stamp is 0).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import InputError, warn

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
#: Encodings of sensor_msgs/Image read: (channels, numpy dtype).
ENCODINGS = {"mono8": (1, np.uint8), "8uc1": (1, np.uint8), "mono16": (1, np.uint16),
             "16uc1": (1, np.uint16), "rgb8": (3, np.uint8), "bgr8": (3, np.uint8),
             "rgba8": (4, np.uint8), "bgra8": (4, np.uint8)}
BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a ROS bag: a ``.bag``/``.db3``/``.mcap`` file or a rosbag2 folder."""
    return (path.is_file() and path.suffix.lower() in BAG_SUFFIXES) or \
        (path.is_dir() and (path / "metadata.yaml").is_file())


def _bag_root(path: Path) -> Path:
    """What the reader opens: a ROS 1 file, or the rosbag2 folder of a ``.db3``/``.mcap``."""
    if path.suffix.lower() in (".db3", ".mcap"):
        if not (path.parent / "metadata.yaml").is_file():
            raise InputError(f"{path}: a rosbag2 file without its folder's metadata.yaml")
        return path.parent
    return path


def decode_image(msg, msgtype: str, source: str) -> np.ndarray:
    """A grey image (H, W) from a ROS image message (see the module docstring)."""
    import cv2

    from .readers import to_grey

    if msgtype.endswith("CompressedImage"):
        img = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(f"{source}: compressed image ({msg.format!r}) cannot be decoded")
        return to_grey(img, source)
    enc = str(msg.encoding).lower()
    if enc not in ENCODINGS:
        raise InputError(f"{source}: image encoding {msg.encoding!r} not supported (read: "
                         f"{', '.join(sorted(ENCODINGS))})")
    ch, dtype = ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * ch * np.dtype(dtype).itemsize
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if step < row or data.size < h * step:
        raise InputError(f"{source}: {h} rows of step {step} need {h * step} bytes, the "
                         f"message holds {data.size}")
    rows = data[:h * step].reshape(h, step)[:, :row]               # padding beyond the row
    px = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(
        ">" if msg.is_bigendian else "<")).astype(dtype).reshape(h, w, ch)
    if enc in ("rgb8", "rgba8"):
        px = px[:, :, [2, 1, 0] + ([3] if ch == 4 else [])]        # to OpenCV's BGR order
    return to_grey(px if ch > 1 else px[:, :, 0], source)


def iter_bag(path: Path, topic: str | None = None) -> Iterator[tuple[str, np.ndarray, float]]:
    """``(source, grey image, t_s)`` of every message of the bag's image topic, in order."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError(f"{path}: reading ROS bags needs the 'rosbags' package") from None
    root = _bag_root(path)
    try:
        reader = AnyReader([root], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:                    # the library's own error types
        raise InputError(f"{path}: not a readable ROS bag: {exc}") from None
    try:
        images = [c for c in reader.connections if c.msgtype in IMAGE_TYPES]
        names = sorted({c.topic for c in images})
        if topic is not None:
            images = [c for c in images if c.topic == topic]
            if not images:
                raise InputError(f"{path}: no image topic {topic!r} (image topics: "
                                 f"{', '.join(names) or 'none'})")
        elif not images:
            raise InputError(f"{path}: no image topic (topics: "
                             f"{', '.join(sorted({c.topic for c in reader.connections}))})")
        elif len(names) > 1:
            raise InputError(f"{path}: {len(names)} image topics ({', '.join(names)}): choose "
                             f"one with --topic")
        warned = False
        for k, (conn, t_ns, raw) in enumerate(reader.messages(connections=images)):
            source = f"{path}#{k}"
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise InputError(f"{source}: message cannot be decoded: {exc}") from None
            stamp = int(msg.header.stamp.sec) + int(msg.header.stamp.nanosec) * 1e-9
            if stamp == 0:
                if not warned:
                    warn(f"{path}: messages without a header stamp: their receive time is "
                         f"used")
                    warned = True
                stamp = t_ns * 1e-9
            yield source, decode_image(msg, conn.msgtype, source), stamp
    finally:
        reader.close()


__all__ = ["BAG_SUFFIXES", "ENCODINGS", "IMAGE_TYPES", "decode_image", "is_bag", "iter_bag"]
