"""``vsvision extract`` on any target or none: plates in clutter, seeds, warnings, exit codes,
the committed cluttered sample."""

import csv

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsvision.errors import InputError
from vsvision.resources import resource
from vsvision.vision.extract import extract
from vsvision.vision.pipeline import read_extracted
from vsvision.vision.score import score_files
from vsvision.vision.synthetic import draw_spots, sample_sequence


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


def test_a_non_planar_target_without_faces_says_to_seed_it(tmp_path, cam384):
    """Four points, no three with a fourth in their plane: nothing to acquire it by — the
    error says why (the last search's reason)."""
    from vsvision.files.target import parse_target

    xyz = [[0, 0, 0], [0.1, 0, 0.02], [0, 0.1, 0.05], [0.1, 0.1, -0.03]]
    tetra = parse_target({"name": "tetra", "points": [
        {"id": i, "xyz_m": p, "normals": [[0.0, 0.0, -1.0]]} for i, p in enumerate(xyz)]}, "t")
    assert tetra.facets() == []
    np.save(tmp_path / "s.npy", np.stack([draw_spots((288, 384), [[100, 100], [200, 100],
                                                                  [100, 200], [200, 200]],
                                                     4.0, 200.0, 0.0)] * 3))
    with pytest.raises(InputError, match="no face of four or more coplanar points: give --init"):
        extract([tmp_path / "s.npy"], tmp_path / "x.csv", cam384, target=tetra, progress=False)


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
    from vsvision.vision.extract import parse_init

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


def test_images_without_the_cube_have_missing_rows(tmp_path, capsys):
    """The cube (the default target) not found: each image has its eight missing rows and
    one warning names the run per field parity; exit 0 for the default, an error after the CSV
    is written when the cube was asked for (--target)."""
    from vsvision.files.camera import default_camera
    from vsvision.files.target import load_target

    np.save(tmp_path / "s.npy", np.full((3, 256, 512), 10, np.uint8))
    assert extract([tmp_path / "s.npy"], tmp_path / "x.csv", default_camera(),
                   progress=False) == 3
    rows = read_extracted(tmp_path / "x.csv")
    assert len(rows) == 24 and {r["quality"] for r in rows} == {"missing"}
    assert sorted({int(r["led_id"]) for r in rows}) == list(range(8))
    assert capsys.readouterr().err.count("even fields of frames 0-2: target not found") == 1
    with pytest.raises(InputError, match="target 'led_cube' not found in any of the 3 images"):
        extract([tmp_path / "s.npy"], tmp_path / "y.csv", default_camera(), progress=False,
                target=load_target(resource("sim", "cube.toml")))
    assert len(read_extracted(tmp_path / "y.csv")) == 24


def test_interlaced_frames_of_another_camera_give_the_field_asked_for(tmp_path, plate,
                                                                     capsys):
    """384x576 interlaced frames (a camera the camera file does not describe) whose two
    fields see the plate 6 px apart (motion between the fields' exposures): ``--field odd``
    measures the odd field, in its own grid (rows halved), stamped half a period later;
    the default takes the frame as progressive (each combed dot measured whole, between its
    fields' places), with one line saying the frames look interlaced."""
    from vsvision.camera import CameraIntrinsics
    from vsvision.files.camera import default_camera
    from vsvision.vision.extract import extract
    from vsvision.vision.pipeline import read_extracted
    from vsvision.vision.synthetic import planar_sequence

    cam = CameraIntrinsics(fx=450.0, fy=450.0, u0=191.5, v0=143.5, width=384, height=288)
    seq = list(planar_sequence(plate, cam, np.random.default_rng(3), 8, "still"))
    frames = []
    for _, img, _, _ in seq:
        frame = np.empty((576, 384), img.dtype)
        frame[0::2] = img
        frame[1::2] = np.roll(img, 6, axis=1)         # the odd field: the plate 6 px right
        frames.append(frame)
    np.save(tmp_path / "s.npy", np.stack(frames))
    truth = seq[0][2]
    for field, shift in (("even", 0.0), ("odd", 6.0)):
        out = tmp_path / f"{field}.csv"
        extract([tmp_path / "s.npy"], out, default_camera(), progress=False, target=plate,
                field=field)
        rows = [r for r in read_extracted(out) if r["frame"] == "5" and r["u_px"]]
        assert {r["field"] for r in rows} == {field} and len(rows) == 4
        for r in rows:
            j = int(np.flatnonzero(plate.ids == int(r["led_id"]))[0])
            want = truth[j] + [shift, 0.0]
            assert [float(r["u_px"]), float(r["v_px"])] == pytest.approx(want, abs=0.1)
            assert float(r["t_s"]) == pytest.approx(5 * 0.04 + (0.02 if field == "odd" else 0))
    # taken as progressive (one line saying the frames look interlaced), each combed dot is
    # measured whole: at the mean of its two fields' places, in the frame's grid
    capsys.readouterr()
    extract([tmp_path / "s.npy"], tmp_path / "auto.csv", default_camera(), progress=False,
            target=plate)
    assert capsys.readouterr().err.count("looks interlaced") == 1         # one line
    rows = [r for r in read_extracted(tmp_path / "auto.csv") if r["frame"] == "5"]
    assert {r["field"] for r in rows} == {"frame"} and len(rows) == 4
    for r in rows:
        j = int(np.flatnonzero(plate.ids == int(r["led_id"]))[0])
        want = [truth[j][0] + 3.0, 2.0 * truth[j][1] + 0.5]
        assert [float(r["u_px"]), float(r["v_px"])] == pytest.approx(want, abs=0.25)


