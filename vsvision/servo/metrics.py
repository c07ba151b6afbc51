"""Metrics of a run, from its log (pure functions on the log's arrays)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..geometry import invert_pose, rotation_angle

VELOCITY_KEYS = ("vx", "vy", "vz", "wx", "wy", "wz")


def velocity_mae(T: np.ndarray, T_ref: np.ndarray) -> dict[str, float]:
    """Mean absolute error of the applied screw (n, 6) against the desired one, as the paper's
    Table 1: ``vx, vy, vz`` in mm/s, ``wx, wy, wz`` in deg/s."""
    err = np.abs(np.asarray(T) - np.asarray(T_ref)).mean(axis=0) if len(T) else np.full(6, np.nan)
    scale = np.array([1e3] * 3 + [180.0 / np.pi] * 3)
    return {k: float(v) for k, v in zip(VELOCITY_KEYS, err * scale, strict=True)}


def image_rms_px(s: np.ndarray, s_ref: np.ndarray) -> float:
    """``√mean(du² + dv²)`` over the features present in ``s`` (n, 8, 2) px (NaN: unused)."""
    d2 = ((np.asarray(s) - np.asarray(s_ref)) ** 2).sum(axis=-1)
    ok = np.isfinite(d2)
    return float(np.sqrt(d2[ok].mean())) if ok.any() else float("nan")


#: The desired path near a point in time that its distance to the path considers, s either
#: side (a camera off its schedule by more is off the path for this metric's purpose).
PATH_WINDOW_S = 10.0


def distance_to_path(points: np.ndarray, path: np.ndarray, window: int | None = None
                     ) -> np.ndarray:
    """Distance of each point (n, 3) to the polyline ``path`` (m, 3), same unit; (n,).

    ``window``: point i is measured against the path's segments from i - window to
    i + window only (points and path sampled at the same times), so that the cost is linear
    in the run's length; None: the whole path."""
    points, path = np.asarray(points, float), np.asarray(path, float)
    if len(path) == 1:
        return np.linalg.norm(points - path[0], axis=1)
    a_all, b_all = path[:-1], path[1:]
    ab_all = b_all - a_all
    den_all = np.maximum((ab_all * ab_all).sum(1), 1e-300)
    best = np.full(len(points), np.inf)
    m = len(a_all)
    for lo in range(0, len(points), 256):                     # bounded memory
        hi = min(lo + 256, len(points))
        s0, s1 = (0, m) if window is None else (max(0, lo - window), min(m, hi + window))
        if s1 <= s0:
            s0, s1 = max(0, m - 1), m
        a, ab, den = a_all[s0:s1], ab_all[s0:s1], den_all[s0:s1]
        p = points[lo:hi, None, :]
        u = np.clip(((p - a) * ab).sum(-1) / den, 0.0, 1.0)
        d = np.linalg.norm(p - (a + u[..., None] * ab), axis=-1)
        best[lo:hi] = d.min(axis=1)
    return best


def path_errors(pose: np.ndarray, pose_ref: np.ndarray, dt: float) -> dict:
    """Time-aligned camera position and orientation errors, and the along-track lag.

    Parameters
    ----------
    pose, pose_ref : (n, 4, 4) world-from-camera, true and desired.
    dt : the steps' period, s.

    Returns
    -------
    ``position_error_mm`` {rms, max}; ``path_deviation_mm`` {rms, max}: distance to the
    nearest point of the desired path (the path, not the schedule: the paper's "within ±1 cm
    of the desired path"); ``lag_mm`` {mean, max}: the error's component along the
    desired direction of travel, positive when the camera is behind (steps where the desired
    camera moves slower than 1 mm/s are left out); ``orientation_error_deg`` {rms, max}.
    """
    p, pr = pose[:, :3, 3], pose_ref[:, :3, 3]
    d = p - pr
    dist = np.linalg.norm(d, axis=1) * 1e3
    tangent = np.gradient(pr, axis=0) if len(pr) > 1 else np.zeros_like(pr)
    speed = np.linalg.norm(tangent, axis=1)
    moving = speed > 1e-3 * dt                 # the desired camera faster than 1 mm/s
    lag = -(d[moving] * tangent[moving]).sum(1) / speed[moving] * 1e3
    ang = np.degrees(rotation_angle(invert_pose(pose_ref)[..., :3, :3] @ pose[..., :3, :3]))

    def stats(x: np.ndarray, kind: str) -> dict:
        if not len(x):
            return {kind: float("nan"), "max": float("nan")}
        first = float(np.sqrt((x ** 2).mean())) if kind == "rms" else float(x.mean())
        return {kind: first, "max": float(np.abs(x).max())}

    dev = distance_to_path(p, pr, int(np.ceil(PATH_WINDOW_S / dt))) * 1e3
    return {"position_error_mm": stats(dist, "rms"), "path_deviation_mm": stats(dev, "rms"),
            "lag_mm": stats(lag, "mean"),
            "orientation_error_deg": stats(ang, "rms")}


