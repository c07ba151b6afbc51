"""The vectorised analytic path: many runs of one experiment stepped at once in numpy.

For Monte Carlo over seeds and sweeps of the noise and the gain: every run shares the
experiment's plan (reference, weights, L̂⁺ along it — the model anchor, L̂ along s*, the
reference's depths) and differs by its seed, its noise (σu, σv) and its gain. Each step
applies the same functions as the serial loop, vectorised over runs: the LEDs' projection and
visibility (:meth:`vsvision.target.LedCube.image`), the tracking law
(:func:`vsvision.control.law.tracking_law`), the saturation, the SE(3) exponential; the noise
of each run comes from its own generator in the order the serial analytic plant draws it, so a
run here gives the same result as :func:`vsvision.studies.runner.run_one` of the same settings
(tests check it).

Supported (else :class:`~vsvision.errors.ConfigError`): the analytic plant, the even field, a
latency that is a whole number of samples, ``latency_compensation`` ``none`` or ``aligned``,
``reference_anchor = "model"``, ``interaction_at = "reference"``, ``depth`` from the reference
(``reference``, ``biased``, ``constant``), no damping, no re-anchoring, no ``[faults]``. A run
whose measured features differ from the plan's (an LED lost, or near the border) is flagged
``exact = False``: its steps used the planned L̂⁺ all the same.

Shared with the serial path: the plan, the LEDs' image and visibility, the noise streams
(:func:`vsvision.plant.measurement.noise_stream`), the command saturation, the SE(3)
exponential, the metrics of a run's log (:func:`run_logs`). Twins kept for speed, each held
equal to the serial loop to 1e-9 by ``tests/test_batch.py``: the feedback term as one matrix
product over all runs (``tracking_law`` per run would be R matrix-vector products), the
plant's world-frame velocity limit in numpy (the serial plant's is compiled per step), the
switch jump under the previous weights, and :func:`batch_metrics` (the Table-1 MAEs, image and
position RMS of all runs in one pass, for the throughput benchmark).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..control.law import saturate
from ..errors import ConfigError
from ..geometry import invert_pose, se3_exp
from ..plant.measurement import measurement_rng, noise_stream
from ..servo.plan import field_camera, make_plan, preroll_times
from ..servo.setup import Setup


@dataclass
class BatchResult:
    """R runs of ``n`` steps.

    Attributes
    ----------
    T : (R, n, 6) applied screws.  T_ref : (n, 6).  s : (R, n, 8, 2) the features used (NaN:
    unused).  s_ref : (n, 8, 2).  pose : (R, n, 4, 4).  pose_ref : (n, 4, 4).
    exact : (R,) every step of the run used the planned feature set.  wall_s : stepping time.
    """

    T: np.ndarray
    T_ref: np.ndarray
    s: np.ndarray
    s_ref: np.ndarray
    pose: np.ndarray
    pose_ref: np.ndarray
    weights: np.ndarray
    exact: np.ndarray
    wall_s: float
    T_fb: np.ndarray | None = None
    switch_jump: np.ndarray | None = None
    scale: np.ndarray | None = None
    s_meas: np.ndarray | None = None
    t_meas: np.ndarray | None = None
    plan: object = None


def check_supported(setup: Setup) -> None:
    """Raise :class:`ConfigError` naming the first setting the batch path does not support."""
    c, tm = setup.cfg.controller, setup.cfg.timing
    bad = []
    if tm.field != "even":
        bad.append(f"timing.field = {tm.field!r}")
    d = tm.latency_s / tm.frame_period_s
    if abs(d - round(d)) > 1e-9:
        bad.append(f"timing.latency_s = {tm.latency_s} (not a whole number of samples)")
    for key, ok in (("latency_compensation", ("none", "aligned")),
                    ("reference_anchor", ("model",)), ("interaction_at", ("reference",)),
                    ("depth", ("reference", "biased", "constant"))):
        if getattr(c, key) not in ok:
            bad.append(f"controller.{key} = {getattr(c, key)!r}")
    if c.damping or c.reanchor_entering:
        bad.append("controller.damping / reanchor_entering")
    if setup.cfg.faults.active:
        bad.append("[faults] (fault injection)")
    if c.stop_on_divergence:
        bad.append("controller.stop_on_divergence")
    ctrl = setup.ctrl_camera if setup.ctrl_camera is not None else setup.camera
    if setup.camera.distortion is not None or ctrl.distortion is not None:
        bad.append("a camera file with [distortion]")
    if bad:
        raise ConfigError(f"{setup.path}: the batch path does not support {bad[0]}")


def run_batch(setup: Setup, seeds: np.ndarray, noise_px: np.ndarray,
              gain_per_s: np.ndarray | None = None,
              measurement_px: np.ndarray | None = None) -> BatchResult:
    """Step ``R`` analytic runs of ``setup`` at once.

    Parameters
    ----------
    seeds : (R,) int, one generator per run.  noise_px : (R, 2) σu, σv per run, px (the
    analytic plant's ``analytic.noise_px``).  gain_per_s : (R,) λ per run (default: the
    experiment's).  measurement_px : (R, 2) the ``measurement.noise_px`` added after the
    measurement, per run (default: the experiment's).
    """
    check_supported(setup)
    cfg = setup.cfg
    c, tm = cfg.controller, cfg.timing
    plan = make_plan(setup)
    stops = (plan.rank < 6) | ~(plan.cond <= c.max_condition) | \
        (plan.weights.sum(axis=1) < c.min_features)
    if stops.any():
        raise ConfigError(f"{setup.path}: the batch path cannot run it: the plan itself stops "
                          f"safely at t = {plan.t[np.argmax(stops)]:.2f} s")
    seeds = np.asarray(seeds, dtype=int)
    r = len(seeds)
    sig = np.broadcast_to(np.asarray(noise_px, dtype=float), (r, 2))
    lam = np.full(r, plan.gain_per_s) if gain_per_s is None else \
        np.broadcast_to(np.asarray(gain_per_s, dtype=float), (r,))
    dt = tm.frame_period_s
    n = len(plan.t)
    d = int(round(tm.latency_s / dt))
    n_pre = len(preroll_times(tm))                 # as the serial loop's pre-roll
    plant = setup.make_analytic(np.random.default_rng(0))          # limits, margin, cameras
    cam = field_camera(setup.camera, "even")
    # each run's noise, in the order the serial plant draws it (pre-roll, then one per step)
    noise = np.stack([noise_stream(np.random.default_rng(int(sd)), n_pre + n, 8, sg)
                      for sd, sg in zip(seeds, sig, strict=True)])
    # the [measurement] noise, from each run's child generator (as make_plant wraps the plant)
    sig_m = np.broadcast_to(np.asarray(cfg.measurement.noise_px if measurement_px is None
                                       else measurement_px, dtype=float), (r, 2))
    meas_noise = None
    if (sig_m > 0).any():
        meas_noise = np.stack([noise_stream(measurement_rng(np.random.default_rng(int(sd))),
                                            n_pre + n, 8, sm) for sd, sm in zip(seeds, sig_m,
                                                                               strict=True)])
    ref_s = plan.ref.s
    w_plan, ff = plan.weights, plan.ff_screw
    hi = c.weights.border_ramp_px[1]
    inv_lim = np.array(plant.inv_limits)
    world_from_cube = setup.world_from_cube
    cube_from_world = invert_pose(world_from_cube)
    cube_from_cam = np.broadcast_to(cube_from_world @ setup.world_from_cam0, (r, 4, 4)).copy()
    cam_from_cube = invert_pose(cube_from_cam)
    r_world_cube = world_from_cube[:3, :3]
    # time-major outputs (contiguous writes per step), runs first on return
    out_T = np.zeros((n, r, 6))
    out_s = np.full((n, r, 8, 2), np.nan)
    out_c = np.zeros((n, r, 4, 4))
    out_fb = np.zeros((n, r, 6))
    out_jump = np.zeros((n, r))
    out_scale = np.ones((n, r))
    bad = np.zeros((r, 8), bool)
    # steps whose planned weights change: L̂⁺ under the previous weights (shared by the runs)
    from ..control.interaction import interaction_matrix_px
    from ..control.law import weighted_pinvs

    prev_pinv = {}
    for k in np.flatnonzero((w_plan[1:] != w_plan[:-1]).any(axis=1)) + 1:
        lhat = interaction_matrix_px(ref_s[k], plan.depth[k], plan.cam)
        (pp, pp_fb), _, rank_prev = weighted_pinvs(lhat, w_plan[k - 1], (0.0, c.damping))
        if rank_prev == 6:
            prev_pinv[int(k)] = (pp, pp_fb)
    planned = w_plan > 0                                  # (n, 8)
    ring = np.full((n_pre + n, r, 8, 2), np.nan)          # measurements by exposure index
    lin_max = float(1.0 / inv_lim[:3].max())              # the smallest linear limit

    def measure(i: int) -> None:
        uv, vis = setup.cube.image(cam_from_cube, cam, plant.margin_px,
                                   cube_from_cam=cube_from_cam)
        uv += noise[:, i]
        uv[~vis] = np.nan
        if meas_noise is not None:
            uv += meas_noise[:, i]
        ring[i] = uv

    for i in range(n_pre):
        measure(i)
    wall0 = time.perf_counter()
    size = np.array([cam.width - 1.0, cam.height - 1.0])
    for k in range(n):
        out_c[k] = cube_from_cam
        measure(n_pre + k)
        uv_m = ring[n_pre + k - d]                          # the field exposed d steps ago
        if c.latency_compensation == "aligned":
            t_e = k - d
            s_used = uv_m - (plan.ref_exposed.s[min(t_e, n - 1)] if t_e >= 0 else ref_s[0]) \
                + ref_s[k]
        else:
            s_used = uv_m
        m = np.minimum(s_used, size - s_used)              # NaN where not measured
        # planned features that are missing (NaN) or near the border leave the plan
        bad |= planned[k] & ~(np.minimum(m[..., 0], m[..., 1]) >= hi)
        e = s_used.reshape(r, 16) - ref_s[k].reshape(16)
        e[np.isnan(e)] = 0.0
        screw = e @ (-plan.pinv_fb[k].T)
        screw *= lam[:, None]
        out_fb[k] = screw
        if c.feed_forward:
            screw += ff[k]
        if k in prev_pinv:
            # the command change due to the feature-set change alone (as the serial loop)
            pp, pp_fb = prev_pinv[k]
            alt = (e @ (-pp_fb.T)) * lam[:, None]
            if c.feed_forward:
                alt += pp @ plan.ds_ff[k].reshape(16)
            out_jump[k] = np.sqrt(((screw - alt) ** 2).sum(axis=1))
        screw, sat_scale = saturate(screw, c.max_linear_m_s, c.max_angular_rad_s)
        out_scale[k] = sat_scale
        # the plant's limits: world-frame linear components (only runs that may exceed them)
        over = (screw[:, :3] ** 2).sum(axis=1) > lin_max ** 2
        over |= np.abs(screw[:, 3:]).max(axis=1) * inv_lim[3] > 1.0
        if over.any():
            rot = r_world_cube @ cube_from_cam[over, :3, :3]
            world = np.concatenate([np.einsum("rij,rj->ri", rot, screw[over, :3]),
                                    screw[over, 3:]], axis=1)
            ratio = np.maximum(np.abs(world * inv_lim).max(axis=1), 1.0)
            screw[over] /= ratio[:, None]
            out_scale[k, over] /= ratio
        out_T[k] = screw
        out_s[k] = s_used
        step = se3_exp(screw, dt)
        cube_from_cam = cube_from_cam @ step
        cam_from_cube = invert_pose(step) @ cam_from_cube
    wall = time.perf_counter() - wall0
    out_pose = world_from_cube @ out_c.transpose(1, 0, 2, 3)
    out_s[~np.broadcast_to(planned[:, None, :], out_s.shape[:3])] = np.nan   # features used
    exact = ~bad.any(axis=1)
    s_meas = ring[n_pre - d:n_pre - d + n].transpose(1, 0, 2, 3)
    t_meas = (np.arange(n) - d) * dt
    return BatchResult(out_T.transpose(1, 0, 2), plan.ref.screw, out_s.transpose(1, 0, 2, 3),
                       ref_s, out_pose,
                       setup.world_from_cam0 @ plan.ref.cam0_from_cam, w_plan, exact, wall,
                       out_fb.transpose(1, 0, 2), out_jump.T, out_scale.T, s_meas, t_meas, plan)





def run_logs(res: BatchResult, setup: Setup) -> list:
    """One :class:`~vsvision.servo.log.RunLog` per run of a batch (the same arrays the
    serial loop logs), e.g. for :func:`vsvision.servo.metrics.run_metrics`."""
    from ..servo.log import RunLog
    from ..servo.metrics import divergence
    from ..servo.plan import latency_steps

    plan = res.plan
    d_steps = latency_steps(setup.cfg.timing)
    lim = setup.cfg.controller.max_image_error_px
    cam_true = field_camera(setup.camera, "even")
    cam_from_cube = invert_pose(res.pose) @ setup.world_from_cube           # (R, n, 4, 4)
    uv, vis = setup.cube.image(cam_from_cube, cam_true)
    s_true = np.where(vis[..., None], uv, np.nan)
    depth_true = setup.cube.points_in_camera(cam_from_cube)[..., 2]
    logs = []
    for i in range(len(res.T)):
        logs.append(RunLog(t=plan.t.copy(), s=res.s[i], s_meas=res.s_meas[i],
                           t_meas=res.t_meas.copy(), s_ref=res.s_ref.copy(), s_true=s_true[i],
                           T=res.T[i], T_ref=res.T_ref.copy(), T_held=plan.step_screw.copy(),
                           T_fb=res.T_fb[i],
                           switch_jump=res.switch_jump[i], pose=res.pose[i],
                           pose_ref=res.pose_ref.copy(), weights=res.weights.copy(),
                           cond=plan.cond.copy(), depth=plan.depth.copy(),
                           depth_true=depth_true[i], scale=res.scale[i], wall_s=res.wall_s))
        why = divergence(plan.t, res.s[i], res.s_ref, res.scale[i], d_steps, lim)
        if why:
            logs[-1].status, logs[-1].stop_reason = "diverged", why
    return logs


def batch_metrics(res: BatchResult) -> dict[str, np.ndarray]:
    """Per-run metrics of a batch, as the serial rows name them: the six velocity MAEs
    (mm/s, deg/s), ``image_rms_px`` and ``position_rms_mm`` — each (R,)."""
    err = np.abs(res.T - res.T_ref[None]).mean(axis=1)                    # (R, 6)
    scale = np.array([1e3] * 3 + [180 / np.pi] * 3)
    out = {f"{k}_mae": err[:, i] * scale[i]
           for i, k in enumerate(("vx", "vy", "vz", "wx", "wy", "wz"))}
    d2 = ((res.s - res.s_ref[None]) ** 2).sum(-1)                          # (R, n, 8)
    ok = np.isfinite(d2)
    out["image_rms_px"] = np.sqrt(np.where(ok, d2, 0).sum((1, 2)) / np.maximum(ok.sum((1, 2)), 1))
    dp = res.pose[:, :, :3, 3] - res.pose_ref[None, :, :3, 3]
    out["position_rms_mm"] = np.sqrt((dp ** 2).sum(-1).mean(axis=1)) * 1e3
    out["exact"] = res.exact
    return out


def _batch_chunk(args: tuple) -> tuple[dict, float]:
    """Worker of :func:`run_batch_parallel`: one chunk of runs, its metrics and stepping time
    (the experiment is re-read in the worker)."""
    experiment, overrides, seeds, noise, gains = args
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup

    cfg, path = load_experiment(experiment, overrides)
    res = run_batch(build_setup(cfg, path), seeds, noise, gains)
    return batch_metrics(res), res.wall_s


def run_batch_parallel(experiment: str, overrides: dict, seeds: np.ndarray,
                       noise_px: np.ndarray, gain_per_s: np.ndarray | None = None,
                       workers: int | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """:func:`run_batch` split over ``workers`` processes (default: all cores), in equal
    chunks of runs; each run keeps its own generator, so the metrics equal one batch's.

    Returns
    -------
    metrics : :func:`batch_metrics` of all runs, in order.
    timing : ``wall_s`` (everything: processes, plans, noise draws, metrics), ``step_s``
        (the slowest chunk's stepping, the chunks running at once) and ``run_steps``.
    """
    import os
    from concurrent.futures import ProcessPoolExecutor

    # what the workers import, imported once here: forked workers inherit it
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup

    cfg, path = load_experiment(experiment, overrides)
    build_setup(cfg, path)
    seeds = np.asarray(seeds, dtype=int)
    r = len(seeds)
    noise = np.broadcast_to(np.asarray(noise_px, dtype=float), (r, 2))
    gains = None if gain_per_s is None else np.broadcast_to(np.asarray(gain_per_s, float), (r,))
    n_w = max(1, min(workers or os.cpu_count() or 1, r))
    parts = np.array_split(np.arange(r), n_w)
    jobs = [(experiment, overrides, seeds[p], noise[p], None if gains is None else gains[p])
            for p in parts]
    t0 = time.perf_counter()
    if n_w == 1:
        outs = [_batch_chunk(jobs[0])]
    else:
        with ProcessPoolExecutor(max_workers=n_w) as pool:
            outs = list(pool.map(_batch_chunk, jobs))
    wall = time.perf_counter() - t0
    metrics = {k: np.concatenate([o[0][k] for o in outs]) for k in outs[0][0]}
    steps = int(round(cfg.timing.duration_s / cfg.timing.frame_period_s)) + 1
    return metrics, {"wall_s": wall, "step_s": max(o[1] for o in outs),
                     "run_steps": r * steps}


__all__ = ["BatchResult", "batch_metrics", "check_supported", "run_batch", "run_batch_parallel",
           "run_logs"]
