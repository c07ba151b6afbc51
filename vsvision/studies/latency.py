"""The latency study: compensation and the stability limit of the delayed loop."""

from __future__ import annotations

import math
from itertools import pairwise
from pathlib import Path

import numpy as np

from ..paper import fmt
from .common import (
    group_rows,
    mean_of,
    plant_words,
    seeds_for,
    unstable,
    write_plot,
)
from .predict import stability_limit
from .runner import RunSpec


def latency_specs(out: Path, quick: bool, renderer: str) -> list[RunSpec]:
    """0-160 ms × compensation, and a gain sweep per latency for the stability limit."""
    lats = (0.0, 0.08, 0.16) if quick else (0.0, 0.04, 0.08, 0.12, 0.16)
    specs = []
    base = {"controller.intrinsics": "camera.toml", "timing.duration_s": 4.0 if quick else 10.0,
            "analytic.noise_px": [0.02, 0.02]}
    for lat in lats:
        for comp in ("none", "kalman", "commanded", "aligned"):
            for seed in seeds_for(quick, 3):
                specs.append(RunSpec(f"comp-{lat}-{comp}-s{seed}", "helix",
                                     {**base, "timing.latency_s": lat,
                                      "controller.latency_compensation": comp}, seed, renderer,
                                     {"kind": "compensation", "renderer": renderer,
                                      "latency_s": lat,
                                      "compensation": comp, "gain_per_sample": 0.2}))
        gains = (0.3, 0.5, 0.7, 0.9) if quick else tuple(np.round(np.arange(0.1, 1.45, 0.1), 2))
        for g in gains:
            specs.append(RunSpec(f"gain-{lat}-{g}", "helix",
                                 {**base, "timing.latency_s": lat, "controller.feed_forward": False,
                                  "controller.gain_per_sample": float(g),
                                  "controller.max_condition": 1e9, "controller.min_features": 0.0},
                                 0, renderer, {"kind": "stability", "renderer": renderer,
                                               "latency_s": lat,
                                               "compensation": "none",
                                               "gain_per_sample": float(g)}))
    return specs


def _helix_speed_m_s() -> float:
    """The helix's mean desired camera speed, m/s (its screw's linear part)."""
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup

    cfg, path = load_experiment("helix")
    setup = build_setup(cfg, path)
    t = np.linspace(0.0, cfg.timing.duration_s, 101)
    return float(np.linalg.norm(setup.motion.screw_at(t)[:, :3], axis=1).mean())


def latency_findings(comp: dict[tuple, list[dict]], rows: list[dict]) -> list[str]:
    """The latency study's reading, each sentence checked on the rows (``comp``: the
    compensation runs grouped by (latency, compensation))."""
    out = []
    lats = sorted({float(k[0]) for k in comp if float(k[0]) > 0})
    if not lats:
        return ["- The rows hold no run with a latency: no reading."]
    v = _helix_speed_m_s()
    none = {lat: mean_of(comp.get((lat, "none"), []), "lag_mm") for lat in lats}
    ahead = all(x < 0 for x in none.values() if math.isfinite(x))
    ratio = [none[lat] / (-v * lat * 1e3) for lat in lats if math.isfinite(none[lat])]
    out.append("- Without compensation, along-track lag " + ", ".join(
        f"{lat * 1e3:.0f} ms: {fmt(none[lat])} mm" for lat in lats) + f" against −v·δ "
        f"(v = {v * 1e3:.1f} mm/s, the mean desired speed): " + (
            f"the camera runs **ahead** by {min(ratio) * 100:.0f}–{max(ratio) * 100:.0f} % "
            "of v·δ (with feed-forward the loop settles where the delayed image matches "
            "s*(t))." if ahead and ratio else "the rows do not show the camera running ahead "
            "at every latency."))
    best = {}
    for lat in lats:
        cands = [(c, mean_of(rs, "image_rms_px")) for (la, c), rs in comp.items()
                 if float(la) == lat]
        best[lat] = min(cands, key=lambda x: x[1] if math.isfinite(x[1]) else math.inf)
    out.append("- Best compensation per latency (image RMS): " + ", ".join(
        f"{lat * 1e3:.0f} ms: `{c}` ({fmt(val, 3)} px)" for lat, (c, val) in best.items()) + ".")
    kal = [mean_of(comp.get((lat, "kalman"), []), "image_rms_px") for lat in lats]
    ali = [mean_of(comp.get((lat, "aligned"), []), "image_rms_px") for lat in lats]
    if all(math.isfinite(x) for x in kal + ali):
        grows = all(b > a for a, b in pairwise(kal))
        worse = kal[-1] > 2 * ali[-1]
        out.append("- The constant-velocity Kalman filter: image RMS " + ", ".join(
            f"{fmt(x, 3)}" for x in kal) + " px at " + ", ".join(f"{lat * 1e3:.0f}"
                                                                 for lat in lats) + " ms — " +
            ("it degrades as the latency grows and ends worse than `aligned` (it predicts "
             "the image motion the loop itself causes, which feeds back)." if grows and worse
             else "it does not degrade steadily with the latency here."))
    n_div = sum(r.get("status") == "diverged" for r in rows)
    out.append(f"- {n_div} of the {len(rows)} runs diverged (status `diverged`): the gain "
               "sweep runs past the stability limit on purpose.")
    return out


