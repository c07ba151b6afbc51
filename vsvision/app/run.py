"""``vsvision run``: one closed-loop experiment and everything it writes.

Output in the run's folder: ``log.npz`` (see :class:`~vsvision.servo.log.RunLog`; the
keys ``t, s, s_ref, T, T_ref, pose, pose_ref, weights, cond`` plus ``s_meas, t_meas,
s_true, scale``), ``config.toml`` (every setting used, with the package version, renderer and
seed; it runs again as an experiment file), ``metrics.json``, the figures of
:data:`~vsvision.app.figures.FIGURES`, ``report.md``, and with ``video`` a video. Every
file is written atomically; a run that stops (safe stop, Ctrl-C) still writes them all, for the
steps done.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

from .._version import __version__
from ..files.experiment import ExperimentConfig, load_experiment
from ..io import save_npz_atomic, write_text_atomic, write_toml_atomic
from ..outdir import claim_folder, release_folder
from ..paper import PAPER_TABLE1, fmt
from ..servo.log import RunLog
from ..servo.metrics import RunMetrics, run_metrics
from ..servo.plan import make_plan
from ..servo.setup import build_setup
from .figures import FIGURES, FigureWorker, figure_data, figure_title, write_figures


@dataclass
class RunResult:
    """A finished run: its log, metrics, output folder and the files written."""

    log: RunLog
    metrics: RunMetrics
    out_dir: Path
    files: list[Path]
    cfg: ExperimentConfig


def finite_json(obj):
    """NaN/inf → None, recursively (strict JSON)."""
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def used_config(cfg: ExperimentConfig, renderer: str, seed: int, source: Path) -> dict:
    """The settings of a run as a TOML-ready mapping, with a ``[run]`` table."""
    data = cfg.model_dump(exclude_none=True, exclude={"run"})
    data["run"] = {"version": __version__, "renderer": renderer, "seed": int(seed),
                   "source": str(source)}
    if cfg.controller is not None:
        dt = cfg.timing.frame_period_s
        lam = cfg.controller.gain_1_s(dt)
        data["run"]["gain_per_s_used"] = lam
        data["run"]["gain_per_sample_used"] = lam * dt
    return data


def run_experiment(experiment: str, out_dir: str | Path, renderer: str = "pybullet",
                   seed: int = 0, overrides: dict | None = None, video: bool = False,
                   figures: bool = True, progress=True, label: str = "",
                   overwrite: bool = False, figure_format: str = "png") -> RunResult:
    """Load, run and write one experiment (see the module docstring).

    ``out_dir`` is the run's own: a rerun into it replaces its files and removes those it
    wrote before but not now; a folder holding other files is refused unless ``overwrite``
    (:mod:`vsvision.outdir`).

    Raises
    ------
    ConfigError
        The experiment file, a setting or an override is invalid, or ``out_dir`` is not this
        command's to write (nothing is written).
    """
    from ..errors import ConfigError
    from ..servo.plants import run_on_plant

    t_start = time.perf_counter()
    cfg, path = load_experiment(experiment, overrides)
    if cfg.controller is None:
        raise ConfigError(f"{path}: missing key 'controller' (a run needs the tracking law's "
                          f"settings, e.g. gain_per_sample)")
    if cfg.timing.field == "frame":
        raise ConfigError(f"{path}: key 'timing.field': a closed loop measures one field "
                          f"('even' or 'odd'), got 'frame'")
    setup = build_setup(cfg, path)
    # the plan needs the first field when the reference is anchored on it (run_loop builds it)
    plan = make_plan(setup) if cfg.controller.reference_anchor == "model" else None
    out = Path(out_dir)
    listed = claim_folder(out_dir, overwrite)
    worker = FigureWorker() if figures else None     # imports matplotlib during the loop
    try:
        log, _ = run_on_plant(setup, renderer, seed, plan, progress, keep_images=video,
                              label=label)
        files = write_outputs(setup, log, out, renderer, seed, video, figures, worker,
                              figure_format)
        release_folder(out, files, listed)
    finally:
        if worker is not None:
            worker.close()
    metrics = RunMetrics.from_dict(json.loads((out / "metrics.json").read_text()))
    metrics.extra["command_s"] = time.perf_counter() - t_start
    return RunResult(log, metrics, out, files, cfg)


def write_outputs(setup, log: RunLog, out: Path, renderer: str, seed: int, video: bool,
                  figures: bool = True, worker: FigureWorker | None = None,
                  figure_format: str = "png") -> list[Path]:
    """Write log, config, metrics, figures, report (and video) of a run into ``out``."""
    cfg = setup.cfg
    files = [out / "log.npz", out / "config.toml", out / "metrics.json"]
    save_npz_atomic(files[0], **log.arrays())
    write_toml_atomic(files[1], used_config(cfg, renderer, seed, setup.path))
    metrics = run_metrics(log)
    metrics.extra.update(renderer=renderer, seed=int(seed))
    write_text_atomic(files[2], json.dumps(finite_json(metrics.to_dict()), indent=2) + "\n")
    cam = setup.camera
    if figures and log.n > 1:
        data = figure_data(log, cfg.name, (cam.width, cam.height), setup)
        files += worker.draw(data, out, figure_format) if worker is not None else \
            write_figures(data, out, figure_format)
    if video and log.n:
        from .video import write_video

        files.append(write_video(log, out, (cam.width, cam.height),
                                 1.0 / cfg.timing.frame_period_s))
    files.append(out / "report.md")
    write_text_atomic(files[-1], run_report(cfg, metrics, renderer, seed,
                                            [f.name for f in files]))
    return files


def run_report(cfg: ExperimentConfig, m: RunMetrics, renderer: str, seed: int,
               files: list[str]) -> str:
    """``report.md`` of one run: settings, metrics against the paper's Table 1, figures."""
    c, tm = cfg.controller, cfg.timing
    dt = tm.frame_period_s
    lam = c.gain_1_s(dt)
    vm, sw = m.velocity_mae, m.feature_switches
    oe = m.orientation_error_deg or {}
    lines = [
        f"# {cfg.name}: {cfg.description}", "",
        f"Status: **{m.status}**" + (f" — {m.stop_reason}" if m.stop_reason else ""),
        f"({m.steps} steps, {fmt(m.sim_s)} s simulated in {fmt(m.wall_s)} s of "
        f"loop time; renderer `{renderer}`, seed {seed}, vsvision {__version__}).", "",
        "## Settings", "",
        f"- gain λ = {lam:.4g} /s = {lam * dt:.4g} per {dt * 1e3:.0f} ms sample; feed-forward "
        f"{'on' if c.feed_forward else 'off'}; L̂ at `{c.interaction_at}`, depth `{c.depth}`",
        f"- controller intrinsics `{c.intrinsics}`, true `{cfg.camera.intrinsics}`; field "
        f"`{tm.field}`, latency {tm.latency_s * 1e3:.0f} ms, compensation "
        f"`{c.latency_compensation}`",
        f"- saturation {c.max_linear_m_s} m/s, {c.max_angular_rad_s} rad/s; max condition "
        f"{c.max_condition:g}; motion `{cfg.motion.type}`, {tm.duration_s} s", "",
        "## Velocity error (mean absolute, as the paper's Table 1)", "",
        "| | vx (mm/s) | vy (mm/s) | vz (mm/s) | ωx (deg/s) | ωy (deg/s) | ωz (deg/s) |",
        "|---|---|---|---|---|---|---|",
        "| this run | " + " | ".join(fmt(vm[k], 3) for k in ("vx", "vy", "vz", "wx", "wy",
                                                             "wz")) + " |",
        "| paper (helix) | " + " | ".join(fmt(v, 3 if k == "wz" else 2)
                                          for k, v in PAPER_TABLE1.items()) + " |", "",
        "## Tracking", "",
        f"- image error the law saw (delayed measurement vs s*(t_k)): "
        f"{fmt(m.image_rms_px, 3)} px RMS; true image vs s*(t_k): "
        f"{fmt(m.image_rms_true_px, 3)} px RMS",
        f"- camera position error (time-aligned): RMS {fmt(m.position_rms_mm)} mm, max "
        f"{fmt(m.position_max_mm)} mm; along-track lag mean {fmt(m.lag_mean_mm)} mm "
        f"(negative: ahead of the reference)",
        f"- path deviation (to the nearest point of the desired path): RMS "
        f"{fmt(m.path_rms_mm)} mm, max {fmt(m.path_max_mm)} mm",
        f"- orientation error: RMS {fmt(oe.get('rms'), 3)}°, max {fmt(oe.get('max'), 3)}°",
        "- velocity error against the desired screw held over each step (what a sampled command "
        "can follow): " + ", ".join(f"{k} {fmt(m.velocity_mae_held.get(k), 3)}"
                                    for k in ("vx", "vy", "vz", "wx", "wy", "wz")),
        f"- feature-set switches: {sw['switch_steps']} steps with changing weights; largest "
        f"command change due to a weight change alone {fmt(sw['switch_max_dT'], 5)}, largest "
        f"step change of the feedback on steady stretches {fmt(sw['steady_max_dT'], 5)} "
        f"(m/s, rad/s; norm of the 6-vector)",
        f"- depths in L̂ (`{c.depth}`): {fmt(m.depth_error_pct, 3)} % RMS from the truth",
        f"- saturated steps: {m['saturated_steps']}; largest condition of L̂: "
        f"{fmt(m['max_condition'], 1)}", "",
        "## Files", "",
        *[f"- `{name}`" + (f": {figure_title(Path(name).stem, cfg.name)}"
                           if Path(name).stem in FIGURES else "") for name in files],
        "",
    ]
    figs = [f for f in files if Path(f).stem in FIGURES]
    lines += [f"![{figure_title(Path(f).stem, cfg.name)}]({f})" for f in figs]
    return "\n".join(lines) + "\n"


__all__ = ["RunResult", "run_experiment", "run_report", "used_config", "write_outputs"]
