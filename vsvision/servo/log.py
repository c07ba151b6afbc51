"""The log of a closed-loop run: one row per step (:class:`RunLog`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
        :func:`vsvision.servo.metrics.divergence`) or ``interrupted``.  stop_reason :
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

    @classmethod
    def for_plan(cls, plan, world_from_cam0: np.ndarray) -> RunLog:
        """An empty log of ``plan``'s steps (:class:`~vsvision.servo.plan.Plan`): the
        reference filled in, everything measured NaN or zero; ``world_from_cam0`` (4, 4) the
        start pose."""
        n, m = len(plan.t), plan.ref.s.shape[1]
        ref = plan.ref
        return cls(t=plan.t.copy(), s=np.full((n, m, 2), np.nan),
                   s_meas=np.full((n, m, 2), np.nan), t_meas=np.full(n, np.nan),
                   s_ref=ref.s.copy(), s_true=np.full((n, m, 2), np.nan), T=np.zeros((n, 6)),
                   T_ref=ref.screw.copy(), T_held=plan.step_screw.copy(), T_fb=np.zeros((n, 6)),
                   switch_jump=np.zeros(n), pose=np.zeros((n, 4, 4)),
                   pose_ref=world_from_cam0 @ ref.cam0_from_cam, weights=np.zeros((n, m)),
                   cond=np.full(n, np.nan), depth=plan.depth.copy(),
                   depth_true=np.full((n, m), np.nan), scale=np.ones(n))

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays for ``log.npz``."""
        return {f: getattr(self, f) for f in ARRAY_FIELDS}


ARRAY_FIELDS = ("t", "s", "s_meas", "t_meas", "s_ref", "s_true", "T", "T_ref", "T_held",
                "T_fb", "switch_jump", "pose",
                "pose_ref", "weights", "cond", "depth", "depth_true", "scale")


__all__ = ["ARRAY_FIELDS", "RunLog"]
