"""The closed loop: reference, (delayed) measurements, latency compensation, the tracking law
(eq. 4) and the plant, step by step; and its log.

Timing (NOTES.md): step k starts at ``t_k = k·Δt``; the field used is exposed at ``t_k`` (even)
or ``t_k + field_offset_s`` (odd), timestamped at mid-exposure, and usable ``latency_s`` later
(:class:`vsvision.plant.latency.DelayLine`); the command ``T_k`` is computed at ``t_k`` from the
newest usable field and held over ``[t_k, t_k + Δt)``. Before t = 0 the camera rests at the start
pose with the vision running, so the line holds fields from then and the first command has one.

What does not depend on measurements is computed once per run, vectorised over all steps:
s*(t_k), ds*/dt, the reference depths, the feature weights along the reference, and — when L̂ is
taken at the reference with reference-based depths (the paper's choice) — L̂⁺ and its condition.
A step recomputes L̂⁺ only when it must (a weighted feature not measured, ``current``/``mean``
interaction, ``truth`` depth).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..camera import CameraIntrinsics
from ..control.interaction import interaction_matrix_px
from ..control.law import (
    border_margin_px,
    feature_weights,
    saturate,
    tracking_law,
    weighted_pinv,
)
from ..control.predict import KalmanPredictor, predict_from_commands
from ..geometry import invert_pose
from ..plant.latency import DelayLine
from ..reference.features import feature_reference
from .setup import Setup


@dataclass
class RunLog:
    """Everything the loop did, one row per step k (n steps).

    Attributes
    ----------
    t : (n,) s.  s : (n, 8, 2) px, the (delayed, compensated) features the law used, NaN
    where unused.  s_meas : (n, 8, 2) px, the raw measurement used (before compensation).
    t_meas : (n,) exposure time of that measurement, s.  s_ref : (n, 8, 2) px, s*(t_k).
    s_true : (n, 8, 2) px, the true LED images at t_k (true camera), NaN out of view.
    T, T_ref : (n, 6) applied and desired screws (m/s, rad/s, camera frame).
    pose, pose_ref : (n, 4, 4) world-from-camera, true and desired.
    weights : (n, 8).  cond : (n,) condition number of the weighted L̂.
    scale : (n,) saturation factor (controller and plant; 1: none).
    status : ``completed``, ``stopped`` or ``interrupted``.  stop_reason : why not completed.
    wall_s : seconds the loop took.
    """

    t: np.ndarray
    s: np.ndarray
    s_meas: np.ndarray
    t_meas: np.ndarray
    s_ref: np.ndarray
    s_true: np.ndarray
    T: np.ndarray
    T_ref: np.ndarray
    pose: np.ndarray
    pose_ref: np.ndarray
    weights: np.ndarray
    cond: np.ndarray
    scale: np.ndarray
    status: str = "completed"
    stop_reason: str = ""
    wall_s: float = 0.0
    images: list = field(default_factory=list)

    @property
    def n(self) -> int:
        """Steps logged."""
        return len(self.t)

    def truncated(self, k: int) -> RunLog:
        """The first ``k`` steps."""
        kw = {f: getattr(self, f)[:k] for f in ARRAY_FIELDS}
        return RunLog(**kw, status=self.status, stop_reason=self.stop_reason,
                      wall_s=self.wall_s, images=self.images[:k])

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays for ``log.npz``."""
        return {f: getattr(self, f) for f in ARRAY_FIELDS}


ARRAY_FIELDS = ("t", "s", "s_meas", "t_meas", "s_ref", "s_true", "T", "T_ref", "pose",
                "pose_ref", "weights", "cond", "scale")


class StopRun(Exception):
    """Raised inside the loop to stop it safely; carries the reason."""


def field_camera(cam_even: CameraIntrinsics, parity: str) -> CameraIntrinsics:
    """Intrinsics of field ``parity`` from those of the even field."""
    return cam_even if parity == "even" else cam_even.other_field("even")


@dataclass
class Plan:
    """The measurement-independent part of a run (see the module docstring)."""

    t: np.ndarray
    ref: object            # FeatureReference at t_k
    ref_exposed: object    # FeatureReference at the fields' exposure times
    depth: np.ndarray      # (n, 8) Ẑ (NaN for depth = truth)
    weights: np.ndarray    # (n, 8)
    pinv: np.ndarray | None
    cond: np.ndarray | None
    rank: np.ndarray | None
    gain_per_s: float
    cam: CameraIntrinsics  # controller's field intrinsics


