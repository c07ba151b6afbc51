"""The fault study: each fault at a few levels, the runs completed, stopped or crashed."""

from __future__ import annotations

from pathlib import Path

from ..paper import fmt
from .common import (
    group_rows,
    mean_of,
    plant_words,
    seeds_for,
)
from .runner import RunSpec

FAULT_LEVELS = {
    "none": [None],
    "dropout": [0.05, 0.1, 0.2, 0.3],
    "spurious": [1.0, 2.0, 4.0],
    "dropout+spurious": [(0.2, 2.0)],
    "drop_frames": [0.1, 0.2, 0.4],
    "jitter_s": [0.02, 0.04, 0.08],
    "occlusion": [1.0, 3.0],
    "freeze": [0.2, 0.5],
    "noise_burst": [5.0, 20.0],
}


def _fault_overrides(fault: str, level) -> dict:
    if fault == "none":
        return {}
    if fault == "dropout+spurious":
        return {"faults.dropout": level[0], "faults.spurious": level[1]}
    if fault == "occlusion":
        return {"faults.occlusion": [[0, 2.0, 2.0 + level]]}
    if fault == "freeze":
        return {"faults.freeze": [3.0, 3.0 + level]}
    if fault == "noise_burst":
        return {"faults.noise_burst": [2.0, 4.0, level]}
    return {f"faults.{fault}": level}


def faults_specs(out: Path, quick: bool, renderer: str) -> list[RunSpec]:
    """The fault matrix: each fault at a few levels, on the helix, several seeds."""
    specs = []
    base = {"timing.duration_s": 4.0 if quick else 10.0}
    for fault, levels in FAULT_LEVELS.items():
        for level in (levels[:1] if quick else levels):
            for seed in seeds_for(quick, 3):
                lv = "+".join(map(str, level)) if isinstance(level, tuple) else str(level)
                specs.append(RunSpec(f"{fault}-{lv}-s{seed}", "helix",
                                     {**base, **_fault_overrides(fault, level)}, seed, renderer,
                                     {"fault": fault, "renderer": renderer, "level": lv}))
    return specs


def faults_summary(rows: list[dict], out: Path, quick: bool) -> str:
    lines = ["# Study: faults — the fault matrix", "",
             f"Helix (the paper's settings), {plant_words(rows)}, each fault at a few levels, "
             "3 seeds: how many runs "
             "completed, stopped safely (exit 3, velocity ramped to zero, log kept) or crashed; "
             "the image error and velocity error of the completed ones.", "",
             "| fault | level | completed | safe-stopped | diverged | crashed/error | "
             "image RMS (px) | vx | vy (mm/s) | position max (mm) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for (fault, level), rs in group_rows(rows, ("fault", "level")).items():
        done = [r for r in rs if r["status"] == "completed"]
        stop = sum(r["status"] == "stopped" for r in rs)
        div = sum(r["status"] == "diverged" for r in rs)
        crash = sum(r["status"] in ("crashed", "error") for r in rs)
        lines.append(f"| {fault} | {level} | {len(done)} | {stop} | {div} | {crash} | "
                     f"{fmt(mean_of(done, 'image_rms_px'), 3)} | {fmt(mean_of(done, 'vx_mae'))} | "
                     f"{fmt(mean_of(done, 'vy_mae'))} | {fmt(mean_of(done, 'position_max_mm'))} |")
    crashed = [r for r in rows if r["status"] in ("crashed", "error")]
    lines += ["", f"Crashed or failed runs: {len(crashed)}."
              + "".join(f"\n- `{r['id']}`: {r.get('stop_reason', '')}" for r in crashed), ""]
    return "\n".join(lines) + "\n"


__all__ = ["FAULT_LEVELS", "faults_specs", "faults_summary"]
