import numpy as np
import pytest

from vsvision.errors import ConfigError
from vsvision.files.experiment import load_experiment
from vsvision.servo.setup import build_setup

CLUTTER = {"scene.backdrop": "lab", "scene.distractors": 30, "scene.near_distractors": 8,
           "scene.shading": True, "scene.vignetting": 0.3, "sensor.read_noise": 0.0}


def _world(over):
    cfg, path = load_experiment("helix", over)
    setup = build_setup(cfg, path)
    return setup, setup.make_world(np.random.default_rng(0))


def test_the_default_scene_is_the_black_world():
    setup, w = _world({"sensor.read_noise": 0.0})
    try:
        assert setup.scene_spec is None and w.scene is None
        img = w.render_field("even", full=True)
        assert (img[:20] == 0).all()                       # black above the cube
    finally:
        w.close()


def test_a_cluttered_scene_renders_a_room_distractors_and_keeps_the_leds():
    _, w = _world(CLUTTER)
    try:
        img = w.render_field("even", full=True).astype(float)
        assert img[:20].std() > 10                          # textured room above the cube
        uv, vis = w.led_truth("even")
        for (u, v), s in zip(uv, vis, strict=True):
            if s:
                assert img[int(round(v)), int(round(u))] > 150   # the LEDs are drawn
        # distractors: as bright as LEDs, beside them (the near ones) and on the walls
        ext = w.scene.emitters_cube()
        assert len(ext) == 38
    finally:
        w.close()


@pytest.mark.parametrize("lens", [{}, {"camera.intrinsics": "camera_lens.toml"}])
def test_fast_mode_sees_the_full_render_around_the_leds(lens):
    """Also through a distorting lens (rendered on a wider canvas, resampled)."""
    _, fast = _world({**CLUTTER, "sensor.fast": True, **lens})
    try:
        a = fast.render_field("even").astype(float)
        b = fast.render_field("even", full=True).astype(float)
        uv, vis = fast.led_truth("even")
        for (u, v), s in zip(uv, vis, strict=True):
            if s:
                u, v = int(round(u)), int(round(v))
                assert np.array_equal(a[v - 12: v + 13, u - 18: u + 19],
                                      b[v - 12: v + 13, u - 18: u + 19])
        assert (a != b).any()                               # elsewhere: not rendered
    finally:
        fast.close()


@pytest.mark.parametrize("key, value, match", [
    ("scene.backdrop", "jungle", "scene.backdrop"),
    ("scene.vignetting", 1.5, "scene.vignetting"),
    ("scene.distractors", -1, "scene.distractors"),
    ("scene.second_target_offset_m", [1.0, 2.0], "second_target_offset_m"),
])
def test_bad_scene_settings_name_the_key(key, value, match):
    with pytest.raises(ConfigError, match=match):
        load_experiment("helix", {key: value})


def test_the_simulator_renders_led_cubes_only(tmp_path):
    from vsvision.resources import resource

    plate = str(resource("sim", "targets/dot_plate.toml"))
    with pytest.raises(ConfigError, match="not an LED cube"):
        build_setup(*load_experiment("helix", {"world.target": plate}))