def step_changes(T_fb: np.ndarray, switch_jump: np.ndarray, weights: np.ndarray) -> dict:
    """Feature-set switches against steady stretches (m/s and rad/s, one norm of the 6-vector).

    ``switch_max_dT``: the largest command change caused by a weight change alone (the log's
    ``switch_jump``: the same errors and L̂ under the previous weights); ``steady_max_dT``: the
    largest step-to-step change of the feedback part ``T_fb = -λ·L̂⁺·e`` where the weights
    stay constant (noise and the loop's own dynamics); ``switch_steps``: steps whose weights
    changed.
    """
    w = np.asarray(weights)
    if len(w) < 2:
        return {"switch_steps": 0, "switch_max_dT": float("nan"),
                "steady_max_dT": float("nan")}
    changing = (np.abs(np.diff(w, axis=0)) > 0).any(axis=1)
    dfb = np.linalg.norm(np.diff(np.asarray(T_fb), axis=0), axis=1)
    steady = ~changing
    jumps = np.asarray(switch_jump)[1:][changing]
    return {"switch_steps": int(changing.sum()),
            "switch_max_dT": float(jumps.max()) if len(jumps) else float("nan"),
            "steady_max_dT": float(dfb[steady].max()) if steady.any() else float("nan")}


def depth_error_pct(depth: np.ndarray, depth_true: np.ndarray, weights: np.ndarray) -> float:
    """RMS relative error of the depths Ẑ in L̂ against the truth, %, over the features used
    (weight > 0)."""
    used = (np.asarray(weights) > 0) & np.isfinite(depth) & np.isfinite(depth_true)
    if not used.any():
        return float("nan")
    rel = (np.asarray(depth)[used] - np.asarray(depth_true)[used]) / np.asarray(depth_true)[used]
    return float(np.sqrt(np.mean(rel ** 2)) * 100)


#: Divergence tests (:func:`divergence`): an error median growing by more than this factor from
#: the second to the last quarter of a run, or oscillating about its trend by more than
#: ``OSCILLATION_PX`` (and 3× the white-noise level), or a command saturated on more than
#: ``SATURATED_FRACTION`` of the steps while the error swings step to step by more than
#: ``OSCILLATION_PX``.
GROWTH_FACTOR = 1.5
OSCILLATION_PX = 1.0
SATURATED_FRACTION = 0.1


def image_error_px(s: np.ndarray, s_ref: np.ndarray) -> np.ndarray:
    """Per step, ``√mean(du² + dv²)`` over the features present in ``s`` (n, N, 2) px; NaN
    where none is; (n,)."""
    d2 = ((np.asarray(s) - np.asarray(s_ref)) ** 2).sum(axis=-1)
    ok = np.isfinite(d2)
    cnt = ok.sum(axis=1)
    tot = np.where(ok, d2, 0.0).sum(axis=1)
    return np.where(cnt > 0, np.sqrt(tot / np.maximum(cnt, 1)), np.nan)


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if len(x) else float("nan")


