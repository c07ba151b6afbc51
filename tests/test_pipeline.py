import csv

import numpy as np
import pytest

from vsvision.errors import InputError
from vsvision.resources import resource
from vsvision.vision.pipeline import CSV_COLUMNS, VisionPipeline, extract, read_extracted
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
    from vsvision.vision.pipeline import CSV_COLUMNS, extract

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


# -- any target, no target -----------------------------------------------------------------

def _truth_csv(path, frames, plate):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "field", "t_s", "led_id", "u_px", "v_px", "visible"])
        for k, _, uv, vis in frames:
            for i, (u, v), s in zip(plate.ids, uv, vis, strict=True):
                w.writerow([k, "frame", k * 0.04, i, u, v, int(s)])


def test_extract_a_dot_plate_in_clutter_and_score_it(tmp_path, cam, plate, sweep):
    """384x288 images: progressive frames, no intrinsics needed for a planar target."""
    from vsvision.target import PointTarget

    assert isinstance(plate, PointTarget)
    np.save(tmp_path / "s.npy", np.stack([f[1] for f in sweep]))
    _truth_csv(tmp_path / "truth.csv", sweep, plate)
    out = tmp_path / "x.csv"
    assert extract([tmp_path / "s.npy"], out, cam, target=plate, progress=False) == len(sweep)
    rows = read_extracted(out)
    assert {r["field"] for r in rows} == {"frame"}
    assert all(r["track_id"] == r["led_id"] for r in rows)
    sc = score_files(out, tmp_path / "truth.csv")
    assert sc.label_errors == 0 and sc.spurious == 0
    assert sc.missed <= 0.02 * sc.n_truth and sc.rms_ok_px < 0.05
    assert sc.n_ok >= 0.85 * sc.n_truth       # the others: cut by the image's edge (border)


def test_init_seeds_the_points(tmp_path, cam, plate, sweep):
    np.save(tmp_path / "s.npy", np.stack([f[1] for f in sweep[:10]]))
    uv = sweep[0][2]
    text = ";".join(f"{u + 1:.1f},{v - 1:.1f}" for u, v in uv)
    out = tmp_path / "x.csv"
    extract([tmp_path / "s.npy"], out, cam, target=plate, init=text, progress=False)
    first = [r for r in read_extracted(out) if r["frame"] == "0"]
    got = {int(r["led_id"]): (float(r["u_px"]), float(r["v_px"])) for r in first}
    assert np.array([got[i] for i in range(4)]) == pytest.approx(uv, abs=0.05)
    # a CSV seed with a subset of the ids
    (tmp_path / "init.csv").write_text(
        f"led_id,u_px,v_px\n2,{uv[2, 0]},{uv[2, 1]}\n0,{uv[0, 0]},{uv[0, 1]}\n")
    extract([tmp_path / "s.npy"], out, cam, target=plate, init=str(tmp_path / "init.csv"),
            progress=False)
    first = [r for r in read_extracted(out) if r["frame"] == "0" and r["quality"] != "missing"]
    assert sorted(int(r["led_id"]) for r in first) == [0, 2]


@pytest.mark.parametrize("init, match", [
    ("1,2;3,4", "2 points given, target 'dot_plate' has 4"),
    ("1,2;3,4;5,6;7,x", "'7,x' is not u,v"),
    ("1,2;3,4;5,6;700,8", r"\(700, 8\) lies outside .*s\.npy#0 \(384x288\)"),
])
def test_bad_init_is_one_line(tmp_path, cam, plate, sweep, init, match):
    np.save(tmp_path / "s.npy", np.stack([f[1] for f in sweep[:2]]))
    with pytest.raises(InputError, match=match):
        extract([tmp_path / "s.npy"], tmp_path / "x.csv", cam, target=plate, init=init,
                progress=False)


def test_a_target_never_found_is_an_error_after_the_csv_is_written(tmp_path, cam, plate,
                                                                   capsys):
    np.save(tmp_path / "s.npy", np.full((5, 288, 384), 20, np.uint8))
    with pytest.raises(InputError, match="target 'dot_plate' not found in any of the 5 images"):
        extract([tmp_path / "s.npy"], tmp_path / "x.csv", cam, target=plate, progress=False)
    rows = read_extracted(tmp_path / "x.csv")
    assert len(rows) == 20 and {r["quality"] for r in rows} == {"missing"}
    assert capsys.readouterr().err.count("frames 0-4: target not found") == 1


