"""The closed loop on both plants: the paper's claims, latency, switches, safe stops."""

import numpy as np
import pytest

from vsvision.files.experiment import load_experiment
from vsvision.servo.loop import run_loop
from vsvision.servo.metrics import run_metrics
from vsvision.servo.plan import make_plan
from vsvision.servo.plants import make_plant, run_on_plant
from vsvision.servo.setup import build_setup

PERFECT = {"controller.intrinsics": "camera.toml"}
ALIGNED = {"controller.latency_compensation": "aligned"}


def run(exp, renderer="analytic", seed=0, fast_path=True, **overrides):
    ov = {k.replace("__", "."): v for k, v in overrides.items()}
    cfg, path = load_experiment(exp, ov)
    setup = build_setup(cfg, path)
    log, _ = run_on_plant(setup, renderer, seed, fast_path=fast_path)
    return log, run_metrics(log)


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_feed_forward_makes_the_helix_image_error_ten_times_smaller(renderer):
    """With the measurement compared at its exposure time, feed-forward on vs off: the image
    error is ≥ 10x smaller with it (without it the error must drive the whole motion)."""
    _, on = run("helix", renderer, **{"controller.latency_compensation": "aligned"})
    _, off = run("helix", renderer, **{"controller.latency_compensation": "aligned",
                                       "controller.feed_forward": False})
    assert on["status"] == off["status"] == "completed"
    assert off["image_rms_px"] > 10 * on["image_rms_px"]
    assert off["image_rms_px"] > 5.0           # ≈ |ds*/dt| / λ


def test_noise_free_perfect_calibration_tracks_at_the_noise_floor():
    _, m = run("helix", **PERFECT, **ALIGNED, **{"analytic.noise_px": [0.0, 0.0]})
    assert m["image_rms_px"] < 1e-6 and m["position_error_mm"]["max"] < 1e-6
    # with the analytic noise, the image error is the noise itself
    _, noisy = run("helix", **PERFECT, **ALIGNED, **{"analytic.noise_px": [0.05, 0.05]})
    assert noisy["image_rms_px"] == pytest.approx(0.05 * np.sqrt(2), rel=0.15)


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_a_distorting_lens_is_undone_by_a_controller_that_models_it(renderer):
    """A barrel lens on the camera: a controller whose camera file models it undistorts the
    measured points and tracks as well as through a pinhole lens (orientation error within
    0.1°, position within 1 mm of it); one that ignores it is off by about 1°."""
    lens = {"camera.intrinsics": "camera_lens.toml"}
    _, pin = run("helix", renderer, **PERFECT)
    _, fixed = run("helix", renderer, **lens, **{"controller.intrinsics": "camera_lens.toml"})
    _, naive = run("helix", renderer, **lens, **PERFECT)
    assert pin["status"] == fixed["status"] == naive["status"] == "completed"
    o = [m["orientation_error_deg"]["rms"] for m in (pin, fixed, naive)]
    p = [m["position_error_mm"]["rms"] for m in (pin, fixed, naive)]
    assert abs(o[1] - o[0]) < 0.1 and abs(p[1] - p[0]) < 1.0
    assert o[2] > 0.5 and o[2] > 10 * abs(o[1] - o[0]) and p[2] > p[0] + 3.0


def test_rendered_helix_with_perfect_calibration_sits_at_the_vision_noise_floor():
    log, m = run("helix", "pybullet", **PERFECT, **ALIGNED)
    # the centroid noise of the rendered pipeline is ~0.01 px per coordinate (README)
    assert m["image_rms_true_px"] < 0.05
    assert m["position_error_mm"]["max"] < 1.0
    assert np.isfinite(log.s[:, :4]).all()         # the four front LEDs used all along


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_cube_edge_path(renderer):
    """Around the edge, the paper's claim: with the coarse calibration the camera follows the
    desired path within ±1 cm (1.6 mm: the reference is the model mapped onto the field seen);
    a perfect calibration does the same, and with latency compensation it stays within 1.5 mm
    of the desired pose. The back-projected first-field anchor misses the claim (12.5 mm)."""
    _, coarse = run("cube_edge", renderer)
    _, perfect = run("cube_edge", renderer, **PERFECT)
    _, best = run("cube_edge", renderer, **PERFECT, **ALIGNED)
    _, back = run("cube_edge", renderer, **{"controller.reference_anchor": "first_field"})
    for m in (coarse, perfect, best):
        assert m["status"] == "completed" and m["saturated_steps"] == 0
    assert coarse["path_deviation_mm"]["max"] < 10.0
    assert coarse["path_deviation_mm"]["max"] < 3.0
    assert perfect["path_deviation_mm"]["max"] < 2.0
    assert best["position_error_mm"]["max"] < 1.5
    assert back["path_deviation_mm"]["max"] > 10.0