def make_plan(setup: Setup) -> Plan:
    """Reference, weights and (when possible) L̂⁺ along the whole run."""
    cfg = setup.cfg
    tm, c = cfg.timing, cfg.controller
    dt = tm.frame_period_s
    n = setup.n_frames()
    t = np.arange(n) * dt
    parity = tm.field
    off = tm.field_offset_s if parity == "odd" else 0.0
    cam = field_camera(setup.ctrl_camera, parity)
    cam0_from_cube = invert_pose(setup.world_from_cam0) @ setup.world_from_cube
    ref = feature_reference(setup.motion, t, cam, setup.cube, cam0_from_cube)
    ref_e = ref if off == 0 else feature_reference(setup.motion, t + off, cam, setup.cube,
                                                   cam0_from_cube)
    cube_from_cam = invert_pose(cam0_from_cube) @ ref.cam0_from_cam
    facing = setup.cube.facing_cos(cube_from_cam)
    margin = border_margin_px(ref.s, cam.width, cam.height)
    w = feature_weights(facing, margin, tuple(c.weights.facing_cos_ramp),
                        tuple(c.weights.border_ramp_px)) * ref.visible
    if c.depth == "reference":
        depth = ref.depth
    elif c.depth == "biased":
        depth = ref.depth * (1.0 + c.depth_bias)
    elif c.depth == "constant":
        z0 = c.depth_m if c.depth_m is not None else float(ref.depth[0][ref.visible[0]].mean())
        depth = np.full_like(ref.depth, z0)
    else:
        depth = np.full_like(ref.depth, np.nan)
    pinv = cond = rank = None
    if c.interaction_at == "reference" and c.depth != "truth":
        lhat = interaction_matrix_px(ref.s, depth, cam)
        pinv, cond, rank = weighted_pinv(lhat, w)
    return Plan(t, ref, ref_e, depth, w, pinv, cond, rank, c.gain_1_s(dt), cam)


def _commands_since(t_e: float, t_now: float, t_log: np.ndarray, T_log: np.ndarray, k: int,
                    dt: float) -> tuple[list, list]:
    """Screws applied over [t_e, t_now) and how long each (steps before k; rest before 0)."""
    screws, durs = [], []
    j0 = max(0, math.floor((t_e + 1e-9) / dt))
    for j in range(j0, k):
        a, b = max(t_log[j], t_e), min(t_log[j] + dt, t_now)
        if b > a:
            screws.append(T_log[j])
            durs.append(b - a)
    return screws, durs


