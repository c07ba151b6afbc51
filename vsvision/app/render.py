"""``vsvision render``: move the camera open-loop along an experiment's motion and write the
rendered fields (or interlaced frames) with their ground truth.

Output: ``fNNNNNN_even.png`` and ``fNNNNNN_odd.png`` (or ``fNNNNNN.png`` interlaced frames),
``truth.csv`` (``frame, field, t_s, led_id, u_px, v_px, visible``; coordinates in each field's
own grid) and ``poses.csv`` (``frame, field, t_s``, then world-from-effector and world-from-camera
as ``x_m, y_m, z_m, qx, qy, qz, qw``). Both tables are written atomically, also when the run
is interrupted, with every field rendered so far.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..geometry import pose_to_xyzquat
from ..io import write_bytes_atomic, write_csv_atomic
from ..outdir import claim_folder, release_folder
from ..servo.setup import Setup
from ..vision.fields import interleave

TRUTH_COLUMNS = ("frame", "field", "t_s", "led_id", "u_px", "v_px", "visible")
POSE_COLUMNS = ("frame", "field", "t_s",
                *(f"eff_{k}" for k in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")),
                *(f"cam_{k}" for k in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")))


def write_png(path: Path, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise InputError(f"{path}: cannot encode image")
    write_bytes_atomic(path, buf.tobytes())


def advance(world, motion, t0: float, dt: float) -> None:
    """Drive ``world`` open-loop along ``motion`` from ``t0`` for ``dt`` seconds, the screw
    re-evaluated at every one of the world's substeps (mid-substep)."""
    n = max(1, int(round(dt / world.substep_s)))
    h = dt / n
    for i in range(n):
        world.step(motion.screw_at(t0 + (i + 0.5) * h)[0], h)


def render_sequence(setup: Setup, out_dir: str | os.PathLike, n_frames: int | None = None,
                    interlaced: bool = False, seed: int = 0, progress=True,
                    overwrite: bool = False) -> int:
    """Render ``n_frames`` frames (default: the experiment's duration) into ``out_dir`` (the
    command's own folder: a rerun replaces it; other files there need ``overwrite``).

    Returns
    -------
    The number of frames written.
    """
    from ..progress import progress_bar

    out = Path(out_dir)
    tm = setup.cfg.timing
    n = setup.n_frames() if n_frames is None else int(n_frames)
    if n < 1:
        raise InputError(f"--frames must be at least 1, got {n}")
    listed = claim_folder(out_dir, overwrite)
    written: list[str] = ["truth.csv", "poses.csv"]
    world = setup.make_world(np.random.default_rng(seed))
    truth: list[tuple] = []
    poses: list[tuple] = []
    done = 0
    bar = progress_bar(n, f"render {setup.cfg.name}", "frame", progress)
    try:
        for k in range(n):
            bar.update()
            t_k = k * tm.frame_period_s
            fields = {}
            for parity, t in (("even", t_k), ("odd", t_k + tm.field_offset_s)):
                if parity == "odd":
                    advance(world, setup.motion, t_k, tm.field_offset_s)
                img = world.render_field(parity)
                fields[parity] = img
                uv, vis = world.led_truth(parity)
                for i in range(8):
                    fin = bool(np.isfinite(uv[i]).all())
                    truth.append((k, parity, f"{t:.6f}", i, f"{uv[i, 0]:.6f}" if fin else "",
                                  f"{uv[i, 1]:.6f}" if fin else "", int(vis[i])))
                eff = pose_to_xyzquat(world.world_from_effector)
                cam = pose_to_xyzquat(world.world_from_cam)
                poses.append((k, parity, f"{t:.6f}", *(f"{v:.9f}" for v in eff),
                              *(f"{v:.9f}" for v in cam)))
                if not interlaced:
                    write_png(out / f"f{k:06d}_{parity}.png", img)
                    written.append(f"f{k:06d}_{parity}.png")
            if interlaced:
                write_png(out / f"f{k:06d}.png", interleave(fields["even"], fields["odd"]))
                written.append(f"f{k:06d}.png")
            advance(world, setup.motion, t_k + tm.field_offset_s,
                    tm.frame_period_s - tm.field_offset_s)
            done = k + 1
    finally:
        bar.close()
        world.close()
        write_csv_atomic(out / "truth.csv", TRUTH_COLUMNS, truth)
        write_csv_atomic(out / "poses.csv", POSE_COLUMNS, poses)
        release_folder(out, written, listed)
    return done
