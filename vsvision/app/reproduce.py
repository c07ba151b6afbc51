"""``vsvision reproduce``: the paper's two experiments, their figures, and tables side by side
with its Table 1 and its ±1 cm claim, plus the variants that explain the differences.

Each run lands in its own folder of ``out`` (as ``vsvision run`` writes it); ``README.md`` in
``out`` ties them together.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..io import write_text_atomic
from ..outdir import claim_folder, release_folder
from ..paper import PAPER_DESIRED, PAPER_EDGE_PATH_MM, PAPER_TABLE1, PAPER_VY_VX, fmt

#: The paper's Table 1 (helix): mean absolute velocity errors, mm/s and deg/s.


@dataclass(frozen=True)
class Variant:
    """One run of the reproduction: folder ``name``, ``experiment``, ``overrides``, why."""

    name: str
    experiment: str
    overrides: dict
    why: str
    figures: bool = False


VARIANTS = (
    Variant("helix", "helix", {},
            "the paper's helix: λ = 0.2 read per sample, coarse calibration, no latency "
            "compensation", True),
    Variant("helix_gain_per_s", "helix", {"controller.gain_per_sample": None,
                                          "controller.gain_per_s": 0.2},
            "the same with λ = 0.2 read per second (the paper's unit is ambiguous)", True),
    Variant("helix_no_feed_forward", "helix", {"controller.feed_forward": False},
            "feed-forward off: the reference's motion must be produced by the error alone"),
    Variant("helix_aligned", "helix", {"controller.latency_compensation": "aligned"},
            "latency compensated (measurement compared with s* at its exposure time)"),
    Variant("helix_aligned_no_feed_forward", "helix",
            {"controller.latency_compensation": "aligned", "controller.feed_forward": False},
            "latency compensated, feed-forward off"),
    Variant("helix_first_field_aligned", "helix",
            {"controller.reference_anchor": "first_field",
             "controller.latency_compensation": "aligned"},
            "latency compensated, s* from the first field back-projected (not an image map)"),
    Variant("helix_model_anchor", "helix", {"controller.reference_anchor": "model"},
            "s* from the cube model at the nominal pose, not mapped onto the field seen"),
    Variant("cube_edge", "cube_edge", {},
            "the paper's path around the edge: λ = 0.1 per sample, coarse calibration", True),
    Variant("cube_edge_gain_per_s", "cube_edge", {"controller.gain_per_sample": None,
                                                  "controller.gain_per_s": 0.1},
            "the same with λ = 0.1 read per second", True),
    Variant("cube_edge_first_field", "cube_edge", {"controller.reference_anchor": "first_field"},
            "s* from the first field back-projected at the model depths (not an image map)"),
    Variant("cube_edge_model_anchor", "cube_edge", {"controller.reference_anchor": "model"},
            "s* from the cube model at the nominal pose"),
    Variant("cube_edge_perfect", "cube_edge", {"controller.intrinsics": "camera.toml"},
            "perfect calibration"),
    Variant("cube_edge_perfect_aligned", "cube_edge",
            {"controller.intrinsics": "camera.toml",
             "controller.latency_compensation": "aligned"},
            "perfect calibration and latency compensation"),
    Variant("cube_edge_0.2m_s", "cube_edge", {"robot.max_prismatic_m_s": 0.2,
                                              "controller.max_linear_m_s": 0.2},
            "the robot limited to 0.2 m/s per axis (ViSP's default): π/5 rad/s at 67.5 cm "
            "needs 0.42 m/s"),
)


def headline(report: Path) -> str:
    """The reproduction's headline, from its ``README.md``: Table 1 beside the paper's (the
    desired, the paper's and the ``helix`` run's rows) and the verdict on the ±1 cm claim (the
    ``cube_edge`` run's row)."""
    out: list[str] = []
    section, table_done = "", False
    for line in Path(report).read_text().splitlines():
        if line.startswith("## "):
            section, table_done = line, False
        elif section.startswith("## Helix: Table 1") and not table_done:
            if not line.startswith("|"):
                table_done = bool(out)
                continue
            first = line.strip("|").split("|")[0].strip()
            if first in ("", "---", "desired (max)", "paper", "[`helix`](helix/report.md)"):
                out.append(line.replace("[`helix`](helix/report.md)", "helix"))
        elif section.startswith("## Around the edge") and line.startswith("| `cube_edge` |"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            dev, mark = cells[2].rsplit(" ", 1)
            out += ["", f"Around the edge (paper: within ±{PAPER_EDGE_PATH_MM / 10:.0f} cm of the "
                        f"desired path): path deviation RMS / max {dev} mm {mark}"]
    return "\n".join(out)


def reproduce(out_dir: str | Path = "results", renderer: str = "pybullet", seed: int = 0,
              progress=True, variants: tuple[Variant, ...] = VARIANTS,
              overwrite: bool = False, figure_format: str = "png", fit: bool = False) -> Path:
    """Run every variant into ``out_dir`` and write ``out_dir/README.md``; returns its path.
    ``fit``: also fit the paper's open choices to Table 1 (:mod:`vsvision.app.fit`, in
    ``out_dir/fit``) and run the best fit on ``renderer`` (``out_dir/helix_fit``)."""
    from .run import run_experiment

    out = Path(out_dir)
    listed = claim_folder(out_dir, overwrite)
    results = {}
    for i, v in enumerate(variants):
        res = run_experiment(v.experiment, out / v.name, renderer, seed, dict(v.overrides),
                             figures=v.figures, progress=progress,
                             label=f"{v.name} {i + 1}/{len(variants)}", overwrite=overwrite,
                             figure_format=figure_format)
        results[v.name] = res
    extra: list[str] = []
    written = ["README.md", "summary.json", *(v.name for v in variants)]
    if fit:
        from .fit import FIT_KEYS, fit_report, fit_table1

        f = fit_table1(out / "fit", progress=progress)
        best = run_experiment("helix", out / "helix_fit", renderer, seed, f.overrides(),
                              figures=False, progress=progress, label="helix_fit",
                              overwrite=overwrite)
        results["helix_fit"] = best
        head = results.get("helix")
        extra = fit_report(f, {k: best.metrics.velocity_mae[k] for k in FIT_KEYS},
                           {k: head.metrics.velocity_mae[k] for k in FIT_KEYS}
                           if head is not None else None)
        written += ["fit", "helix_fit"]
    path = out / "README.md"
    write_text_atomic(path, reproduction_report(results, variants, renderer, seed, extra))
    from .run import finite_json

    summary = {name: finite_json(r.metrics.to_dict()) for name, r in results.items()}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, default=str) + "\n")
    release_folder(out, written, listed)
    return path


