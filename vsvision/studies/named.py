"""The named studies: ``anisotropy``, ``latency``, ``calibration``, ``faults``.

Each builds its run specs (``quick``: a small version for tests and CI), then summarises the
rows into ``summary.md`` beside ``results.csv``, with PNG plots; every finding a summary states
is computed from the rows. Runs use the analytic plant by default (the rendered one with
``renderer = "pybullet"``).
"""

from __future__ import annotations

from pathlib import Path

from ..io import write_text_atomic
from .anisotropy import anisotropy_specs, anisotropy_summary
from .calibration import calibration_specs, calibration_summary
from .common import PLOT_FORMAT, Study, unstable
from .faults import faults_specs, faults_summary
from .latency import latency_specs, latency_summary

STUDIES = {
    "anisotropy": Study("anisotropy", anisotropy_specs, anisotropy_summary),
    "latency": Study("latency", latency_specs, latency_summary),
    "calibration": Study("calibration", calibration_specs, calibration_summary),
    "faults": Study("faults", faults_specs, faults_summary),
}


def run_named(name: str, out_dir: str | Path, quick: bool = False, executor: str = "batch",
              workers: int | None = None, dask_address: str | None = None,
              renderer: str = "analytic", progress=True, force: bool = False,
              figure_format: str = "png", dask_timeout_s: float = 30.0) -> Path:
    """Run study ``name`` into ``out_dir``; returns the summary's path. ``force``: rerun the
    rows of ``results.csv`` made with other settings instead of refusing them."""
    from ..errors import ConfigError
    from .runner import run_study

    if name not in STUDIES:
        raise ConfigError(f"unknown study {name!r} (choose {', '.join(STUDIES)})")
    study = STUDIES[name]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = study.specs(out, quick, renderer)
    rows = run_study(specs, out, executor, workers, dask_address, progress, force=force,
                     dask_timeout_s=dask_timeout_s)
    path = out / "summary.md"
    token = PLOT_FORMAT.set(figure_format)
    try:
        write_text_atomic(path, study.summarize(rows, out, quick))
    finally:
        PLOT_FORMAT.reset(token)
    return path


__all__ = ["STUDIES", "Study", "run_named", "unstable"]
