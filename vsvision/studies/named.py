"""The named studies: ``anisotropy``, ``latency``, ``calibration``.

Each builds its run specs (``quick``: a small version for tests and CI), then summarises the
rows into ``summary.md`` beside ``results.csv``, with PNG plots. Runs use the analytic plant by
default (the rendered one with ``renderer = "pybullet"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np

from ..files.camera import save_camera
from ..io import write_text_atomic
from ..paper import PAPER_VY_VX, fmt
from .predict import predicted_velocity_mae, stability_limit
from .runner import RunSpec

MAE_COLS = ("vx_mae", "vy_mae", "vz_mae", "wx_mae", "wy_mae", "wz_mae")
#: Settings that isolate what a study varies: a perfect calibration and the latency
#: compensated, so that the velocity errors come from what is swept.
CLEAN = {"controller.intrinsics": "camera.toml", "controller.latency_compensation": "aligned",
         "controller.reference_anchor": "model"}


@dataclass(frozen=True)
class Study:
    """A named study: its run specs and its summary."""

    name: str
    specs: Callable[[Path, bool, str], list[RunSpec]]
    summarize: Callable[[list[dict], Path, bool], str]


def _seeds(quick: bool, n: int) -> range:
    return range(1 if quick else n)


def _mean(rows: list[dict], key: str) -> float:
    vals = [float(r[key]) for r in rows if isinstance(r.get(key), int | float)
            and math.isfinite(float(r[key]))]
    return float(np.mean(vals)) if vals else float("nan")


def _group(rows: list[dict], keys: tuple[str, ...]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return out


def _plot(path: Path, draw: Callable) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io import write_bytes_atomic

    fig = draw(plt)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


# ---- anisotropy ------------------------------------------------------------------------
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
        for seed in _seeds(quick, 4):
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


def _plant_words(rows: list[dict], own_noise: str = "its `analytic.noise_px`") -> str:
    """How the rows' plant measured: from their ``renderer`` column."""
    kinds = sorted({str(r.get("renderer", "analytic")) for r in rows})
    words = {"analytic": f"analytic plant (projected LEDs with {own_noise})",
             "pybullet": "rendered plant (PyBullet fields through the vision pipeline, whose "
                         "own centroid noise adds to the swept one)"}
    return " and ".join(words.get(k, k) for k in kinds) or "no runs"


