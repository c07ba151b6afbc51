import numpy as np
import pytest

from vsvision.errors import ConfigError
from vsvision.files.experiment import load_experiment
from vsvision.geometry import invert_pose, se3_exp
from vsvision.servo.setup import build_setup
from vsvision.vision.detect import detect


@pytest.fixture(scope="module")
def setup():
    cfg, path = load_experiment("helix", {"sensor.read_noise": 0.0})
    return build_setup(cfg, path)


@pytest.fixture
def world(setup):
    w = setup.make_world(np.random.default_rng(0))
    yield w
    w.close()


def test_forward_kinematics_against_numpy_chain(world, rng):
    for _ in range(10):
        q = rng.uniform(world.chain.lower * 0.5, world.chain.upper * 0.5)
        world.q = q
        world._apply_q()
        assert world.world_from_cam == pytest.approx(world.chain.fk(q), abs=1e-6)
        eff = world.chain.fk(q, upto="effector")
        assert world.world_from_effector == pytest.approx(eff, abs=1e-6)
        assert world.world_from_effector @ world.effector_from_cam == \
            pytest.approx(world.world_from_cam, abs=1e-6)


def test_reset_places_the_camera(world, setup):
    assert world.world_from_cam == pytest.approx(setup.world_from_cam0, abs=1e-6)  # float32
    cam_from_cube = world.cam_from_cube
    assert cam_from_cube[2, 3] == pytest.approx(0.675 + 0.125)


def test_constant_screw_follows_the_exponential(world, setup):
    screw = np.array([0.02, -0.01, 0.03, 0.05, -0.1, 0.08])
    for _ in range(25):
        rep = world.step(screw, 0.04)
        assert not rep.velocity_saturated and not rep.position_limited
    want = setup.world_from_cam0 @ se3_exp(screw, 1.0)
    assert world.world_from_cam == pytest.approx(want, abs=2e-4)
    assert world.time_s == pytest.approx(1.0)


def test_velocity_limits_enforced_and_reported(world):
    p0 = world.world_from_cam[:3, 3].copy()
    rep = world.step(np.array([0.0, 0.0, 0.5, 0, 0, 0]), 0.1)      # 0.5 m/s forward
    assert rep.velocity_saturated and rep.scale == pytest.approx(0.4, rel=1e-3)
    dist = np.linalg.norm(world.world_from_cam[:3, 3] - p0)
    assert dist == pytest.approx(0.02, rel=1e-2)                   # 0.2 m/s for 0.1 s
    rep = world.step(np.array([0.0, 0, 0, 0, 0, 2.0]), 0.1)        # 2 rad/s roll
    assert rep.velocity_saturated


def test_position_limits_enforced_and_reported(world):
    hit = False
    for _ in range(60):
        rep = world.step(np.array([0.0, 0.19, 0.0, 0, 0, 0]), 0.1)  # down, towards q3's limit
        hit |= rep.position_limited
    assert hit
    assert world.q[2] == pytest.approx(world.chain.lower[2])


def test_start_pose_outside_limits(setup):
    w = setup.make_world(np.random.default_rng(0))
    try:
        with pytest.raises(ConfigError, match="joint limits"):
            w.reset(setup.world_from_cam0 @ se3_exp(np.array([0, 0, -2.0, 0, 0, 0]), 1.0))
    finally:
        w.close()


def test_determinism_with_a_seed():
    cfg, path = load_experiment("helix")
    s = build_setup(cfg, path)
    imgs = []
    for seed in (5, 5, 6):
        w = s.make_world(np.random.default_rng(seed))
        imgs.append(w.render_field("even"))
        w.close()
    assert (imgs[0] == imgs[1]).all()
    assert (imgs[0] != imgs[2]).any()


def poses_around_start(setup, rng, n, rot=0.15):
    for _ in range(n):
        pert = np.concatenate([rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.15, 0.15, 1),
                               rng.uniform(-rot, rot, 3)])
        yield setup.world_from_cam0 @ se3_exp(pert, 1.0)


def rendered_errors(world, poses, fast=False):
    world.fast = fast
    cam = world.field_cams["even"]
    errs = []
    for pose in poses:
        img = world.render_field("even", pose)
        uv, vis = world.led_truth("even", pose)
        blobs = detect(img)
        for i in np.flatnonzero(vis):
            others = np.delete(uv[vis], np.flatnonzero(np.flatnonzero(vis) == i), axis=0)
            if (len(others) and np.linalg.norm(others - uv[i], axis=1).min() < 12) or \
                    not cam.in_image(uv[i], 8.0):
                continue                      # merged with another LED, or at the border
            d = np.linalg.norm(blobs.uv - uv[i], axis=1)
            assert d.min() < 0.5, "an LED in view was not found"
            errs.append(blobs.uv[d.argmin()] - uv[i])
    return np.array(errs)


def test_rendered_centroids_match_the_analytic_projection(world, setup):
    """The simulator's bound, through the vision pipeline: noise-free, mean bias <= 0.01 px and
    RMS <= 0.03 px over random poses; the fast mode measures the same."""
    rng = np.random.default_rng(1)
    poses = list(poses_around_start(setup, rng, 40))
    e = rendered_errors(world, poses)
    assert len(e) > 120
    assert np.abs(e.mean(axis=0)).max() <= 0.01
    assert np.sqrt((e**2).sum(axis=1).mean()) <= 0.03
    ef = rendered_errors(world, poses, fast=True)
    assert ef == pytest.approx(e, abs=1e-9)


@pytest.mark.parametrize("overrides", [{"sensor.led_peak": 120.0},
                                       {"sensor.led_peak": 150.0}])