def test_uncompensated_latency_puts_the_camera_ahead_by_the_latency():
    """With feed-forward and an 80 ms delay, the law settles where the delayed image matches
    s*(t): the camera runs 80 ms ahead (v·δ ≈ 6 mm on the helix); compensation removes it."""
    _, none = run("helix", **PERFECT)
    speed = 0.03 * 4 * np.pi / 5                                  # ωR, m/s
    assert none["lag_mm"]["mean"] == pytest.approx(-speed * 0.08 * 1e3, rel=0.1)
    for comp in ("aligned", "commanded", "kalman"):
        _, m = run("helix", **PERFECT, **{"controller.latency_compensation": comp})
        assert abs(m["lag_mm"]["mean"]) < 0.25 * abs(none["lag_mm"]["mean"]), comp


def test_latency_makes_per_sample_gains_unstable():
    """With the two-sample delay a discrete integrator loop is stable only below a
    per-sample gain of ~0.62 (the root of z³ - z² + g on the unit circle). At 0.5 the
    feedback-only helix runs unsaturated; at 0.75 the error oscillates up to the saturation
    (a limit cycle) and keeps growing."""
    free = {"controller.feed_forward": False, "analytic.noise_px": [0.0, 0.0]}
    logs = {}
    for g in (0.5, 0.75):
        logs[g], m = run("helix", **PERFECT, **free, **{"controller.gain_per_sample": g})
        logs[g].sat = m["saturated_steps"]
    assert logs[0.5].sat == 0 and logs[0.75].sat > 50
    e = np.sqrt(np.nanmean(((logs[0.75].s - logs[0.75].s_ref) ** 2).sum(-1), axis=1))
    assert np.nanmax(e[175:225]) > 1.3 * np.nanmax(e[25:75])
    roots = np.abs(np.roots([1, -1, 0, 0.62]))
    assert roots.max() == pytest.approx(1.0, abs=2e-3)


def test_weights_ramp_so_switches_do_not_jump():
    """Around the edge with a perfect calibration the command change caused by the changing
    feature set is no larger than the steady step-to-step change; a hard switch is larger."""
    _, m = run("cube_edge", "pybullet", **PERFECT, **ALIGNED)
    sw = m["feature_switches"]
    assert sw["switch_steps"] > 20
    assert sw["switch_max_dT"] <= sw["steady_max_dT"]
    _, hard = run("cube_edge", **PERFECT, **ALIGNED,
                  **{"controller.weights.facing_cos_ramp": [0.1, 0.1],
                     "controller.weights.max_rise_per_s": 1000.0})
    _, ramp = run("cube_edge", **PERFECT, **ALIGNED)
    assert hard["feature_switches"]["switch_max_dT"] > \
        1.5 * ramp["feature_switches"]["switch_max_dT"]


def test_model_anchor_with_a_coarse_calibration_drifts():
    _, anchored = run("helix")
    _, model = run("helix", **{"controller.reference_anchor": "model"})
    assert model["position_error_mm"]["rms"] > 3 * anchored["position_error_mm"]["rms"]


