"""The controller side of the loop at each step (:class:`TrackingController`):
latency compensation, weights, L̂⁺, the safe-stop checks and the tracking law
(eq. 4)."""

from __future__ import annotations

import math

import numpy as np

from ..control.interaction import interaction_matrix_px
from ..control.law import (
    border_margin_px,
    smoothstep,
    tracking_law,
    weighted_pinv,
    weighted_pinvs,
)
from ..control.predict import KalmanPredictor, predict_from_commands
from ..errors import SafeStop
from .log import RunLog
from .plan import Plan
from .setup import Setup


class StopRun(SafeStop):
    """Raised by the controller to stop the loop safely; carries the reason (a
    :class:`~vsvision.errors.SafeStop`, exit code 3)."""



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
    fast_path : take the nominal path (:meth:`_nominal`) on steps where nothing is off the
        plan — the same commands, bitwise, with a fraction of the work (tested); False: the
        general path on every step.
    """

    def __init__(self, setup: Setup, plan: Plan, log: RunLog, fast_path: bool = True) -> None:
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
        self._fast = (fast_path and plan.pinv is not None
                      and c.latency_compensation in ("none", "aligned")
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
        self._fields: dict[float, np.ndarray] = {}       # recent fields, by exposure time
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
        at ``t_e`` (the ``depth = "pose"`` source) with the believed intrinsics — SQPnP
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
            self._remember(t_s, uv)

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
            self._remember(t_e, uv)
        self._pending.clear()

    def _remember(self, t_e: float, uv: np.ndarray) -> None:
        """Keep the field exposed at ``t_e`` (its LEDs (8, 2) px) while an LED last seen in it
        may coast (``coast_s``)."""
        self._fields[t_e] = uv
        for t in [t for t in self._fields if t < t_e - self.c.coast_s - 1e-9]:
            del self._fields[t]

    def coast(self, t_e: float, uv_m: np.ndarray, depth_true) -> np.ndarray:
        """The measurement with briefly missing LEDs (seen within ``controller.coast_s``)
        filled by prediction: their last measured position moved by the screws commanded
        since (eq. 6, with the reference's depths), so that a dropout does not jolt the
        command; and by that prediction's error on the LEDs measured now (the median over three
        or more of them, predicted from the same field): the camera does not move exactly as
        commanded, and an LED coasting longer drifts as far."""
        self._flush_seen()
        seen = np.isfinite(uv_m[:, 0])
        if t_e != self._seen_t:
            self._last_uv[seen], self._last_t[seen] = uv_m[seen], t_e
            self._seen_t = t_e
            self._remember(t_e, uv_m)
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
            # (the LEDs measured now and in that field, predicted with them: three at least)
            then = self._fields.get(float(t_last))
            others = seen & np.isfinite(then[:, 0]) if then is not None else np.zeros(8, bool)
            others &= others.sum() >= 3
            src = np.concatenate([self._last_uv[ids], then[others]]) if others.any() \
                else self._last_uv[ids]
            pred = predict_from_commands(src, np.concatenate([z[ids], z[others]]),
                                         self.plan.cam, screws, durs) if screws else src
            n = int(ids.sum())
            out[ids] = pred[:n] + (np.median(uv_m[others] - pred[n:], axis=0)
                                   if others.any() else 0.0)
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


__all__ = ["StopRun", "TrackingController"]
