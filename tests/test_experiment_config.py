import pytest

from vsvision.errors import ConfigError
from vsvision.files.experiment import experiment_path, load_experiment, resolve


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


def test_cube_edge_path_around_the_edge():
    import numpy as np

    from vsvision.geometry import invert_pose
    from vsvision.servo.setup import build_setup

    cfg, path = load_experiment("cube_edge")
    s = build_setup(cfg, path)
    end = s.motion.start_from_cam(np.array([15.0]))[0]
    cube_from_cam = invert_pose(invert_pose(s.world_from_cam0) @ s.world_from_cube) @ end
    # ends facing the centre of side 2 (the right side) at 67.5 cm, looking along -x
    assert cube_from_cam[:3, 3] == pytest.approx([0.8, 0.0, 0.0], abs=2e-3)
    assert cube_from_cam[:3, 2] == pytest.approx([-1.0, 0.0, 0.0], abs=1e-6)


@pytest.mark.parametrize(("limit", "saturates"), [(0.2, True), (None, False)])
def test_cube_edge_velocity_limits(limit, saturates):
    """π/5 rad/s about an edge 67.5 cm away needs the camera to move at 0.42 m/s: with the
    URDF's 0.2 m/s per axis (the project's default) the plant saturates, and says so, only while
    turning; the experiment's own 0.5 m/s limit lets it run unsaturated."""
    import numpy as np

    from vsvision.servo.setup import build_setup

    cfg, path = load_experiment("cube_edge", {"robot.max_prismatic_m_s": limit} if limit
                                else None)
    s = build_setup(cfg, path)
    w = s.make_world(np.random.default_rng(0))
    try:
        saturated = []
        for k in range(375):
            t = k * 0.04
            rep = w.step(s.motion.screw_at(t + 0.02)[0], 0.04)
            saturated.append(rep.velocity_saturated)
            assert not rep.position_limited
        sat_t = np.flatnonzero(saturated) * 0.04
        if not saturates:
            assert len(sat_t) == 0
            return
        assert len(sat_t) > 20
        assert sat_t.min() > 6.25 - 0.8 - 0.04 and sat_t.max() < 8.75 + 0.8
    finally:
        w.close()


def test_bad_sequence(tmp_path):
    from vsvision.servo.setup import build_setup

    p = tmp_path / "e.toml"
    p.write_text('[motion]\ntype = "sequence"\nblend_s = 3.0\n[[motion.segments]]\n'
                 'kind = "translation"\nvelocity_m_s = [0.01, 0.0, 0.0]\nduration_s = 1.0\n')
    cfg, path = load_experiment(str(p))
    with pytest.raises(ConfigError, match="blend_s"):
        build_setup(cfg, path)
    p.write_text('[motion]\ntype = "sequence"\n[[motion.segments]]\nkind = "spin"\n'
                 'duration_s = 1.0\n')
    with pytest.raises(ConfigError, match="motion.segments"):
        load_experiment(str(p))


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_values = st.one_of(st.none(), st.booleans(), st.integers(-10, 10),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                    st.lists(st.floats(-2, 2), max_size=4))


@settings(max_examples=60)
@given(st.dictionaries(st.sampled_from(["controller.gain_per_s", "controller.gain_per_sample",
                                        "timing.latency_s", "timing.field", "motion.radius_m",
                                        "start.distance_m", "faults.dropout", "faults.freeze",
                                        "controller.depth", "sensor.read_noise",
                                        "world.cube_position_m", "analytic.noise_px",
                                        "controller.weights.facing_cos_ramp", "nosuch.key"]),
                       _values, max_size=4))
def test_random_settings_are_valid_or_one_line_errors(overrides):
    """Any mix of keys and values: the experiment loads, or a ConfigError names the key —
    never another exception."""
    try:
        load_experiment("helix", overrides)
    except ConfigError as exc:
        msg = str(exc)
        assert ("\n" not in msg and "helix.toml" in msg) or msg.startswith("--set")


def test_a_folder_named_like_an_experiment_does_not_hide_it(tmp_path, monkeypatch):
    (tmp_path / "helix").mkdir()                 # e.g. the output folder of an earlier run
    monkeypatch.chdir(tmp_path)
    assert experiment_path("helix").name == "helix.toml"
    with pytest.raises(ConfigError, match="not found"):
        experiment_path("./helix")
