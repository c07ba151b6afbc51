"""The calibration study: where tracking degrades and where the loop goes unstable."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..files.camera import save_camera
from ..paper import fmt
from .common import (
    group_rows,
    plant_words,
    unstable,
    write_plot,
)
from .predict import stability_limit
from .runner import RunSpec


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
    by = group_rows(rows, ("parameter",))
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
             "", f"Helix, {plant_words(rows)}, λ = 0.2 per sample, latency compensated, s* "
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
    by = group_rows(rows, ("parameter",))

    names = {"fx_pct": "fx", "fy_pct": "fy", "depth_pct": "depth Ẑ", "u0_px": "u0",
             "v0_px": "v0"}
    styles = {"fx_pct": "-o", "fy_pct": "--s", "depth_pct": ":^", "u0_px": "-o", "v0_px": "--s"}

    def draw(plt):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
        for ax, pars, unit in ((axes[0], ("fx_pct", "fy_pct", "depth_pct"), "%"),
                               (axes[1], ("u0_px", "v0_px"), "px")):
            for par in pars:
                rs = sorted(by.get((par,), []), key=lambda r: float(r["error"]))
                if not rs:
                    continue
                ax.plot([float(r["error"]) for r in rs],
                        [float(r["position_rms_mm"]) for r in rs], styles[par],
                        label=names[par])
                bad = [r for r in rs if unstable(r)]
                if bad:
                    ax.plot([float(r["error"]) for r in bad],
                            [float(r["position_rms_mm"]) for r in bad], "x", color="red",
                            ms=9, label=f"{names[par]}: unstable")
            ax.set_xlabel(f"calibration error ({unit})")
            ax.set_ylabel("position error RMS (mm)")
            ax.set_yscale("log")
            ax.legend(fontsize=8)
        return fig

    name = write_plot(out, "calibration_errors", draw)
    lines.append(f"![calibration errors]({name})")
    return "\n".join(lines) + "\n"


__all__ = ["calibration_findings", "calibration_specs", "calibration_summary"]
