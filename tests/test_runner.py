"""The study runner: executors give identical rows, results.csv resumes, Dask works."""

import numpy as np
import pytest

from vsvision.errors import ConfigError
from vsvision.studies.runner import RunSpec, read_results, run_one, run_study


def _specs(n=3):
    return [RunSpec(f"r{i}", "helix", {"timing.duration_s": 1.0,
                                       "analytic.noise_px": [0.05 * (i + 1), 0.05]}, i,
                    "analytic", {"sigma_u_px": 0.05 * (i + 1)}) for i in range(n)]


def test_serial_and_processes_agree(tmp_path):
    a = run_study(_specs(), tmp_path / "a", "serial", progress=False)
    b = run_study(_specs(), tmp_path / "b", "processes", workers=2, progress=False)
    cols = ("vx_mae", "vy_mae", "image_rms_px")
    assert [[r[c] for c in cols] for r in a] == [[r[c] for c in cols] for r in b]
    rows = read_results(tmp_path / "a" / "results.csv")
    assert [r["id"] for r in rows] == ["r0", "r1", "r2"] and rows[0]["sigma_u_px"] == 0.05
    assert rows[2]["seed"] == 2 and rows[0]["status"] == "completed"


def test_resume_runs_only_what_is_missing(tmp_path, monkeypatch):
    specs = _specs(3)
    run_study(specs[:2], tmp_path, "serial", progress=False)
    import vsvision.studies.runner as runner

    seen = []
    real = runner.run_one
    monkeypatch.setattr(runner, "run_one", lambda s: seen.append(s.id) or real(s))
    rows = run_study(specs, tmp_path, "serial", progress=False)
    assert seen == ["r2"] and len(rows) == 3


def test_resume_refuses_rows_made_with_other_settings(tmp_path):
    """A resume matches runs by their settings, not their id alone: another renderer, a
    changed setting or a changed file named by a setting is refused, unless forced."""
    specs = _specs(2)
    first = run_study(specs, tmp_path, "serial", progress=False)
    assert all(len(r["fingerprint"]) == 16 for r in first)
    again = run_study(specs, tmp_path, "serial", progress=False)          # same: reused
    assert [(r["fingerprint"], r["wall_s"]) for r in again] == \
        [(r["fingerprint"], pytest.approx(r["wall_s"], rel=1e-5)) for r in first]
    changed = [RunSpec(s.id, s.experiment, {**s.overrides, "timing.duration_s": 2.0}, s.seed,
                       s.renderer, s.params) for s in specs]
    with pytest.raises(ConfigError, match="other settings.*--force"):
        run_study(changed, tmp_path, "serial", progress=False)
    other = [RunSpec(s.id, s.experiment, s.overrides, s.seed, "pybullet", s.params)
             for s in specs]
    with pytest.raises(ConfigError, match="other settings"):
        run_study(other, tmp_path, "serial", progress=False)
    with pytest.raises(ConfigError, match="does not have"):       # rows of other runs
        run_study(specs[:1], tmp_path, "serial", progress=False)
    rows = run_study(changed, tmp_path, "serial", progress=False, force=True)
    assert [r["vx_mae"] for r in rows] != [r["vx_mae"] for r in first]
    assert [r["fingerprint"] for r in run_study(changed, tmp_path, "serial", progress=False)] \
        == [r["fingerprint"] for r in rows]


def test_a_changed_file_changes_the_fingerprint(tmp_path):
    from vsvision.files.camera import default_camera, save_camera
    from vsvision.studies.runner import fingerprint

    cam = tmp_path / "cam.toml"
    save_camera(default_camera(), cam)
    spec = RunSpec("c", "helix", {"controller.intrinsics": str(cam)}, 0)
    a = fingerprint(spec)
    moved = tmp_path / "sub" / "cam.toml"
    moved.parent.mkdir()
    moved.write_bytes(cam.read_bytes())
    assert fingerprint(RunSpec("c", "helix", {"controller.intrinsics": str(moved)}, 0)) == a
    save_camera(default_camera().perturbed(dfx_rel=0.01), cam)
    assert fingerprint(spec) != a
    assert fingerprint(RunSpec("c", "helix", {"bogus": 1}, 0)) != a     # an error row's


def test_interrupted_study_keeps_finished_runs(tmp_path, monkeypatch):
    import vsvision.studies.runner as runner

    real = runner.run_one

    def flaky(s):
        if s.id == "r1":
            raise KeyboardInterrupt
        return real(s)

    monkeypatch.setattr(runner, "run_one", flaky)
    with pytest.raises(KeyboardInterrupt):
        run_study(_specs(3), tmp_path, "serial", progress=False)
    assert [r["id"] for r in read_results(tmp_path / "results.csv")] == ["r0"]


def test_dask_executor_matches(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        rows = run_study(_specs(), tmp_path / "d", "dask", dask_address=cluster.scheduler_address,
                         progress=False)
    ref = [run_one(s) for s in _specs()]
    np.testing.assert_allclose([r["vx_mae"] for r in rows], [r["vx_mae"] for r in ref])


def test_bad_executor_settings(tmp_path):
    with pytest.raises(ConfigError, match="unknown executor"):
        run_study(_specs(1), tmp_path, "threads", progress=False)
    with pytest.raises(ConfigError, match="--dask ADDRESS"):
        run_study(_specs(1), tmp_path, "dask", progress=False)
    with pytest.raises(ConfigError, match="no dask scheduler answered within 2 s"):
        run_study(_specs(1), tmp_path / "x", "dask", dask_address="tcp://127.0.0.1:9",
                  progress=False, dask_timeout_s=2.0)
    with pytest.raises(ConfigError, match="unique"):
        run_study(_specs(1) * 2, tmp_path, "serial", progress=False)
