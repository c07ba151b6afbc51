"""``--video``: the camera view of a run with measured (green circles) and reference (red
crosses) features — only the features the law used at that step (a weight above zero).

Each field is shown at frame aspect (lines doubled). Written as MP4 (OpenCV's ``mp4v``) to a
temporary file renamed into place; where OpenCV cannot encode MP4, an animated GIF (Pillow).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ..io import publish
from ..vision.synthetic import draw_spots


def video_frames(log, size_px: tuple[int, int], led_radius_px: float = 3.0):
    """Yield BGR frames (2H, W, 3) uint8 of a :class:`~vsvision.servo.log.RunLog`: the
    rendered field where the log kept it, else the true LED images drawn as spots."""
    w, h = size_px
    for k in range(log.n):
        img = log.images[k] if k < len(log.images) and log.images[k] is not None else None
        if img is None:
            ok = np.isfinite(log.s_true[k, :, 0])
            img = draw_spots((h, w), log.s_true[k][ok], led_radius_px, 230.0, 20.0, supersample=4)
        g = np.asarray(img)
        if g.dtype != np.uint8:
            g = np.clip(g / max(float(g.max()), 1.0) * 255, 0, 255).astype(np.uint8)
        bgr = cv2.cvtColor(np.repeat(g, 2, axis=0), cv2.COLOR_GRAY2BGR)
        for i in range(log.s_ref.shape[1]):
            r = log.s_ref[k, i]
            if log.weights[k, i] > 0 and np.isfinite(r).all():
                c = (int(round(r[0])), int(round(2 * r[1])))
                cv2.drawMarker(bgr, c, (0, 0, 255), cv2.MARKER_CROSS, 9, 1)
            m = log.s[k, i]
            if np.isfinite(m).all():
                cv2.circle(bgr, (int(round(m[0])), int(round(2 * m[1]))), 6, (0, 255, 0), 1)
        cv2.putText(bgr, f"t = {log.t[k]:5.2f} s", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1)
        yield bgr


def write_video(log, out_dir: str | Path, size_px: tuple[int, int], fps: float) -> Path:
    """Write ``video.mp4`` (or ``video.gif``) into ``out_dir``; returns its path."""
    out = Path(out_dir)
    frames = video_frames(log, size_px)
    first = next(frames, None)
    if first is None:
        first = np.zeros((2 * size_px[1], size_px[0], 3), np.uint8)
    h, w = first.shape[:2]
    fd, tmp = tempfile.mkstemp(suffix=".mp4", dir=out)
    os.close(fd)
    writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    try:
        if writer.isOpened():
            writer.write(first)
            for f in frames:
                writer.write(f)
            writer.release()
            if os.path.getsize(tmp) > 0:
                dest = out / "video.mp4"
                publish(tmp, dest)
                return dest
        from PIL import Image

        imgs = [Image.fromarray(first[:, :, ::-1])] + [Image.fromarray(f[:, :, ::-1])
                                                       for f in video_frames(log, size_px)][1:]
        gif = out / "video.gif"
        with open(tmp, "wb") as fh:
            imgs[0].save(fh, format="GIF", save_all=True, append_images=imgs[1:],
                         duration=int(1000 / fps), loop=0)
        publish(tmp, gif)
        return gif
    finally:
        writer.release()
        Path(tmp).unlink(missing_ok=True)


__all__ = ["video_frames", "write_video"]
