"""The vision latency line."""

import pytest

from vsvision.plant.latency import DelayLine


def test_fields_become_usable_after_the_latency():
    line = DelayLine(0.08)
    assert line.ready(0.0) is None
    for k in range(5):
        line.push(0.04 * k, k)
    assert line.ready(0.079) is None
    assert line.ready(0.08) == (0.0, 0)            # usable exactly at t_e + latency
    assert line.ready(0.16)[1] == 2                # the newest usable one
    assert line.ready(0.161)[1] == 2


def test_zero_latency_and_bad_input():
    line = DelayLine(0.0)
    line.push(0.5, "a")
    assert line.ready(0.5) == (0.5, "a")
    with pytest.raises(ValueError, match="must not decrease"):
        line.push(0.4, "b")
    with pytest.raises(ValueError, match="latency_s"):
        DelayLine(-0.1)
