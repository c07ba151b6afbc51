from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsvision.errors import InputError
from vsvision.vision.fields import field_time, interleave, select_field, split_frame


@given(arrays(np.uint8, st.tuples(st.integers(1, 20).map(lambda n: 2 * n), st.integers(1, 20))))
def test_split_interleave_round_trip(frame):
    even, odd = split_frame(frame)
    assert (even == frame[0::2]).all() and (odd == frame[1::2]).all()
    assert (interleave(even, odd) == frame).all()


def test_split_rejects_odd_heights():
    with pytest.raises(InputError):
        split_frame(np.zeros((5, 4), np.uint8))


def test_field_times_follow_notes():
    assert field_time(0, "even") == 0.0
    assert field_time(3, "even") == pytest.approx(0.12)
    assert field_time(3, "odd") == pytest.approx(0.14)
    assert field_time(np.arange(3), "odd") == pytest.approx([0.02, 0.06, 0.10])


def test_select_field(cam):
    frame = np.arange(512 * 512, dtype=np.uint16).reshape(512, 512)
    img, name, c = select_field(frame, "auto", cam)
    assert name == "even" and c == cam and (img == frame[0::2]).all()
    img, name, c = select_field(frame, "odd", cam)
    assert name == "odd" and c.v0 == cam.v0 - 0.5 and (img == frame[1::2]).all()
    img, name, c = select_field(frame, "frame", cam)
    assert name == "frame" and c.height == 512 and c.fy == 2 * cam.fy
    field = frame[0::2]
    assert select_field(field, "auto", cam)[1] == "even"
    with pytest.raises(InputError, match="one field"):
        select_field(field, "frame", cam, "x.png")
    with pytest.raises(InputError, match="x.png: image size 100x100"):
        select_field(np.zeros((100, 100), np.uint8), "auto", cam, "x.png")


def test_a_combed_frame_is_told_from_a_progressive_image():
    """Two fields of a sweeping plate exposed 5 px apart, interleaved, are combed; the
    progressive images themselves and a still plate's interleaved fields are not."""
    from vsvision.camera import CameraIntrinsics
    from vsvision.files.target import load_target
    from vsvision.resources import resource
    from vsvision.vision.fields import COMB_RATIO, comb_ratio, interleave
    from vsvision.vision.synthetic import planar_sequence

    plate = load_target(resource("sim", "targets/dot_plate.toml"))
    cam = CameraIntrinsics(fx=450.0, fy=450.0, u0=191.5, v0=143.5, width=384, height=288)
    for motion, combed in (("sweep", True), ("still", False)):
        seq = [s[1] for s in planar_sequence(plate, cam, np.random.default_rng(3), 12, motion)]
        for a, b in pairwise(seq[4:]):
            assert comb_ratio(a) < 1.0
            assert (comb_ratio(interleave(a, b)) > COMB_RATIO) == combed
