"""Linear predictions of the studies: noise propagation and stability limits."""

import numpy as np
import pytest

from vsvision.studies.predict import (
    closed_loop_noise_gain,
    predicted_velocity_mae,
    stability_limit,
)


def test_stability_limits_of_the_delayed_integrator():
    assert stability_limit(0) == pytest.approx(2.0, abs=1e-3)
    assert stability_limit(1) == pytest.approx(1.0, abs=1e-3)
    assert stability_limit(2) == pytest.approx(0.618, abs=2e-3)     # two-sample delay
    assert stability_limit(3) == pytest.approx(0.445, abs=2e-3)


def test_noise_gain():
    # no delay: T_k = -λ(x_k + ν_k), x_{k+1} = (1-g) x_k - g ν_k: Σh² = 1 + g²/(1-(1-g)²)·... > 1
    assert closed_loop_noise_gain(0.2, 0) > 1.0
    assert closed_loop_noise_gain(0.7, 2) == float("inf")
    assert closed_loop_noise_gain(0.3, 2) > closed_loop_noise_gain(0.1, 2)


def test_prediction_matches_simulation():
    """The noise-driven velocity error of analytic helix runs (perfect calibration, latency
    compensated) is predicted within 20 % for every component the noise drives."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_loop import ALIGNED, PERFECT, run

    from vsvision.files.experiment import load_experiment
    from vsvision.servo.plan import make_plan
    from vsvision.servo.setup import build_setup

    ov = {**PERFECT, **ALIGNED, "controller.reference_anchor": "model"}
    sims = []
    for seed in range(3):
        _, m = run("helix", seed=seed, **ov, **{"analytic.noise_px": [0.3, 0.3]})
        sims.append([m["velocity_mae"][k] for k in ("vx", "vy", "vz", "wx", "wy", "wz")])
    cfg, path = load_experiment("helix", ov)
    plan = make_plan(build_setup(cfg, path))
    pred = predicted_velocity_mae(plan.pinv, plan.weights, (0.3, 0.3), plan.gain_per_s, 0.04, 2)
    pred = pred * np.array([1e3] * 3 + [180 / np.pi] * 3)
    np.testing.assert_allclose(np.mean(sims, axis=0), pred, rtol=0.2)
