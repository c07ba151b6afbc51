import csv

import numpy as np
import pytest

from vsvision.app.render import POSE_COLUMNS, TRUTH_COLUMNS, render_sequence
from vsvision.cli import main
from vsvision.files.experiment import load_experiment
from vsvision.servo.setup import build_setup
from vsvision.vision.extract import extract
from vsvision.vision.readers import read_image
from vsvision.vision.score import score_files


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_render_writes_fields_truth_and_poses(tmp_path, cam, cube):
    cfg, path = load_experiment("helix")
    n = render_sequence(build_setup(cfg, path), tmp_path / "r", n_frames=3, progress=False)
    assert n == 3
    names = sorted(p.name for p in (tmp_path / "r").glob("*.png"))
    assert names == [f"f{k:06d}_{f}.png" for k in range(3) for f in ("even", "odd")]
    truth = rows(tmp_path / "r" / "truth.csv")
    assert tuple(truth[0]) == TRUTH_COLUMNS and len(truth) == 3 * 2 * 8
    assert [r["t_s"] for r in truth if r["led_id"] == "0"][:4] == \
        ["0.000000", "0.020000", "0.040000", "0.060000"]
    poses = rows(tmp_path / "r" / "poses.csv")
    assert tuple(poses[0]) == POSE_COLUMNS and len(poses) == 6
    # the output feeds extract unchanged, and scores well against its truth
    extract([tmp_path / "r"], tmp_path / "x.csv", cam, cube, progress=False)
    sc = score_files(tmp_path / "x.csv", tmp_path / "r" / "truth.csv")
    assert sc.missed == 0 and sc.spurious == 0 and sc.label_errors == 0
    assert sc.n_matched == 24 and sc.rms_px < 0.03


def test_interlaced_frame_equals_its_fields_rendered_at_their_own_times(tmp_path):
    cfg, path = load_experiment("helix")
    s = build_setup(cfg, path)
    render_sequence(s, tmp_path / "f", n_frames=2, seed=3, progress=False)
    render_sequence(s, tmp_path / "i", n_frames=2, interlaced=True, seed=3, progress=False)
    for k in range(2):
        frame = read_image(tmp_path / "i" / f"f{k:06d}.png")
        assert frame.shape == (512, 512)
        even = read_image(tmp_path / "f" / f"f{k:06d}_even.png")
        odd = read_image(tmp_path / "f" / f"f{k:06d}_odd.png")
        assert (frame[0::2] == even).all() and (frame[1::2] == odd).all()
    # the camera moved between the fields: combing
    even = read_image(tmp_path / "f" / "f000001_even.png").astype(int)
    odd = read_image(tmp_path / "f" / "f000001_odd.png").astype(int)
    assert np.abs(even - odd).max() > 50


def test_render_cli_and_bad_input(tmp_path, capsys):
    assert main(["render", "helix", "--out", str(tmp_path / "o"), "--frames", "1",
                 "--set", "sensor.read_noise=0.0"]) == 0
    assert (tmp_path / "o" / "f000000_even.png").exists()
    assert main(["render", "nope", "--out", str(tmp_path / "o")]) == 2
    assert "unknown experiment 'nope'" in capsys.readouterr().err
    assert main(["render", "helix", "--out", str(tmp_path / "o"),
                 "--set", "sensor.read_noise=-1.0"]) == 2
    assert "sensor.read_noise" in capsys.readouterr().err
    assert main(["render", "helix", "--out", str(tmp_path / "o"),
                 "--set", "start.distance_m=3.5"]) == 2
    assert "joint limits" in capsys.readouterr().err
    assert main(["render", "helix", "--out", str(tmp_path / "o"),
                 "--set", "start.offset_m=[1.5, 0.0]"]) == 2
    assert "out of view" in capsys.readouterr().err
    assert main(["render", "helix", "--out", str(tmp_path / "o"), "--set", "bogus=1"]) == 2
    assert "unknown key 'bogus'" in capsys.readouterr().err
    assert main(["render", "helix", "--out", str(tmp_path / "o"), "--set", "x"]) == 2


@pytest.mark.parametrize("text, key", [
    ('[motion]\ntype = "helix"\nradius_m = -0.1\n', "motion.radius_m"),
    ('[motion]\ntype = "spiral"\n', "motion"),
    ('[motion]\ntype = "helix"\n[timing]\nlatency_s = -0.04\n', "timing.latency_s"),
    ('[motion]\ntype = "helix"\n[timing]\nfield = "both"\n', "timing.field"),
    ('[motion]\ntype = "constant"\nscrew = [0.0, 0.0]\n', "motion.screw"),
])
def test_bad_experiment_files(tmp_path, text, key, capsys):
    p = tmp_path / "e.toml"
    p.write_text(text)
    assert main(["render", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and key in err and err.count("\n") == 1
