import pytest

from vsvision.errors import ConfigError
from vsvision.experiment.config import experiment_path, load_experiment, resolve


def test_embedded_helix_is_the_paper_setup():
    cfg, path = load_experiment("helix")
    assert path.name == "helix.toml"
    assert cfg.motion.type == "helix"
    assert cfg.motion.radius_m == 0.03 and cfg.motion.vz_m_s == 0.02
    assert cfg.motion.angular_frequency_rad_s == pytest.approx(2.5132741228718345)
    assert cfg.timing.frame_period_s == 0.04 and cfg.timing.latency_s == 0.08
    assert cfg.start.distance_m == 0.675


def test_overrides_and_paths(tmp_path):
    cfg, _ = load_experiment("helix", {"sensor.read_noise": 3.0, "timing.duration_s": 2.0})
    assert cfg.sensor.read_noise == 3.0 and cfg.timing.duration_s == 2.0
    with pytest.raises(ConfigError, match="unknown experiment"):
        experiment_path("nope")
    with pytest.raises(ConfigError, match="not found"):
        resolve("missing.toml", tmp_path, "sim")
    assert resolve("cube.toml", tmp_path, "sim").name == "cube.toml"
    with pytest.raises(ConfigError, match="not a table"):
        load_experiment("helix", {"name.x": 1})
