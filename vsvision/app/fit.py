"""``vsvision reproduce --fit``: the choices the paper leaves open, fitted to its Table 1.

The paper gives λ = 0.2 without a unit and an 80 ms "data flow latency" without saying where
it counts from; the centroid noise of its vision system is not given. The fit runs the helix
(its headline settings otherwise) over a small grid of those three — the effective delay
between a field's mid-exposure and its use, λ per sample or per second, and centroid noise
added after the measurement — on the analytic plant with a few seeds, and scores each point by
the log-ratio least squares of its mean vx, vy, vz errors against Table 1:
``J = Σ_c log²(E_c / E_c,paper)``. The best point, its spread over the seeds and the points
whose J is within that spread are reported; the best point is then run on the rendered plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..paper import PAPER_TABLE1, fmt
from ..studies.runner import RunSpec, run_study

#: The grid: effective delays (s, whole samples), λ's unit, centroid noise (σu = σv, px).
DELAYS_S = (0.0, 0.04, 0.08, 0.12)
UNITS = ("per sample", "per second")
NOISE_PX = (0.0, 0.02, 0.05, 0.1, 0.2)
SEEDS = (0, 1, 2)
FIT_KEYS = ("vx", "vy", "vz")


def gain_overrides(unit: str) -> dict:
    """λ = 0.2 read ``per sample`` or ``per second``, as overrides of the helix."""
    return ({"controller.gain_per_sample": 0.2} if unit == "per sample" else
            {"controller.gain_per_sample": None, "controller.gain_per_s": 0.2})


def grid_specs(seeds: tuple[int, ...] = SEEDS) -> list[RunSpec]:
    """The fit's runs: every grid point × seed, the helix's headline settings otherwise."""
    specs = []
    for d in DELAYS_S:
        for unit in UNITS:
            gain = gain_overrides(unit)
            for sigma in NOISE_PX:
                for seed in seeds:
                    ov = {"timing.latency_s": d, **gain,
                          "measurement.noise_px": [sigma, sigma]}
                    specs.append(RunSpec(f"d{d * 1e3:.0f}-{unit.split()[1]}-n{sigma}-s{seed}",
                                         "helix", ov, seed, "analytic",
                                         {"delay_s": d, "gain_unit": unit,
                                          "noise_px": sigma}))
    return specs


def score(row_maes: dict[str, float]) -> float:
    """``J`` of one run or mean (see the module docstring)."""
    return float(sum(math.log(row_maes[k] / PAPER_TABLE1[k]) ** 2 for k in FIT_KEYS))


@dataclass
class FitResult:
    """The fit: every grid point's mean MAEs and J, the best point and its spread."""

    points: list[dict]
    best: dict
    spread_j: float
    close: list[dict]

    def overrides(self) -> dict:
        """The best point's settings, as overrides of the helix."""
        s = self.best["noise_px"]
        return {"timing.latency_s": self.best["delay_s"], **gain_overrides(self.best["gain_unit"]),
                "measurement.noise_px": [s, s]}


def fit_table1(out_dir: str | Path, progress=True, seeds: tuple[int, ...] = SEEDS
               ) -> FitResult:
    """Run the grid (resumable, in ``out_dir``) and fit it."""
    rows = run_study(grid_specs(seeds), out_dir, "batch", progress=progress)
    by: dict[tuple, list[dict]] = {}
    for r in rows:
        by.setdefault((r["delay_s"], r["gain_unit"], r["noise_px"]), []).append(r)
    points = []
    for (d, unit, sigma), rs in by.items():
        ok = [r for r in rs if all(isinstance(r.get(f"{k}_mae"), float)
                                   and r[f"{k}_mae"] > 0 for k in FIT_KEYS)]
        if not ok:
            continue
        mean = {k: float(np.mean([r[f"{k}_mae"] for r in ok])) for k in FIT_KEYS}
        js = [score({k: r[f"{k}_mae"] for k in FIT_KEYS}) for r in ok]
        points.append({"delay_s": float(d), "gain_unit": unit, "noise_px": float(sigma),
                       **{f"{k}_mae": mean[k] for k in FIT_KEYS},
                       **{f"{k}_sd": float(np.std([r[f"{k}_mae"] for r in ok], ddof=1))
                          if len(ok) > 1 else 0.0 for k in FIT_KEYS},
                       "J": score(mean), "J_sd": float(np.std(js, ddof=1)) if len(js) > 1
                       else 0.0, "runs": len(ok)})
    points.sort(key=lambda p: p["J"])
    best = points[0]
    spread = best["J_sd"]
    close = [p for p in points[1:] if p["J"] - best["J"] <= spread + p["J_sd"]]
    return FitResult(points, best, spread, close)


