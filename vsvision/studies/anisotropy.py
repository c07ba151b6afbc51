"""The anisotropy study: which centroid noise drives which velocity component."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np

from ..files.camera import save_camera
from ..io import write_text_atomic
from ..paper import PAPER_VY_VX, fmt
from .common import (
    CLEAN,
    MAE_COLS,
    group_rows,
    mean_of,
    plant_words,
    safe_ratio,
    seeds_for,
    spread_of,
    write_plot,
)
from .predict import predicted_velocity_mae
from .runner import RunSpec


def _camera_file(assets: Path, name: str, fx: float, fy: float, u0: float, v0: float,
                 w: int, h: int) -> str:
    from ..camera import CameraIntrinsics

    p = assets / f"{name}.toml"
    save_camera(CameraIntrinsics(fx, fy, u0, v0, w, h), p, provenance={"study": name})
    return str(p.resolve())


def anisotropy_specs(out: Path, quick: bool, renderer: str) -> list[RunSpec]:
    """Centroid noise σu, σv apart (``measurement.noise_px``, added after the measurement on
    either plant); focal factor; field vs frame; LED layout; gain and unit."""
    assets = out / "assets"
    assets.mkdir(parents=True, exist_ok=True)
    specs: list[RunSpec] = []
    noise = [(0.0, 0.0), (0.1, 0.0), (0.0, 0.1), (0.1, 0.1)] if quick else \
        [(0.0, 0.0), (0.1, 0.0), (0.0, 0.1), (0.1, 0.1), (0.2, 0.1), (0.1, 0.2), (0.2, 0.2)]
    # the analytic plant's own noise off: the swept noise is all there is (the rendered
    # plant keeps its pipeline's, ~0.007 px)
    base = {**CLEAN, "timing.duration_s": 4.0 if quick else 10.0, "analytic.noise_px": [0, 0]}

    def add(tag: str, params: dict, ov: dict, su: float, sv: float) -> None:
        for seed in seeds_for(quick, 4):
            o = {**base, **ov, "measurement.noise_px": [su, sv]}
            specs.append(RunSpec(f"{tag}_s{seed}", "helix", o, seed, renderer,
                                 {"group": tag.split("-")[0], "renderer": renderer,
                                  "sigma_u_px": su, "sigma_v_px": sv,
                                  "focal_ratio": params.get("focal_ratio", 1.5),
                                  "image": params.get("image", "field"),
                                  "layout": params.get("layout", "25x15"),
                                  "gain": params.get("gain", "0.2/sample")}))

    for su, sv in noise:
        add(f"noise-{su}-{sv}", {}, {}, su, sv)
    for ratio in ((1.0, 1.5) if quick else (1.0, 1.5, 2.0)):
        cam = _camera_file(assets, f"ratio_{ratio}", 495.0, 495.0 / ratio, 256, 128, 512, 256)
        add(f"focal-{ratio}", {"focal_ratio": ratio},
            {"camera.intrinsics": cam, "controller.intrinsics": cam}, 0.1, 0.1)
    frame = _camera_file(assets, "frame", 495.0, 660.0, 256, 256, 512, 512)
    add("image-frame", {"image": "frame", "focal_ratio": 0.75},
        {"camera.intrinsics": frame, "controller.intrinsics": frame}, 0.1, 0.1)
    cube = assets / "cube_square.toml"
    write_text_atomic(cube, "# the LEDs on a square: 25 x 24 cm faces instead of the paper's "
                      "25 x 15\nedge_m = 0.25\nled_y_m = 0.12\nled_offset_m = 0.003\n"
                      "led_radius_m = 0.004\n")
    add("layout-square", {"layout": "25x24"}, {"world.cube": str(cube.resolve())}, 0.1, 0.1)
    for g, ov in (("0.1/sample", {"controller.gain_per_sample": 0.1}),
                  ("0.4/sample", {"controller.gain_per_sample": 0.4}),
                  ("0.2/s", {"controller.gain_per_sample": None, "controller.gain_per_s": 0.2})):
        if quick and g == "0.1/sample":
            continue
        add(f"gain-{g.replace('/', '_per_')}", {"gain": g}, ov, 0.1, 0.1)
    return specs


def _prediction(spec_over: dict, sigma: tuple[float, float]) -> np.ndarray:
    """Predicted velocity MAEs (mm/s, deg/s) of a run's settings from centroid noise
    ``sigma`` (σu, σv) px alone."""
    from ..files.experiment import load_experiment
    from ..servo.plan import make_plan
    from ..servo.setup import build_setup

    ov = {k: v for k, v in spec_over.items()
          if not k.startswith(("analytic.", "measurement."))}
    cfg, path = load_experiment("helix", ov)
    plan = make_plan(build_setup(cfg, path))
    d = int(round(cfg.timing.latency_s / cfg.timing.frame_period_s))
    p = predicted_velocity_mae(plan.pinv, plan.weights, sigma, plan.gain_per_s,
                               cfg.timing.frame_period_s, d)
    return p * np.array([1e3] * 3 + [180 / np.pi] * 3)


def anisotropy_findings(table: list[tuple[tuple, list[float], np.ndarray]]) -> list[str]:
    """The summary's reading, each sentence decided by a comparison of the rows ``table``
    ((key, simulated MAEs, predicted MAEs) per group): what the rows show, or that they do not
    show it."""
    noise = {(float(k[1]), float(k[2])): (np.array(s), p) for k, s, p in table
             if k[0] == "noise"}
    out = []
    floor = noise.get((0.0, 0.0), (np.zeros(6), None))[0]
    u, v = noise.get((0.1, 0.0)), noise.get((0.0, 0.1))
    if u is None or v is None:
        return ["- The rows lack the σu-only or σv-only runs: no reading of which noise drives "
                "which component."]
    us, vs = u[0] - floor, v[0] - floor           # noise-driven part, above the floor
    line = (f"- Noise on u alone (0.1 px) gives vx {fmt(u[0][0])}, vy {fmt(u[0][1])} mm/s; on v "
            f"alone vx {fmt(v[0][0])}, vy {fmt(v[0][1])} mm/s (noise-free floor vx "
            f"{fmt(floor[0])}, vy {fmt(floor[1])}). ")
    cross = us[1] > 2 * us[0] and vs[0] > 2 * vs[1]
    direct = us[0] > 2 * us[1] and vs[1] > 2 * vs[0]
    if cross:
        line += ("Above the floor, u noise drives **vy** and v noise drives **vx** (each at "
                 "least twice the other component): noise maps across axes.")
    elif direct:
        line += "Above the floor, u noise drives vx and v noise drives vy."
    else:
        line += ("Above the floor the rows show no clear axis pattern (neither component is "
                 "twice the other for both noises).")
    out.append(line)
    both = noise.get((0.1, 0.1))
    if both is not None:
        r = safe_ratio(both[0][1], both[0][0])
        paper = ("so equal pixel noise in a field gives a **larger Vy** error, as the paper "
                 f"reports (its Vy/Vx {PAPER_VY_VX:.2f})" if r > 1.1 else
                 "so equal pixel noise in a field does **not** give the paper's larger Vy "
                 f"error (its Vy/Vx {PAPER_VY_VX:.2f}): its explanation by the focal factor "
                 "and the field's sub-sampling does not hold for centroid noise here"
                 if r < 0.9 else
                 f"so equal pixel noise gives Vy ≈ Vx: the paper's Vy/Vx {PAPER_VY_VX:.2f} is "
                 "not explained by centroid noise here")
        out.append(f"- σu = σv = 0.1 px in a field (Fx/Fy 1.5): vy/vx = {fmt(r)}, {paper}.")
    focal = sorted((float(k[3]), safe_ratio(s[1], s[0])) for k, s, _ in table
                   if k[0] in ("focal", "image"))
    if len(focal) >= 2:
        ratios = [q for _, q in focal]
        trend = ("falls" if all(b < a for a, b in pairwise(ratios)) else
                 "rises" if all(b > a for a, b in pairwise(ratios)) else
                 "does not change monotonically")
        out.append("- vy/vx against the focal factor Fx/Fy (" + ", ".join(
            f"{fr:g}: {fmt(q)}" for fr, q in focal) + f"): it {trend} as Fx/Fy grows"
            + (" — a pixel of v noise is Fx/Fy times larger in normalised units, and v noise "
               "drives vx." if trend == "falls" and cross else "."))
    dev = []
    for _, s, p in table:
        s, p = np.asarray(s), np.asarray(p)
        big = np.isfinite(p) & (p > 2 * np.maximum(floor, 1e-9))   # noise dominates the floor
        dev += list(np.abs(s[big] - p[big]) / p[big])
    if dev:
        med, worst = float(np.median(dev)), float(np.max(dev))
        out.append(f"- The linear prediction against the simulation, where the noise dominates "
                   f"the floor ({len(dev)} values): median deviation {med * 100:.0f} %, largest "
                   f"{worst * 100:.0f} %" + (" — it explains the noise-driven errors." if med
                                               < 0.15 else " — it does not explain them well."))
    return out


def anisotropy_summary(rows: list[dict], out: Path, quick: bool) -> str:
    specs = {s.id: s for s in anisotropy_specs(out, quick, "analytic")}
    groups = group_rows(rows, ("group", "sigma_u_px", "sigma_v_px", "focal_ratio", "image",
                           "layout", "gain"))
    lines = ["# Study: anisotropy — which noise drives which velocity component", "",
             f"Helix, {plant_words(rows, 'no noise of their own')}, perfect calibration, "
             "latency compensated (so that "
             "the errors come from the swept centroid noise, `measurement.noise_px`, added "
             "after the measurement); mean over seeds; beside each, the linear prediction "
             "√(2/π)·λ·√(Σ_j (L̂⁺)_ij² σ_j² · Σh²) of the swept noise through L̂⁺ and the "
             "delayed loop (`vsvision.studies.predict`).", "",
             "| group | σu | σv (px) | Fx/Fy | image | layout | gain | vx | vy | vz (mm/s) | "
             "ωx | ωy | ωz (deg/s) | vy/vx |", "|---|" + "---|" * 13]
    table = []
    for key, rs in groups.items():
        sim = [mean_of(rs, c) for c in MAE_COLS]
        sp = specs.get(str(rs[0]["id"]))
        pred = _prediction(sp.overrides, (float(key[1]), float(key[2]))) if sp else \
            np.full(6, np.nan)
        table.append((key, sim, pred))
        cells = " | ".join(f"{fmt(s)} ({fmt(p)})" for s, p in zip(sim, pred, strict=True))
        ratio = sim[1] / sim[0] if sim[0] else float("nan")
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {key[4]} | {key[5]} | "
                     f"{key[6]} | {cells} | {fmt(ratio)} |")
    lines += ["", "Simulated (predicted). Reading (each sentence checked on the rows above):",
              "", *anisotropy_findings(table), ""]
    noise = {(float(k[1]), float(k[2])): (s, p) for k, s, p in table if k[0] == "noise"}
    spread = {(float(k[1]), float(k[2])): [spread_of(rs, c) for c in MAE_COLS]
              for k, rs in groups.items() if k[0] == "noise"}

    def draw(plt):
        fig, axes = plt.subplots(2, 2, figsize=(9, 6), layout="constrained")
        cases = (((0.1, 0.0), "σu = 0.1 px alone"), ((0.0, 0.1), "σv = 0.1 px alone"))
        for col, (sigma, title) in enumerate(cases):
            if sigma not in noise:
                continue
            s, p = np.asarray(noise[sigma][0]), np.asarray(noise[sigma][1])
            sd = np.asarray(spread[sigma])
            for row, (sl, names, unit) in enumerate(((slice(0, 3), ("vx", "vy", "vz"), "mm/s"),
                                                     (slice(3, 6), ("ωx", "ωy", "ωz"),
                                                      "deg/s"))):
                ax = axes[row, col]
                x = np.arange(3)
                ax.bar(x - 0.2, s[sl], 0.4, yerr=sd[sl], capsize=3,
                       label="simulated (± sd over seeds)")
                ax.bar(x + 0.2, p[sl], 0.4, hatch="//", label="linear prediction")
                ax.set_xticks(x, names)
                ax.set_ylabel(f"mean absolute error ({unit})")
                ax.set_title(title, fontsize=10)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8)
        return fig

    name = write_plot(out, "anisotropy_noise", draw)
    lines.append(f"![noise to velocity]({name})")
    return "\n".join(lines) + "\n"


__all__ = ["anisotropy_findings", "anisotropy_specs", "anisotropy_summary"]
