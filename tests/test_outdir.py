"""Output folders a command owns: reruns replace, stale files go, foreign files are refused."""

import subprocess
import sys

import pytest

from vsvision.errors import ConfigError
from vsvision.outdir import MANIFEST, claim_folder, release_folder


def test_a_rerun_removes_what_it_no_longer_writes(tmp_path):
    listed = claim_folder(tmp_path / "o")
    for name in ("a.txt", "video.mp4"):
        (tmp_path / "o" / name).write_text("x")
    (tmp_path / "o" / "sub").mkdir()
    (tmp_path / "o" / "sub" / "f").write_text("x")
    release_folder(tmp_path / "o", ["a.txt", "video.mp4", "sub"], listed)
    listed = claim_folder(tmp_path / "o")
    assert listed == {"a.txt", "video.mp4", "sub"}
    release_folder(tmp_path / "o", [tmp_path / "o" / "a.txt"], listed)
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted([MANIFEST, "a.txt"])


def test_a_folder_of_other_files_is_refused_unless_overwrite(tmp_path):
    (tmp_path / "mine.txt").write_text("precious")
    with pytest.raises(ConfigError, match=r"mine\.txt.*--overwrite"):
        claim_folder(tmp_path)
    assert claim_folder(tmp_path, overwrite=True) == set()
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="not a folder"):
        claim_folder(tmp_path / "f")


def test_run_into_its_own_folder_again(tmp_path):
    out = tmp_path / "r"

    def run(*extra):
        return subprocess.run([sys.executable, "-m", "vsvision", "run", "helix", "--renderer",
                               "analytic", "--out", str(out), "-q",
                               "--set", "timing.duration_s=0.4", *extra],
                              capture_output=True, text=True)

    assert run("--video").returncode == 0
    assert any(p.stem == "video" for p in out.iterdir())
    assert run().returncode == 0                                  # no video this time
    assert not any(p.stem == "video" for p in out.iterdir())      # the stale one is gone
    (out / "notes.txt").write_text("mine")
    r = run()
    assert r.returncode == 2 and "notes.txt" in r.stderr and "--overwrite" in r.stderr
    assert run("--overwrite").returncode == 0 and (out / "notes.txt").exists()
