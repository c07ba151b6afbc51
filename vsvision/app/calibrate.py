"""``vsvision calibrate``: intrinsics and hand-eye from LED images taken at known robot poses,
and ``--simulate`` views rendered by the PyBullet world to try it on.

The images go through the vision pipeline (detection, labelling, tracked from image to
image), the labelled LEDs of each image become a view (:mod:`vsvision.calib.intrinsics`), the
robot poses of ``poses.csv`` (the format ``vsvision render`` writes) give the hand-eye
transform (:mod:`vsvision.calib.handeye`).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..calib.handeye import estimate_hand_eye, hand_eye_error, hand_eye_residual
from ..calib.intrinsics import IntrinsicsResult, View, calibrate_intrinsics, usable_view
from ..calib.perturb import perturbed_camera
from ..camera import CameraIntrinsics, LensDistortion
from ..errors import ConfigError, InputError
from ..files.camera import load_camera, save_camera
from ..files.handeye import load_hand_eye, save_hand_eye
from ..geometry import make_pose, pose_to_xyzquat, so3_exp, xyzquat_to_pose
from ..io import write_csv_atomic
from ..target import LedCube
from .render import POSE_COLUMNS, write_png


@dataclass
class CalibrationReport:
    """What ``calibrate`` found: the intrinsic result, the hand-eye estimate (or None without
    poses), and the truth when the views were simulated."""

    intrinsics: IntrinsicsResult
    effector_from_cam: np.ndarray | None
    truth_camera: CameraIntrinsics | None = None
    truth_hand_eye: np.ndarray | None = None

    def lines(self) -> list[str]:
        """A human-readable summary."""
        r = self.intrinsics
        c = r.camera
        out = [f"{len(r.frames)} views, reprojection RMS {r.rms_px:.4f} px",
               f"fx {c.fx:.3f} ± {r.std['fx']:.3f}  fy {c.fy:.3f} ± {r.std['fy']:.3f}  "
               f"u0 {c.u0:.3f} ± {r.std['u0']:.3f}  v0 {c.v0:.3f} ± {r.std['v0']:.3f} px"]
        if "k1" in r.std:
            out.append(f"k1 {r.distortion['k1']:.4f} ± {r.std['k1']:.4f}  "
                       f"k2 {r.distortion['k2']:.4f} ± {r.std['k2']:.4f}")
        if self.truth_camera is not None:
            t = self.truth_camera
            line = (f"vs truth: fx {100 * (c.fx / t.fx - 1):+.3f} %  fy "
                    f"{100 * (c.fy / t.fy - 1):+.3f} %  u0 {c.u0 - t.u0:+.3f} px  v0 "
                    f"{c.v0 - t.v0:+.3f} px")
            if c.distortion is not None or t.distortion is not None:
                ec, et = (x.distortion or LensDistortion() for x in (c, t))
                line += f"  k1 {ec.k1 - et.k1:+.4f}  k2 {ec.k2 - et.k2:+.4f}"
            out.append(line)
        if self.effector_from_cam is not None:
            t = self.effector_from_cam[:3, 3] * 1e3
            out.append(f"hand-eye translation [{t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}] mm")
            if self.truth_hand_eye is not None:
                dt, dr = hand_eye_error(self.effector_from_cam, self.truth_hand_eye)
                out.append(f"hand-eye vs truth: {dt:.2f} mm, {dr:.3f} deg")
        return out


def read_poses(path: str | os.PathLike, field: str = "even") -> dict[int, np.ndarray]:
    """``poses.csv`` → {frame: world_from_effector (4, 4)} for the rows of ``field``."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise InputError(f"{path}: cannot read poses: {exc.strerror or exc}") from None
    need = {"frame", "field", *(c for c in POSE_COLUMNS if c.startswith("eff_"))}
    if not rows or not need <= set(rows[0]):
        missing = sorted(need - set(rows[0])) if rows else sorted(need)
        raise InputError(f"{path}: not a poses table (missing columns: {', '.join(missing)})")
    out = {}
    for i, r in enumerate(rows, start=2):
        if r["field"] not in (field, "frame"):
            continue
        try:
            frame = int(r["frame"])
            vals = np.array([float(r[f"eff_{k}"]) for k in
                             ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")])
        except ValueError:
            raise InputError(f"{path}: line {i}: not a number in a pose column") from None
        if not np.isfinite(vals).all() or not 0.9 < np.linalg.norm(vals[3:]) < 1.1:
            raise InputError(f"{path}: line {i}: invalid pose (a unit quaternion is needed)")
        vals[3:] /= np.linalg.norm(vals[3:])
        out[frame] = xyzquat_to_pose(vals)
    return out


def views_from_images(inputs: list[str], guess: CameraIntrinsics, cube: LedCube, field: str,
                      face: str, cold_start_tol_px: float = 2.0
                      ) -> tuple[list[View], tuple[int, int]]:
    """Run the vision pipeline over the images (labels tracked from image to image, cold
    starts checked against ``guess`` within ``cold_start_tol_px``); one view per image."""
    from ..vision.pipeline import VisionPipeline, named_field
    from ..vision.readers import iter_images

    pipe = VisionPipeline(guess, cube, field, face, cold_start_tol_px=cold_start_tol_px,
                          mode="field", backoff=False)
    views: list[View] = []
    sizes: set[tuple[int, int]] = set()
    for k, (source, img) in enumerate(iter_images(list(inputs))):
        frame, parity = named_field(source, k)
        if parity is not None and parity != field:
            continue
        res = pipe.process(img, frame, source, parity)
        lab = res.ids >= 0
        views.append(View(res.frame, res.ids[lab].copy(), res.blobs.uv[lab].copy()))
        sizes.add((res.image.shape[1], res.image.shape[0]))
    if len(sizes) > 1:
        raise InputError(f"images of different sizes: {sorted(sizes)}")
    return views, sizes.pop() if sizes else (guess.width, guess.height)


def robust_intrinsics(views: list[View], cube: LedCube, size: tuple[int, int],
                      distortion: bool, source: str, max_view_rms_px: float = 1.0
                      ) -> IntrinsicsResult:
    """:func:`calibrate_intrinsics` that drops views fitting much worse than the others
    (mislabelled LEDs): per-view RMS above ``max(max_view_rms_px, 5 × median)``, twice."""
    res = calibrate_intrinsics(views, cube, size, distortion, source)
    for _ in range(2):
        bad = res.per_view_rms_px > max(max_view_rms_px, 5 * float(np.median(res.per_view_rms_px)))
        if not bad.any():
            break
        keep = set(res.frames[~bad].tolist())
        views = [v for v in views if v.frame in keep]
        res = calibrate_intrinsics(views, cube, size, distortion, source)
    return res


def calibrate(inputs: list[str], out: str | os.PathLike, poses: str | os.PathLike | None,
              guess: CameraIntrinsics, cube: LedCube, field: str = "even", face: str = "front",
              distortion: bool = False, max_views: int | None = None,
              hand_eye_out: str | os.PathLike | None = None,
              truth: tuple[CameraIntrinsics, np.ndarray] | None = None) -> CalibrationReport:
    """Calibrate from images (and robot poses), write the camera file (and the hand-eye file).

    ``max_views``: use at most this many views, evenly spread over the sequence.
    """
    src = ", ".join(str(i) for i in inputs)

    def pick(views: list[View], limit: int | None) -> list[View]:
        usable = [v for v in views if usable_view(v, cube) is not None]    # as OpenCV can use
        if limit is not None and len(usable) > limit:
            idx = np.unique(np.linspace(0, len(usable) - 1, limit).round().astype(int))
            usable = [usable[i] for i in idx]
        return usable

    # Two passes: labels with the guess (cold starts loosely checked, the intrinsics being
    # uncertain), a calibration from every usable view without those that fit badly (a few
    # views spread over a tour cannot correct a coarse guess); then labels again with that
    # calibration (strictly checked), and the final calibration from at most max_views.
    views, size = views_from_images(inputs, guess, cube, field, face, cold_start_tol_px=15.0)
    first = robust_intrinsics(pick(views, None), cube, size, distortion, src)
    views, size = views_from_images(inputs, first.camera, cube, field, face)
    res = robust_intrinsics(pick(views, max_views), cube, size, distortion, src)
    if res.rms_px > 1.0:
        raise InputError(f"{src}: reprojection RMS {res.rms_px:.2f} px after calibration: the "
                         f"LEDs are mislabelled or the views do not show the cube model")
    prov = {"source": src, "views": len(res.frames), "rms_px": res.rms_px,
            **{f"std_{k}": v for k, v in res.std.items()}}
    save_camera(res.camera, out, distortion=res.distortion if distortion else None,
                provenance=prov)
    eff = None
    if poses is not None:
        robot = read_poses(poses, field)
        missing = [int(f) for f in res.frames if int(f) not in robot]
        if missing:
            raise InputError(f"{poses}: no robot pose for frame(s) "
                             f"{', '.join(map(str, missing[:5]))}: poses and images do not match")
        if len(res.frames) < MIN_HAND_EYE_VIEWS:
            raise InputError(f"{poses}: the hand-eye transform needs {MIN_HAND_EYE_VIEWS} or "
                             f"more views, the calibration kept {len(res.frames)} (the camera "
                             f"file is written; give more views, e.g. --views "
                             f"{MIN_HAND_EYE_VIEWS})")
        world_from_eff = np.stack([robot[int(f)] for f in res.frames])
        eff = estimate_hand_eye(world_from_eff, res.cam_from_cube, source=str(poses))
        t_mm, r_deg = hand_eye_residual(world_from_eff, res.cam_from_cube, eff)
        if not np.isfinite(eff).all():
            raise InputError(f"{poses}: the hand-eye transform is undetermined by these "
                             f"{len(res.frames)} views (their rotations too few or too alike)")
        if not (t_mm <= MAX_HAND_EYE_RESIDUAL_MM and r_deg <= MAX_HAND_EYE_RESIDUAL_DEG):
            raise InputError(f"{poses}: the views disagree with the robot poses by {t_mm:.1f} mm "
                             f"and {r_deg:.2f}° RMS after the hand-eye fit (more than "
                             f"{MAX_HAND_EYE_RESIDUAL_MM:g} mm or {MAX_HAND_EYE_RESIDUAL_DEG:g}°): "
                             f"mislabelled LEDs, or poses that do not belong to the images")
        he = Path(hand_eye_out) if hand_eye_out else Path(out).with_name(
            Path(out).stem + "_hand_eye.toml")
        save_hand_eye(eff, he, provenance={"source": str(poses), "views": len(res.frames)})
    return CalibrationReport(res, eff, *(truth if truth else (None, None)))


#: The largest disagreement of the views with the robot poses a calibration accepts: RMS
#: spread of the target's pose in the world after the hand-eye fit.
MAX_HAND_EYE_RESIDUAL_MM = 5.0
#: The fewest views a hand-eye transform is estimated from: with fewer, views fit a wrong
#: transform as well as the right one (4 simulated views: 0.4 m off with a small residual).
MIN_HAND_EYE_VIEWS = 6
MAX_HAND_EYE_RESIDUAL_DEG = 0.5
#: The fewest fields a simulated tour is rendered with: sampled more coarsely, consecutive
#: fields are too far apart for the labels to be tracked from one to the next.
MIN_TOUR_FIELDS = 160


def simulated_orbit(cube: LedCube, n: int) -> np.ndarray:
    """``cube_from_cam`` (n, 4, 4): a smooth tour in front of the cube — orbiting ±0.6 rad
    about its vertical axis (one or two sides in view), 0.6–0.85 m away, tilting ±0.12 rad,
    turning ±0.15 rad and rolling ±0.35 rad about the optical axis."""
    s = np.linspace(0.0, 1.0, n)
    out = []
    for si in s:
        base = cube.nominal_view("front", 0.725 + 0.125 * np.sin(2 * np.pi * 2 * si),
                                 0.6 * np.sin(2 * np.pi * si))
        tilt = so3_exp(np.array([0.12 * np.sin(2 * np.pi * 3 * si + 0.4),
                                 0.15 * np.sin(2 * np.pi * 2 * si + 1.1),
                                 0.35 * np.sin(2 * np.pi * 1.5 * si)]))
        out.append(base @ make_pose(tilt, np.zeros(3)))
    return np.stack(out)


def simulate_views(out_dir: str | os.PathLike, n_views: int, seed: int = 0,
                   experiment: str = "helix", frames_per_view: int = 8,
                   camera: CameraIntrinsics | None = None
                   ) -> tuple[CameraIntrinsics, np.ndarray, int]:
    """Render a smooth tour of ``n_views · frames_per_view`` (at least :data:`MIN_TOUR_FIELDS`)
    even fields with a camera whose
    intrinsics are drawn from ``seed`` (fx, fy with sd 2 %, u0, v0 with sd 4 px around
    ``camera``, default ``calibration/camera.toml``; its lens' distortion rendered as it is),
    writing ``fNNNNNN_even.png``, ``poses.csv``, and the truth (``truth_camera.toml``,
    ``truth_hand_eye.toml``).

    Returns
    -------
    The true camera, the true ``effector_from_cam``, and the number of fields written.
    """
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup

    if n_views < 3:
        raise ConfigError(f"--simulate needs 3 or more views, got {n_views}")
    # the cube nearer the middle of the gantry's x travel, so that the tour stays in reach
    cfg, path = load_experiment(experiment, {"sensor.fast": True,
                                             "world.cube_position_m": [-0.1, 0.6, 1.0]})
    setup = build_setup(cfg, path)
    rng = np.random.default_rng(seed)
    true_cam, _ = perturbed_camera(setup.camera if camera is None else camera, rng, 0.02, 4.0)
    setup = replace(setup, camera=true_cam)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = max(n_views * frames_per_view, MIN_TOUR_FIELDS)
    world = setup.make_world(rng)
    rows = []
    try:
        for k, cube_from_cam in enumerate(simulated_orbit(setup.cube, n)):
            world.reset(setup.world_from_cube @ cube_from_cam)
            write_png(out / f"f{k:06d}_even.png", world.render_field("even"))
            eff = pose_to_xyzquat(world.world_from_effector)
            cam = pose_to_xyzquat(world.world_from_cam)
            rows.append((k, "even", f"{k * cfg.timing.frame_period_s:.6f}",
                         *(f"{v:.9f}" for v in eff), *(f"{v:.9f}" for v in cam)))
    finally:
        world.close()
        write_csv_atomic(out / "poses.csv", POSE_COLUMNS, rows)
    save_camera(true_cam, out / "truth_camera.toml", provenance={"seed": int(seed)})
    save_hand_eye(setup.effector_from_cam, out / "truth_hand_eye.toml")
    return true_cam, setup.effector_from_cam, n


def load_truth(folder: Path) -> tuple[CameraIntrinsics, np.ndarray] | None:
    """The truth files ``simulate_views`` writes, if present."""
    c, h = folder / "truth_camera.toml", folder / "truth_hand_eye.toml"
    return (load_camera(c), load_hand_eye(h)) if c.is_file() and h.is_file() else None


__all__ = ["CalibrationReport", "calibrate", "read_poses", "simulate_views", "simulated_orbit",
           "views_from_images"]
