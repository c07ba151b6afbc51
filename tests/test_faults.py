"""Fault injection and the loop's behaviour under faults."""

import subprocess
import sys

import numpy as np
import pytest

from vsvision.errors import ConfigError
from vsvision.files.experiment import load_experiment
from vsvision.plant.faults import FaultyPlant, FrameFaults
from vsvision.servo.metrics import run_metrics
from vsvision.servo.plants import make_plant, run_on_plant
from vsvision.servo.setup import build_setup


def run(renderer="analytic", seed=0, **faults):
    ov = {f"faults.{k}": v for k, v in faults.items()}
    cfg, path = load_experiment("helix", ov)
    setup = build_setup(cfg, path)
    log, plant = run_on_plant(setup, renderer, seed)
    return log, run_metrics(log), plant


def test_no_faults_no_wrapper():
    _, _, plant = run()
    assert not isinstance(plant, FaultyPlant)


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_tracking_kept_with_dropout(renderer):
    """20 % dropout per LED and field (with 4 LEDs in view, 18 % of fields have 2 or fewer):
    briefly missing LEDs are predicted from the commanded motion, the run completes, the
    tracking is as good as without, and the command does not jump."""
    _, clean, _ = run(renderer)
    log, m, plant = run(renderer, dropout=0.2)
    assert m["status"] == "completed" and plant.counts["hidden"] > 150
    measured = np.isfinite(log.s_meas[:, :4, 0]).sum(axis=1)
    assert (measured <= 2).mean() > 0.1
    assert m["position_error_mm"]["max"] < clean["position_error_mm"]["max"] + 1.0
    assert m["feature_switches"]["steady_max_dT"] < 3 * clean["feature_switches"][
        "steady_max_dT"]


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_tracking_kept_with_dropout_and_reflections(renderer):
    """The target: 20 % dropout and two reflections per field, tracking kept — every
    run completes, the error stays bounded (a reflection taken for an LED can cause a
    transient) and is back to the clean run's level at the end."""
    worst = []
    for seed in range(3):
        log, m, plant = run(renderer, seed=seed, dropout=0.2, spurious=2.0)
        assert m["status"] == "completed" and plant.counts["spurious"] > 300
        worst.append(m["position_error_mm"]["max"])
        p = np.linalg.norm(log.pose[-50:, :3, 3] - log.pose_ref[-50:, :3, 3], axis=1) * 1e3
        assert np.median(p) < 10.0                # back to the clean run's ~6 mm at the end
    assert np.median(worst) < 25.0 and max(worst) < 80.0


@pytest.mark.parametrize("fault", [{"drop_frames": 0.3}, {"jitter_s": 0.06},
                                   {"occlusion": [[0, 2.0, 4.0]]},
                                   {"freeze": [3.0, 3.3]}, {"noise_burst": [2.0, 4.0, 10.0]}])
def test_other_faults_are_survived(fault):
    _, m, _ = run(**fault)
    assert m["status"] == "completed" and m["position_error_mm"]["max"] < 25.0


def test_a_long_loss_stops_safely_with_a_ramp():
    """Every LED occluded for 2 s: feed-forward for the timeout, then the velocity ramps to
    zero and the run stops (exit 3), its log kept."""
    occl = [[i, 3.0, 5.0] for i in range(4)]
    log, m, _ = run(occlusion=occl)
    assert m["status"] == "stopped" and "lost_timeout_s" in m["stop_reason"]
    speed = np.linalg.norm(log.T[:, :3], axis=1)
    assert speed[-1] < 1e-9 and speed[-5] < speed[-10]             # ramped down
    assert np.all(np.diff(speed[-10:]) <= 1e-12)


def test_rendered_faults_go_into_the_image():
    cfg, path = load_experiment("helix")
    setup = build_setup(cfg, path)
    plant = make_plant(setup, "pybullet", np.random.default_rng(0))
    try:
        plant.reset(setup.world_from_cam0)
        clean = plant.measure("even")
        hidden = np.zeros(8, bool)
        hidden[0] = True
        uv = plant.measure("even", FrameFaults(hidden, np.array([[60.0, 40.0]]), 1.0))
        assert np.isnan(uv[0]).all() and np.isfinite(uv[1:4]).all()
        assert np.abs(uv[1:4] - clean[1:4]).max() < 0.1
        assert (plant.last_image[38:43, 57:64] > 150).any()          # the reflection drawn
    finally:
        plant.close()


def test_bad_fault_settings():
    for ov, key in (({"faults.dropout": 1.5}, "faults.dropout"),
                    ({"faults.occlusion": [[9, 1.0, 2.0]]}, "occlusion"),
                    ({"faults.freeze": [3.0, 2.0]}, "freeze"),
                    ({"faults.jitter_s": -0.1}, "jitter_s")):
        with pytest.raises(ConfigError, match=key):
            load_experiment("helix", ov)


def test_cli_fault_option(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vsvision", "run", "helix", "--renderer",
                        "analytic", "--out", str(tmp_path), "--set", "timing.duration_s=2.0",
                        "--fault", "dropout=0.2", "--fault", "spurious=2"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "dropout = 0.2" in (tmp_path / "config.toml").read_text()
    r = subprocess.run([sys.executable, "-m", "vsvision", "run", "helix", "--renderer",
                        "analytic", "--out", str(tmp_path / "x"), "--fault", "nosuch=1"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "faults.nosuch" in r.stderr and "Traceback" not in r.stderr
