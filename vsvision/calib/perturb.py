"""Coarse calibrations for studies: perturbed camera files drawn reproducibly from a seed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..camera import CameraIntrinsics
from ..files.camera import save_camera


def perturbed_camera(cam: CameraIntrinsics, rng: np.random.Generator, f_rel_sd: float = 0.03,
                     c_px_sd: float = 5.0) -> tuple[CameraIntrinsics, dict]:
    """A copy of ``cam`` with fx, fy scaled by ``1 + N(0, f_rel_sd)`` each and u0, v0 moved by
    ``N(0, c_px_sd)`` px each; returns it and the offsets drawn."""
    d = {"dfx_rel": float(rng.normal(0, f_rel_sd)), "dfy_rel": float(rng.normal(0, f_rel_sd)),
         "du0_px": float(rng.normal(0, c_px_sd)), "dv0_px": float(rng.normal(0, c_px_sd))}
    return cam.perturbed(**d), d


def write_perturbed(cam: CameraIntrinsics, n: int, seed: int, out_dir: str | Path,
                    f_rel_sd: float = 0.03, c_px_sd: float = 5.0) -> list[Path]:
    """Write ``coarse_000.toml`` … into ``out_dir``: ``n`` perturbed copies of ``cam``, each
    with its offsets, the seed and its index in ``[provenance]``."""
    rng = np.random.default_rng(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        c, d = perturbed_camera(cam, rng, f_rel_sd, c_px_sd)
        p = out / f"coarse_{i:03d}.toml"
        save_camera(c, p, provenance={"seed": int(seed), "index": i, "f_rel_sd": f_rel_sd,
                                      "c_px_sd": c_px_sd, **d})
        paths.append(p)
    return paths


__all__ = ["perturbed_camera", "write_perturbed"]