def run_loop(setup: Setup, plant, plan: Plan | None = None, progress: bool = True,
             keep_images: bool = False) -> RunLog:
    """Run the closed loop of ``setup`` on ``plant`` (a :class:`vsvision.plant.Plant`).

    A safe stop (L̂ rank-deficient or more ill-conditioned than ``controller.max_condition``,
    a joint position limit) ends the run early with ``status = "stopped"``; Ctrl-C ends it with
    ``"interrupted"``. Either way the log holds every step done.
    """
    from tqdm import tqdm

    cfg = setup.cfg
    tm, c = cfg.timing, cfg.controller
    plan = plan or make_plan(setup)
    dt = tm.frame_period_s
    n = len(plan.t)
    parity = tm.field
    off = tm.field_offset_s if parity == "odd" else 0.0
    cam = plan.cam
    ref, ref_e = plan.ref, plan.ref_exposed
    s_ref_flat = ref.s.reshape(n, 16)
    ds_flat = ref.ds.reshape(n, 16)
    lam, ff = plan.gain_per_s, c.feed_forward
    comp = c.latency_compensation
    planned = plan.pinv is not None
    pts_cube = setup.cube.points
    cam_true = field_camera(setup.camera, parity)

    log = RunLog(t=plan.t.copy(), s=np.full((n, 8, 2), np.nan), s_meas=np.full((n, 8, 2), np.nan),
                 t_meas=np.full(n, np.nan), s_ref=ref.s.copy(), s_true=np.full((n, 8, 2), np.nan),
                 T=np.zeros((n, 6)), T_ref=ref.screw.copy(), pose=np.zeros((n, 4, 4)),
                 pose_ref=setup.world_from_cam0 @ ref.cam0_from_cam, weights=np.zeros((n, 8)),
                 cond=np.full(n, np.nan), scale=np.ones(n))
    line = DelayLine(tm.latency_s)
    kf = (KalmanPredictor(8, c.kalman_accel_px_s2, c.kalman_meas_px, reset_after_s=4 * dt)
          if comp == "kalman" else None)
    last_kf_t = -np.inf

    plant.reset(setup.world_from_cam0)
    # Pre-roll: the camera rests at the start pose, fields exposed before t = 0 enter the line.
    n_pre = int(math.ceil((tm.latency_s + off) / dt - 1e-9)) + 1
    for j in range(-n_pre, 0):
        line.push(j * dt + off, plant.measure(parity))

    def true_image(pose: np.ndarray) -> np.ndarray:
        pc = transform(pose)
        uv = cam_true.project(pc)
        uv[~(setup.cube.visible(invert_pose(pose) @ setup.world_from_cube)
             & cam_true.in_image(uv))] = np.nan
        return uv

    def transform(pose: np.ndarray) -> np.ndarray:
        cam_from_cube = invert_pose(pose) @ setup.world_from_cube
        return pts_cube @ cam_from_cube[:3, :3].T + cam_from_cube[:3, 3]

    wall0 = time.perf_counter()
    k = 0
    bar = tqdm(total=n, unit="step", disable=None if progress else True, leave=False)
    try:
        for k in range(n):
            tk = plan.t[k]
            pose_k = plant.world_from_cam.copy()
            log.pose[k] = pose_k
            if off == 0:
                uv_new = plant.measure(parity)
                line.push(tk, uv_new)
                if keep_images:
                    log.images.append(getattr(plant, "last_image", None))
            got = line.ready(tk)
            t_e, uv_m = got
            log.t_meas[k], log.s_meas[k] = t_e, uv_m
            j_e = min(max(int(round((t_e - off) / dt)), 0), n - 1)
            # ---- latency compensation: the features the law compares with s*(t_k)
            if comp == "none":
                s_used = uv_m
            elif comp == "aligned":
                # the measurement against s* at its own exposure: e = s(t_e) - s*(t_e)
                s_used = uv_m - (ref_e.s[j_e] if t_e >= 0 else ref.s[0]) + ref.s[k]
            elif comp == "kalman":
                if t_e > last_kf_t:
                    kf.update(t_e, uv_m)
                    last_kf_t = t_e
                s_used = kf.predict(tk, tm.latency_s + off + 4 * dt)
            else:                                              # commanded
                z_e = plan.depth[j_e] if c.depth != "truth" else \
                    transform(log.pose[j_e] if t_e >= 0 else setup.world_from_cam0)[:, 2]
                screws, durs = _commands_since(t_e, tk, plan.t, log.T, k, dt)
                s_used = predict_from_commands(uv_m, z_e, cam, screws, durs) if screws \
                    else uv_m
            avail = np.isfinite(s_used).all(axis=1)
            w_plan = plan.weights[k]
            w = np.where(avail, w_plan, 0.0)
            if planned and avail[w_plan > 0].all():
                pinv, cond, rank = plan.pinv[k], plan.cond[k], plan.rank[k]
            else:
                if c.depth == "truth":
                    z = transform(pose_k)[:, 2]
                else:
                    z = plan.depth[k]
                s_fill = np.where(avail[:, None], s_used, ref.s[k])
                if c.interaction_at == "current":
                    lhat = interaction_matrix_px(s_fill, z, cam)
                elif c.interaction_at == "mean":
                    lhat = 0.5 * (interaction_matrix_px(s_fill, z, cam)
                                  + interaction_matrix_px(ref.s[k], z, cam))
                else:
                    lhat = interaction_matrix_px(ref.s[k], z, cam)
                pinv, cond, rank = weighted_pinv(lhat, w)
            log.weights[k] = w
            log.cond[k] = cond
            if rank < 6 or not cond <= c.max_condition:
                raise StopRun(f"L̂ {'rank ' + str(int(rank)) if rank < 6 else 'condition'} "
                              f"{cond:.3g} > controller.max_condition = {c.max_condition:g} at "
                              f"t = {tk:.2f} s ({int((w > 0).sum())} features in use)")
            e = s_used.reshape(16) - s_ref_flat[k]
            screw = tracking_law(pinv, e, ds_flat[k], lam, ff)
            screw, scale = saturate(screw, c.max_linear_m_s, c.max_angular_rad_s)
            used = w > 0
            log.s[k][used] = s_used[used]
            # ---- apply over [t_k, t_k + Δt), exposing the odd field on the way
            if off > 0:
                r1 = plant.step(screw, off)
                uv_new = plant.measure(parity)
                line.push(tk + off, uv_new)
                if keep_images:
                    log.images.append(getattr(plant, "last_image", None))
                r2 = plant.step(screw, dt - off)
                reps = (r1, r2)
            else:
                reps = (plant.step(screw, dt),)
            log.T[k] = screw * min(r.scale for r in reps)
            log.scale[k] = float(scale) * min(r.scale for r in reps)
            log.s_true[k] = true_image(pose_k)
            bar.update()
            if any(r.position_limited for r in reps):
                raise StopRun(f"a joint reached its position limit at t = {tk:.2f} s")
        k = n
    except StopRun as stop:
        log.status, log.stop_reason = "stopped", str(stop)
    except KeyboardInterrupt:
        log.status, log.stop_reason = "interrupted", "interrupted by the user (Ctrl-C)"
    finally:
        bar.close()
    log.wall_s = time.perf_counter() - wall0
    return log if k == n else log.truncated(k)


__all__ = ["Plan", "RunLog", "field_camera", "make_plan", "run_loop"]
