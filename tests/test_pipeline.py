import csv

import numpy as np
import pytest

from vsvision.errors import InputError
from vsvision.resources import resource
from vsvision.vision.extract import extract
from vsvision.vision.pipeline import CSV_COLUMNS, VisionPipeline, read_extracted
from vsvision.vision.score import score_files
from vsvision.vision.synthetic import sample_sequence


def test_extract_on_the_committed_rendered_sequence_scores_against_its_truth(tmp_path, cam,
                                                                              cube):
    """Regression: the rendered helix start in data/sample, scored against its truth and
    against the score recorded when it was made."""
    import json

    out = tmp_path / "x.csv"
    n = extract([resource("data", "sample")], out, cam, cube, progress=False)
    assert n == 40
    rows = read_extracted(out)
    assert rows and set(rows[0]) == set(CSV_COLUMNS)
    assert {r["field"] for r in rows} == {"even", "odd"}
    sc = score_files(out, resource("data", "sample") / "truth.csv")
    assert sc.missed == 0 and sc.spurious == 0 and sc.label_errors == 0
    assert sc.n_matched == sc.n_truth == 160
    assert sc.rms_px <= 0.015 and sc.max_px <= 0.05
    assert abs(sc.bias_u_px) < 0.005 and abs(sc.bias_v_px) < 0.005
    want = json.loads((resource("data", "sample") / "expected_score.json").read_text())
    for key in ("rms_px", "max_px", "rms_u_px", "rms_v_px"):
        assert getattr(sc, key) == pytest.approx(want[key], abs=2e-3), key


def test_only_the_fields_asked_for(tmp_path, cam, cube):
    out = tmp_path / "x.csv"
    assert extract([resource("data", "sample")], out, cam, cube, field="odd",
                   overlay_dir=tmp_path / "ov", progress=False) == 40
    assert {r["field"] for r in read_extracted(out)} == {"odd"}
    names = sorted(p.name for p in (tmp_path / "ov").iterdir())
    assert names == [f"f{k:06d}_odd.png" for k in range(20)]


def test_missing_led_rows_and_overlay(tmp_path, cam, cube):
    frames = [img for _, img, _, _ in sample_sequence(6, 1)]
    frames[3] = frames[3].copy()
    frames[3][80:100, 330:370] = 0          # hide LED 0 (upper right)
    np.save(tmp_path / "s.npy", np.stack(frames))
    out = tmp_path / "x.csv"
    extract([tmp_path / "s.npy"], out, cam, cube, overlay_dir=tmp_path / "ov", progress=False)
    rows = read_extracted(out)
    miss = [r for r in rows if r["quality"] == "missing"]
    assert [(r["frame"], r["led_id"], r["u_px"]) for r in miss] == [("3", "0", "")]
    assert len(list((tmp_path / "ov").glob("*.png"))) == 6
    # the LED comes back with its id
    assert any(r["frame"] == "4" and r["led_id"] == "0" for r in rows)


def test_bad_image_midway_keeps_earlier_frames(tmp_path, cam, cube):
    import cv2

    folder = tmp_path / "seq"
    folder.mkdir()
    for k, img, _, _ in sample_sequence(4, 2):
        cv2.imwrite(str(folder / f"f{k}.png"), img)
    data = (folder / "f2.png").read_bytes()
    (folder / "f2.png").write_bytes(data[:100])
    out = tmp_path / "x.csv"
    with pytest.raises(InputError, match="f2.png"):
        extract([folder], out, cam, cube, progress=False)
    with out.open() as fh:
        frames = {r["frame"] for r in csv.DictReader(fh)}
    assert frames == {"0", "1"}


def test_pipeline_on_interlaced_frames(cam, cube):
    from vsvision.vision.fields import interleave

    imgs = [img for _, img, _, _ in sample_sequence(2, 3)]
    pipe = VisionPipeline(cam, cube, field="odd")
    res = pipe.process(interleave(imgs[0], imgs[1]), 0)
    assert res.field == "odd" and (res.ids >= 0).sum() == 4
    assert np.isfinite(res.led_uv()[:4]).all()


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(arrays(np.uint8, st.sampled_from([(256, 512), (512, 512), (64, 80), (3, 3)]),
              elements=st.integers(0, 255)),
       st.integers(0, 6))
def test_extract_on_random_images_never_crashes(tmp_path, img, n_spots):
    """Random images (noise, random bright squares, odd sizes): extract either measures them
    or stops with a one-line InputError, and its CSV is always well formed."""
    import csv

    from vsvision.errors import InputError
    from vsvision.files.camera import default_camera
    from vsvision.files.target import load_cube
    from vsvision.vision.extract import extract
    from vsvision.vision.pipeline import CSV_COLUMNS

    img = img.copy()
    rng = np.random.default_rng(n_spots)
    for _ in range(n_spots):
        y, x = rng.integers(0, img.shape[0]), rng.integers(0, img.shape[1])
        img[y:y + 4, x:x + 5] = 250
    stack = tmp_path / "s.npy"
    np.save(stack, np.stack([img, img]))
    out = tmp_path / "x.csv"
    try:
        extract([str(stack)], out, default_camera(), load_cube(), progress=False)
    except InputError as exc:
        assert "\n" not in str(exc)
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    for r in rows[1:]:
        assert len(r) == len(CSV_COLUMNS) and int(r[0]) >= 0