def test_one_warning_per_run_of_frames_without_the_target(tmp_path, cam, plate, sweep, capsys):
    imgs = [f[1] for f in sweep[:12]]
    for k in (3, 4, 5, 9):
        imgs[k] = np.full_like(imgs[k], 20)
    np.save(tmp_path / "s.npy", np.stack(imgs))
    extract([tmp_path / "s.npy"], tmp_path / "x.csv", cam, target=plate, progress=False)
    err = capsys.readouterr().err
    assert "frames 3-5: target not found" in err and "frame 9: target not found" in err
    assert err.count("\n") == 2


def test_no_target_gives_blobs_with_track_ids(tmp_path, cam, sweep):
    np.save(tmp_path / "s.npy", np.stack([f[1] for f in sweep[:20]]))
    out = tmp_path / "x.csv"
    extract([tmp_path / "s.npy"], out, cam, target="none", progress=False)
    rows = read_extracted(out)
    assert rows and all(r["led_id"] == "-1" for r in rows)
    # the four dots: one track each over all twenty frames
    per_frame = {}
    for r in rows:
        per_frame.setdefault(r["frame"], []).append(r)
    tracks = set()
    for k, (_, _, uv, _) in enumerate(sweep[:20]):
        for p in uv:
            r = min(per_frame[str(k)], key=lambda r: np.hypot(float(r["u_px"]) - p[0],
                                                            float(r["v_px"]) - p[1]))
            tracks.add(r["track_id"])
    assert len(tracks) == 4


def test_the_cube_by_default_only_for_the_camera_s_size(tmp_path, cam, capsys):
    seq = sample_sequence(3)
    np.save(tmp_path / "c.npy", np.stack([img for _, img, _, _ in seq]))
    extract([tmp_path / "c.npy"], tmp_path / "x.csv", cam, progress=False)
    assert {r["led_id"] for r in read_extracted(tmp_path / "x.csv")} >= {"0", "1", "2", "3"}
    assert capsys.readouterr().err == ""
    np.save(tmp_path / "o.npy", np.zeros((2, 240, 320), np.uint8))
    extract([tmp_path / "o.npy"], tmp_path / "y.csv", cam, progress=False)
    assert "320x240 images match neither" in capsys.readouterr().err


def test_extract_on_the_committed_cluttered_sequence(tmp_path, cam):
    """Regression: the helix start in a cluttered room (data/sample_clutter): the cube found
    among distractors by the windows mode, scored against its truth and its recorded score."""
    import json

    src = resource("data", "sample_clutter")
    out = tmp_path / "x.csv"
    assert extract([src], out, cam, progress=False) == 24
    sc = score_files(out, src / "truth.csv")
    assert sc.missed == 0 and sc.spurious == 0 and sc.label_errors == 0
    assert sc.n_matched == sc.n_truth == 96
    want = json.loads((src / "expected_score.json").read_text())
    for key in ("rms_px", "max_px", "rms_u_px", "rms_v_px"):
        assert getattr(sc, key) == pytest.approx(want[key], abs=2e-3), key


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)), min_size=0,
                max_size=6), st.text(max_size=20))
def test_init_strings_parse_or_fail_in_one_line(plate, pts, junk):
    """Property: a well-formed "u,v;..." of the target's size round-trips; any other string is
    an InputError of one line, never another exception."""
    from vsvision.vision.pipeline import parse_init

    text = ";".join(f"{u!r},{v!r}" for u, v in pts)
    if len(pts) == plate.n_points:
        assert parse_init(text, plate) == pytest.approx(np.array(pts, float))
    for t in (text, junk, text + ";" + junk):
        if t.lower().endswith(".csv"):
            continue
        try:
            out = parse_init(t, plate)
        except InputError as exc:
            assert "\n" not in str(exc)
        else:
            assert out.shape == (plate.n_points, 2) and np.isfinite(out).all()