def divergence(t: np.ndarray, s: np.ndarray, s_ref: np.ndarray, scale: np.ndarray,
               latency_steps: int, max_image_error_px: float | None) -> str:
    """Why a run's loop diverged, or ``""`` if it did not.

    Parameters
    ----------
    t : (n,) s.  s, s_ref : (n, N, 2) px, the features used (NaN: unused) and their reference.
    scale : (n,) the saturation factor of each step's command (1: none).
    latency_steps : the measurement's delay in steps (sets the oscillation's time scale).
    max_image_error_px : a bound on any step's image error (None: no bound).

    Tests, in order: the bound; the error's median growing (by :data:`GROWTH_FACTOR` from the
    second quarter to the last eighth, above :data:`OSCILLATION_PX`, and by 5 % or more from
    each eighth of the second half to the next); over the run's second half, the error
    oscillating about its moving average over ``2(d+1)+1`` steps (the period of a delayed
    loop past its limit is 2(d+1)–4(d+1) steps) by more than :data:`OSCILLATION_PX` and three
    times the white-noise level ``RMS(Δ²e)/√6``; or the command saturated on more than
    :data:`SATURATED_FRACTION` of the steps with a step-to-step swing (``RMS Δ²e``) above
    :data:`OSCILLATION_PX`.
    """
    n = len(t)
    if n < 8:
        return ""
    err = image_error_px(s, s_ref)
    if max_image_error_px is not None and np.nanmax(np.append(err, 0.0)) > max_image_error_px:
        k = int(np.nanargmax(err > max_image_error_px))
        return (f"image error {err[k]:.1f} px > controller.max_image_error_px = "
                f"{max_image_error_px:g} px at t = {t[k]:.2f} s")
    if n >= 32:
        # medians per eighth of the run: a transient (a reflection taken for an LED) is no
        # growth, and neither is a later phase of the reference with a larger steady error —
        # growth must go on through each of the last four eighths
        med = np.array([np.nanmedian(x) if np.isfinite(x).any() else np.nan
                        for x in np.array_split(err, 8)])
        early, late = float(np.nanmedian(err[n // 4:n // 2])), float(med[-1])
        rising = bool(np.all(med[5:] > 1.05 * med[4:-1]))
        if late > OSCILLATION_PX and late > GROWTH_FACTOR * early and rising:
            return (f"image error growing: median {late:.2f} px in the last eighth of the "
                    f"run against {early:.2f} px in the second quarter, rising through the "
                    f"second half")
    e = (np.asarray(s) - np.asarray(s_ref)).reshape(n, -1)[n // 2:]
    w = 2 * (max(int(latency_steps), 0) + 1) + 1
    if len(e) >= 2 * w:
        kern = np.ones(w) / w
        res, dd = [], []
        for col in e.T:
            ok = np.isfinite(col)
            if ok.mean() <= 0.5:
                continue
            x = np.where(ok, col, col[ok].mean())
            res.append(x[w // 2:w // 2 + len(x) - w + 1] - np.convolve(x, kern, mode="valid"))
            dd.append(np.diff(x, 2))
        if res:
            r, swing = _rms(np.concatenate(res)), _rms(np.concatenate(dd))
            if r > OSCILLATION_PX and r > 3 * swing / np.sqrt(6):
                return (f"the image error oscillates by {r:.2f} px RMS about its trend from "
                        f"t = {t[n // 2]:.2f} s to {t[-1]:.2f} s (a loop past its stability "
                        f"limit)")
            sat = float(np.mean(np.asarray(scale) < 1 - 1e-12))
            if sat > SATURATED_FRACTION and swing * np.sqrt(2) > OSCILLATION_PX:
                return (f"the command saturated on {sat * 100:.0f} % of the steps with the "
                        f"image error swinging by {swing * np.sqrt(2):.2f} px step to step")
    return ""


def _period(t: np.ndarray) -> float:
    """The steps' period of a log's times (n,), s (1 for a single step)."""
    return float(t[1] - t[0]) if len(t) > 1 else 1.0


PATH_KEYS = ("position_error_mm", "path_deviation_mm", "lag_mm", "orientation_error_deg")


def _num(v) -> float:
    return float("nan") if v is None else float(v)


@dataclass
class RunMetrics:
    """Every metric of a run, as ``metrics.json`` holds them.

    Attributes
    ----------
    status, stop_reason : the run's end (``completed``, ``stopped``, ``diverged``,
        ``interrupted``) and why.  steps : steps logged.
    velocity_mae, velocity_mae_held : ``vx, vy, vz`` (mm/s), ``wx, wy, wz`` (deg/s): the
        applied screw against T*(t_k) (the paper's Table 1) and against the screw held over
        each step.
    image_rms_px, image_rms_true_px : the error the law saw and the true image's, px.
    position_error_mm, path_deviation_mm, orientation_error_deg : ``{rms, max}``;
    lag_mm : ``{mean, max}`` (:func:`path_errors`; None for a run with no step).
    feature_switches : :func:`step_changes`.  depth_error_pct : :func:`depth_error_pct`.
    saturated_steps : steps whose command was scaled down.  max_condition : of the weighted L̂.
    sim_s, wall_s : simulated and loop time, s.
    extra : what a command adds (``renderer``, ``seed``, ``command_s``).
    """

    status: str
    stop_reason: str
    steps: int
    velocity_mae: dict[str, float]
    velocity_mae_held: dict[str, float]
    image_rms_px: float
    image_rms_true_px: float
    position_error_mm: dict | None
    path_deviation_mm: dict | None
    lag_mm: dict | None
    orientation_error_deg: dict | None
    feature_switches: dict
    depth_error_pct: float
    saturated_steps: int
    max_condition: float
    sim_s: float
    wall_s: float
    extra: dict = field(default_factory=dict)

    def _stat(self, name: str, key: str) -> float:
        d = getattr(self, name)
        return float("nan") if d is None else _num(d.get(key))

    @property
    def position_rms_mm(self) -> float:
        """Time-aligned camera position error, RMS, mm (NaN: no step)."""
        return self._stat("position_error_mm", "rms")

    @property
    def position_max_mm(self) -> float:
        """Time-aligned camera position error, max, mm."""
        return self._stat("position_error_mm", "max")

    @property
    def path_rms_mm(self) -> float:
        """Distance to the desired path, RMS, mm."""
        return self._stat("path_deviation_mm", "rms")

    @property
    def path_max_mm(self) -> float:
        """Distance to the desired path, max, mm."""
        return self._stat("path_deviation_mm", "max")

    @property
    def lag_mean_mm(self) -> float:
        """Along-track lag, mean, mm (negative: ahead)."""
        return self._stat("lag_mm", "mean")

    def to_dict(self) -> dict:
        """The ``metrics.json`` mapping (path keys left out for a run with no step)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        for k in PATH_KEYS:
            if out[k] is None:
                del out[k]
        return {**out, **self.extra}

    @classmethod
    def from_dict(cls, d: dict) -> RunMetrics:
        """From a ``metrics.json`` mapping (None read as NaN)."""
        names = {f.name for f in fields(cls)} - {"extra"}
        kw = {k: d.get(k) for k in names}
        for k in ("image_rms_px", "image_rms_true_px", "depth_error_pct", "max_condition",
                  "sim_s", "wall_s"):
            kw[k] = _num(kw[k])
        return cls(**kw, extra={k: v for k, v in d.items() if k not in names})

    def __getitem__(self, key: str):
        """Read access by ``metrics.json`` key."""
        return self.to_dict()[key]

    def get(self, key: str, default=None):
        """Read access by ``metrics.json`` key, with a default."""
        return self.to_dict().get(key, default)


def run_metrics(log, sim_s: float | None = None) -> RunMetrics:
    """Every metric of a :class:`~vsvision.servo.log.RunLog` (:class:`RunMetrics`)."""
    path = path_errors(log.pose, log.pose_ref, _period(log.t)) if log.n else \
        dict.fromkeys(PATH_KEYS)
    return RunMetrics(
        status=log.status, stop_reason=log.stop_reason, steps=int(log.n),
        velocity_mae=velocity_mae(log.T, log.T_ref),
        velocity_mae_held=velocity_mae(log.T, log.T_held),
        image_rms_px=image_rms_px(log.s, log.s_ref),
        image_rms_true_px=image_rms_px(np.where(np.isfinite(log.s), log.s_true, np.nan),
                                       log.s_ref),
        **path,
        feature_switches=step_changes(log.T_fb, log.switch_jump, log.weights),
        depth_error_pct=depth_error_pct(log.depth, log.depth_true, log.weights),
        saturated_steps=int((log.scale < 1 - 1e-12).sum()),
        max_condition=float(np.nanmax(log.cond)) if np.isfinite(log.cond).any()
        else float("nan"),
        sim_s=float(sim_s if sim_s is not None else (log.t[-1] + log.t[1] - log.t[0]
                                                     if log.n > 1 else 0.0)),
        wall_s=float(log.wall_s))


__all__ = ["RunMetrics", "divergence", "image_error_px", "image_rms_px", "path_errors",
           "run_metrics", "step_changes", "velocity_mae"]