def test_extract_names_the_field_with_nan_pixels(tmp_path, cam, cube):
    stack = np.zeros((3, 256, 512), np.float32)
    stack[1, 5, 5] = np.nan
    np.save(tmp_path / "s.npy", stack)
    with pytest.raises(InputError, match=r"s\.npy#1: image has NaN"):
        extract([tmp_path / "s.npy"], tmp_path / "o.csv", cam, cube, progress=False)
    assert (tmp_path / "o.csv").read_text().startswith("frame,field")


@pytest.mark.parametrize("scene_seed", [0, 3])
def test_a_lit_scene_without_a_cube_in_field_mode_switches_to_windows(cam, cube, scene_seed):
    """The helix's start in the `windows` room (a real PyBullet render): over-exposed windows
    hold the whole-field threshold above the LEDs, half of each LED over a window — few blobs,
    and none labelled. A whole-field search that finds no cube then switches the pipeline to
    windows, which acquires the side faced (reported with the next field's confirmation); the
    field mode never labels it. (Scene seed 3: an LED mostly over a
    window, its candidate sized with its pixels of unknown coverage as the fitted ellipse
    covers them — else it is too small beside the others, and two clutter spots win.)"""
    from vsvision.files.experiment import load_experiment
    from vsvision.servo.setup import build_setup

    cfg, path = load_experiment("helix", {"scene.backdrop": "windows",
                                          "scene.seed": scene_seed})
    world = build_setup(cfg, path).make_world(np.random.default_rng(0))
    try:
        img = world.render_field("even", full=True)
    finally:
        world.close()
    auto, field = (VisionPipeline(cam, cube, "even", mode=m) for m in ("auto", "field"))
    got = [auto.process(img, k, "x", "even").ids for k in range(2)]
    assert auto.mode == "windows" and sorted(got[1].tolist()) == [0, 1, 2, 3]
    assert not any((field.process(img, k, "x", "even").ids >= 0).any() for k in range(2))


def test_a_lone_led_flagged_merged_for_its_size_is_one_led(cam, cube):
    """Detection flags a blob ``merged`` when it is much larger than the others (an LED
    nearer the camera): labelled, with no other LED of the cube's pose near it, it is one LED
    (``ok``, or ``saturated`` at the saturation level); beside another LED in view, or just
    past the silhouette, it stays ``merged``."""
    from vsvision.geometry import make_pose
    from vsvision.vision.detect import MERGED, OK, SATURATED, Blobs
    from vsvision.vision.pipeline import unmerge_lone

    pose = make_pose(np.eye(3), np.array([0.0, 0.0, 0.7]))          # facing the front
    ids = cube.face_leds("front")
    uv = cam.project_image(cube.points_in_camera(pose))[ids]
    q = np.array([MERGED, MERGED, OK, OK], dtype=np.int8)
    blobs = Blobs(uv, np.array([40.0, 40.0, 20.0, 20.0]), np.array([255.0, 240.0, 230, 230]),
                  q)
    out = unmerge_lone(blobs, ids, pose, cube, cam, 16.0, 255.0)
    assert list(out.quality) == [SATURATED, OK, OK, OK]
    assert list(blobs.quality) == list(q)                       # a copy
    # looking along the front side from the right: LED 1 lies just past the silhouette,
    # beside LED 0 in the image, so a large blob at LED 0 may be both (three labelled: the
    # pose given is used)
    eye = np.array([1.0, 0.0, -0.137])
    z = np.array([0.0, 0.0, -0.127]) - eye
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    from vsvision.geometry import invert_pose

    edge = invert_pose(make_pose(np.stack([x, np.cross(z, x), z], axis=1), eye))
    proj = cam.project_image(cube.points_in_camera(edge))
    assert np.linalg.norm(proj[1] - proj[0]) < 16.0
    three = np.array([0, 2, 4])
    near = Blobs(proj[three], np.array([40.0, 20.0, 20.0]), np.full(3, 230.0),
                 np.array([MERGED, OK, OK], dtype=np.int8))
    assert unmerge_lone(near, three, edge, cube, cam, 16.0, 255.0).quality[0] == MERGED


@pytest.mark.parametrize(("effect", "mode"), [("over_exposed", "auto"),
                                              ("motion_blur", "windows"),
                                              ("defocus", "auto")])
def test_the_cube_through_a_real_cameras_effects_is_found(cam, cube, effect, mode,
                                                          helix_start_field):
    """A real PyBullet render of the helix's start, black world, through what a real camera
    does: a gain of 2.5 or a defocus of σ = 2 px put the cube's grey side above the
    whole-field threshold, which is then taken again over the side's level (the field mode
    finds the LEDs); 7 px of motion blur merges every LED's image with nothing else — no cube
    is found over the whole field, the field mode alone never finds it, and the auto mode
    switches to windows. Either way the four LEDs are labelled (in windows, with the next
    field's confirmation), each within 1 px of where the untouched field puts them."""
    from vsvision.vision.synthetic import camera_effect

    raw = helix_start_field
    img = camera_effect(raw, effect, np.random.default_rng(1))
    auto, field, plain = (VisionPipeline(cam, cube, "even", mode=m)
                          for m in ("auto", "field", "field"))
    got = [auto.process(img, k, "x", "even") for k in range(2)][1]
    assert auto.mode == mode and sorted(got.ids.tolist()) == [0, 1, 2, 3]
    ref = plain.process(raw, 0, "x", "even").led_uv()
    assert np.all(np.linalg.norm(got.led_uv()[:4] - ref[:4], axis=1) < 1.0)
    in_field = any((field.process(img, k, "x", "even").ids >= 0).any() for k in range(2))
    assert in_field == (mode == "auto")
