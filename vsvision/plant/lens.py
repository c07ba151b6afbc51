"""Lens distortion in the rendered image: the scene is rendered through a pinhole camera on a
canvas large enough to hold what the lens shows, then resampled onto the field's grid.

A distorted pixel ``(u_d, v_d)`` shows the pinhole point ``undistort_pixels(u_d, v_d)``; the map
of those points (computed once per field camera) drives one bilinear ``cv2.remap``. A barrel
lens (``k1 < 0``) sees beyond the pinhole image's edges: the canvas is widened by as much.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..camera import CameraIntrinsics

#: Canvas margin beyond what the map reaches, px (bilinear sampling reads one more pixel).
CANVAS_PAD_PX = 2
#: The largest canvas margin per side, px (a lens seeing further than this is refused).
MAX_MARGIN_PX = 4096


class LensWarp:
    """Resample a pinhole render onto a distorted field.

    Parameters
    ----------
    cam : the field's intrinsics, with ``distortion`` (not None).

    Attributes
    ----------
    canvas : pinhole intrinsics of the canvas to render (the field's, shifted and widened).
    offset : (x, y) px of the field's pinhole origin in the canvas.
    scale : the largest local magnification from field pixels to canvas pixels (≥ 1 near the
        edges of a barrel lens): a window of the field spans up to this many canvas pixels per
        field pixel.
    """

    def __init__(self, cam: CameraIntrinsics) -> None:
        if cam.distortion is None:
            raise ValueError("LensWarp needs a camera with distortion")
        v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
        src = cam.undistort_pixels(np.stack([u, v], axis=-1))        # (H, W, 2) pinhole px
        if not np.isfinite(src).all():
            raise ValueError("the lens' distortion has no inverse over the image")
        lo = np.floor(src.reshape(-1, 2).min(axis=0)).astype(int) - CANVAS_PAD_PX
        hi = np.ceil(src.reshape(-1, 2).max(axis=0)).astype(int) + CANVAS_PAD_PX
        left, top = max(0, -int(lo[0])), max(0, -int(lo[1]))
        right = max(0, int(hi[0]) - (cam.width - 1))
        bottom = max(0, int(hi[1]) - (cam.height - 1))
        if max(left, top, right, bottom) > MAX_MARGIN_PX:
            raise ValueError("the lens sees too far beyond the pinhole image to render")
        self.offset = (left, top)
        self.canvas = replace(cam, u0=cam.u0 + left, v0=cam.v0 + top,
                              width=cam.width + left + right,
                              height=cam.height + top + bottom, distortion=None)
        self.map_x = (src[..., 0] + left).astype(np.float32)
        self.map_y = (src[..., 1] + top).astype(np.float32)
        gu = np.abs(np.diff(src[..., 0], axis=1)).max(initial=1.0)
        gv = np.abs(np.diff(src[..., 1], axis=0)).max(initial=1.0)
        self.scale = float(max(gu, gv, 1.0))

    def apply(self, canvas_image: np.ndarray) -> np.ndarray:
        """The field ``(H, W)`` float32 the lens shows, from the pinhole ``canvas_image``
        (``canvas.shape``) float32 (bilinear)."""
        import cv2

        return cv2.remap(canvas_image, self.map_x, self.map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)


__all__ = ["CANVAS_PAD_PX", "LensWarp"]
