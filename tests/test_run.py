"""``vsvision run`` end to end: every output, re-running from config.toml, stops."""

import json
import tomllib

import numpy as np
import pytest

from vsvision.app.run import run_experiment
from vsvision.errors import ConfigError

LOG_KEYS = {"t", "s", "s_ref", "T", "T_ref", "pose", "pose_ref", "weights", "cond"}
METRIC_KEYS = {"velocity_mae", "image_rms_px", "position_error_mm", "lag_mm",
               "orientation_error_deg", "status", "stop_reason", "sim_s", "wall_s"}


def test_run_writes_everything(tmp_path):
    res = run_experiment("helix", tmp_path / "h", "analytic", 1, {"timing.duration_s": 2.0},
                         video=True, progress=False)
    out = tmp_path / "h"
    names = {p.name for p in out.iterdir()}
    assert {"log.npz", "config.toml", "metrics.json", "report.md", "image_trajectories.png",
            "velocities.png", "path_3d.png", "x1_x4.png"} <= names
    assert "video.mp4" in names or "video.gif" in names
    log = np.load(out / "log.npz")
    assert LOG_KEYS <= set(log.files)
    n = len(log["t"])
    assert n == 51 and log["s"].shape == (n, 8, 2) and log["pose"].shape == (n, 4, 4)
    assert log["T"].shape == log["T_ref"].shape == (n, 6) and log["weights"].shape == (n, 8)
    m = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= set(m) and m["status"] == "completed"
    assert set(m["velocity_mae"]) == {"vx", "vy", "vz", "wx", "wy", "wz"}
    assert m["sim_s"] == pytest.approx(2.04) and m["wall_s"] > 0
    cfg = tomllib.loads((out / "config.toml").read_text())
    assert cfg["run"]["seed"] == 1 and cfg["run"]["renderer"] == "analytic"
    assert cfg["timing"]["duration_s"] == 2.0 and cfg["controller"]["gain_per_sample"] == 0.2
    assert "Table 1" in (out / "report.md").read_text()
    assert res.metrics["command_s"] > 0
    # config.toml is itself an experiment: the same run again gives the same log
    again = run_experiment(str(out / "config.toml"), tmp_path / "again", "analytic", 1,
                           figures=False, progress=False)
    np.testing.assert_array_equal(again.log.T, res.log.T)


def test_figures_are_images(tmp_path):
    import cv2

    run_experiment("cube_edge", tmp_path, "analytic", 0, {"timing.duration_s": 1.0},
                   progress=False)
    for name in ("image_trajectories.png", "velocities.png", "path_3d.png", "x1_x4.png"):
        img = cv2.imread(str(tmp_path / name))
        assert img is not None and img.shape[0] > 200 and img.shape[1] > 300


def test_safe_stop_still_writes_the_outputs(tmp_path):
    res = run_experiment("helix", tmp_path, "analytic", 0,
                         {"motion": {"type": "constant", "screw": [0.1, 0, 0, 0, 0, 0]}},
                         progress=False)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["status"] == "stopped" and res.log.n == len(np.load(tmp_path / "log.npz")["t"])
    assert "stop" in (tmp_path / "report.md").read_text().lower()


def test_interrupted_run_keeps_what_was_done(tmp_path, monkeypatch):
    """Ctrl-C in the middle of a run: the steps done are written, status 'interrupted'."""
    from vsvision.plant.analytic import AnalyticPlant

    calls = {"n": 0}
    real = AnalyticPlant.measure

    def measure(self, parity):
        calls["n"] += 1
        if calls["n"] == 40:
            raise KeyboardInterrupt
        return real(self, parity)

    monkeypatch.setattr(AnalyticPlant, "measure", measure)
    res = run_experiment("helix", tmp_path, "analytic", 0, progress=False)
    assert res.metrics["status"] == "interrupted"
    assert 30 < len(np.load(tmp_path / "log.npz")["t"]) < 40


def test_bad_settings_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="gain_per_s"):
        run_experiment("helix", tmp_path, "analytic", 0, {"controller.gain_per_s": 0.2})
    with pytest.raises(ConfigError, match="controller.latency_compensation"):
        run_experiment("helix", tmp_path, "analytic", 0,
                       {"controller.latency_compensation": "magic"})
    with pytest.raises(ConfigError, match="renderer"):
        run_experiment("helix", tmp_path, "opengl", 0)
    with pytest.raises(ConfigError, match="timing.field"):
        run_experiment("helix", tmp_path, "analytic", 0, {"timing.field": "frame"})
    assert not (tmp_path / "log.npz").exists()
