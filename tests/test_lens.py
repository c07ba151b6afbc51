"""The lens' resampling of a pinhole render: the canvas holds everything the lens shows, and a
spot drawn at a pinhole position lands where the lens' model puts it."""

import numpy as np
import pytest

from vsvision.camera import CameraIntrinsics, LensDistortion
from vsvision.plant.lens import CANVAS_PAD_PX, LensWarp

LENS = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256, LensDistortion(-0.12, 0.06))


def test_the_canvas_holds_what_the_lens_shows():
    w = LensWarp(LENS)
    assert w.canvas.distortion is None and w.scale >= 1.0
    assert w.canvas.width > LENS.width and w.canvas.height > LENS.height   # a barrel lens
    for m, size in ((w.map_x, w.canvas.width), (w.map_y, w.canvas.height)):
        assert m.min() >= CANVAS_PAD_PX - 1 and m.max() <= size - CANVAS_PAD_PX
    # the field's pinhole principal point sits at the offset in the canvas
    assert (w.canvas.u0 - LENS.u0, w.canvas.v0 - LENS.v0) == w.offset


@pytest.mark.parametrize("uv", [(40.0, 30.0), (256.0, 128.0), (480.0, 230.0), (10.0, 240.0)])
def test_a_spot_lands_where_the_lens_model_puts_it(uv):
    w = LensWarp(LENS)
    pin = np.array(uv) + w.offset                        # the pinhole position on the canvas
    yy, xx = np.mgrid[0:w.canvas.height, 0:w.canvas.width]
    spot = np.exp(-((xx - pin[0]) ** 2 + (yy - pin[1]) ** 2) / (2 * 1.5**2)).astype(np.float32)
    out = w.apply(spot)
    assert out.shape == LENS.shape
    y, x = np.mgrid[0:out.shape[0], 0:out.shape[1]]
    c = np.array([(out * x).sum(), (out * y).sum()]) / out.sum()
    want = LENS.distort_pixels(np.array([uv]))[0]
    assert np.hypot(*(c - want)) < 0.1


def test_a_pinhole_camera_needs_no_warp():
    with pytest.raises(ValueError, match="distortion"):
        LensWarp(LENS.pinhole())
