import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsvision.vision.motion_checks import drifting


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=4, max_size=8),
       st.tuples(st.floats(-50, 50), st.floats(-50, 50)))
def test_drifting_flags_at_most_one_point_and_ignores_a_common_motion(steps, common):
    """At most one point drifts, the one departing most from the median step; adding the
    same motion to every point changes nothing."""
    s = np.array(steps)
    out = drifting(s)
    assert out.sum() <= 1
    dep = np.hypot(*(s - np.median(s, axis=0)).T)
    if out.any():
        assert dep[out][0] == dep.max() and dep.max() > 0.4
    np.testing.assert_array_equal(drifting(s + np.array(common)), out)


def test_drifting_tells_one_point_from_two():
    base = np.zeros((5, 2))
    one = base.copy()
    one[3] = [0.6, 0.0]
    assert drifting(one).tolist() == [False, False, False, True, False]
    two = one.copy()
    two[1] = [0.0, 0.5]
    assert not drifting(two).any()                     # which one? none is dropped
    assert not drifting(base + [[0.3, 0.0]] * 5).any()
    assert not drifting(one[:3]).any()                 # fewer than four: no common motion
