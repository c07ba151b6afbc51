"""Assembling an experiment from its validated file: models, start pose, motion, world."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import CameraIntrinsics
from ..errors import ConfigError
from ..files.camera import load_camera
from ..files.experiment import ExperimentConfig, resolve
from ..files.handeye import load_hand_eye
from ..files.target import load_cube
from ..geometry import invert_pose, make_pose, rpy_to_matrix
from ..reference.screws import ConstantScrew, Helix, Sequence, rotation_about_axis
from ..target import LedCube


@dataclass
class Setup:
    """Everything an experiment needs, resolved from its file.

    Attributes
    ----------
    cfg : the validated file.  path : where it was read.
    camera : true intrinsics of the even field.  cube : the LED cube.
    ctrl_camera : the even-field intrinsics the controller believes (``controller.intrinsics``).
    effector_from_cam, world_from_cube, world_from_cam0 : (4, 4) poses (the last: start pose).
    motion : the reference motion (``screw_at``, ``start_from_cam``).
    urdf : robot file.
    """

    cfg: ExperimentConfig
    path: Path
    camera: CameraIntrinsics
    cube: LedCube
    effector_from_cam: np.ndarray
    world_from_cube: np.ndarray
    world_from_cam0: np.ndarray
    motion: object
    urdf: Path
    ctrl_camera: CameraIntrinsics | None = None

    def n_frames(self) -> int:
        """Frames in ``duration_s`` at ``frame_period_s`` (the first at t = 0)."""
        t = self.cfg.timing
        return int(round(t.duration_s / t.frame_period_s)) + 1

    def make_world(self, rng: np.random.Generator, parallel: bool | None = None):
        """The PyBullet world at the start pose (imports pybullet); ``parallel``: see
        :class:`vsvision.plant.pybullet_world.PyBulletWorld`."""
        from ..plant.pybullet_world import PyBulletWorld
        from ..plant.sensor import SensorModel

        s = self.cfg.sensor
        sensor = SensorModel(**{k: v for k, v in s.model_dump().items() if k != "fast"})
        sub = self.cfg.timing.frame_period_s / self.cfg.robot.substeps_per_frame
        r = self.cfg.robot
        world = PyBulletWorld(self.urdf, self.effector_from_cam, self.cube, self.world_from_cube,
                              self.camera, sensor, rng, sub, fast=s.fast,
                              max_prismatic_m_s=r.max_prismatic_m_s,
                              max_revolute_rad_s=r.max_revolute_rad_s, parallel=parallel,
                              scene=self.scene_spec)
        try:
            world.reset(self.world_from_cam0)
        except ConfigError as exc:
            world.close()
            raise ConfigError(f"{self.path}: {exc}") from None
        return world


    @property
    def scene_spec(self):
        """The :class:`vsvision.plant.scene.SceneSpec` of ``[scene]`` (None: the black world)."""
        sc = self.cfg.scene
        if not sc.active:
            return None
        from ..plant.scene import SceneSpec

        d = sc.model_dump()
        off = d.pop("second_target_offset_m")
        return SceneSpec(**d, second_target_offset_m=None if off is None else tuple(off))

    def make_analytic(self, rng: np.random.Generator):
        """The analytic plant (:mod:`vsvision.plant.analytic`) with this experiment's limits."""
        from ..plant.analytic import AnalyticPlant
        from ..plant.kinematics import Chain

        r, a = self.cfg.robot, self.cfg.analytic
        chain = Chain(self.urdf)
        lin = [j.velocity for j in chain.movable if j.kind == "prismatic"]
        ang = [j.velocity for j in chain.movable if j.kind != "prismatic"]
        return AnalyticPlant(self.cube, self.world_from_cube, self.camera, rng,
                             tuple(a.noise_px), r.max_prismatic_m_s or min(lin, default=np.inf),
                             r.max_revolute_rad_s or min(ang, default=np.inf), a.margin_px)


def load_setup(experiment: str, overrides: dict | None = None) -> Setup:
    """The :class:`Setup` of an experiment named (``helix``) or given by path, with
    ``overrides`` (dotted keys → values) applied."""
    from ..files.experiment import load_experiment

    return build_setup(*load_experiment(experiment, overrides))


