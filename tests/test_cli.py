import subprocess
import sys

import numpy as np

from vsvision import __version__
from vsvision.cli import main
from vsvision.resources import resource


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vsvision", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_version():
    r = run("--version")
    assert r.returncode == 0 and __version__ in r.stdout


def test_extract_default_sample_and_score(tmp_path, capsys):
    out = tmp_path / "x.csv"
    assert main(["extract", "--out", str(out)]) == 0
    # the closing line says what was found: every field labelled, all 160 LED images ok
    assert f"40 images -> {out}: target in 40 of 40 image(s), points ok 160, missing 0" in \
        capsys.readouterr().out
    np.save(tmp_path / "b.npy", np.full((2, 256, 512), 10, np.uint8))
    assert main(["extract", str(tmp_path / "b.npy"), "-o", str(tmp_path / "b.csv")]) == 0
    assert "target in 0 of 2 image(s), points missing 16" in capsys.readouterr().out
    assert (tmp_path / "b.csv").is_file()                 # (-o: --out's short form)

    assert main(["score", str(out), str(resource("data", "sample") / "truth.csv"),
                 "--json", str(tmp_path / "s.json")]) == 0
    text = capsys.readouterr().out
    assert "label_errors  0" in text and (tmp_path / "s.json").exists()


def test_bad_input_is_one_line_exit_2(tmp_path):
    np.save(tmp_path / "s.npy", np.zeros((2, 100, 100), np.uint8))
    # the cube is not planar: images of another size than the camera's have no intrinsics
    r = run("extract", str(tmp_path / "s.npy"), "--target", str(resource("sim", "cube.toml")),
            "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "s.npy#0: target 'led_cube' is not planar" in r.stderr and "--camera" in r.stderr
    assert (tmp_path / "x.csv").read_text().startswith("frame,field,t_s,led_id")
    # without a target: unlabelled blobs, one line saying so, exit 0
    r = run("extract", str(tmp_path / "s.npy"), "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 0 and r.stderr.count("\n") == 1
    assert "100x100 images match neither the camera's field nor its frame" in r.stderr
    r = run("extract", str(tmp_path / "none"), "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "no such file" in r.stderr
    (tmp_path / "cam.toml").write_text("fx = 0.0\nfy = 1.0\nu0 = 1.0\nv0 = 1.0\n"
                                       "width = 512\nheight = 256\n")
    r = run("extract", "--camera", str(tmp_path / "cam.toml"), "--out", str(tmp_path / "y.csv"))
    assert r.returncode == 2 and "cam.toml" in r.stderr and "'fx'" in r.stderr


def test_bench_runs(capsys):
    assert main(["bench", "--repeat", "2"]) == 0
    out = capsys.readouterr().out
    assert "window tracking of 8 LEDs" in out and out.count(" us") == 6


def test_run_analytic(tmp_path):
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "r"),
            "--set", "timing.duration_s=1.0")
    assert r.returncode == 0, r.stderr
    assert "helix: completed" in r.stdout and (tmp_path / "r" / "metrics.json").exists()


def test_run_bad_set_is_one_line(tmp_path):
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path),
            "--set", "controller.gain_per_s=0.2")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "gain_per_s" in r.stderr
    r = run("run", "nosuch", "--out", str(tmp_path))
    assert r.returncode == 2 and "unknown experiment 'nosuch'" in r.stderr


def test_run_safe_stop_exit_3(tmp_path):
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path),
            "--set", "motion={type='constant', screw=[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]}")
    assert r.returncode == 3, r.stderr
    assert "safe stop" in r.stderr and (tmp_path / "log.npz").exists()


def test_study_resume_with_other_settings_needs_force(tmp_path):
    out = str(tmp_path / "s")
    r = run("study", "calibration", "--quick", "--out", out, "--workers", "1")
    assert r.returncode == 0, r.stderr
    r = run("study", "calibration", "--out", out, "--workers", "1")      # not --quick now
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "--force" in r.stderr and "Traceback" not in r.stderr


def test_a_diverging_run_is_reported_and_exits_3(tmp_path):
    """An 0.3 s latency with the paper's gain is past the stability limit: not 'completed'."""
    out = tmp_path / "d"
    r = run("run", "helix", "--renderer", "analytic", "--out", str(out),
            "--set", "timing.latency_s=0.3")
    assert r.returncode == 3 and "helix: diverged" in r.stdout
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "diverged" in err[0] and "oscillates" in err[0]
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["steps"] == 251        # ran to the end
    assert {"log.npz", "config.toml", "report.md"} <= {p.name for p in out.iterdir()}
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "e"),
            "--set", "timing.latency_s=0.3", "--set", "controller.stop_on_divergence=true")
    m = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert r.returncode == 3 and m["status"] == "diverged" and m["steps"] < 251


def test_render_writes_full_fidelity_fields_by_default(tmp_path):
    """The experiments' sensor.fast serves the loop; a rendered test set is the whole field."""
    import cv2

    for flag, name in (([], "full"), (["--fast"], "fast")):
        r = run("render", "helix", "--out", str(tmp_path / name), "--frames", "1",
                "--set", "sensor.read_noise=0.0", *flag)
        assert r.returncode == 0, r.stderr
    full = cv2.imread(str(tmp_path / "full" / "f000000_even.png"), cv2.IMREAD_UNCHANGED)
    fast = cv2.imread(str(tmp_path / "fast" / "f000000_even.png"), cv2.IMREAD_UNCHANGED)
    face = full > 20                                     # the grey cube face, LEDs included
    assert face.mean() > 0.1 and (fast > 20).mean() < 0.5 * face.mean()


