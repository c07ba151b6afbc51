"""The vectorised analytic path: the same runs as the serial loop, many at once."""

import numpy as np
import pytest

from vsvision.errors import ConfigError
from vsvision.files.experiment import load_experiment
from vsvision.servo.metrics import run_metrics
from vsvision.servo.setup import build_setup
from vsvision.studies.batch import (
    batch_metrics,
    check_supported,
    run_batch,
    run_batch_parallel,
    run_logs,
)
from vsvision.studies.runner import RunSpec, run_one, run_study

MODEL = {"controller.intrinsics": "camera.toml", "controller.reference_anchor": "model"}


def _setup(exp="helix", **ov):
    cfg, path = load_experiment(exp, {**MODEL, **ov})
    return build_setup(cfg, path)


@pytest.mark.parametrize("comp", ["none", "aligned"])
def test_batch_equals_the_serial_loop(comp):
    ov = {**MODEL, "controller.latency_compensation": comp, "analytic.noise_px": [0.1, 0.05]}
    setup = _setup(**{"controller.latency_compensation": comp})
    res = run_batch(setup, np.array([3, 4]), np.array([[0.1, 0.05], [0.1, 0.05]]))
    logs = run_logs(res, setup)
    assert res.exact.all()
    for i, seed in enumerate((3, 4)):
        row = run_one(RunSpec("x", "helix", ov, seed))
        m = run_metrics(logs[i])
        for k in ("vx", "vy", "wz"):
            assert m["velocity_mae"][k] == pytest.approx(row[f"{k}_mae"], abs=1e-9)
        assert m["image_rms_true_px"] == pytest.approx(row["image_rms_true_px"], abs=1e-9)


def test_batch_equals_the_serial_loop_with_measurement_noise(tmp_path):
    """The [measurement] noise (its own child generator) is drawn as the serial wrapper draws
    it, on top of the analytic plant's own noise."""
    ov = {**MODEL, "controller.latency_compensation": "aligned", "analytic.noise_px": [0.02, 0.0],
          "measurement.noise_px": [0.0, 0.1], "timing.duration_s": 3.0}
    setup = _setup(**{k: v for k, v in ov.items() if k.startswith("timing")},
                   **{"controller.latency_compensation": "aligned"})
    res = run_batch(setup, np.array([5, 6]), np.array([[0.02, 0.0]] * 2),
                    measurement_px=np.array([[0.0, 0.1]] * 2))
    logs = run_logs(res, setup)
    for i, seed in enumerate((5, 6)):
        row = run_one(RunSpec("x", "helix", ov, seed))
        m = run_metrics(logs[i])
        for k in ("vx", "vy", "wy"):
            assert m["velocity_mae"][k] == pytest.approx(row[f"{k}_mae"], abs=1e-9)
    # the batch executor of a study passes each run's measurement noise
    specs = [RunSpec(f"m{i}", "helix", {**ov, "measurement.noise_px": [0.0, 0.1 * i]}, 1)
             for i in range(2)]
    rows = run_study(specs, tmp_path / "b", "batch", progress=False)
    ref = run_study(specs, tmp_path / "s", "serial", progress=False)
    assert rows[0]["vx_mae"] < rows[1]["vx_mae"]
    for a, b in zip(rows, ref, strict=True):
        assert a["vx_mae"] == pytest.approx(b["vx_mae"], abs=1e-9)


def test_per_run_gain_and_noise():
    setup = _setup(**{"timing.duration_s": 2.0})
    res = run_batch(setup, np.array([0, 0, 0]), np.array([[0.0, 0.0], [0.2, 0.2], [0.2, 0.2]]),
                    np.array([5.0, 5.0, 10.0]))
    m = batch_metrics(res)
    assert m["vx_mae"][0] < m["vx_mae"][1] < m["vx_mae"][2]     # noise, then a higher gain


def test_parallel_chunks_give_the_same_metrics():
    ov = {**MODEL, "timing.duration_s": 2.0}
    seeds, noise = np.arange(6), np.full((6, 2), 0.05)
    m2, t = run_batch_parallel("helix", ov, seeds, noise, workers=2)
    m1, _ = run_batch_parallel("helix", ov, seeds, noise, workers=1)
    np.testing.assert_allclose(m2["vx_mae"], m1["vx_mae"], rtol=1e-12)
    assert t["run_steps"] == 6 * 51 and t["step_s"] > 0


def test_batch_executor_falls_back_where_it_must(tmp_path):
    specs = [RunSpec(f"h{i}", "helix", {**MODEL, "analytic.noise_px": [0.05, 0.05]}, i)
             for i in range(3)]
    specs.append(RunSpec("k", "helix", {**MODEL, "controller.latency_compensation": "kalman",
                                        "timing.duration_s": 1.0}, 0))
    rows = run_study(specs, tmp_path / "b", "batch", progress=False)
    ref = run_study(specs, tmp_path / "s", "serial", progress=False)
    for a, b in zip(rows, ref, strict=True):
        assert a["id"] == b["id"] and a["vy_mae"] == pytest.approx(b["vy_mae"], abs=1e-9)


def test_unsupported_settings():
    with pytest.raises(ConfigError, match="latency_compensation"):
        check_supported(_setup(**{"controller.latency_compensation": "kalman"}))
    with pytest.raises(ConfigError, match="whole number of samples"):
        check_supported(_setup(**{"timing.latency_s": 0.05}))
    # the batch path injects no faults: a faulty run must go the serial way
    with pytest.raises(ConfigError, match="faults"):
        check_supported(_setup(**{"faults.dropout": 0.2}))
    with pytest.raises(ConfigError, match="distortion"):
        check_supported(_setup(**{"camera.intrinsics": "camera_lens.toml"}))
