import csv

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsvision.files.target import load_cube
from vsvision.geometry import invert_pose, make_pose, transform_points
from vsvision.vision.cut_leds import area_ratio, measure_cut, visible_part
from vsvision.vision.detect import OCCLUDED, OK, Blobs


def _looking_at(eye, target=(0.0, 0.0, 0.0)):
    """cam_from_cube of a camera at ``eye`` (cube frame) looking at ``target``, upright (its
    y axis along the cube's +y, "down")."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return invert_pose(make_pose(np.stack([x, y, z], axis=1), eye))


def test_facing_a_side_its_leds_show_whole_and_the_back_ones_not_at_all(cube):
    pose = _looking_at([0.0, 0.0, -0.8])                 # facing the front (-z) side
    frac, cen = visible_part(pose, cube, np.arange(8))
    front = cube.face_leds("front")
    back = np.setdiff1d(np.arange(8), front)
    assert np.all(frac[front] == 1.0) and np.all(frac[back] == 0.0)
    np.testing.assert_allclose(cen[front], cube.points[front], atol=1e-12)


def test_an_led_seen_past_the_silhouette_shows_its_outer_part(cube):
    """The camera looking along the front side's plane from the right: the front side's left
    LEDs (ids 1, 3) sit behind its right edge (ids 0, 2), partly hidden by the body; what
    shows of them lies to the left (-x), away from the body."""
    eye = np.array([0.6, 0.0, -0.127 - 0.01])
    frac, cen = visible_part(_looking_at(eye, [0.0, 0.0, -0.127]), cube, np.arange(8))
    assert 0.2 < frac[1] < 0.95 and frac[1] == pytest.approx(frac[3])
    assert frac[0] == 1.0 and frac[2] == 1.0
    shift = cen[1] - cube.points[1]
    assert shift[2] < 0 and abs(shift[1]) < 1e-4        # off the side, not along the edge


@given(st.floats(-np.pi, np.pi), st.floats(-0.5, 0.5), st.floats(0.5, 2.0))
def test_the_part_that_shows_follows_the_facing_rule(yaw, lift, dist):
    """Anywhere around the cube: an LED both of whose sides face well away is hidden, one
    that faces the camera squarely shows (all but a sliver at a silhouette edge, where the
    body's side stands in front of the part of its sphere inside the body)."""
    cube = load_cube()
    eye = dist * np.array([np.sin(yaw), lift, -np.cos(yaw)])
    pose = _looking_at(eye)
    frac, _ = visible_part(pose, cube, np.arange(8))
    cos = cube.facing_cos(invert_pose(pose))
    assert np.all((frac >= 0) & (frac <= 1))
    assert np.all(frac[cos < -0.2] == 0.0)
    assert np.all(frac[cos > 0.6] > 0.95)


def test_area_ratio_scales_with_depth_and_rejects_bad_input():
    z = np.array([0.6, 0.7, 0.9, 1.2])
    area = 20.0 * (0.6 / z) ** 2
    np.testing.assert_allclose(area_ratio(area, z), 1.0)
    cut = area.copy()
    cut[2] *= 0.4
    np.testing.assert_allclose(area_ratio(cut, z)[[0, 1, 3]], 1.0)
    assert area_ratio(cut, z)[2] == pytest.approx(0.4)
    ref = np.array([True, True, False, False])
    assert area_ratio(cut, z, ref)[2] == pytest.approx(0.4)
    with pytest.raises(ValueError, match="depth_m"):
        area_ratio(area, -z)
    with pytest.raises(ValueError, match="both be"):
        area_ratio(area, z[:3])
    with pytest.raises(ValueError, match="ref"):
        area_ratio(area, z, np.zeros(4, bool))


def test_an_led_under_half_its_area_is_occluded_with_fewer_than_four_nothing_is(cam, cube):
    pose = _looking_at([0.25, 0.0, -0.75])
    uv = cam.project_image(transform_points(pose, cube.points))
    z = transform_points(pose, cube.points)[:, 2]
    ids = cube.face_leds("front")
    area = 22.0 * (0.7 / z[ids]) ** 2
    area[1] *= 0.45
    blobs = Blobs(uv[ids], np.round(area), np.full(4, 230.0), np.full(4, OK, dtype=np.int8))
    out = measure_cut(blobs, ids, cube, cam)
    assert list(out.quality) == [OK, OCCLUDED, OK, OK]
    assert blobs.quality[1] == OK                         # a copy, the input kept
    np.testing.assert_array_equal(out.uv, blobs.uv)
    assert measure_cut(blobs.subset(np.arange(3)), ids[:3], cube, cam) is not None
    assert (measure_cut(blobs.subset(np.arange(3)), ids[:3], cube, cam).quality == OK).all()
    assert measure_cut(blobs, ids, cube, cam, by_area=False) is blobs


@pytest.fixture(scope="module")
def edge_render(tmp_path_factory):
    """The path around the cube's edge, black world, rendered to the frames where the far
    side's LEDs are seen past the silhouette (the LEDs' truth with it)."""
    from vsvision.cli.commands import main

    out = tmp_path_factory.mktemp("edge")
    assert main(["render", "cube_edge", "--out", str(out), "--frames", "236", "-q"]) == 0
    truth = {}
    with open(out / "truth.csv") as fh:
        for r in csv.DictReader(fh):
            if r["field"] == "even" and r["visible"] in ("1", "True", "true"):
                truth[int(r["frame"]), int(r["led_id"])] = (float(r["u_px"]),
                                                            float(r["v_px"]))
    return out, truth


@pytest.mark.parametrize("place", [False, True])
def test_leds_seen_past_the_silhouette_placed_from_the_pose(edge_render, place):
    """A real PyBullet render: the far side's LEDs cut by the cube's body lie up to 0.6 px
    off at their centroids (the paper's measure, ``place=False``); moved across the body's
    edge to the pose of the LEDs left whole, within 0.3 px, RMS under 0.1 px."""
    import cv2

    from vsvision.servo.setup import load_setup
    from vsvision.vision.pipeline import VisionPipeline

    out, truth = edge_render
    setup = load_setup("cube_edge")
    pipe = VisionPipeline(setup.camera, setup.cube, field="even", face=setup.cfg.start.face,
                          place_cut=place)
    errs = []
    for k in range(236):
        img = cv2.imread(str(out / f"f{k:06d}_even.png"), cv2.IMREAD_UNCHANGED)
        res = pipe.process(img, k, "field", "even")
        if k < 140:
            continue
        for i, p, q in zip(res.ids, res.blobs.uv, res.blobs.quality, strict=True):
            if (k, i) in truth and i in (1, 3, 5, 7) and q == OK:
                errs.append(float(np.hypot(*(p - truth[k, i]))))
    errs = np.array(errs)
    assert len(errs) > 100
    if place:
        assert errs.max() < 0.3 and np.sqrt(np.mean(errs ** 2)) < 0.1
    else:
        assert errs.max() > 0.45


def test_extract_places_the_cut_leds_of_its_csv(edge_render, tmp_path):
    """``vsvision extract`` on the render: the cut LEDs placed, its ``ok`` rows within the
    benchmark's 0.05 px RMS (0.16 px at their centroids), no LED mislabelled."""
    from vsvision.cli.commands import main
    from vsvision.vision.score import score_files

    out, _ = edge_render
    csv_path = tmp_path / "leds.csv"
    assert main(["extract", str(out), "-o", str(csv_path), "-q", "--field", "even"]) == 0
    sc = score_files(csv_path, out / "truth.csv")
    assert sc.label_errors == 0 and sc.n_matched > 1000
    assert sc.rms_ok_px < 0.05


@given(st.floats(-np.pi, np.pi), st.floats(-0.5, 0.5), st.floats(0.4, 2.0),
       st.floats(-1.0, 1.0), st.lists(st.integers(-1, 7), min_size=0, max_size=8),
       st.floats(0.0, 1.0))
def test_the_compiled_look_test_is_the_facing_cosine_and_the_areas(yaw, lift, dist, limit,
                                                                   ids, cut):
    from vsvision.vision._kernels_body import needs_look

    cube = load_cube()
    pose = _looking_at(dist * np.array([np.sin(yaw), lift, -np.cos(yaw)]))
    cos = cube.facing_cos(invert_pose(pose))
    ids = np.array(ids, dtype=np.int64)
    k = len(ids)
    quality = np.where(np.arange(k) % 3 == 2, 1, 0).astype(np.int8)     # every third merged
    area = 20.0 - 19.0 * cut * (np.arange(k) == 0)
    use = (ids >= 0) & (quality != 1)
    area_l, body = needs_look(ids, quality, area, pose, cube.led_faces(), cube.edge_m / 2,
                              limit, True, 1, 0, 0.5)
    if use.sum() < 4:
        assert not area_l and not body
        return
    assert body == bool((cos[ids[use]] < limit).any())
    ok = use & (quality == 0)
    assert area_l == bool(ok.sum() >= 3 and area[use].min() < 0.5 * area[ok].max())


@given(st.floats(-0.3, 0.3), st.floats(0.5, 1.2), st.lists(st.floats(-0.02, 0.02), min_size=6,
                                                            max_size=6))
def test_the_compiled_pose_refinement_recovers_the_pose_of_exact_projections(yaw, dist, dp):
    """Gauss-Newton from a pose 2 cm / 0.02 rad off, on noise-free LED images: the pose comes
    back within 1e-6 and its residual is under 1e-6 px."""
    from vsvision.camera import CameraIntrinsics
    from vsvision.geometry import se3_exp
    from vsvision.vision._kernels_body import refine_pose

    cube = load_cube()
    cam = CameraIntrinsics(fx=495.0, fy=330.0, u0=256.0, v0=128.0, width=512, height=256)
    pose = _looking_at(dist * np.array([np.sin(yaw), 0.1, -np.cos(yaw)]))
    ids = np.flatnonzero(cube.facing_cos(invert_pose(pose)) > 0.2)
    obj = np.ascontiguousarray(cube.points[ids])
    uv = cam.project_image(transform_points(pose, obj))
    guess = se3_exp(np.array(dp), 1.0) @ pose
    got, worst = refine_pose(guess, obj, uv, np.ones(len(ids), bool), cam.fx, cam.fy, cam.u0,
                             cam.v0, 6)
    assert worst < 1e-6
    np.testing.assert_allclose(got, pose, atol=1e-6)
