"""The named studies (quick versions) and ``vsvision study``."""

import subprocess
import sys

import numpy as np

from vsvision.studies.named import STUDIES, run_named, unstable
from vsvision.studies.runner import read_results

SIX = ("vx_mae", "vy_mae", "vz_mae", "wx_mae", "wy_mae", "wz_mae", "image_rms_px")


def test_anisotropy_quick(tmp_path):
    summary = run_named("anisotropy", tmp_path, quick=True, workers=2, progress=False)
    rows = read_results(tmp_path / "results.csv")
    assert {"sigma_u_px", "sigma_v_px", "focal_ratio", "seed", *SIX} <= set(rows[0])
    text = summary.read_text()
    assert "prediction" in text and (tmp_path / "anisotropy_noise.png").stat().st_size > 1000
    by = {(r["group"], r["sigma_u_px"], r["sigma_v_px"]): r for r in rows}
    u_only, v_only = by[("noise", 0.1, 0.0)], by[("noise", 0.0, 0.1)]
    # which noise drives which component: v noise drives vx, u noise drives vy
    assert v_only["vx_mae"] > 3 * u_only["vx_mae"] and u_only["vy_mae"] > 3 * v_only["vy_mae"]


def test_anisotropy_sweeps_what_acts_on_the_rendered_plant(tmp_path):
    """The swept noise acts on the rendered plant too (it is added after the pipeline): the
    σu-only and σv-only rows differ as on the analytic plant, and the summary names the plant
    the rows ran on."""
    run_named("anisotropy", tmp_path, quick=True, renderer="pybullet", progress=False)
    rows = read_results(tmp_path / "results.csv")
    assert {r["renderer"] for r in rows} == {"pybullet"}
    by = {(r["group"], r["sigma_u_px"], r["sigma_v_px"]): r for r in rows}
    u_only, v_only = by[("noise", 0.1, 0.0)], by[("noise", 0.0, 0.1)]
    assert v_only["vx_mae"] > 3 * u_only["vx_mae"] and u_only["vy_mae"] > 3 * v_only["vy_mae"]
    text = (tmp_path / "summary.md").read_text()
    assert "rendered plant" in text and "analytic plant" not in text
    assert "u noise drives **vy** and v noise drives **vx**" in text


def test_anisotropy_reading_follows_the_rows():
    """Each sentence is decided by the numbers: reversed numbers, reversed reading."""
    from vsvision.studies.anisotropy import anisotropy_findings

    def key(su, sv, group="noise", ratio=1.5):
        return (group, su, sv, ratio, "field", "25x15", "0.2/sample")

    z = np.zeros(6)
    direct = [(key(0.0, 0.0), [1, 1, 0, 0, 0, 0], z),
              (key(0.1, 0.0), [9, 2, 0, 0, 0, 0], z), (key(0.0, 0.1), [2, 9, 0, 0, 0, 0], z),
              (key(0.1, 0.1), [5, 9, 0, 0, 0, 0], z)]
    text = "\n".join(anisotropy_findings(direct))
    assert "u noise drives vx and v noise drives vy" in text and "drives **vx**" not in text
    assert "**larger Vy** error, as the paper reports" in text
    flat = [(key(0.1, 0.0), [3, 3, 0, 0, 0, 0], z), (key(0.0, 0.1), [3, 3, 0, 0, 0, 0], z)]
    assert "no clear axis pattern" in "\n".join(anisotropy_findings(flat))
    assert "lack" in anisotropy_findings(direct[:2])[0]


def test_latency_quick(tmp_path):
    run_named("latency", tmp_path, quick=True, workers=2, progress=False)
    rows = read_results(tmp_path / "results.csv")
    comp = {(r["latency_s"], r["compensation"]): r for r in rows if r["kind"] == "compensation"}
    assert comp[(0.08, "none")]["lag_mm"] < -4.0 < comp[(0.08, "aligned")]["lag_mm"]
    stab = {(r["latency_s"], r["gain_per_sample"]): r for r in rows if r["kind"] == "stability"}
    assert not unstable(stab[(0.08, 0.5)]) and unstable(stab[(0.08, 0.9)])
    assert "predicted limit" in (tmp_path / "summary.md").read_text()


def test_calibration_quick_and_cli(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vsvision", "study", "calibration", "--quick",
                        "--out", str(tmp_path), "--workers", "2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = {(x["parameter"], x["error"]): x for x in read_results(tmp_path / "results.csv")}
    assert not unstable(rows[("none", 0)]) and unstable(rows[("depth_pct", 250)])
    assert rows[("fx_pct", 5)]["position_rms_mm"] > rows[("none", 0)]["position_rms_mm"]
    assert (tmp_path / "calibration_errors.png").exists()
    r = subprocess.run([sys.executable, "-m", "vsvision", "study", "calibration", "--quick",
                        "--out", str(tmp_path), "--workers", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "--workers" in r.stderr


def test_all_named():
    assert set(STUDIES) == {"anisotropy", "latency", "calibration", "faults"}


def test_faults_quick(tmp_path):
    """The fault matrix: no crash, no lost log; tracking kept with 20 % dropout and two
    reflections per field (analytic plant)."""
    run_named("faults", tmp_path, quick=True, progress=False)
    rows = read_results(tmp_path / "results.csv")
    assert rows and not [r for r in rows if r["status"] in ("crashed", "error")]
    both = [r for r in rows if r["fault"] == "dropout+spurious"]
    assert both and all(r["status"] == "completed" for r in both)
    assert "fault matrix" in (tmp_path / "summary.md").read_text()


def _lat_rows(lag_none, kalman):
    rows = []
    for lat, lag, k in zip((0.04, 0.08), lag_none, kalman, strict=True):
        for comp, rms, lg in (("none", 1.0, lag), ("aligned", 0.03, 0.0), ("kalman", k, 0.0)):
            rows.append({"kind": "compensation", "latency_s": lat, "compensation": comp,
                         "image_rms_px": rms, "lag_mm": lg, "status": "completed"})
    return rows


def test_latency_reading_follows_the_rows():
    from vsvision.studies.common import group_rows
    from vsvision.studies.latency import latency_findings

    def text(rows):
        comp = group_rows(rows, ("latency_s", "compensation"))
        return "\n".join(latency_findings(comp, rows))

    good = text(_lat_rows((-2.7, -5.6), (0.2, 0.5)))
    assert "runs **ahead**" in good and "degrades as the latency grows" in good
    bad = text(_lat_rows((2.7, -5.6), (0.5, 0.2)))
    assert "do not show the camera running ahead" in bad and "does not degrade" in bad


def test_calibration_reading_follows_the_rows():
    from vsvision.studies.calibration import calibration_findings

    def row(par, err, pos, status="completed"):
        return {"parameter": par, "error": err, "position_rms_mm": pos, "status": status,
                "growth": 1.0, "saturated_steps": 0}

    rows = [row("none", 0, 0.1), row("fx_pct", 5, 1.9), row("fx_pct", 10, 3.6),
            row("depth_pct", 100, 8.0), row("depth_pct", 250, 16.0, "diverged")]
    text = "\n".join(calibration_findings(rows))
    assert "0.35 mm per % of fx" in text and "the prediction falls between them" in text
    rows[-2] = row("depth_pct", 100, 8.0, "diverged")          # unstable earlier than predicted
    text = "\n".join(calibration_findings(rows))
    assert "the prediction does not fall between them" in text