def _ratio(a: float, b: float) -> float:
    return a / b if b and math.isfinite(a) and math.isfinite(b) else float("nan")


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
        r = _ratio(both[0][1], both[0][0])
        paper = ("so equal pixel noise in a field gives a **larger Vy** error, as the paper "
                 f"reports (its Vy/Vx {PAPER_VY_VX:.2f})" if r > 1.1 else
                 "so equal pixel noise in a field does **not** give the paper's larger Vy "
                 f"error (its Vy/Vx {PAPER_VY_VX:.2f}): its explanation by the focal factor "
                 "and the field's sub-sampling does not hold for centroid noise here"
                 if r < 0.9 else
                 f"so equal pixel noise gives Vy ≈ Vx: the paper's Vy/Vx {PAPER_VY_VX:.2f} is "
                 "not explained by centroid noise here")
        out.append(f"- σu = σv = 0.1 px in a field (Fx/Fy 1.5): vy/vx = {fmt(r)}, {paper}.")
    focal = sorted((float(k[3]), _ratio(s[1], s[0])) for k, s, _ in table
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
    groups = _group(rows, ("group", "sigma_u_px", "sigma_v_px", "focal_ratio", "image",
                           "layout", "gain"))
    lines = ["# Study: anisotropy — which noise drives which velocity component", "",
             f"Helix, {_plant_words(rows, 'no noise of their own')}, perfect calibration, "
             "latency compensated (so that "
             "the errors come from the swept centroid noise, `measurement.noise_px`, added "
             "after the measurement); mean over seeds; beside each, the linear prediction "
             "√(2/π)·λ·√(Σ_j (L̂⁺)_ij² σ_j² · Σh²) of the swept noise through L̂⁺ and the "
             "delayed loop (`vsvision.studies.predict`).", "",
             "| group | σu | σv (px) | Fx/Fy | image | layout | gain | vx | vy | vz (mm/s) | "
             "ωx | ωy | ωz (deg/s) | vy/vx |", "|---|" + "---|" * 13]
    table = []
    for key, rs in groups.items():
        sim = [_mean(rs, c) for c in MAE_COLS]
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

    def draw(plt):
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        for ax, (sigma, title) in zip(axes, (((0.1, 0.0), "σu = 0.1 px"),
                                             ((0.0, 0.1), "σv = 0.1 px")), strict=True):
            if sigma in noise:
                s, p = noise[sigma]
                x = np.arange(6)
                ax.bar(x - 0.2, s, 0.4, label="simulated")
                ax.bar(x + 0.2, p, 0.4, label="predicted")
                ax.set_xticks(x, ["vx", "vy", "vz", "ωx", "ωy", "ωz"])
                ax.set_title(title)
                ax.set_ylabel("MAE (mm/s, deg/s)")
        axes[0].legend()
        fig.tight_layout()
        return fig

    _plot(out / "anisotropy_noise.png", draw)
    lines.append("![noise to velocity](anisotropy_noise.png)")
    return "\n".join(lines) + "\n"


# ---- latency -----------------------------------------------------------------------------
def latency_specs(out: Path, quick: bool, renderer: str) -> list[RunSpec]:
    """0-160 ms × compensation, and a gain sweep per latency for the stability limit."""
    lats = (0.0, 0.08, 0.16) if quick else (0.0, 0.04, 0.08, 0.12, 0.16)
    specs = []
    base = {"controller.intrinsics": "camera.toml", "timing.duration_s": 4.0 if quick else 10.0,
            "analytic.noise_px": [0.02, 0.02]}
    for lat in lats:
        for comp in ("none", "kalman", "commanded", "aligned"):
            for seed in _seeds(quick, 3):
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


def unstable(row: dict) -> bool:
    """A run counts as unstable when its error grows (growth > 1.3), it saturates for 10 %
    of its steps, or it stopped."""
    g = row.get("growth")
    sat = row.get("saturated_steps", 0)
    return row.get("status") != "completed" or (isinstance(g, float) and g > 1.3) or sat > 10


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
    none = {lat: _mean(comp.get((lat, "none"), []), "lag_mm") for lat in lats}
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
        cands = [(c, _mean(rs, "image_rms_px")) for (la, c), rs in comp.items()
                 if float(la) == lat]
        best[lat] = min(cands, key=lambda x: x[1] if math.isfinite(x[1]) else math.inf)
    out.append("- Best compensation per latency (image RMS): " + ", ".join(
        f"{lat * 1e3:.0f} ms: `{c}` ({fmt(val, 3)} px)" for lat, (c, val) in best.items()) + ".")
    kal = [_mean(comp.get((lat, "kalman"), []), "image_rms_px") for lat in lats]
    ali = [_mean(comp.get((lat, "aligned"), []), "image_rms_px") for lat in lats]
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
             f"Helix, {_plant_words(rows, 'centroid noise 0.02 px')}, perfect calibration.", "",
             "| latency (ms) | compensation | image RMS (px) | vx | vy (mm/s) | along-track "
             "lag (mm) |", "|---|---|---|---|---|---|"]
    comp = _group([r for r in rows if r.get("kind") == "compensation"],
                  ("latency_s", "compensation"))
    for (lat, c), rs in sorted(comp.items()):
        lines.append(f"| {float(lat) * 1e3:.0f} | {c} | {fmt(_mean(rs, 'image_rms_px'), 3)} | "
                     f"{fmt(_mean(rs, 'vx_mae'))} | {fmt(_mean(rs, 'vy_mae'))} | "
                     f"{fmt(_mean(rs, 'lag_mm'))} |")
    lines += ["", *latency_findings(comp, rows), "",
              "| latency (ms) | predicted limit (per sample) | first unstable gain measured |",
              "|---|---|---|"]
    stab = _group([r for r in rows if r.get("kind") == "stability"], ("latency_s",))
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
        fig, ax = plt.subplots(figsize=(5, 3.5))
        lat = sorted(meas)
        ax.plot([x * 1e3 for x in lat], [meas[x][0] for x in lat], "k-o", label="predicted")
        ax.plot([x * 1e3 for x in lat], [meas[x][1] for x in lat], "rs", label="measured")
        ax.set_xlabel("latency (ms)")
        ax.set_ylabel("gain limit (per sample)")
        ax.legend()
        fig.tight_layout()
        return fig

    _plot(out / "latency_stability.png", draw)
    lines.append("![stability limit](latency_stability.png)")
    return "\n".join(lines) + "\n"