def test_safe_stop_before_a_singularity_keeps_the_steps_done():
    """A camera sliding sideways loses the LEDs one after the other: the run stops safely
    when L̂ is about to lose rank, with the steps done logged."""
    slide = {"motion": {"type": "constant", "screw": [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]}}
    log, m = run("helix", **slide)
    assert m["status"] == "stopped" and "controller.min_features" in m["stop_reason"]
    assert "rank" not in m["stop_reason"]            # stopped before the rank is lost
    assert 10 < log.n < 251 and np.isfinite(log.T).all()
    assert np.nanmax(log.cond) <= 1000.0
    # a condition limit stops it too
    _, m2 = run("helix", **slide, **{"controller.max_condition": 140.0})
    assert m2["status"] == "stopped" and "max_condition" in m2["stop_reason"]


def test_other_settings_run(cam):
    for ov in ({"controller.interaction_at": "current"}, {"controller.interaction_at": "mean"},
               {"controller.depth": "truth"}, {"controller.depth": "constant"},
               {"controller.depth": "biased", "controller.depth_bias": 0.2},
               {"controller.damping": 30.0}, {"controller.reanchor_entering": True},
               {"controller.feed_forward_hold": "instant"}, {"timing.field": "odd"},
               {"timing.latency_s": 0.0}):
        _, m = run("cube_edge", **ov)
        assert m["status"] == "completed", ov
        assert m["path_deviation_mm"]["max"] < 60.0, ov


def test_instant_feed_forward_lags_half_a_step():
    _, step = run("cube_edge", **PERFECT, **{"controller.gain_per_sample": 0.0,
                                             "analytic.noise_px": [0.0, 0.0]})
    _, inst = run("cube_edge", **PERFECT, **{"controller.gain_per_sample": 0.0,
                                             "analytic.noise_px": [0.0, 0.0],
                                             "controller.feed_forward_hold": "instant"})
    assert step["position_error_mm"]["max"] < 1e-5
    assert inst["position_error_mm"]["max"] == pytest.approx(0.42 * 0.02 * 1e3, rel=0.1)


def test_deterministic_for_a_seed():
    a, _ = run("helix", seed=3)
    b, _ = run("helix", seed=3)
    c, _ = run("helix", seed=4)
    np.testing.assert_array_equal(a.T, b.T)
    assert not np.array_equal(a.T, c.T)


def test_plan_is_reusable_for_the_model_anchor():
    cfg, path = load_experiment("helix", {"controller.reference_anchor": "model"})
    setup = build_setup(cfg, path)
    plan = make_plan(setup)
    assert plan.pinv.shape == (251, 6, 16) and (plan.rank == 6).all()
    plant = make_plant(setup, "analytic", np.random.default_rng(0))
    a = run_loop(setup, plant, plan, progress=False)
    b = run_loop(setup, plant, plan, progress=False)
    assert a.status == "completed" and a.n == b.n == 251


@pytest.mark.parametrize("renderer", ["analytic", "pybullet"])
def test_pose_based_depth(renderer):
    """depth = "pose": the cube's pose fitted to each measured field gives the depths of
    L̂; with a perfect calibration they are within 0.5 % RMS of the truth (0.01 % typical, up
    to 1 % from the 80 ms staleness while accelerating) — as good as the reference's own
    depths on a path tracked this closely, and far better than a constant."""
    _, pose = run("cube_edge", renderer, **PERFECT, **{"controller.depth": "pose"})
    _, ref = run("cube_edge", renderer, **PERFECT)
    _, const = run("cube_edge", renderer, **PERFECT, **{"controller.depth": "constant"})
    assert pose["status"] == "completed"
    assert pose["depth_error_pct"] < 0.5 and ref["depth_error_pct"] < 0.5
    assert const["depth_error_pct"] > 5.0
    assert pose["path_deviation_mm"]["max"] < 3.0


@pytest.mark.parametrize("overrides", [{}, ALIGNED, {**PERFECT, **ALIGNED},
                                       {"faults.dropout": 0.2, "faults.spurious": 2.0}])
def test_nominal_path_gives_the_same_commands(overrides):
    """The loop's fast path for steps where nothing is off the plan gives bitwise the same
    commands as the general path (selected by an explicit argument)."""
    fast, _ = run("cube_edge", seed=2, **overrides)
    general, _ = run("cube_edge", seed=2, fast_path=False, **overrides)
    np.testing.assert_array_equal(fast.T, general.T)
    np.testing.assert_array_equal(fast.weights, general.weights)
