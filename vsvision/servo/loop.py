"""The closed loop: reference, (delayed) measurements, latency compensation, the tracking law
(eq. 4) and the plant, step by step; and its log.

Timing (README, Conventions): step k starts at ``t_k = k·Δt``; the field used is exposed at ``t_k``
(even) or ``t_k + field_offset_s`` (odd), timestamped at mid-exposure, and usable ``latency_s``
later (:class:`vsvision.plant.latency.DelayLine`); the command ``T_k`` is computed at ``t_k`` from
the newest usable field and held over ``[t_k, t_k + Δt)``. Before t = 0 the camera rests at the
start pose with the vision running, so the line holds fields from then and the first command has
one.

What does not depend on measurements is computed once per run, vectorised over all steps:
s*(t_k), ds*/dt, the reference depths, the feature weights along the reference, and — when L̂ is
taken at the reference with reference-based depths (the paper's choice) — L̂⁺ and its condition.
A step recomputes L̂⁺ only when it must (a weighted feature not measured, ``current``/``mean``
interaction, ``truth`` depth).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..control.law import (
    saturate,
)
from ..errors import ConfigError, Terminated, interrupted_by
from ..geometry import invert_pose
from ..plant.latency import DelayLine
from ..progress import Progress, progress_bar
from .controller import StopRun, TrackingController
from .log import RunLog
from .plan import Plan, field_camera, latency_steps, make_plan, preroll_times
from .setup import Setup


class DivergedRun(StopRun):
    """Raised inside the loop when it has diverged and ``controller.stop_on_divergence``."""



def _interrupt_hook() -> int:
    """Test hook: ``VSVISION_TEST_SIGNAL_AT_STEP=k`` sends this process the signal of
    ``VSVISION_TEST_SIGNAL`` (INT or TERM) at step k, so that tests interrupt a run at a known
    point; -1 (no hook) otherwise."""
    import os

    try:
        return int(os.environ.get("VSVISION_TEST_SIGNAL_AT_STEP", "-1"))
    except ValueError:
        return -1


def _raise_signal() -> None:
    import os
    import signal

    name = os.environ.get("VSVISION_TEST_SIGNAL", "INT")
    os.kill(os.getpid(), signal.SIGTERM if name == "TERM" else signal.SIGINT)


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


def run_loop(setup: Setup, plant, plan: Plan | None = None, progress: Progress = True,
             keep_images: bool = False, fast_path: bool = True, label: str = "") -> RunLog:
    """Run the closed loop of ``setup`` on ``plant`` (a :class:`vsvision.plant.Plant`).

    A safe stop (L̂ rank-deficient or more ill-conditioned than ``controller.max_condition``,
    a joint position limit) ends the run early with ``status = "stopped"``; Ctrl-C ends it with
    ``"interrupted"``. Either way the log holds every step done.
    """
    cfg = setup.cfg
    tm, c = cfg.timing, cfg.controller
    dt = tm.frame_period_s
    parity = tm.field
    off = tm.field_offset_s if parity == "odd" else 0.0
    line = DelayLine(tm.latency_s)
    # measured pixels are where the lens shows the LEDs: the features are their pinhole
    # positions, as the controller's camera file models its lens (none: used as measured)
    cam_ctrl = field_camera(setup.ctrl_camera or setup.camera, parity)
    lens = cam_ctrl.undistort_pixels if cam_ctrl.distortion is not None else None
    plant.reset(setup.world_from_cam0)
    # Pre-roll: the camera rests at the start pose, fields exposed before t = 0 enter the line.
    times_pre = preroll_times(tm)
    n_pre = len(times_pre)
    pre: list[np.ndarray] = []
    for _ in range(100 * n_pre):              # fields lost to a fault are not delivered
        uv0 = plant.measure(parity)
        if uv0 is not None:
            pre.append(uv0 if lens is None else lens(uv0))
        if len(pre) == n_pre:
            break
    if not pre:
        raise ConfigError(f"{setup.path}: no field delivered at the start pose")
    pre = [pre[0]] * (n_pre - len(pre)) + pre
    for t_pre, uv0 in zip(times_pre, pre, strict=True):
        line.push(t_pre, uv0)                 # at rest, the delivery delay does not matter
    # the camera is at rest: each LED's image is its position in any pre-roll field
    import warnings

    with warnings.catch_warnings():              # an LED never seen: NaN, no warning
        warnings.simplefilter("ignore", RuntimeWarning)
        at_rest = np.nanmedian(np.stack(pre), axis=0)    # robust to one bad field
    if plan is None or c.reference_anchor in ("first_field", "image_affine"):
        plan = make_plan(setup, at_rest)
    n = len(plan.t)
    pts_cube = setup.cube.points
    cam_true = field_camera(setup.camera, parity)
    log = RunLog.for_plan(plan, setup.world_from_cam0)
    ctrl = TrackingController(setup, plan, log, fast_path)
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
            if lens is not None:
                uv = lens(uv)
            key = uv.tobytes()
            if key != last_uv[0]:
                line.push(t, uv, plant.extra_delay_s)
                last_uv[0] = key
        if keep_images:
            log.images.append(plant.last_image)

    from .metrics import divergence, image_error_px

    d_steps = latency_steps(tm)
    watch = c.stop_on_divergence
    window = max(100, 16 * (d_steps + 1))           # the trailing steps checked when watching
    wall0 = time.perf_counter()
    k = 0
    bar = progress_bar(n, label or setup.cfg.name, "step", progress)
    try:
        times = plan.t.tolist()
        hook = _interrupt_hook()
        for k in range(n):
            tk = times[k]
            if k == hook:
                _raise_signal()
            log.pose[k] = plant.world_from_cam
            if off == 0:
                expose(tk)
            t_e, uv_m = line.ready(tk)
            log.t_meas[k], log.s_meas[k] = t_e, uv_m
            try:
                screw = ctrl.command(k, t_e, uv_m, depth_true)
            except (np.linalg.LinAlgError, FloatingPointError) as exc:
                raise StopRun(f"numerical failure of the control law at t = {tk:.2f} s "
                              f"({exc})") from None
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
    except (KeyboardInterrupt, SystemError) as exc:
        why = interrupted_by(exc)
        if why is None:                              # a real SystemError: not ours to hide
            raise
        log.status = "interrupted"
        log.stop_reason = ("terminated (SIGTERM)" if isinstance(why, Terminated)
                           else "interrupted by the user (Ctrl-C)")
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


__all__ = ["DivergedRun", "ramp_down", "run_loop"]
