"""The PyBullet world: the Cartesian robot carrying the camera, the LED cube, and the renderer.

This is the only module that imports pybullet. The plant is kinematic: a camera screw becomes
joint velocities through the robot's Jacobian (PyBullet's ``calculateJacobian``), integrated over
substeps; joint velocity limits (which PyBullet's velocity control does not enforce) scale the
command down uniformly, position limits stop the joint, and both are reported. Fields are
rendered with TinyRenderer (no backdrop, inverted: the cube's grey is drawn as its complement on
the fixed white clear colour, ambient light only), and the LEDs are composited analytically with
the rendered depth for occlusion (:mod:`.sensor`).
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..camera import CameraIntrinsics
from ..errors import ConfigError
from ..geometry import invert_pose, make_pose, matrix_to_rpy, move_points
from ..target import LedCube
from . import StepReport
from . import _kernels as _k
from ._pybullet import connect_direct, pb
from .gl import FAR_M, NEAR_M, projection_matrix, view_matrix
from .kinematics import Chain, gantry_ik
from .lens import LensWarp
from .regions import SCENE_FACING_MARGIN, cube_region, fast_renders_whole, led_regions
from .render_helper import render_region
from .sensor import NoiseSource, SensorModel, composite_leds, finish

#: Regions of at least this many pixels are split with the render helper (when parallel).
PARALLEL_MIN_PX = 12000


def _patched_urdf(urdf: Path, effector_from_cam: np.ndarray) -> str:
    """URDF text with ``camera_joint``'s origin set to the hand-eye transform."""

    tree = ET.parse(urdf)
    joint = next((j for j in tree.getroot().findall("joint") if j.get("name") == "camera_joint"),
                 None)
    if joint is None:
        raise ConfigError(f"{urdf}: no joint named 'camera_joint'")
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", " ".join(f"{v:.12g}" for v in effector_from_cam[:3, 3]))
    rpy = matrix_to_rpy(effector_from_cam[:3, :3])
    origin.set("rpy", " ".join(f"{v:.12g}" for v in rpy))
    return ET.tostring(tree.getroot(), encoding="unicode")


