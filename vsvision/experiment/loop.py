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
    smoothstep,
    tracking_law,
    weighted_pinv,
    weighted_pinvs,
)
from ..control.predict import KalmanPredictor, predict_from_commands
from ..errors import ConfigError
from ..geometry import invert_pose, se3_log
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
    t_meas : (n,) exposure time of that measurement, s.  s_ref : (n, 8, 2) px, s*(t_k) (plus
    the entry offsets of features re-anchored as they entered, ``reanchor_entering``).
    s_true : (n, 8, 2) px, the true LED images at t_k (true camera), NaN out of view.
    T, T_ref : (n, 6) applied and desired screws (m/s, rad/s, camera frame); T_ref is T*(t_k).
    T_held : (n, 6) the desired screw held over [t_k, t_k+1) (takes the desired pose from t_k
        to t_k+1 exactly; what a sampled command can follow).
    T_fb : (n, 6) the feedback part of the command, ``-λ·L̂⁺·e`` (before saturation).
    switch_jump : (n,) where the weights changed, the norm of the command change due to the
        weight change alone (same errors and L̂, previous weights); 0 elsewhere.
    pose, pose_ref : (n, 4, 4) world-from-camera, true and desired.
    weights : (n, 8).  cond : (n,) condition number of the weighted L̂.
    depth : (n, 8) the depths Ẑ in L̂, m.  depth_true : (n, 8) the true depths at t_k, m.
    scale : (n,) saturation factor (controller and plant; 1: none).
    status : ``completed``, ``stopped`` (a safe stop), ``diverged`` (the loop diverged:
        :func:`vsvision.experiment.metrics.divergence`) or ``interrupted``.  stop_reason :
        why not completed.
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
    T_held: np.ndarray
    T_fb: np.ndarray
    switch_jump: np.ndarray
    pose: np.ndarray
    pose_ref: np.ndarray
    weights: np.ndarray
    cond: np.ndarray
    depth: np.ndarray
    depth_true: np.ndarray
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


ARRAY_FIELDS = ("t", "s", "s_meas", "t_meas", "s_ref", "s_true", "T", "T_ref", "T_held",
                "T_fb", "switch_jump", "pose",
                "pose_ref", "weights", "cond", "depth", "depth_true", "scale")


class StopRun(Exception):
    """Raised inside the loop to stop it safely; carries the reason."""


class DivergedRun(StopRun):
    """Raised inside the loop when it has diverged and ``controller.stop_on_divergence``."""


def latency_steps(timing) -> int:
    """The measurement's delay in whole steps (at least), from exposure to use."""
    off = timing.field_offset_s if timing.field == "odd" else 0.0
    return int(math.ceil((timing.latency_s + off) / timing.frame_period_s - 1e-9))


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
    ds_ff: np.ndarray      # (n, 8, 2) px/s, the image rate fed forward
    anchored: bool = False  # built from the first field
    pinv_fb: np.ndarray | None = None   # damped L̂⁺ for the error (controller.damping)
    ff_screw: np.ndarray | None = None  # (n, 6) the feed-forward L̂⁺·ds*/dt along the plan
    step_screw: np.ndarray | None = None  # (n, 6) the desired screw held over each step


def anchored_points(setup: Setup, first_uv: np.ndarray) -> np.ndarray:
    """The LEDs in the start camera frame (8, 3), m, as the controller sees them in its first
    field ``first_uv`` (8, 2) px: each measured LED back-projected with the believed
    intrinsics at its model depth. A calibration error maps the camera-frame points linearly,
    ``p ↦ K̂⁻¹K·p`` (first two rows affine in x/z, y/z); that map is fitted on the measured LEDs
    (least squares, 3 or more) and applied to the others, so that all eight stay one
    consistent set."""
    cam = field_camera(setup.ctrl_camera, setup.cfg.timing.field)
    cam0_from_cube = invert_pose(setup.world_from_cam0) @ setup.world_from_cube
    model = setup.cube.points_in_camera(cam0_from_cube)
    pts = model.copy()
    ok = np.isfinite(first_uv).all(axis=1)
    xy = cam.pixels_to_normalized(first_uv[ok])
    pts[ok] = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) * model[ok, 2:3]
    if 3 <= ok.sum() < len(ok):
        # x_a = a·x + b·z (and y likewise), with z kept: fit (a, b) per row on the measured.
        for r in (0, 1):
            m = np.stack([model[ok, r], model[ok, 2]], axis=1)
            coef, *_ = np.linalg.lstsq(m, pts[ok, r], rcond=None)
            pts[~ok, r] = np.stack([model[~ok, r], model[~ok, 2]], axis=1) @ coef
    return pts