def test_stills_are_each_measured_on_their_own(tmp_path, cam, cam384, plate, capsys):
    """Separate views of the plate (a folder of calibration shots: near, far, turned): as a
    sequence each acquisition waits for the next images' confirmation, which such views
    never give (and a line says so); with ``stills`` each view stands on its own, exactly as
    measured alone."""
    from vsvision.geometry import invert_pose, look_at
    from vsvision.vision.synthetic import lab_wall, render_planar_scene

    wall = lab_wall(np.random.default_rng(1))
    views = []
    for k, (dist, up) in enumerate([(0.45, (0.0, 1.0)), (0.8, (0.5, 1.0)), (0.35, (-0.3, 1.0)),
                                    (0.6, (0.0, 1.0))]):
        pose = invert_pose(look_at(np.array([0.01 * k, 0.0, -dist]), np.zeros(3),
                                   np.array([*up, 0.0])))
        views.append((k, *render_planar_scene(cam384, plate, pose, np.random.default_rng(k),
                                              wall)))
    np.save(tmp_path / "s.npy", np.stack([f[1] for f in views]))
    _truth_csv(tmp_path / "truth.csv", views, plate)
    out = tmp_path / "x.csv"
    extract([tmp_path / "s.npy"], out, cam, target=plate, progress=False)
    assert "give --stills" in capsys.readouterr().err
    assert score_files(out, tmp_path / "truth.csv").missed >= 4
    extract([tmp_path / "s.npy"], out, cam, target=plate, progress=False, stills=True)
    sc = score_files(out, tmp_path / "truth.csv")
    assert sc.missed == sc.label_errors == sc.spurious == 0
    rows = read_extracted(out)
    for k, f in enumerate(views):
        np.save(tmp_path / "one.npy", f[1][None])
        extract([tmp_path / "one.npy"], tmp_path / "one.csv", cam, target=plate,
                progress=False)
        alone = [(r["led_id"], r["u_px"], r["v_px"]) for r in read_extracted(tmp_path /
                                                                              "one.csv")]
        assert [(r["led_id"], r["u_px"], r["v_px"]) for r in rows if r["frame"] == str(k)] \
            == alone
    with pytest.raises(InputError, match="--stills"):
        extract([tmp_path / "s.npy"], out, cam, target=plate, progress=False, stills=True,
                init=";".join(f"{u},{v}" for u, v in views[0][2]))


def test_stills_of_the_cube_in_clutter(tmp_path, cam):
    """Fields of the committed cluttered sample out of order, as separate images: the cube's
    windows mode acquires each on its own with ``stills`` (without, each acquisition waits
    for a next field that shows the cube elsewhere)."""
    import shutil

    src = resource("data", "sample_clutter")
    picks = ["f000011_even.png", "f000002_even.png", "f000007_even.png"]
    for k, name in enumerate(picks):
        shutil.copy(src / name, tmp_path / f"view{k}.png")
    out = tmp_path / "x.csv"
    extract([tmp_path], out, cam, progress=False, stills=True)
    rows = read_extracted(out)
    for k in range(len(picks)):
        assert sorted(int(r["led_id"]) for r in rows if r["frame"] == str(k)
                      and r["quality"] != "missing" and int(r["led_id"]) >= 0) == [0, 1, 2, 3]
