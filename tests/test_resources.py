import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from vsvision.errors import ConfigError
from vsvision.resources import resource, resource_dir

REPO = Path(__file__).resolve().parent.parent


def test_embedded_defaults_found():
    assert resource("calibration", "camera.toml").is_file()
    assert resource("sim", "cube.toml").is_file()
    assert resource_dir("data").is_dir()
    with pytest.raises(ConfigError, match="nope.toml"):
        resource("calibration", "nope.toml")


@pytest.mark.slow
def test_wheel_carries_the_defaults_and_runs_from_anywhere(tmp_path):
    """Build the wheel, unpack it away from the repository, and run a command that needs
    calibration/camera.toml and the sample data from another working directory."""
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-q", "-w", str(tmp_path / "dist"), str(REPO)], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    wheel = next((tmp_path / "dist").glob("vsvision-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        z.extractall(tmp_path / "site")
    assert "vsvision/_data/calibration/camera.toml" in names
    assert "vsvision/_data/sim/cube.toml" in names
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import vsvision, vsvision.cli;"
            "assert vsvision.__file__.startswith(sys.argv[1]), vsvision.__file__;"
            "sys.exit(vsvision.cli.main(['extract', '--out', 'x.csv']))")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "site")], cwd=work,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (work / "x.csv").read_text().count("\n") > 100
