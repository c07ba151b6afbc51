"""The public API: a servo loop of one's own with vs.Controller, and the README's code."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vsvision as vs

README = Path(__file__).resolve().parent.parent / "README.md"


@pytest.mark.parametrize("overrides", [{"timing.latency_s": 0.0},
                                       {"timing.latency_s": 0.0,
                                        "controller.latency_compensation": "aligned"}])
def test_a_hand_written_loop_gives_the_loops_commands(overrides):
    """vs.Controller stepped by hand on the analytic plant gives run_loop's commands."""
    from vsvision.servo.plants import run_on_plant

    setup = vs.load_setup("cube_edge", overrides)
    log, _ = run_on_plant(setup, "analytic", 3)
    ctrl = vs.Controller(setup)
    robot = vs.make_plant(setup, "analytic", np.random.default_rng(3))
    robot.reset(ctrl.world_from_cam0)
    ctrl.start(robot.measure("even"))
    screws = []
    for t in ctrl.t_s:
        pose = robot.world_from_cam
        screw, rec = ctrl.step(t, robot.measure("even"), t, pose)
        assert rec.k == len(screws) and rec.s_ref.shape == (8, 2)
        screws.append(robot.step(screw, ctrl.dt_s).scale * screw)
    np.testing.assert_allclose(np.array(screws), log.T, rtol=1e-12, atol=1e-15)
    assert ctrl.metrics()["image_rms_px"] == pytest.approx(vs.run_metrics(log)["image_rms_px"])


def test_controller_misuse_is_one_clear_error():
    ctrl = vs.Controller("helix")
    with pytest.raises(vs.ConfigError, match="start"):
        ctrl.step(0.0, np.zeros((8, 2)), 0.0)
    with pytest.raises(vs.ConfigError, match="needs the field seen at rest"):
        ctrl.start()
    ctrl.start(_at_rest(ctrl))
    with pytest.raises(vs.ConfigError, match="next step is at 0"):
        ctrl.step(0.08, np.zeros((8, 2)), 0.0)
    with pytest.raises(vs.ConfigError, match="shape"):
        ctrl.step(0.0, np.zeros((4, 2)), 0.0)
    with pytest.raises(vs.ConfigError, match="truth"):
        vs.Controller("helix", {"controller.depth": "truth"})


def _at_rest(ctrl):
    robot = vs.make_plant(ctrl.setup, "analytic", np.random.default_rng(0))
    robot.reset(ctrl.world_from_cam0)
    return robot.measure("even")


def test_a_safe_stop_raises_safestop():
    ctrl = vs.Controller("helix", {"timing.latency_s": 0.0})
    ctrl.start(_at_rest(ctrl))
    with pytest.raises(vs.SafeStop):
        for t in ctrl.t_s:                      # every LED lost: feed-forward, then a stop
            ctrl.step(t, np.full((8, 2), np.nan), t)


def test_the_api_is_lazy_and_complete():
    code = ("import sys, vsvision as vs; print(sorted(m for m in ('cv2', 'pybullet', "
            "'matplotlib', 'numba', 'scipy', 'pydantic') if m in sys.modules)); "
            "[getattr(vs, n) for n in vs.__all__]; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.split("\n")[:2] == ["[]", "ok"], out.stderr
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        vs.nope  # noqa: B018


def test_the_readmes_python_blocks_run(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks
    for code in blocks:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert "image RMS" in r.stdout