def stability_finding(meas: dict[float, tuple[float, float]], rows: list[dict]) -> str:
    """Measured against predicted gain limits, from the rows."""
    pairs = [(lat, p, m) for lat, (p, m) in sorted(meas.items())
             if math.isfinite(m) and math.isfinite(p) and p < 2]
    if not pairs:
        return "No latency has a measured limit in the swept gains: no comparison."
    step = min((b - a for a, b in pairwise(sorted({float(r["gain_per_sample"]) for r in rows
                                                   if r.get("kind") == "stability"}))),
               default=0.1)
    above = all(m >= p for _, p, m in pairs)
    close = all(m - p <= step + 1e-9 for _, p, m in pairs)
    return (f"At every latency with a measured limit ({len(pairs)}), the first unstable swept "
            f"gain is {'at or above' if above else 'not always above'} the predicted limit"
            + (f" and within one gain step ({step:g}) of it: the prediction holds."
               if above and close else ": the prediction does not match the sweep."))


def latency_summary(rows: list[dict], out: Path, quick: bool) -> str:
    lines = ["# Study: latency — compensation and the stability limit", "",
             f"Helix, {plant_words(rows, 'centroid noise 0.02 px')}, perfect calibration.", "",
             "| latency (ms) | compensation | image RMS (px) | vx | vy (mm/s) | along-track "
             "lag (mm) |", "|---|---|---|---|---|---|"]
    comp = group_rows([r for r in rows if r.get("kind") == "compensation"],
                  ("latency_s", "compensation"))
    for (lat, c), rs in sorted(comp.items()):
        lines.append(f"| {float(lat) * 1e3:.0f} | {c} | {fmt(mean_of(rs, 'image_rms_px'), 3)} | "
                     f"{fmt(mean_of(rs, 'vx_mae'))} | {fmt(mean_of(rs, 'vy_mae'))} | "
                     f"{fmt(mean_of(rs, 'lag_mm'))} |")
    lines += ["", *latency_findings(comp, rows), "",
              "| latency (ms) | predicted limit (per sample) | first unstable gain measured |",
              "|---|---|---|"]
    stab = group_rows([r for r in rows if r.get("kind") == "stability"], ("latency_s",))
    meas = {}
    for (lat,), rs in sorted(stab.items()):
        d = int(round(float(lat) / 0.04))
        bad = sorted(float(r["gain_per_sample"]) for r in rs if unstable(r))
        meas[float(lat)] = (stability_limit(d), bad[0] if bad else float("nan"))
        lines.append(f"| {float(lat) * 1e3:.0f} | {stability_limit(d):.3f} | "
                     f"{fmt(meas[float(lat)][1])} |")
    lines += ["", "The limit is that of z^(d+1) − z^d + g (a discrete integrator with a "
              "d-sample delay); the measured one is the smallest swept gain whose run is "
              "unstable (status not completed, its error growing by 1.3× or saturating on 10 "
              "steps).", "", stability_finding(meas, rows), ""]

    def draw(plt):
        fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
        lat = sorted(meas)
        ax.plot([x * 1e3 for x in lat], [meas[x][0] for x in lat], "k-o",
                label="predicted limit, z^(d+1) − z^d + g")
        ax.plot([x * 1e3 for x in lat], [meas[x][1] for x in lat], "rs", ls="none",
                label="first unstable swept gain")
        ax.set_xlabel("latency (ms)")
        ax.set_ylabel("gain limit (per sample)")
        ax.legend(fontsize=8)
        return fig

    name = write_plot(out, "latency_stability", draw)
    lines.append(f"![stability limit]({name})")
    return "\n".join(lines) + "\n"


__all__ = ["latency_findings", "latency_specs", "latency_summary", "stability_finding"]