# ---- calibration -------------------------------------------------------------------------
def calibration_specs(out: Path, quick: bool, renderer: str) -> list[RunSpec]:
    """One-at-a-time errors on fx, fy, u0, v0 and the depth, on the helix."""
    assets = out / "assets"
    assets.mkdir(parents=True, exist_ok=True)
    specs = []
    base = {"controller.latency_compensation": "aligned", "timing.duration_s":
            4.0 if quick else 10.0, "controller.reference_anchor": "first_field"}
    sweeps = {"fx_pct": (-5, 5) if quick else (-20, -10, -5, -2, 2, 5, 10, 20),
              "fy_pct": (-5, 5) if quick else (-20, -10, -5, -2, 2, 5, 10, 20),
              "u0_px": (10,) if quick else (-20, -10, -5, 5, 10, 20),
              "v0_px": (10,) if quick else (-20, -10, -5, 5, 10, 20),
              "depth_pct": (-50, 100, 250) if quick else (-50, -25, 25, 50, 100, 150, 200, 250,
                                                          300)}
    specs.append(RunSpec("none-0", "helix", {**base, "controller.intrinsics": "camera.toml"}, 0,
                         renderer, {"parameter": "none", "renderer": renderer, "error": 0}))
    for par, values in sweeps.items():
        for v in values:
            ov = dict(base)
            if par == "depth_pct":
                ov |= {"controller.intrinsics": "camera.toml", "controller.depth": "biased",
                       "controller.depth_bias": v / 100}
            else:
                kw = {"fx_pct": "dfx_rel", "fy_pct": "dfy_rel", "u0_px": "du0_px",
                      "v0_px": "dv0_px"}[par]
                from ..files.camera import default_camera

                amount = v / 100 if par.endswith("pct") else float(v)
                cam = default_camera().perturbed(**{kw: amount})
                p = assets / f"{par}_{v}.toml"
                save_camera(cam, p, provenance={"study": "calibration", par: v})
                ov["controller.intrinsics"] = str(p.resolve())
            specs.append(RunSpec(f"{par}-{v}", "helix", ov, 0, renderer,
                                 {"parameter": par, "renderer": renderer, "error": v}))
    return specs


def calibration_findings(rows: list[dict]) -> list[str]:
    """The calibration study's reading from its rows: the position error per unit of each
    parameter's error (least squares through the error-free run), and where the depth bias
    destabilises the loop against the prediction."""
    by = _group(rows, ("parameter",))
    base = [float(r["position_rms_mm"]) for r in by.get(("none",), [])]
    b0 = base[0] if base and math.isfinite(base[0]) else 0.0
    units = {"fx_pct": "mm per % of fx", "fy_pct": "mm per % of fy", "u0_px": "mm per px of u0",
             "v0_px": "mm per px of v0"}
    out = []
    slopes = []
    for par, unit in units.items():
        rs = [r for r in by.get((par,), []) if not unstable(r)
              and math.isfinite(float(r["position_rms_mm"]))]
        if len(rs) >= 2:
            x = np.abs([float(r["error"]) for r in rs])
            y = np.array([float(r["position_rms_mm"]) for r in rs]) - b0
            slope = float(x @ y / (x @ x))
            resid = float(np.sqrt(np.mean((y - slope * x) ** 2)))
            slopes.append(f"{slope:.2f} {unit} (residual {resid:.2f} mm)")
    if slopes:
        out.append("- Position error RMS grows with each error about linearly (least squares "
                   "through the error-free run, stable runs): " + "; ".join(slopes) + ".")
    depth = sorted(by.get(("depth_pct",), []), key=lambda r: float(r["error"]))
    bad = [float(r["error"]) for r in depth if unstable(r) and float(r["error"]) > 0]
    pred = (stability_limit(2) / 0.2 - 1) * 100
    if depth:
        if bad:
            ok = [float(r["error"]) for r in depth if not unstable(r) and float(r["error"]) > 0]
            below = max([e for e in ok if e < bad[0]], default=float("nan"))
            out.append(f"- Depth overestimated: stable up to +{fmt(below, 0)} %, unstable from "
                       f"+{bad[0]:.0f} % (predicted +{pred:.0f} %): "
                       + ("the prediction falls between them." if below <= pred <= bad[0]
                          else "the prediction does not fall between them."))
        else:
            out.append(f"- No swept depth bias made the loop unstable (predicted from "
                       f"+{pred:.0f} %).")
    others = [r for r in rows if r["parameter"] != "depth_pct" and unstable(r)]
    out.append(f"- Intrinsics errors that made the loop unstable: {len(others)}"
               + (": " + ", ".join(f"{r['parameter']} {r['error']}" for r in others)
                  if others else " (all the swept ones stay stable)."))
    return out


