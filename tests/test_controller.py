import numpy as np
import pytest

from vsvision.servo.controller import TrackingController
from vsvision.servo.log import RunLog
from vsvision.servo.plan import make_plan
from vsvision.servo.setup import load_setup


@pytest.fixture(scope="module")
def helix():
    setup = load_setup("helix", {"controller.reference_anchor": "model"})
    plan = make_plan(setup)
    return setup, plan


def _started(setup, plan):
    """A controller that saw the reference's first field at rest and at t = 0, nothing
    commanded (the commands predict no motion); with its field period and that field."""
    log = RunLog.for_plan(plan, setup.world_from_cam0)
    log.T[:] = 0.0
    ctrl = TrackingController(setup, plan, log, fast_path=False)
    first = plan.ref.s[0].copy()
    ctrl.prime([first], -ctrl.dt)
    ctrl.coast(0.0, first, None)
    return ctrl, ctrl.dt, first


@pytest.mark.parametrize("n_others, corrected", [(3, True), (2, False)])
def test_a_coasting_led_moves_as_the_others_moved_beyond_the_commands(helix, n_others,
                                                                     corrected):
    """An LED lost while three others are measured coasts by the commanded screws (here none)
    and by those screws' error on the others (their median: the camera moved otherwise than
    commanded); with two others, by the commands alone."""
    ctrl, dt, first = _started(*helix)
    moved = first + np.array([0.4, -0.3])                       # the camera drifted so
    moved[[1, 2, 3]] += np.array([[0.05, 0.0], [-0.05, 0.02], [0.0, -0.02]])   # and noise
    now = np.full_like(first, np.nan)
    now[1:1 + n_others] = moved[1:1 + n_others]
    out = ctrl.coast(dt, now, None)
    assert ctrl.coasted[0]
    want = first[0] + (np.median(moved[1:4] - first[1:4], axis=0) if corrected else 0.0)
    assert out[0] == pytest.approx(want, abs=1e-9)
    assert np.array_equal(out[1:1 + n_others], now[1:1 + n_others])  # measured: as measured


def test_a_coasting_led_is_corrected_from_the_field_it_was_last_seen_in(helix):
    """The others' error is taken from the field the lost LED was last seen in, not from a
    later one: an LED lost two fields ago moves as the others moved since then."""
    ctrl, dt, first = _started(*helix)
    step = np.array([0.2, 0.1])
    one = first + step
    one[0] = np.nan                                             # LED 0 lost
    ctrl.coast(dt, one, None)
    two = first + 2 * step
    two[0] = np.nan
    out = ctrl.coast(2 * dt, two, None)
    assert out[0] == pytest.approx(first[0] + 2 * step, abs=1e-9)