def test_fast_mode_measures_as_a_full_render_when_the_side_reaches_the_threshold(overrides):
    """Dim LEDs (peak 120 or 150 over the side's 50) put the whole-field detection's threshold
    under the cube's grey side: a render of the regions around the LEDs alone would show the
    side in patches, each a blob. Those fields are rendered whole in fast mode too, so fast
    mode measures exactly what a full render does (noise-free), over random poses."""
    cfg, path = load_experiment("helix", {"sensor.read_noise": 0.0, **overrides})
    s = build_setup(cfg, path)
    w = s.make_world(np.random.default_rng(0))
    try:
        poses = list(poses_around_start(s, np.random.default_rng(2), 10))
        e = rendered_errors(w, poses)
        ef = rendered_errors(w, poses, fast=True)
    finally:
        w.close()
    assert len(e) > 30
    assert ef == pytest.approx(e, abs=1e-9)


def test_leds_partly_hidden_at_grazing_views(world, setup):
    """Seen past the edge, LEDs of the far side are partly hidden by the cube: found, with
    a bias of a fraction of a pixel (measured: mean 0.07 px, max 0.24 px)."""
    cube = world.cube
    errs = []
    for yaw in np.linspace(0.35, 0.7, 8):
        cube_from_cam = cube.nominal_view("front", 0.675, yaw)
        pose = world.world_from_cube @ cube_from_cam
        cam_from_cube = invert_pose(cube_from_cam)
        cos = cube.facing_cos(invert_pose(cam_from_cube))
        img = world.render_field("even", pose)
        uv, vis = world.led_truth("even", pose)
        blobs = detect(img)
        for i in np.flatnonzero(vis & (cos < 0.7)):
            d = np.linalg.norm(blobs.uv - uv[i], axis=1)
            if d.min() < 2:
                errs.append(d.min())
    assert len(errs) >= 8
    assert np.mean(errs) < 0.15 and np.max(errs) < 0.5


def test_full_render_over_the_cube_region_equals_a_whole_field_render(world, setup):
    """The full-fidelity mode renders only the cube's bounding box (the scene holds nothing
    else): pixel for pixel the render of the whole field, at poses around the start and with
    the cube partly out of the field."""
    rng = np.random.default_rng(5)
    whole = lambda cam, cam_from_cube: (0, 0, cam.width, cam.height)  # noqa: E731
    poses = list(poses_around_start(setup, rng, 6))
    poses.append(setup.world_from_cam0 @ se3_exp(np.array([0.25, 0.1, 0, 0, 0, 0]), 1.0))
    for pose in poses:
        for parity in ("even", "odd"):
            roi = world._cube_region(world.field_cams[parity],
                                     invert_pose(pose) @ world.world_from_cube)
            a = world.render_field(parity, pose)
            world._cube_region, keep = whole, world._cube_region
            try:
                b = world.render_field(parity, pose)
            finally:
                world._cube_region = keep
            assert np.array_equal(a, b)
            assert roi is None or roi[2] * roi[3] < 512 * 256


def test_full_render_split_with_the_helper_process_is_pixel_identical(setup):
    """A full-fidelity field rendered half by a forked helper equals the field rendered by
    one process; a helper that dies is replaced by rendering alone, with the same pixels."""
    a = setup.make_world(np.random.default_rng(3), parallel=True)
    b = setup.make_world(np.random.default_rng(3), parallel=False)
    a.fast = b.fast = False
    try:
        rng = np.random.default_rng(8)
        for pose in poses_around_start(setup, rng, 4):
            for parity in ("even", "odd"):
                assert np.array_equal(a.render_field(parity, pose), b.render_field(parity, pose))
        assert a._helper is not None and a.parallel
        a._helper._proc.kill()
        a._helper._proc.join()
        pose = setup.world_from_cam0
        assert np.array_equal(a.render_field("even", pose), b.render_field("even", pose))
        assert not a.parallel and a._helper is None
    finally:
        a.close()
        b.close()


@pytest.fixture(scope="module")
def lens_setup():
    cfg, path = load_experiment("helix", {"sensor.read_noise": 0.0,
                                          "camera.intrinsics": "camera_lens.toml"})
    return build_setup(cfg, path)


def test_lens_distortion_is_rendered_where_the_truth_says(lens_setup):
    """A barrel lens (k1 < 0): the LEDs are found where the distorted projection puts them
    (mean bias <= 0.02 px, RMS <= 0.05 px), up to several px away from the pinhole image; the
    fast mode sees the same pixels around the LEDs as a full render."""
    world = lens_setup.make_world(np.random.default_rng(0))
    try:
        cam = world.field_cams["even"]
        assert cam.distortion is not None and world.render_cams["even"].width > cam.width
        poses = list(poses_around_start(lens_setup, np.random.default_rng(1), 25))
        e = rendered_errors(world, poses)
        assert len(e) > 60
        assert np.abs(e.mean(axis=0)).max() <= 0.02
        assert np.sqrt((e**2).sum(axis=1).mean()) <= 0.05
        shift = []
        for pose in poses:
            uv, vis = world.led_truth("even", pose)
            pin = world.cube.image(invert_pose(pose) @ world.world_from_cube, cam.pinhole())[0]
            shift += np.linalg.norm(uv - pin, axis=1)[vis].tolist()
        assert max(shift) > 2.0                     # the lens moves them measurably
        ef = rendered_errors(world, poses, fast=True)
        assert ef == pytest.approx(e, abs=1e-9)
    finally:
        world.close()