class PyBulletWorld:
    """The simulated robot, cube and camera.

    Parameters
    ----------
    urdf : the robot's URDF (joint ``camera_joint`` gets the hand-eye transform).
    effector_from_cam : (4, 4) hand-eye transform.
    cube : LED cube model.  world_from_cube : (4, 4) cube pose.
    field_cam : intrinsics of the even field (the odd field's are derived).
    sensor : sensor model.  rng : seeded generator for the sensor noise.
    substep_s : integration substep, s.
    fast : render the scene only in regions of interest around the LEDs in view.
    max_prismatic_m_s, max_revolute_rad_s : joint velocity limits replacing the URDF's
        (None: the URDF's).
    parallel : a full-fidelity field is split between this process and a forked helper
        (:mod:`.render_helper`; pixel-identical); ``None``: when two or more cores are usable.
    scene : :class:`.scene.SceneSpec` of what surrounds the cube (None: the black world).
    """

    def __init__(self, urdf: Path, effector_from_cam: np.ndarray, cube: LedCube,
                 world_from_cube: np.ndarray, field_cam: CameraIntrinsics, sensor: SensorModel,
                 rng: np.random.Generator, substep_s: float = 0.005, fast: bool = False,
                 max_prismatic_m_s: float | None = None,
                 max_revolute_rad_s: float | None = None, parallel: bool | None = None,
                 scene=None) -> None:
        import os

        from .scene import Scene

        self.parallel = len(os.sched_getaffinity(0)) >= 2 if parallel is None and \
            hasattr(os, "sched_getaffinity") else bool(parallel)
        self._helper = None
        self.cube, self.world_from_cube = cube, np.asarray(world_from_cube, dtype=float)
        self.cube_from_world = invert_pose(self.world_from_cube)
        self.field_cams = {"even": field_cam, "odd": field_cam.other_field("even")}
        # with a lens' distortion, each field is rendered on a wider pinhole canvas, resampled
        self.lenses = {p: LensWarp(c) if c.distortion is not None else None
                       for p, c in self.field_cams.items()}
        self.render_cams = {p: c if self.lenses[p] is None else self.lenses[p].canvas
                            for p, c in self.field_cams.items()}
        self.sensor, self.rng, self.fast = sensor, rng, fast
        self.substep_s = float(substep_s)
        self.effector_from_cam = np.asarray(effector_from_cam, dtype=float)
        self.noise = NoiseSource(field_cam.shape, rng, sensor.noise_pool)
        self.cid = connect_direct()
        pb.setTimeStep(self.substep_s, physicsClientId=self.cid)
        pb.setGravity(0, 0, 0, physicsClientId=self.cid)
        text = _patched_urdf(Path(urdf), self.effector_from_cam)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
            fh.write(text)
            tmp = fh.name
        try:
            self.robot = pb.loadURDF(tmp, useFixedBase=True, physicsClientId=self.cid)
        finally:
            Path(tmp).unlink(missing_ok=True)
        self.chain = Chain(urdf)
        # The chain parsed from the file has the hand-eye of the file; patch its last transform.
        self._fix_chain_hand_eye()
        self.vmax = np.array([
            (max_prismatic_m_s if j.kind == "prismatic" else max_revolute_rad_s) or j.velocity
            for j in self.chain.movable])
        names = {pb.getJointInfo(self.robot, i, physicsClientId=self.cid)[1].decode(): i
                 for i in range(pb.getNumJoints(self.robot, physicsClientId=self.cid))}
        self.joint_ids = [names[j.name] for j in self.chain.movable]
        self.cam_link = names["camera_joint"]          # joint index = child link index
        self.eff_link = names["effector_joint"]
        half = cube.edge_m / 2
        grey = 1.0 - sensor.cube_grey / 255.0
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[half] * 3,
                                   rgbaColor=[grey, grey, grey, 1], physicsClientId=self.cid)
        from scipy.spatial.transform import Rotation

        q = Rotation.from_matrix(self.world_from_cube[:3, :3]).as_quat()
        self.cube_body = pb.createMultiBody(0, -1, vis, self.world_from_cube[:3, 3].tolist(),
                                            q.tolist(), physicsClientId=self.cid)
        self.scene = Scene(scene, cube) if scene is not None and scene.active else None
        self.light = None
        if self.scene is not None:
            off = self.scene.second_cube_offset
            if off is not None:
                pos = self.world_from_cube[:3, :3] @ off + self.world_from_cube[:3, 3]
                pb.createMultiBody(0, -1, vis, pos.tolist(), q.tolist(),
                                   physicsClientId=self.cid)
            if self.scene.spec.shading:
                # a lamp above, in front and to the right of the cube's front side
                ldir = self.world_from_cube[:3, :3] @ np.array([0.5, -0.8, -0.6])
                self.light = {"lightDirection": (ldir / np.linalg.norm(ldir)).tolist(),
                              "lightAmbientCoeff": 0.55, "lightDiffuseCoeff": 0.45,
                              "lightSpecularCoeff": 0.35}
        self.q = np.zeros(len(self.joint_ids))
        self.time_s = 0.0
        self._last_screw = np.zeros(6)
        self._apply_q()

    def _fix_chain_hand_eye(self) -> None:
        from dataclasses import replace

        self.chain.joints = [replace(j, origin=self.effector_from_cam.copy())
                             if j.name == "camera_joint" else j for j in self.chain.joints]

    # ---- state ----------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the render helper and disconnect from PyBullet."""
        self._close_helper()
        if self.cid is not None and pb.isConnected(self.cid):
            pb.disconnect(self.cid)
        self.cid = None

    def __enter__(self) -> PyBulletWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _apply_q(self) -> None:
        for jid, qi in zip(self.joint_ids, self.q, strict=True):
            pb.resetJointState(self.robot, jid, float(qi), physicsClientId=self.cid)

    def _link_pose(self, link: int) -> np.ndarray:
        st = pb.getLinkState(self.robot, link, computeForwardKinematics=True,
                             physicsClientId=self.cid)
        rot = np.array(pb.getMatrixFromQuaternion(st[5], physicsClientId=self.cid)).reshape(3, 3)
        return make_pose(rot, np.array(st[4]))

    @property
    def world_from_cam(self) -> np.ndarray:
        """True camera pose (4, 4), from PyBullet's forward kinematics."""
        return self._link_pose(self.cam_link)

    @property
    def world_from_effector(self) -> np.ndarray:
        """True effector pose (4, 4)."""
        return self._link_pose(self.eff_link)

    @property
    def cam_from_cube(self) -> np.ndarray:
        """Pose of the cube in the camera frame (4, 4)."""
        return invert_pose(self.world_from_cam) @ self.world_from_cube

    def reset(self, world_from_cam: np.ndarray) -> None:
        """Place the camera at ``world_from_cam`` by inverse kinematics; time restarts at 0.

        Raises
        ------
        ConfigError
            The pose needs joint positions outside the robot's limits.
        """
        q = gantry_ik(self.chain, np.asarray(world_from_cam, dtype=float))
        lo, hi = self.chain.lower, self.chain.upper
        bad = [f"{j.name}={qi:.3f} not in [{j.lower}, {j.upper}]"
               for j, qi in zip(self.chain.movable, q, strict=True)
               if not j.lower - 1e-9 <= qi <= j.upper + 1e-9]
        if bad:
            raise ConfigError(f"start pose outside the joint limits: {'; '.join(bad)}")
        self.q = np.clip(q, lo, hi)
        self.time_s = 0.0
        self._last_screw = np.zeros(6)
        self._apply_q()

    # ---- motion ---------------------------------------------------------------------------
    def joint_velocities(self, screw: np.ndarray) -> np.ndarray:
        """Joint velocities (6,) realising the camera screw (6,) at the current joints."""
        zero = [0.0] * len(self.joint_ids)
        lin, ang = pb.calculateJacobian(self.robot, self.cam_link, [0.0, 0.0, 0.0],
                                        self.q.tolist(), zero, zero, physicsClientId=self.cid)
        jac = np.vstack([np.array(lin), np.array(ang)])
        rot = self.world_from_cam[:3, :3]
        twist = np.concatenate([rot @ screw[:3], rot @ screw[3:]])
        return np.linalg.solve(jac, twist)

    def step(self, screw: np.ndarray, dt: float) -> StepReport:
        """Apply the camera screw (6,) (m/s, rad/s, camera frame) for ``dt`` seconds."""
        screw = np.asarray(screw, dtype=float)
        n = max(1, int(round(dt / self.substep_s)))
        h = dt / n
        rep = StepReport()
        vmax = self.vmax
        lo, hi = self.chain.lower, self.chain.upper
        for _ in range(n):
            qd = self.joint_velocities(screw)
            ratio = np.max(np.abs(qd) / vmax)
            if ratio > 1.0:
                qd = qd / ratio
                rep.velocity_saturated = True
                rep.scale = min(rep.scale, 1.0 / ratio)
            q = self.q + qd * h
            if (q < lo).any() or (q > hi).any():
                rep.position_limited = True
                q = np.clip(q, lo, hi)
            self.q = q
            self._apply_q()
        self._last_screw = screw * rep.scale
        self.time_s += dt
        return rep

    # ---- camera ---------------------------------------------------------------------------
    def led_truth(self, parity: str = "even",
                  world_from_cam: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Analytic LED images (8, 2) px in the field's grid (with the lens' distortion) and
        visibility (8,) bool."""
        cam = self.field_cams[parity]
        pose = self.world_from_cam if world_from_cam is None else world_from_cam
        cam_from_cube = invert_pose(pose) @ self.world_from_cube
        if cam.distortion is None:
            return self.cube.image(cam_from_cube, cam)
        uv, vis = self.cube.image(cam_from_cube, self.render_cams[parity])
        uv = cam.distort_pixels(uv - self.lenses[parity].offset)
        return uv, vis & cam.in_image(uv)

    def _render_region(self, cam: CameraIntrinsics, view: list, roi: tuple[int, int, int, int],
                       grey: np.ndarray, depth: np.ndarray) -> None:
        """Render the region ``roi`` = x0, y0, w, h (px) of the field of ``cam`` seen through the
        OpenGL ``view`` matrix into ``grey`` (grey levels) and ``depth`` (m), (H, W) float32
        (a region renders pixel-identically to the same crop of a full render)."""
        x0, y0, w, h = roi
        rgba, buf = render_region(self.cid, view, projection_matrix(cam, roi=roi), w, h,
                                  self.light)
        _k.paste_scene(rgba, buf, grey, depth, x0, y0, NEAR_M, FAR_M)

    def _render_split(self, cam: CameraIntrinsics, view: list, roi: tuple[int, int, int, int],
                      grey: np.ndarray, depth: np.ndarray) -> None:
        """:meth:`_render_region`, the region's lower half rendered by the helper process
        meanwhile (large regions, when :attr:`parallel`); alone if the helper fails."""
        x0, y0, w, h = roi
        helper = self._get_helper() if w * h >= PARALLEL_MIN_PX and h >= 32 else None
        if helper is None:
            self._render_region(cam, view, roi, grey, depth)
            return
        top, bottom = (x0, y0, w, h // 2), (x0, y0 + h // 2, w, h - h // 2)
        try:
            helper.submit(view, projection_matrix(cam, roi=bottom), bottom[2], bottom[3],
                          self.light)
            self._render_region(cam, view, top, grey, depth)
            rgba, buf = helper.collect()
            _k.paste_scene(rgba, buf, grey, depth, bottom[0], bottom[1], NEAR_M, FAR_M)
            del rgba, buf                          # views into the shared memory
        except RuntimeError:
            self._close_helper()
            self.parallel = False
            self._render_region(cam, view, roi, grey, depth)

    def _get_helper(self):
        if not self.parallel:
            return None
        if self._helper is None:
            from .render_helper import RegionHelper

            try:
                size = max(c.width * c.height for c in self.render_cams.values())
                self._helper = RegionHelper(self.cid, size)
            except Exception:       # no fork, no shared memory, or a daemonic process
                self.parallel = False
        return self._helper

    def _close_helper(self) -> None:
        if getattr(self, "_helper", None) is not None:
            self._helper.close()
            self._helper = None

    def _cube_region(self, cam: CameraIntrinsics,
                     cam_from_cube: np.ndarray) -> tuple[int, int, int, int] | None:
        """The field region holding the cube's image (and its second copy's, in a scene that
        has one): :func:`.regions.cube_region` (the scene holds nothing else: the robot has no
        visual shapes)."""
        second = self.scene.second_cube_offset if self.scene is not None else None
        return cube_region(cam, cam_from_cube, self.cube.edge_m, second)

    def render_field(self, parity: str = "even",
                     world_from_cam: np.ndarray | None = None,
                     hidden: np.ndarray | None = None, full: bool = False,
                     noise: NoiseSource | None = None) -> np.ndarray:
        """Render the field ``parity`` exposed at the camera's current pose (mid-exposure);
        LEDs where ``hidden`` (8,) bool is True are not drawn (a fault: off or occluded).
        ``full``: at full fidelity even in fast mode; ``noise``: the sensor noise's source
        instead of the world's own (an extra render that must not shift the world's noise
        stream, e.g. a video frame).

        Returns
        -------
        (H, W) uint8 (or uint16) image in the field's grid.
        """
        lens = self.lenses[parity]
        cam = self.render_cams[parity]             # pinhole; the lens resamples it at the end
        pose = self.world_from_cam if world_from_cam is None else world_from_cam
        cube_from_cam = self.cube_from_world @ pose
        cam_from_cube = invert_pose(cube_from_cam)
        pts = self.cube.points_in_camera(cam_from_cube)
        uv = cam.project(pts)
        # LEDs whose sides are both turned away (beyond ~93°) are behind the cube: not drawn.
        draw = (pts[:, 2] > 0.05) & (self.cube.facing_cos(cube_from_cam) > -0.05) & \
            cam.in_image(uv, -10.0)
        if hidden is not None:
            draw &= ~np.asarray(hidden, bool)
        s = self.sensor.motion_blur_samples
        if s > 1:
            taus = (np.arange(s) + 0.5) / s * self.sensor.exposure_s - self.sensor.exposure_s / 2
            centres = np.stack([move_points(pts[draw], self._last_screw, tau) for tau in taus])
        else:
            centres = pts[draw][None]
        img = np.zeros(cam.shape, np.float32)
        depth = np.full(cam.shape, FAR_M, np.float32)
        view = view_matrix(pose)
        rois: list[tuple[int, int, int, int]] = []
        if full or not self.fast:
            # Full fidelity: every pixel of the scene, rendered over the cube's image only.
            roi = self._cube_region(cam, cam_from_cube)
            if roi is not None:
                self._render_split(cam, view, roi, img, depth)
            rois.append((0, 0, cam.width, cam.height))
        else:
            # Regions of interest: the scene is rendered only around the LEDs drawn (a black
            # field elsewhere); the LEDs are then composited as in a full render.
            around = draw
            if self.scene is not None:
                # also around the LEDs about to turn into view, which the pipeline predicts
                # and measures (from -0.1 in facing cosine, at a pose a field old; here with
                # a margin of SCENE_FACING_MARGIN)
                around = draw | ((pts[:, 2] > 0.05) & cam.in_image(uv, -10.0)
                                 & (self.cube.facing_cos(cube_from_cam) >
                                    -0.1 - SCENE_FACING_MARGIN))
            # (sized for the nearest LED drawn; wider in a real scene, whose pipeline
            # measures each LED in a window of its own around a prediction, so that it sees
            # what a full render shows; scaled through a lens)
            z = pts[draw, 2]
            for roi in led_regions(cam, uv[around], float(z.min()) if len(z) else None,
                                   self.cube.led_radius_m, self.scene is not None,
                                   lens.scale if lens is not None else None):
                self._render_region(cam, view, roi, img, depth)
                rois.append(roi)
        if self.scene is not None:
            # the room where the rendered scene shows nothing, and the extra emitters (over the
            # exposure, as the LEDs) composited with the LEDs
            self.scene.paint_backdrop(img, depth, cam, cam_from_cube, rois, FAR_M * 0.999)
            pe = self.scene.emitters_in_camera(cam_from_cube, cube_from_cam, draw)
            if len(pe):
                more = np.stack([move_points(pe, self._last_screw, tau) for tau in taus]) \
                    if s > 1 else pe[None]
                centres = np.concatenate([centres, more], axis=1)
        composite_leds(img, cam, centres, self.cube.led_radius_m, self.sensor, depth)
        if self.fast and not full and self.scene is None and \
                fast_renders_whole(self.sensor, float(img.max())):
            # the cube's side may reach the whole-field detection's threshold (dim, blurred
            # LEDs): the pipeline looks at all of it, so it is rendered whole (its noise not
            # yet drawn, the same as a full render's)
            return self.render_field(parity, world_from_cam, hidden, True, noise)
        if lens is not None:
            img = lens.apply(img)
            cam = self.field_cams[parity]
        if self.scene is not None:
            vig = self.scene.vignetting_map(cam)
            if vig is not None:
                img *= vig
        return finish(img, self.sensor, self.noise if noise is None else noise)


__all__ = ["PyBulletWorld"]