def calibration_summary(rows: list[dict], out: Path, quick: bool) -> str:
    lines = ["# Study: calibration — where tracking degrades and where the loop goes unstable",
             "", f"Helix, {_plant_words(rows)}, λ = 0.2 per sample, latency compensated, s* "
             "anchored on the first field; one error at a time.", "",
             "| parameter | error | position error RMS / max (mm) | image RMS (px) | vx | vy "
             "(mm/s) | stable |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['parameter']} | {r['error']} | {fmt(r['position_rms_mm'])} / "
                     f"{fmt(r['position_max_mm'])} | {fmt(r['image_rms_px'], 3)} | "
                     f"{fmt(r['vx_mae'])} | {fmt(r['vy_mae'])} | "
                     f"{'no' if unstable(r) else 'yes'} |")
    lines += ["", "An overestimated depth raises the loop's effective gain (L̂⁺ ∝ Ẑ): with "
              f"λ = 0.2 per sample and the 2-sample delay the limit {stability_limit(2):.3f} is "
              f"reached at Ẑ/Z ≈ {stability_limit(2) / 0.2:.1f}, i.e. a depth bias of about "
              f"+{(stability_limit(2) / 0.2 - 1) * 100:.0f} %.", "",
              *calibration_findings(rows), ""]
    by = _group(rows, ("parameter",))

    def draw(plt):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for (par,), rs in by.items():
            if par == "none":
                continue
            rs = sorted(rs, key=lambda r: float(r["error"]))
            ax.plot([float(r["error"]) for r in rs], [float(r["position_rms_mm"]) for r in rs],
                    "-o", label=par)
        ax.set_xlabel("error (% or px)")
        ax.set_ylabel("position error RMS (mm)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
        fig.tight_layout()
        return fig

    _plot(out / "calibration_errors.png", draw)
    lines.append("![calibration errors](calibration_errors.png)")
    return "\n".join(lines) + "\n"


# ---- faults ------------------------------------------------------------------------------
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
            for seed in _seeds(quick, 3):
                lv = "+".join(map(str, level)) if isinstance(level, tuple) else str(level)
                specs.append(RunSpec(f"{fault}-{lv}-s{seed}", "helix",
                                     {**base, **_fault_overrides(fault, level)}, seed, renderer,
                                     {"fault": fault, "renderer": renderer, "level": lv}))
    return specs


def faults_summary(rows: list[dict], out: Path, quick: bool) -> str:
    lines = ["# Study: faults — the fault matrix", "",
             f"Helix (the paper's settings), {_plant_words(rows)}, each fault at a few levels, "
             "3 seeds: how many runs "
             "completed, stopped safely (exit 3, velocity ramped to zero, log kept) or crashed; "
             "the image error and velocity error of the completed ones.", "",
             "| fault | level | completed | safe-stopped | diverged | crashed/error | "
             "image RMS (px) | vx | vy (mm/s) | position max (mm) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for (fault, level), rs in _group(rows, ("fault", "level")).items():
        done = [r for r in rs if r["status"] == "completed"]
        stop = sum(r["status"] == "stopped" for r in rs)
        div = sum(r["status"] == "diverged" for r in rs)
        crash = sum(r["status"] in ("crashed", "error") for r in rs)
        lines.append(f"| {fault} | {level} | {len(done)} | {stop} | {div} | {crash} | "
                     f"{fmt(_mean(done, 'image_rms_px'), 3)} | {fmt(_mean(done, 'vx_mae'))} | "
                     f"{fmt(_mean(done, 'vy_mae'))} | {fmt(_mean(done, 'position_max_mm'))} |")
    crashed = [r for r in rows if r["status"] in ("crashed", "error")]
    lines += ["", f"Crashed or failed runs: {len(crashed)}."
              + "".join(f"\n- `{r['id']}`: {r.get('stop_reason', '')}" for r in crashed), ""]
    return "\n".join(lines) + "\n"


STUDIES = {
    "anisotropy": Study("anisotropy", anisotropy_specs, anisotropy_summary),
    "latency": Study("latency", latency_specs, latency_summary),
    "calibration": Study("calibration", calibration_specs, calibration_summary),
    "faults": Study("faults", faults_specs, faults_summary),
}


def run_named(name: str, out_dir: str | Path, quick: bool = False, executor: str = "batch",
              workers: int | None = None, dask_address: str | None = None,
              renderer: str = "analytic", progress: bool = True, force: bool = False) -> Path:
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
    rows = run_study(specs, out, executor, workers, dask_address, progress, force=force)
    path = out / "summary.md"
    write_text_atomic(path, study.summarize(rows, out, quick))
    return path


__all__ = ["STUDIES", "Study", "run_named", "unstable"]