def timing_reading(delay_s: float, stated_s: float = 0.08, period_s: float = 0.04) -> str:
    """What a fitted effective delay says of the paper's stated 80 ms latency."""
    d = delay_s - stated_s
    if abs(d) < 1e-9:
        return ("the paper's 80 ms is the delay from a field's mid-exposure to the command "
                "that uses it, as the headline run reads it")
    steps = abs(d) / period_s
    return (f"the fitted delay from a field's mid-exposure to the command using it is "
            f"{delay_s * 1e3:.0f} ms, {abs(d) * 1e3:.0f} ms ({steps:.0f} sample"
            f"{'s' if steps != 1 else ''}) {'longer' if d > 0 else 'shorter'} than the stated "
            f"{stated_s * 1e3:.0f} ms: the paper's latency would count from "
            + ("a later point than mid-exposure (e.g. the end of the field's read-out)"
               if d > 0 else "an earlier point than mid-exposure (e.g. the start of the "
               "frame's exposure), or include time its commands did not wait"))


def fit_report(fit: FitResult, rendered: dict | None, headline: dict | None) -> list[str]:
    """The README section of the fit (markdown lines)."""
    b = fit.best
    lines = ["## Table 1: the open choices fitted", "",
             "The paper leaves λ's unit, the point its 80 ms latency counts from and its "
             "centroid noise open. Fitted on the analytic plant (the helix's headline settings "
             f"otherwise; {len(fit.points)} grid points × {b['runs']} seeds; "
             "J = Σ log²(E/E_paper) over vx, vy, vz):", "",
             "| | delay (ms) | λ = 0.2 | centroid noise (px) | vx | vy | vz (mm/s) | J |",
             "|---|---|---|---|---|---|---|---|",
             "| paper, Table 1 | 80 (stated) | (no unit) | – | "
             + " | ".join(fmt(PAPER_TABLE1[k]) for k in FIT_KEYS) + " | 0 |"]

    def row(name: str, p: dict, vals: dict, j: float | None) -> str:
        return (f"| {name} | {p['delay_s'] * 1e3:.0f} | {p['gain_unit']} | "
                f"{p['noise_px']:g} | " + " | ".join(fmt(vals[k]) for k in FIT_KEYS)
                + f" | {fmt(j, 3)} |")

    lines.append(row("best fit (analytic, mean over seeds)", b,
                     {k: b[f"{k}_mae"] for k in FIT_KEYS}, b["J"]))
    if rendered is not None:
        lines.append(row("best fit, rendered plant (`helix_fit`)", b, rendered,
                         score(rendered)))
    if headline is not None:
        lines.append("| headline run (`helix`, rendered) | 80 | per sample | – | "
                     + " | ".join(fmt(headline[k]) for k in FIT_KEYS)
                     + f" | {fmt(score(headline), 3)} |")
    lines += ["", f"Spread of the best point over seeds: vx ± {fmt(b['vx_sd'])}, vy ± "
              f"{fmt(b['vy_sd'])}, vz ± {fmt(b['vz_sd'], 3)} mm/s, J ± {fmt(fit.spread_j, 3)}. "
              + (f"{len(fit.close)} other grid point(s) fit within that spread: "
                 + "; ".join(f"{p['delay_s'] * 1e3:.0f} ms, {p['gain_unit']}, "
                             f"{p['noise_px']:g} px (J {fmt(p['J'], 3)})"
                             for p in fit.close[:5])
                 + "." if fit.close else "No other grid point fits within that spread."),
              "", f"Reading: with λ read {b['gain_unit']}, {timing_reading(b['delay_s'])}"
              + (f"; a centroid noise of {b['noise_px']:g} px" if b["noise_px"] else
                 "; no centroid noise beyond the pipeline's own") + " reproduces Table 1 "
              "best. The headline run keeps the paper's stated reading (80 ms from "
              "mid-exposure, λ per sample).", ""]
    return lines


__all__ = [
    "DELAYS_S",
    "NOISE_PX",
    "UNITS",
    "FitResult",
    "fit_report",
    "fit_table1",
    "grid_specs",
    "score",
    "timing_reading",
]