def build_setup(cfg: ExperimentConfig, path: Path) -> Setup:
    """Resolve files, compute the start pose, and check the cube is in view there."""
    base = path.parent
    camera = load_camera(resolve(cfg.camera.intrinsics, base, "calibration"))
    cube = load_cube(resolve(cfg.world.target_file, base, "sim"))
    hand_eye = load_hand_eye(resolve(cfg.camera.hand_eye, base, "calibration"))
    urdf = resolve(cfg.robot.urdf, base, "sim")
    world_from_cube = make_pose(rpy_to_matrix(np.array(cfg.world.cube_rpy_rad)),
                                np.array(cfg.world.cube_position_m))
    st = cfg.start
    cube_from_cam = cube.nominal_view(st.face, st.distance_m)
    cube_from_cam = cube_from_cam @ make_pose(np.eye(3), [st.offset_m[0], st.offset_m[1], 0.0])
    world_from_cam0 = world_from_cube @ cube_from_cam
    cam_from_cube = invert_pose(cube_from_cam)
    _, vis = cube.image(cam_from_cube, camera, 2.0)
    if vis.sum() < 4:
        raise ConfigError(f"{path}: the cube is out of view at the start pose "
                          f"({int(vis.sum())} LEDs in the image, 4 needed; key 'start')")
    m = cfg.motion
    if m.type == "helix":
        motion: object = Helix(m.radius_m, m.angular_frequency_rad_s, m.vz_m_s)
    elif m.type == "constant":
        motion = ConstantScrew(tuple(m.screw))
    elif m.type == "sequence":
        screws, durations = [], []
        for seg in m.segments:
            if seg.kind == "translation":
                screws.append((*seg.velocity_m_s, 0.0, 0.0, 0.0))
            else:
                if np.linalg.norm(seg.axis) == 0:
                    raise ConfigError(f"{path}: key 'motion.segments.axis' must not be zero")
                screws.append(rotation_about_axis(seg.omega_rad_s, np.array(seg.axis),
                                                  np.array(seg.point_m)).screw)
            durations.append(seg.duration_s)
        shortest = min(durations)
        if m.blend_s > shortest:
            raise ConfigError(f"{path}: key 'motion.blend_s' ({m.blend_s} s) is longer than the "
                              f"shortest segment ({shortest} s)")
        motion = Sequence(tuple(tuple(float(v) for v in sc) for sc in screws),
                          tuple(durations), m.blend_s)
    else:  # pragma: no cover - the schema allows no other
        raise ConfigError(f"{path}: unknown motion type {m.type!r}")
    ctrl_camera = (load_camera(resolve(cfg.controller.intrinsics, base, "calibration"))
                   if cfg.controller is not None else camera)
    setup = Setup(cfg, path, camera, cube, hand_eye, world_from_cube, world_from_cam0, motion,
                  urdf, ctrl_camera)
    check_run_size(setup)
    check_clearance(setup)
    return setup


#: Memory a run needs per step (its plan, log and references, measured with margin), bytes.
BYTES_PER_STEP = 8192


def machine_memory_bytes() -> int:
    """This machine's physical memory, bytes (16 GiB where it cannot be read)."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 16 << 30


def check_run_size(setup: Setup) -> None:
    """Refuse a run whose steps would not fit in half this machine's memory (one line naming
    the keys), before anything is allocated."""
    n = setup.n_frames()
    need, limit = n * BYTES_PER_STEP, machine_memory_bytes() // 2
    if need > limit:
        raise ConfigError(f"{setup.path}: {n} steps ('timing.duration_s' / "
                          f"'timing.frame_period_s') need about {need / 2 ** 30:.1f} GiB, more "
                          f"than half this machine's memory ({limit / 2 ** 30:.1f} GiB): "
                          f"shorten the run or lengthen the frame period")


#: The closest the desired camera path may come to the target's body, m.
CLEARANCE_M = 0.05


def check_clearance(setup: Setup, clearance_m: float = CLEARANCE_M) -> None:
    """Refuse a motion whose desired path comes closer than ``clearance_m`` to the cube (or
    into it) at any step (:class:`ConfigError` naming the time and the keys to change)."""
    n = setup.n_frames()
    t = np.arange(n) * setup.cfg.timing.frame_period_s
    cube_from_cam0 = invert_pose(setup.world_from_cube) @ setup.world_from_cam0
    p = (cube_from_cam0 @ setup.motion.start_from_cam(t))[:, :3, 3]      # camera, cube frame
    outside = np.maximum(np.abs(p) - setup.cube.edge_m / 2, 0.0)
    dist = np.linalg.norm(outside, axis=1)
    k = int(np.argmax(dist < clearance_m)) if (dist < clearance_m).any() else -1
    if k >= 0:
        where = "into the cube" if dist[k] == 0 else f"{dist[k] * 100:.1f} cm from the cube"
        raise ConfigError(f"{setup.path}: the desired camera path goes {where} at t = "
                          f"{t[k]:.2f} s (clearance {clearance_m * 100:.0f} cm): shorten "
                          f"'timing.duration_s' or change 'motion' / 'start'")