def test_set_takes_bare_words_and_unset_removes_a_key(tmp_path):
    r = run("config", "helix", "--set", "controller.latency_compensation=aligned",
            "--unset", "controller.gain_per_sample", "--set", "controller.gain_per_s=5.0")
    assert r.returncode == 0, r.stderr
    import tomllib

    cfg = tomllib.loads(r.stdout)
    assert cfg["controller"]["latency_compensation"] == "aligned"
    assert cfg["controller"]["gain_per_s"] == 5.0 and "gain_per_sample" not in cfg["controller"]
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "u"), "-q",
            "--unset", "controller.gain_per_sample", "--set", "controller.gain_per_s=5.0",
            "--set", "timing.duration_s=1.0")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""       # -q: silent


def test_an_error_an_override_causes_names_the_override():
    r = run("config", "helix", "--set", "controller.gain_per_s=0.2")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert r.stderr.startswith("vsvision: error: --set controller.gain_per_s=0.2:")
    assert "helix.toml" not in r.stderr
    r = run("config", "helix", "--set", "timing.latency_s=-1")
    assert "--set timing.latency_s=-1" in r.stderr and "timing.latency_s" in r.stderr
    r = run("config", "helix", "--set", "timing.field=both sides")
    assert r.returncode == 2 and "quote strings" in r.stderr


def test_reproduce_prints_its_headline(tmp_path):
    r = run("reproduce", "--renderer", "analytic", "--out", str(tmp_path / "r"))
    assert r.returncode == 0, r.stderr
    assert "| paper | 5.510 | 7.200" in r.stdout and "| helix |" in r.stdout
    assert "Around the edge" in r.stdout and "✓" in r.stdout


def test_verbose_shows_labelled_progress_off_a_terminal(tmp_path):
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "v"), "-v",
            "--set", "timing.duration_s=1.0")
    assert r.returncode == 0 and "helix" in r.stderr and "26/26" in r.stderr
    r = run("run", "helix", "--renderer", "analytic", "--out", str(tmp_path / "w"),
            "--set", "timing.duration_s=1.0")
    assert r.returncode == 0 and r.stderr == ""                 # not a terminal: no bar


def test_help_is_plain_text():
    """No reST markup in any --help (double backquotes, roles)."""
    from vsvision.cli import build_parser

    parser = build_parser()
    texts = [parser.format_help()]
    sub = next(a for a in parser._actions if a.dest == "command")
    texts += [p.format_help() for p in sub.choices.values()]
    for text in texts:
        assert "``" not in text and ":class:" not in text and ":func:" not in text, text


def test_the_readmes_first_steps(tmp_path):
    """A new user's first steps, as the README gives them: every `vsvision` command of its
    shell blocks runs (paths under /tmp moved into a test folder; the install lines and the
    test command are CI's own), and exits 0."""
    import re
    import shlex
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", readme, flags=re.S):
        for line in block.splitlines():
            cmd = line.split("#", 1)[0].strip()
            for part in cmd.split("&&"):
                part = part.strip()
                if part.startswith("vsvision "):
                    commands.append(part.replace("/tmp/", f"{tmp_path}/"))
    assert any(c.startswith("vsvision reproduce") for c in commands)
    assert any(c.startswith("vsvision score") for c in commands)
    for cmd in commands:
        args = shlex.split(cmd)[1:]
        if args[0] == "reproduce":
            args += ["--renderer", "analytic", "--out", str(tmp_path / "results")]
        r = run(*args, cwd=tmp_path)
        assert r.returncode == 0, (cmd, r.stderr)
        assert "Traceback" not in r.stderr


def test_targets_on_the_command_line(tmp_path):
    plate = str(resource("sim", "targets/dot_plate.toml"))
    r = run("run", "helix", "--out", str(tmp_path / "r"), "--target", plate)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not an LED cube" in r.stderr
    np.save(tmp_path / "s.npy", np.zeros((2, 288, 384), np.uint8))
    r = run("extract", str(tmp_path / "s.npy"), "--target", plate, "--init", "1,2;3,4",
            "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "2 points given, target 'dot_plate' has 4" in r.stderr
    r = run("extract", str(tmp_path / "s.npy"), "--target", "none", "--out",
            str(tmp_path / "y.csv"))
    assert r.returncode == 0 and r.stderr == ""
    assert (tmp_path / "y.csv").read_text().startswith(
        "frame,field,t_s,led_id,track_id,u_px,v_px")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\n[[points]]\nid = 0\nxyz_m = [0.0, 0.0, 0.0]\n'
                   'normals = [[0.0, 0.0, -1.0]]\n')
    r = run("extract", str(tmp_path / "s.npy"), "--target", str(bad), "--out",
            str(tmp_path / "z.csv"))
    assert r.returncode == 2 and "bad.toml" in r.stderr and "at least 4 points" in r.stderr
