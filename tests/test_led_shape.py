import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.vision.led_shape import LED_AREA_RANGE, led_like, moved_lines

finite = st.floats(-500, 500, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 2 * np.pi), finite, finite, finite, finite)
def test_a_moved_line_passes_through_its_point_moved(angle, u, v, du, dv):
    """A line through (u, v), moved by (du, dv), passes through (u + du, v + dv); a NaN move
    leaves it."""
    a, b = np.cos(angle), np.sin(angle)
    line = np.array([[a, b, -(a * u + b * v)]])
    out = moved_lines(line, np.array([[du, dv]]))[0]
    assert abs(out[0] * (u + du) + out[1] * (v + dv) + out[2]) < 1e-6
    np.testing.assert_array_equal(moved_lines(line, np.array([[np.nan, np.nan]])), line)


def test_an_led_has_an_led_s_area_and_shape():
    radii = np.tile([3.0, 2.0], (4, 1))
    area = np.pi * 6.0
    fine = np.full((4, 6), np.nan)
    fine[:, 2] = [area, area * LED_AREA_RANGE[1] * 1.1, area * LED_AREA_RANGE[0] * 0.9, area]
    fine[:, 4] = [0.05, 0.05, 0.05, 0.2]
    assert led_like(fine, radii).tolist() == [True, False, False, False]
    assert led_like(fine, radii, max_rms=0.3).tolist() == [True, False, False, True]
    fine[0, 2] = np.nan                                   # not measured: no LED
    assert not led_like(fine, radii)[0]