def reproduction_report(results: dict, variants: tuple[Variant, ...], renderer: str,
                        seed: int, extra: list[str] | None = None) -> str:
    """The reproduction's README.md (``extra``: sections put before the list of runs)."""
    from .._version import __version__

    lines = [
        "# Reproduction of Berry, Martinet & Gallice, *Visual feedback in camera motion "
        "generation*", "",
        f"vsvision {__version__}, renderer `{renderer}`, seed {seed}. Every run's folder holds "
        "its `log.npz`, `config.toml` (every setting used), `metrics.json` and `report.md`; the "
        "four main runs also their figures (the helix's are the paper's Fig. 4 and 5, the "
        "edge's Fig. 7 and 8).", "",
        "## Settings used, and why", "",
        "- 25 Hz loop, the even field of 512×256 px, 80 ms vision latency (two samples), the "
        "coarse calibration (fx +3 %, fy −2 %, u0 +5 px, v0 −3 px) for the "
        "controller, as in the paper (\"a coarsely calibrated vision system has been used for "
        "all the experimentations\").",
        "- λ has no unit in the paper: the main runs read it per sample (0.2 and 0.1 per 40 ms "
        "step = 5 /s and 2.5 /s), the `_gain_per_s` runs per second.",
        "- L̂ is taken along s*(t) with the reference's depths (the paper's choice); the "
        "feed-forward is the image rate of the constant screw that reaches the next desired "
        "pose in one step (exact for a command held over the step).",
        "- s*(t) is the cube model's image mapped by the per-axis affine that takes it onto "
        "the field seen at rest (`reference_anchor = image_affine`): a calibration error is "
        "exactly such a map, so the reference is what this camera sees along the desired "
        "path. The raw model image can never be matched by a mis-calibrated camera; its "
        "residual drives the camera along the weakly observed vx/ωy and vy/ωx directions "
        "(see the `_model_anchor` and `_first_field` variants).",
        "- The path around the edge needs 0.42 m/s (π/5 rad/s at 67.5 cm): the experiment "
        "raises the robot's 0.2 m/s limit to 0.5 m/s (see `cube_edge_0.2m_s`).", "",
    ]
    if "helix" in results:
        lines += ["## Helix: Table 1 (mean absolute velocity error)", "",
                  "| | vx (mm/s) | vy (mm/s) | vz (mm/s) | ωx (deg/s) | ωy (deg/s) | ωz (deg/s) |",
                  "|---|---|---|---|---|---|---|",
                  "| desired (max) | " + " | ".join(fmt(PAPER_DESIRED[k], 1) for k in
                                                   PAPER_DESIRED) + " |",
                  "| paper | " + " | ".join(fmt(PAPER_TABLE1[k], 3) for k in PAPER_TABLE1)
                  + " |"]
        for v in variants:
            if v.experiment == "helix" and v.name in results:
                m = results[v.name].metrics.velocity_mae
                lines.append(f"| [`{v.name}`]({v.name}/report.md) | "
                             + " | ".join(fmt(m[k], 3) for k in PAPER_TABLE1) + " |")
        lines += ["", "| run | what | image RMS seen (px) | true image RMS (px) | position "
                  "error RMS / max (mm) | along-track lag (mm) | vy/vx error |",
                  "|---|---|---|---|---|---|---|"]
        for v in variants:
            if v.experiment == "helix" and v.name in results:
                m = results[v.name].metrics
                vm = m.velocity_mae
                ratio = vm["vy"] / vm["vx"] if vm["vx"] else float("nan")
                lines.append(f"| `{v.name}` | {v.why} | {fmt(m.image_rms_px, 3)} | "
                             f"{fmt(m.image_rms_true_px, 3)} | {fmt(m.position_rms_mm)} / "
                             f"{fmt(m.position_max_mm)} | {fmt(m.lag_mean_mm)} | "
                             f"{fmt(ratio)} |")
        lines += ["", f"The paper's Vy/Vx error ratio is {PAPER_VY_VX:.2f}.", ""]
    if "cube_edge" in results:
        lines += ["## Around the edge: the ±1 cm claim", "",
                  "| run | what | path deviation RMS / max (mm) | position error (time-aligned)"
                  " RMS / max (mm) | saturated steps | largest switch jump / steady change |",
                  "|---|---|---|---|---|---|"]
        for v in variants:
            if v.experiment == "cube_edge" and v.name in results:
                m = results[v.name].metrics
                sw = m.feature_switches
                ok = m.path_max_mm <= PAPER_EDGE_PATH_MM
                lines.append(f"| `{v.name}` | {v.why} | {fmt(m.path_rms_mm)} / "
                             f"{fmt(m.path_max_mm)} {'✓' if ok else '✗'} | "
                             f"{fmt(m.position_rms_mm)} / {fmt(m.position_max_mm)} | "
                             f"{m.saturated_steps} | "
                             f"{fmt(sw['switch_max_dT'], 4)} / {fmt(sw['steady_max_dT'], 4)} |")
        lines += ["", "Path deviation: distance from the camera to the nearest point of the "
                  "desired path; position error: to the desired pose at the same time (it "
                  "includes running ahead of or behind the schedule).", ""]
    lines += [*(extra or []), "## Runs", ""]
    for v in variants:
        if v.name in results:
            m = results[v.name].metrics
            lines.append(f"- [`{v.name}`]({v.name}/report.md): {v.why} — {m.status}, "
                         f"{m.steps} steps, loop {fmt(m.wall_s)} s")
    return "\n".join(lines) + "\n"


__all__ = ["VARIANTS", "Variant", "reproduce", "reproduction_report"]
