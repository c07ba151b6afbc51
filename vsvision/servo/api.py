"""The tracking law of an experiment as a step function, for a servo loop of one's own.

:class:`Controller` holds everything of an experiment that does not depend on measurements
(the reference s*(t), ds*/dt, the feature weights, L̂⁺ along the reference) and the state that
carries over between steps (latency compensation, coasting of lost points, the rise limit of
(re)appearing features, safe-stop checks). Each :meth:`Controller.step` takes the points
measured in one field and returns the camera screw to apply — the same commands as
``vsvision run`` computes on the same measurements (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.law import saturate
from ..errors import ConfigError
from .controller import StopRun, TrackingController
from .log import RunLog
from .metrics import RunMetrics, run_metrics
from .plan import make_plan, preroll_times
from .setup import Setup, load_setup


@dataclass(frozen=True)
class StepRecord:
    """What one :meth:`Controller.step` did.

    Attributes
    ----------
    k : the step index.  t_s : its time, s.  screw : (6,) the command (m/s, rad/s, camera
    frame), saturated.  feedback : (6,) its feedback part ``-λ·L̂⁺·e`` (before saturation).
    s : (N, 2) px, the features the law used (NaN: unused).  s_ref : (N, 2) px, s*(t_k).
    weights : (N,) the features' weights.  cond : the condition number of the weighted L̂.
    scale : the saturation factor (1: none).
    """

    k: int
    t_s: float
    screw: np.ndarray
    feedback: np.ndarray
    s: np.ndarray
    s_ref: np.ndarray
    weights: np.ndarray
    cond: float
    scale: float


class Controller:
    """An experiment's controller, stepped by the caller.

    Parameters
    ----------
    experiment : a name (``helix``) or a path to an experiment file; or a
        :class:`~vsvision.servo.setup.Setup`.
    overrides : dotted keys → values, as ``--set``.
    fast_path : see :class:`~vsvision.servo.controller.TrackingController`.

    Use: place the camera at :attr:`world_from_cam0`, call :meth:`start` with a field measured
    there at rest (it anchors s* on what this camera sees), then :meth:`step` once per
    :attr:`t_s`. A safe stop raises :class:`~vsvision.errors.SafeStop`.
    """

    def __init__(self, experiment: str | Setup = "helix", overrides: dict | None = None,
                 fast_path: bool = True) -> None:
        self.setup = experiment if isinstance(experiment, Setup) else \
            load_setup(experiment, overrides)
        c = self.setup.cfg.controller
        if c is None:
            raise ConfigError(f"{self.setup.path}: missing key 'controller'")
        if c.depth == "truth":
            raise ConfigError(f"{self.setup.path}: key 'controller.depth': 'truth' needs the "
                              f"simulation's depths; a Controller has none")
        self._fast_path = fast_path
        self._ctrl: TrackingController | None = None
        self.log: RunLog | None = None
        self._k = 0
        self._poses = 0

    @property
    def world_from_cam0(self) -> np.ndarray:
        """The start pose (4, 4), world from camera."""
        return self.setup.world_from_cam0.copy()

    @property
    def dt_s(self) -> float:
        """The step period, s."""
        return self.setup.cfg.timing.frame_period_s

    @property
    def t_s(self) -> np.ndarray:
        """The steps' times (n,), s (the first at 0)."""
        return np.arange(self.setup.n_frames()) * self.dt_s

    def start(self, uv_at_rest_px: np.ndarray | None = None) -> None:
        """Plan the run: ``uv_at_rest_px`` (N, 2) px, a field measured at the start pose at rest
        (NaN where a point is not seen); needed when the reference is anchored on it
        (``controller.reference_anchor`` ``image_affine`` or ``first_field``)."""
        anchor = self.setup.cfg.controller.reference_anchor
        uv0 = None if uv_at_rest_px is None else np.asarray(uv_at_rest_px, dtype=float)
        if uv0 is None and anchor != "model":
            raise ConfigError(f"reference_anchor = {anchor!r} needs the field seen at rest: "
                              f"call start(uv_at_rest_px)")
        plan = make_plan(self.setup, uv0)
        self.log = RunLog.for_plan(plan, self.setup.world_from_cam0)
        self._ctrl = TrackingController(self.setup, plan, self.log, self._fast_path)
        if uv0 is not None:
            # as the loop's pre-roll: the newest field at rest usable at t = 0
            tm = self.setup.cfg.timing
            t0 = max(t for t in preroll_times(tm) if t <= -tm.latency_s + 1e-9)
            self._ctrl.prime([uv0], t0)
        self._k = 0
        self._poses = 0

    def step(self, t_s: float, uv_px: np.ndarray, exposure_t_s: float,
             world_from_cam: np.ndarray | None = None) -> tuple[np.ndarray, StepRecord]:
        """The command of the step at ``t_s`` (the next of :attr:`t_s`).

        Parameters
        ----------
        t_s : the step's time, s.  uv_px : (N, 2) px, the newest field's points (NaN: not
        measured).  exposure_t_s : when that field was exposed (mid-exposure), s.
        world_from_cam : (4, 4) the camera pose now, if known (logged for :meth:`metrics`).

        Returns
        -------
        screw : (6,) m/s and rad/s, camera frame, to hold until the next step.
        record : :class:`StepRecord`.
        """
        if self._ctrl is None:
            raise ConfigError("Controller.step before start()")
        k, log = self._k, self.log
        if k >= log.n:
            raise ConfigError(f"Controller.step: the run has {log.n} steps, all done")
        if abs(t_s - log.t[k]) > 1e-6:
            raise ConfigError(f"Controller.step: t_s = {t_s:g} s, but the next step is at "
                              f"{log.t[k]:g} s")
        uv = np.asarray(uv_px, dtype=float)
        if uv.shape != log.s[k].shape:
            raise ConfigError(f"Controller.step: uv_px has shape {uv.shape}, expected "
                              f"{log.s[k].shape}")
        log.t_meas[k], log.s_meas[k] = exposure_t_s, uv
        if world_from_cam is not None:
            log.pose[k] = world_from_cam
            self._poses += 1
        c = self.setup.cfg.controller
        try:
            screw = self._ctrl.command(k, float(exposure_t_s), uv, None)
        except StopRun:
            self._k = k                       # the step did not happen
            raise
        screw, scale = saturate(screw, c.max_linear_m_s, c.max_angular_rad_s)
        log.T[k], log.scale[k] = screw, scale
        self._k = k + 1
        return screw.copy(), StepRecord(k, float(log.t[k]), screw.copy(), log.T_fb[k].copy(),
                                        log.s[k].copy(), log.s_ref[k].copy(),
                                        log.weights[k].copy(), float(log.cond[k]), float(scale))

    def done_log(self) -> RunLog:
        """The log of the steps done so far."""
        if self.log is None:
            raise ConfigError("Controller: no step done (call start() first)")
        return self.log if self._k == self.log.n else self.log.truncated(self._k)

    def metrics(self) -> RunMetrics:
        """The run's metrics over the steps done; the pose-based ones (None) only when every
        step was given its ``world_from_cam``."""
        log = self.done_log()
        m = run_metrics(log)
        if self._poses < log.n:
            m.position_error_mm = m.path_deviation_mm = m.lag_mm = None
            m.orientation_error_deg = None
        return m


__all__ = ["Controller", "StepRecord"]