def image_affine(model_uv: np.ndarray, seen_uv: np.ndarray, cam: CameraIntrinsics
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The per-axis map ``u ↦ c + g·(u - c) + h`` (c the believed principal point) that takes
    the model's LED images (8, 2) px at the start pose to those seen there (8, 2) px, least
    squares over the LEDs seen by both.

    A calibration error is exactly such a map: the true image in the believed camera's
    normalised coordinates is ``(fx/f̂x)·x + (u0 - û0)/f̂x`` (and likewise in y), so the
    model's reference mapped by it is what this camera sees along the desired path.

    Returns
    -------
    gain : (2,) per axis.  shift : (2,) px.
    """
    ok = np.isfinite(model_uv).all(axis=1) & np.isfinite(seen_uv).all(axis=1)
    if ok.sum() < 2:
        return np.ones(2), np.zeros(2)
    gain, shift = np.ones(2), np.zeros(2)
    for a in (0, 1):
        m = model_uv[ok, a] - cam._c[a]
        if np.ptp(m) < 1.0:                       # the LEDs do not spread on this axis
            shift[a] = float(np.mean(seen_uv[ok, a] - model_uv[ok, a]))
            continue
        design = np.stack([m, np.ones_like(m)], axis=1)
        target = seen_uv[ok, a] - cam._c[a]
        (g, h), *_ = np.linalg.lstsq(design, target, rcond=None)
        resid = np.abs(design @ (g, h) - target)
        keep = resid <= max(2.0, 3 * float(np.median(resid)))   # a reflection taken for an LED
        if keep.sum() >= 2 and not keep.all():
            (g, h), *_ = np.linalg.lstsq(design[keep], target[keep], rcond=None)
        gain[a], shift[a] = g, h
    return gain, shift


def make_plan(setup: Setup, first_uv: np.ndarray | None = None) -> Plan:
    """Reference, weights and (when possible) L̂⁺ along the whole run; ``first_uv`` (8, 2) px,
    the first field, anchors the reference when ``controller.reference_anchor`` is
    ``first_field``."""
    cfg = setup.cfg
    tm, c = cfg.timing, cfg.controller
    dt = tm.frame_period_s
    n = setup.n_frames()
    t = np.arange(n) * dt
    parity = tm.field
    off = tm.field_offset_s if parity == "odd" else 0.0
    cam = field_camera(setup.ctrl_camera, parity)
    cam0_from_cube = invert_pose(setup.world_from_cam0) @ setup.world_from_cube
    anchor = None
    if c.reference_anchor == "first_field":
        if first_uv is None:
            raise ValueError("make_plan: reference_anchor = 'first_field' needs first_uv")
        anchor = anchored_points(setup, np.asarray(first_uv, dtype=float))
    ref = feature_reference(setup.motion, t, cam, setup.cube, cam0_from_cube, anchor)
    ref_e = ref if off == 0 else feature_reference(setup.motion, t + off, cam, setup.cube,
                                                   cam0_from_cube, anchor)
    if c.reference_anchor == "image_affine":
        if first_uv is None:
            raise ValueError("make_plan: reference_anchor = 'image_affine' needs first_uv")
        gain, shift = image_affine(ref.s[0], np.asarray(first_uv, dtype=float), cam)
        for r in {id(ref): ref, id(ref_e): ref_e}.values():
            r.s = (r.s - cam._c) * gain + cam._c + shift
            lpx = interaction_matrix_px(r.s, r.depth, cam)
            r.ds = np.einsum("nij,nj->ni", lpx, r.screw).reshape(r.s.shape)
            r.visible = r.visible & cam.in_image(r.s)
    # The constant screw that takes the desired pose from t_k to t_k+1 exactly (the command
    # is held over the step): fed forward as the image rate L(s*, Z*)·T_k ("step").
    nxt = setup.motion.start_from_cam(np.array([n * dt]))
    poses = np.concatenate([ref.cam0_from_cam, nxt], axis=0)
    step = se3_log(invert_pose(poses[:-1]) @ poses[1:], dt)
    if c.feed_forward_hold == "step":
        ds_ff = np.einsum("nij,nj->ni", interaction_matrix_px(ref.s, ref.depth, cam),
                          step).reshape(n, 8, 2)
    else:
        ds_ff = ref.ds
    cube_from_cam = invert_pose(cam0_from_cube) @ ref.cam0_from_cam
    facing = setup.cube.facing_cos(cube_from_cam)
    margin = border_margin_px(ref.s, cam.width, cam.height)
    w = feature_weights(facing, margin, tuple(c.weights.facing_cos_ramp),
                        tuple(c.weights.border_ramp_px)) * ref.visible
    if c.depth in ("reference", "pose"):       # pose: the reference's depths stand in until
        depth = ref.depth                       # a pose is estimated (and if one fails)
    elif c.depth == "biased":
        depth = ref.depth * (1.0 + c.depth_bias)
    elif c.depth == "constant":
        z0 = c.depth_m if c.depth_m is not None else float(ref.depth[0][ref.visible[0]].mean())
        depth = np.full_like(ref.depth, z0)
    else:
        depth = np.full_like(ref.depth, np.nan)
    pinv = pinv_fb = cond = rank = ff_screw = None
    if c.interaction_at == "reference" and c.depth not in ("truth", "pose"):
        lhat = interaction_matrix_px(ref.s, depth, cam)
        (pinv, pinv_fb), cond, rank = weighted_pinvs(lhat, w, (0.0, c.damping))
        ds_flat = np.where(np.isfinite(ds_ff), ds_ff, 0.0).reshape(n, 16)
        ff_screw = np.einsum("nij,nj->ni", pinv, ds_flat)      # L̂⁺·ds*/dt per step
    return Plan(t, ref, ref_e, depth, w, pinv, cond, rank, c.gain_1_s(dt), cam, ds_ff,
                anchor is not None, pinv_fb, ff_screw, step)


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


class TrackingController:
    """The controller side of the loop at each step: latency compensation, weights, L̂⁺,
    the safe-stop checks and the tracking law (eq. 4). Holds the state that carries over
    between steps (previous weights, entry offsets, the Kalman filters).

    Parameters
    ----------
    setup : the experiment.  plan : its measurement-independent part.
    log : the run's log (the commanded screws so far are read from it; the controller writes
        ``s``, ``s_ref``, ``weights``, ``cond``, ``T_fb``, ``switch_jump``).
    """

    def __init__(self, setup: Setup, plan: Plan, log: RunLog) -> None:
        cfg = setup.cfg
        self.setup, self.plan, self.log = setup, plan, log
        self.c, self.tm = cfg.controller, cfg.timing
        self.dt = self.tm.frame_period_s
        self.off = self.tm.field_offset_s if self.tm.field == "odd" else 0.0
        self.n = len(plan.t)
        self.ds = plan.ds_ff.reshape(self.n, 16)
        self.rise = self.c.weights.max_rise_per_s * self.dt
        self.offset = np.zeros((8, 2))
        self.w_prev: np.ndarray | None = None
        self.kf = (KalmanPredictor(8, self.c.kalman_accel_px_s2, self.c.kalman_meas_px,
                                   reset_after_s=4 * self.dt)
                   if self.c.latency_compensation == "kalman" else None)
        self._kf_t = -np.inf
        self._pose_t, self._pose_z, self._pose = None, None, None
        # the nominal path (see _nominal): what it needs, computed once per run
        c = self.c
        self._fast = (plan.pinv is not None and c.latency_compensation in ("none", "aligned")
                      and c.depth not in ("truth", "pose") and not c.reanchor_entering
                      and c.interaction_at == "reference")
        self._aligned = c.latency_compensation == "aligned"
        self._prev_planned = False
        if self._fast:
            w = plan.weights
            self._times = plan.t.tolist()
            self._lat_off = self.tm.latency_s - self.off
            self._planned_idx = [np.flatnonzero(wk > 0) for wk in w]
            self._unplanned = list(w <= 0)
            self._few = ((w.sum(axis=1) < c.min_features) | ((w > 0).sum(axis=1) < 3)
                         | (plan.rank < 6) | ~(plan.cond <= c.max_condition)).tolist()
            prev = np.vstack([w[:1], w[:-1]])
            self._rise_ok = (w <= prev + self.rise).all(axis=1).tolist()
            self._changes = np.concatenate([[False], (w[1:] != w[:-1]).any(axis=1)]).tolist()
            self._size = np.array([plan.cam.width - 1.0, plan.cam.height - 1.0])
            self._hi = float(c.weights.border_ramp_px[1])
            marg = border_margin_px(plan.ref.s, plan.cam.width, plan.cam.height)
            self._margin_ref = np.where(w > 0, marg, np.inf).min(axis=1).tolist()
            self._gate2 = float(c.outlier_px) ** 2
        self._last_uv = np.full((8, 2), np.nan)
        self._last_t = np.full(8, -np.inf)
        self._seen_t = None
        self._pending: list[tuple[float, np.ndarray]] = []
        self.coasted = np.zeros(8, bool)
        self.lost_since: float | None = None
        self.rejected = 0

    def compensate(self, k: int, t_e: float, uv_m: np.ndarray, depth_true) -> np.ndarray:
        """The features (8, 2) px the law compares with s*(t_k), from the measurement
        ``uv_m`` exposed at ``t_e`` (``depth_true(j)``: true depths at step j, for ``truth``)."""
        c, plan, dt = self.c, self.plan, self.dt
        uv_m = self.coast(t_e, uv_m, depth_true)
        comp = c.latency_compensation
        if comp == "none":
            return uv_m
        j_e = self._step_of(t_e)
        if comp == "aligned":
            # the measurement against s* at its own exposure: e = s(t_e) - s*(t_e)
            ref_e = plan.ref_exposed.s[j_e] if t_e >= 0 else plan.ref.s[0]
            return uv_m - ref_e + plan.ref.s[k]
        tk = plan.t[k]
        if comp == "kalman":
            if t_e > self._kf_t:
                self.kf.update(t_e, uv_m)
                self._kf_t = t_e
            return self.kf.predict(tk, self.tm.latency_s + self.off + 4 * dt)
        z_e = plan.depth[j_e] if c.depth != "truth" else depth_true(max(j_e, 0))
        screws, durs = _commands_since(t_e, tk, plan.t, self.log.T, k, dt)
        return predict_from_commands(uv_m, z_e, plan.cam, screws, durs) if screws else uv_m

    def pose_depth(self, t_e: float, uv_m: np.ndarray) -> np.ndarray | None:
        """Depths (8,) m of all LEDs from the cube's pose fitted to the measured LEDs exposed
        at ``t_e`` (#6's depth source, ``depth = "pose"``) with the believed intrinsics — SQPnP
        at first, then Levenberg–Marquardt from the previous pose so that the track stays on
        one of the two near-equal fits four coplanar LEDs allow; None when fewer than 4 LEDs
        are measured or the fit fails."""
        if self._pose_t == t_e:
            return self._pose_z
        ok = np.isfinite(uv_m).all(axis=1)
        from ..vision.label import solve_pose

        pose = solve_pose(np.flatnonzero(ok), uv_m[ok], self.setup.cube, self.plan.cam,
                          refine=True, guess=self._pose) if ok.sum() >= 4 else None
        self._pose_t, self._pose = t_e, pose
        self._pose_z = None if pose is None else self.setup.cube.points_in_camera(pose)[:, 2]
        return self._pose_z

    def _step_of(self, t_e: float) -> int:
        """The step (0 … n-1) whose field was exposed at ``t_e`` s (clamped)."""
        return min(max(int(round((t_e - self.off) / self.dt)), 0), self.n - 1)

    def prime(self, fields: list[np.ndarray], t_s: float) -> None:
        """Learn the LEDs seen in the fields taken at rest before t = 0 (any of them is where
        the LED is at ``t_s``), so that an LED missing from the first field is coasted."""
        self._flush_seen()
        for uv in fields:
            seen = np.isfinite(uv[:, 0])
            self._last_uv[seen], self._last_t[seen] = uv[seen], t_s

    def freshen(self, k: int, t_e: float, uv_m: np.ndarray, depth_true
                ) -> tuple[float, np.ndarray]:
        """A measurement older than expected (a field lost, frozen or late) moved forward to
        the exposure time it should have had, by the screws commanded since (eq. 6); beyond
        ``coast_s`` it is no measurement at all (all NaN)."""
        t_want = float(self.plan.t[k]) - self.tm.latency_s + self.off
        age = t_want - t_e
        if age <= 1e-9:
            return t_e, uv_m
        if age > self.c.coast_s + 1e-9:
            return t_want, np.full_like(uv_m, np.nan)
        j = self._step_of(t_e)
        z = self.plan.depth[j] if self.c.depth != "truth" else depth_true(j)
        screws, durs = _commands_since(t_e, t_want, self.plan.t, self.log.T, k, self.dt)
        moved = predict_from_commands(uv_m, z, self.plan.cam, screws, durs) if screws \
            else uv_m
        return t_want, moved

    def reject_outliers(self, k: int, s_used: np.ndarray) -> np.ndarray:
        """Features whose error differs from the median error of the others by more than
        ``controller.outlier_px`` (a reflection taken for an LED, a mislabel) are dropped
        for this step (NaN), so that one bad centroid cannot jolt the command."""
        e = s_used - self.plan.ref.s[k]
        ok = np.isfinite(e[:, 0]) & (self.plan.weights[k] > 0)
        eo = e[ok]
        if len(eo) < 3:
            return s_used
        spread = eo.max(axis=0) - eo.min(axis=0)
        if spread[0] * spread[0] + spread[1] * spread[1] <= self.c.outlier_px ** 2:
            return s_used                       # every error within the gate of the others
        med = np.median(eo, axis=0)
        bad = ok & (np.linalg.norm(e - med, axis=1) > self.c.outlier_px)
        if not bad.any():
            return s_used
        if ok.sum() >= 4:
            # a large but consistent error (the camera off its path) is no outlier: only the
            # residuals of the least-squares camera motion explaining the errors count
            lhat = interaction_matrix_px(self.plan.ref.s[k], self.plan.depth[k], self.plan.cam)
            rows = np.repeat(ok, 2)
            x, *_ = np.linalg.lstsq(lhat[rows], e[ok].reshape(-1), rcond=None)
            resid = np.full(8, 0.0)
            resid[ok] = np.linalg.norm((lhat[rows] @ x).reshape(-1, 2) - e[ok], axis=1)
            bad = ok & (resid > self.c.outlier_px)
            if not bad.any():
                return s_used
            if bad.sum() > 1:                 # drop the worst only; the others may be fine
                bad = resid == resid.max()
        out = s_used.copy()
        out[bad] = np.nan
        self.rejected += int(bad.sum())
        return out

    def _flush_seen(self) -> None:
        """Fold the fields the nominal path saw into the coasting memory, in order."""
        for t_e, uv in self._pending:
            seen = np.isfinite(uv[:, 0])
            self._last_uv[seen], self._last_t[seen] = uv[seen], t_e
        self._pending.clear()

    def coast(self, t_e: float, uv_m: np.ndarray, depth_true) -> np.ndarray:
        """The measurement with briefly missing LEDs (seen within ``controller.coast_s``)
        filled by prediction: their last measured position moved by the screws commanded
        since (eq. 6, with the reference's depths), so that a dropout does not jolt the
        command."""
        self._flush_seen()
        seen = np.isfinite(uv_m[:, 0])
        if t_e != self._seen_t:
            self._last_uv[seen], self._last_t[seen] = uv_m[seen], t_e
            self._seen_t = t_e
        if seen.all():
            return uv_m
        lost = ~seen & (t_e - self._last_t <= self.c.coast_s + 1e-9) & \
            np.isfinite(self._last_t)
        if not lost.any():
            return uv_m
        out = uv_m.copy()
        j = self._step_of(t_e)
        z = self.plan.depth[j] if self.c.depth != "truth" else depth_true(j)
        for t_last in np.unique(self._last_t[lost]):
            ids = lost & (self._last_t == t_last)
            screws, durs = _commands_since(t_last, t_e, self.plan.t, self.log.T,
                                           int(np.searchsorted(self.plan.t, t_e + 1e-9)),
                                           self.dt)
            pred = predict_from_commands(self._last_uv[ids], z[ids], self.plan.cam, screws,
                                         durs) if screws else self._last_uv[ids]
            out[ids] = pred
        self.coasted = lost
        return out

    def interaction(self, k: int, s_used: np.ndarray, avail: np.ndarray,
                    depth_now: np.ndarray | None) -> np.ndarray:
        """L̂ (16, 6) px at step k per ``interaction_at`` and ``depth``."""
        c, plan = self.c, self.plan
        z = depth_now if depth_now is not None else plan.depth[k]
        s_ref = plan.ref.s[k]
        if c.interaction_at == "reference":
            return interaction_matrix_px(s_ref, z, plan.cam)
        cur = interaction_matrix_px(np.where(avail[:, None], s_used, s_ref), z, plan.cam)
        if c.interaction_at == "current":
            return cur
        return 0.5 * (cur + interaction_matrix_px(s_ref, z, plan.cam))

    def command(self, k: int, t_e: float, uv_m: np.ndarray, depth_true) -> np.ndarray:
        """The screw (6,) (before saturation) of step k.

        Raises
        ------
        StopRun
            L̂ rank-deficient or worse conditioned than ``controller.max_condition``.
        """
        if self._fast:
            screw = self._nominal(k, t_e, uv_m)
            if screw is not None:
                return screw
        c, plan, log = self.c, self.plan, self.log
        mu = c.damping
        t_e, uv_m = self.freshen(k, t_e, uv_m, depth_true)
        s_used = self.compensate(k, t_e, uv_m, depth_true)
        s_used = self.reject_outliers(k, s_used)
        avail = np.isfinite(s_used).all(axis=1)
        w_plan = plan.weights[k]
        w = np.where(avail, w_plan, 0.0)
        # the measured features fade out near the border too (they may lead the reference)
        lo, hi = self.c.weights.border_ramp_px
        margin = border_margin_px(s_used, plan.cam.width, plan.cam.height)
        near = avail & (margin < hi)
        if near.any():
            w[near] *= smoothstep(margin[near], lo, hi)
        if self.w_prev is not None:
            w = np.minimum(w, self.w_prev + self.rise)   # (re)appearing features ramp in
        depth_now = depth_true(k) if c.depth == "truth" else \
            self.pose_depth(t_e, uv_m) if c.depth == "pose" else None
        log.depth[k] = plan.depth[k] if depth_now is None else depth_now
        lhat = None
        ff_screw = None
        if plan.pinv is not None and (w == w_plan).all():
            pinv, pinv_fb = plan.pinv[k], plan.pinv_fb[k]
            cond, rank = plan.cond[k], plan.rank[k]
            ff_screw = plan.ff_screw[k]
        else:
            lhat = self.interaction(k, s_used, avail, depth_now)
            (pinv, pinv_fb), cond, rank = weighted_pinvs(lhat, w, (0.0, mu))
        log.weights[k], log.cond[k] = w, cond
        n_eff = float(w.sum())
        tk = float(plan.t[k])
        # "too few" counts the features measured (or coasted), not those still ramping in
        w_avail = np.where(avail, w_plan, 0.0)
        few = float(w_avail.sum()) < c.min_features or int((w_avail > 0).sum()) < 3
        if few:
            # too few features: the reference's motion alone, until the timeout
            self.lost_since = tk if self.lost_since is None else self.lost_since
            if tk - self.lost_since < c.lost_timeout_s - 1e-9:
                log.weights[k] = w
                self.w_prev = w
                return plan.ff_screw[k].copy() if plan.ff_screw is not None and \
                    c.feed_forward else np.zeros(6)
        else:
            self.lost_since = None
        if few or rank < 6 or not cond <= c.max_condition:
            if few:
                what = (f"{n_eff:.2f} features in use (sum of weights) < "
                        f"controller.min_features = {c.min_features:g} for "
                        f"controller.lost_timeout_s = {c.lost_timeout_s:g} s")
            elif rank < 6:
                what = f"L̂ has rank {int(rank)}"
            else:
                what = f"L̂ condition {cond:.3g} > controller.max_condition = {c.max_condition:g}"
            raise StopRun(f"{what} at t = {plan.t[k]:.2f} s ({int((w > 0).sum())} features "
                          f"with a weight)")
        if c.reanchor_entering:
            self.offset[w == 0] = 0.0
        if c.reanchor_entering and self.w_prev is not None and self.offset is not None:
            entering = (w > 0) & (self.w_prev == 0)
            old = (self.w_prev > 0) & avail
            if entering.any() and old.sum() >= 3:
                # Entering features keep only the error that the pose error seen by the
                # features already in use explains; the rest (an inconsistent model or
                # calibration) becomes their reference offset.
                lhat = self.interaction(k, s_used, avail, depth_now) if lhat is None else lhat
                p_old, _, r_old = weighted_pinv(lhat, np.where(old, self.w_prev, 0.0))
                if r_old == 6:
                    e_all = s_used - plan.ref.s[k] - self.offset
                    x = p_old @ np.where(np.isfinite(e_all), e_all, 0.0).reshape(16)
                    self.offset[entering] = (e_all - (lhat @ x).reshape(8, 2))[entering]
        if c.reanchor_entering:
            s_ref_k = plan.ref.s[k] + self.offset
            log.s_ref[k] = s_ref_k
        else:
            s_ref_k = plan.ref.s[k]                  # log.s_ref holds it already
        e = (s_used - s_ref_k).reshape(16)
        lam, ff = plan.gain_per_s, c.feed_forward
        fb = tracking_law(pinv_fb, e, self.ds[k], lam, False)
        if not ff:
            screw = fb
        else:
            screw = fb + (pinv @ self.ds[k] if ff_screw is None else ff_screw)
        log.T_fb[k] = fb
        if self.w_prev is not None and (w != self.w_prev).any():
            # The command change due to the feature-set change alone: the same errors and
            # L̂ under the previous step's weights.
            lhat = self.interaction(k, s_used, avail, depth_now) if lhat is None else lhat
            (pp, pp_fb), _, rank_prev = weighted_pinvs(lhat, self.w_prev, (0.0, mu))
            if rank_prev == 6:
                alt = tracking_law(pp_fb, e, self.ds[k], lam, ff, pp)
                log.switch_jump[k] = float(np.linalg.norm(screw - alt))
        self.w_prev = w
        self._prev_planned = bool((w == w_plan).all())
        used = w > 0
        log.s[k][used] = s_used[used]
        return screw

    def _nominal(self, k: int, t_e: float, uv_m: np.ndarray) -> np.ndarray | None:
        """The command of step k when nothing is off the plan — a fresh field, every planned
        LED measured, none near the border, no outlier, the weights those of the plan — from
        the plan's L̂⁺: the same numbers as the general path, with a fraction of its work.
        None when any condition fails (the general path then decides)."""
        plan, log, c = self.plan, self.log, self.c
        if self._times[k] - self._lat_off - t_e > 1e-9 or self._few[k]:
            return None
        if not (self._prev_planned or k == 0) or not self._rise_ok[k] or self._changes[k]:
            return None
        idx = self._planned_idx[k]
        ref_k = plan.ref.s[k]
        if self._aligned:
            j = self._step_of(t_e)
            s_used = uv_m - (plan.ref_exposed.s[j] if t_e >= 0 else plan.ref.s[0]) + ref_k
        else:
            s_used = uv_m
        e8 = s_used - ref_k
        e_sub = e8[idx]
        emax = float(np.abs(e_sub).max())
        if not emax < 1e12:                           # NaN: a planned LED not measured
            return None
        # quick sufficient tests (s* is at least margin_ref from the border; errors within
        # ±emax differ by at most 2·√2·emax), else the exact ones
        if self._margin_ref[k] - emax < self._hi:
            sub = s_used[idx]
            m = np.minimum(sub, self._size - sub)
            if m.min() < self._hi:
                return None
        if 8.0 * emax * emax > self._gate2:
            spread = e_sub.max(axis=0) - e_sub.min(axis=0)
            if spread[0] * spread[0] + spread[1] * spread[1] > self._gate2:
                return None
        if t_e != self._seen_t:                       # the coasting memory, kept lazily
            self._pending.append((t_e, uv_m))
            self._seen_t = t_e
        # tracking_law's operations, the unplanned rows (zero columns of L̂⁺) set to zero
        e8[self._unplanned[k]] = 0.0
        fb = -plan.gain_per_s * (plan.pinv_fb[k] @ e8.reshape(16, 1))[:, 0]
        screw = fb + plan.ff_screw[k] if c.feed_forward else fb
        w = plan.weights[k]
        log.T_fb[k], log.weights[k], log.cond[k] = fb, w, plan.cond[k]
        log.s[k][idx] = s_used[idx]
        self.w_prev, self._prev_planned, self.lost_since = w, True, None
        return screw


def ramp_down(plant, log: RunLog, k: int, ramp_s: float, dt: float) -> int:
    """After a safe stop at step ``k``: the last applied screw ramped linearly to zero over
    ``ramp_s`` (logged as steps k, k+1, …, within the log's length); returns the steps kept."""
    last = log.T[k - 1].copy() if k > 0 else np.zeros(6)
    n_ramp = int(math.ceil(ramp_s / dt - 1e-9))
    for j in range(n_ramp):
        if k >= len(log.t):
            break
        screw = last * (1.0 - (j + 1) / n_ramp)
        log.pose[k] = plant.world_from_cam
        rep = plant.step(screw, dt)
        log.T[k] = screw * rep.scale
        log.weights[k] = 0.0
        k += 1
    return k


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
    dt = tm.frame_period_s
    parity = tm.field
    off = tm.field_offset_s if parity == "odd" else 0.0
    line = DelayLine(tm.latency_s)
    plant.reset(setup.world_from_cam0)
    # Pre-roll: the camera rests at the start pose, fields exposed before t = 0 enter the line.
    n_pre = int(math.ceil((tm.latency_s + off) / dt - 1e-9)) + 1
    pre: list[np.ndarray] = []
    for _ in range(100 * n_pre):              # fields lost to a fault are not delivered
        uv0 = plant.measure(parity)
        if uv0 is not None:
            pre.append(uv0)
        if len(pre) == n_pre:
            break
    if not pre:
        raise ConfigError(f"{setup.path}: no field delivered at the start pose")
    pre = [pre[0]] * (n_pre - len(pre)) + pre
    for j, uv0 in zip(range(-n_pre, 0), pre, strict=True):
        line.push(j * dt + off, uv0)          # at rest, the delivery delay does not matter
    # the camera is at rest: each LED's image is its position in any pre-roll field
    import warnings

    with warnings.catch_warnings():              # an LED never seen: NaN, no warning
        warnings.simplefilter("ignore", RuntimeWarning)
        at_rest = np.nanmedian(np.stack(pre), axis=0)    # robust to one bad field
    if plan is None or c.reference_anchor in ("first_field", "image_affine"):
        plan = make_plan(setup, at_rest)
    n = len(plan.t)
    ref = plan.ref
    pts_cube = setup.cube.points
    cam_true = field_camera(setup.camera, parity)
    log = RunLog(t=plan.t.copy(), s=np.full((n, 8, 2), np.nan), s_meas=np.full((n, 8, 2), np.nan),
                 t_meas=np.full(n, np.nan), s_ref=ref.s.copy(), s_true=np.full((n, 8, 2), np.nan),
                 T=np.zeros((n, 6)), T_ref=ref.screw.copy(), T_held=plan.step_screw.copy(),
                 T_fb=np.zeros((n, 6)), switch_jump=np.zeros(n), pose=np.zeros((n, 4, 4)),
                 pose_ref=setup.world_from_cam0 @ ref.cam0_from_cam, weights=np.zeros((n, 8)),
                 cond=np.full(n, np.nan), depth=plan.depth.copy(),
                 depth_true=np.full((n, 8), np.nan), scale=np.ones(n))
    ctrl = TrackingController(setup, plan, log)
    ctrl.prime(pre, line.ready(0.0)[0])

    def points_cam(pose: np.ndarray) -> np.ndarray:
        cam_from_cube = invert_pose(pose) @ setup.world_from_cube
        return pts_cube @ cam_from_cube[:3, :3].T + cam_from_cube[:3, 3]

    def depth_true(j: int) -> np.ndarray:
        return points_cam(log.pose[j])[:, 2]

    last_uv = [None]

    def expose(t: float) -> None:
        uv = plant.measure(parity)
        # None: the field was lost; bitwise the same as the last: a frozen image (centroid
        # noise makes real repeats impossible) — neither is a new measurement
        if uv is not None:
            key = uv.tobytes()
            if key != last_uv[0]:
                line.push(t, uv, getattr(plant, "extra_delay_s", 0.0))
                last_uv[0] = key
        if keep_images:
            log.images.append(getattr(plant, "last_image", None))

    from .metrics import divergence, image_error_px

    d_steps = latency_steps(tm)
    watch = c.stop_on_divergence
    window = max(100, 16 * (d_steps + 1))           # the trailing steps checked when watching
    wall0 = time.perf_counter()
    k = 0
    bar = tqdm(total=n, unit="step", disable=None if progress else True, leave=False)
    try:
        times = plan.t.tolist()
        for k in range(n):
            tk = times[k]
            log.pose[k] = plant.world_from_cam
            if off == 0:
                expose(tk)
            t_e, uv_m = line.ready(tk)
            log.t_meas[k], log.s_meas[k] = t_e, uv_m
            screw = ctrl.command(k, t_e, uv_m, depth_true)
            screw, scale = saturate(screw, c.max_linear_m_s, c.max_angular_rad_s)
            # apply over [t_k, t_k + Δt), exposing the odd field on the way
            if off > 0:
                r1 = plant.step(screw, off)
                expose(tk + off)
                reps = (r1, plant.step(screw, dt - off))
            else:
                reps = (plant.step(screw, dt),)
            plant_scale = reps[0].scale if off == 0 else min(r.scale for r in reps)
            log.T[k] = screw if plant_scale == 1.0 else screw * plant_scale
            log.scale[k] = scale * plant_scale
            bar.update()
            if any(r.position_limited for r in reps):
                raise StopRun(f"a joint reached its position limit at t = {tk:.2f} s")
            if watch:
                lim = c.max_image_error_px
                if lim is not None and image_error_px(log.s[k:k + 1], log.s_ref[k:k + 1])[0] \
                        > lim:
                    raise DivergedRun(divergence(log.t[:k + 1], log.s[:k + 1],
                                                 log.s_ref[:k + 1], log.scale[:k + 1],
                                                 d_steps, lim))
                if (k + 1) % 25 == 0 and k + 1 >= window:
                    j = k + 1 - window
                    why = divergence(log.t[j:k + 1], log.s[j:k + 1], log.s_ref[j:k + 1],
                                     log.scale[j:k + 1], d_steps, lim)
                    if why:
                        raise DivergedRun(f"{why} (stopped at t = {tk:.2f} s)")
        k = n
    except StopRun as stop:
        log.status = "diverged" if isinstance(stop, DivergedRun) else "stopped"
        log.stop_reason = str(stop)
        k = ramp_down(plant, log, k + (log.status == "diverged"), c.stop_ramp_s, dt)
    except KeyboardInterrupt:
        log.status, log.stop_reason = "interrupted", "interrupted by the user (Ctrl-C)"
    finally:
        bar.close()
    log.wall_s = time.perf_counter() - wall0
    if k:
        cam_from_cube = invert_pose(log.pose[:k]) @ setup.world_from_cube
        uv, vis = setup.cube.image(cam_from_cube, cam_true)
        log.s_true[:k] = np.where(vis[..., None], uv, np.nan)
        log.depth_true[:k] = setup.cube.points_in_camera(cam_from_cube)[..., 2]
    out = log if k == n else log.truncated(k)
    if out.status == "completed":
        why = divergence(out.t, out.s, out.s_ref, out.scale, d_steps, c.max_image_error_px)
        if why:
            out.status, out.stop_reason = "diverged", why
    return out


__all__ = ["DivergedRun", "Plan", "RunLog", "TrackingController", "field_camera",
           "latency_steps", "make_plan", "run_loop"]
