"""The measurement-independent part of a run, computed once and vectorised over its
steps: s*(t_k), ds*/dt, the reference depths, the feature weights along the reference
and, when L̂ is taken at the reference with reference-based depths, L̂⁺ and its
condition (:func:`make_plan`); and the anchoring of s* on the first field."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..camera import CameraIntrinsics
from ..control.interaction import interaction_matrix_px
from ..control.law import (
    border_margin_px,
    feature_weights,
    weighted_pinvs,
)
from ..geometry import invert_pose, se3_log
from ..reference.features import FeatureReference, feature_reference
from .setup import Setup


def latency_steps(timing) -> int:
    """The measurement's delay in whole steps (at least), from exposure to use."""
    off = timing.field_offset_s if timing.field == "odd" else 0.0
    return int(math.ceil((timing.latency_s + off) / timing.frame_period_s - 1e-9))


def preroll_times(timing) -> list[float]:
    """Exposure times (s) of the fields measured at rest before t = 0, oldest first: enough
    that the field usable at t = 0 (``latency_s`` after its exposure) is among them."""
    dt = timing.frame_period_s
    off = timing.field_offset_s if timing.field == "odd" else 0.0
    return [j * dt + off for j in range(-(latency_steps(timing) + 1), 0)]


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
        m = model_uv[ok, a] - cam.principal_point[a]
        if np.ptp(m) < 1.0:                       # the LEDs do not spread on this axis
            shift[a] = float(np.mean(seen_uv[ok, a] - model_uv[ok, a]))
            continue
        design = np.stack([m, np.ones_like(m)], axis=1)
        target = seen_uv[ok, a] - cam.principal_point[a]
        (g, h), *_ = np.linalg.lstsq(design, target, rcond=None)
        resid = np.abs(design @ (g, h) - target)
        keep = resid <= max(2.0, 3 * float(np.median(resid)))   # a reflection taken for an LED
        if keep.sum() >= 2 and not keep.all():
            (g, h), *_ = np.linalg.lstsq(design[keep], target[keep], rcond=None)
        gain[a], shift[a] = g, h
    return gain, shift


def mapped_reference(ref: FeatureReference, gain: np.ndarray, shift: np.ndarray,
                     cam: CameraIntrinsics) -> FeatureReference:
    """A new reference: ``ref``'s features mapped by :func:`image_affine`'s ``gain`` (2,) and
    ``shift`` (2,) px about the principal point, their rates ``L(s, Z)·T*`` recomputed and
    their visibility limited to the image."""
    c = cam.principal_point
    s = (ref.s - c) * gain + c + shift
    ds = np.einsum("nij,nj->ni", interaction_matrix_px(s, ref.depth, cam),
                   ref.screw).reshape(s.shape)
    return replace(ref, s=s, ds=ds, visible=ref.visible & cam.in_image(s))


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
        mapped = mapped_reference(ref, gain, shift, cam)
        ref_e = mapped if ref_e is ref else mapped_reference(ref_e, gain, shift, cam)
        ref = mapped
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


__all__ = [
    "Plan",
    "anchored_points",
    "field_camera",
    "image_affine",
    "latency_steps",
    "make_plan",
    "mapped_reference",
    "preroll_times",
]
