"""Kinematics of a serial chain read from a URDF, in numpy (no PyBullet): forward kinematics, the
geometric Jacobian, and the closed-form inverse kinematics of the Cartesian (gantry) robot.

This is an independent computation of what the PyBullet world does, used to reset the robot to a
camera pose and to check the simulator.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..geometry import invert_pose, make_pose, rpy_to_matrix, so3_exp


@dataclass(frozen=True)
class Joint:
    """One URDF joint: ``origin`` (4, 4) parent_from_joint, ``axis`` (3,), limits."""

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float


class Chain:
    """The serial chain of a URDF from its root to ``tip``.

    Attributes
    ----------
    joints : every joint on the path, fixed ones included.
    movable : the movable joints, in order (6 for the gantry).
    """

    def __init__(self, urdf: str | Path, tip: str = "camera") -> None:
        path = Path(urdf)
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError) as exc:
            raise ConfigError(f"{path}: cannot read URDF: {exc}") from None
        by_child: dict[str, Joint] = {}
        for j in root.findall("joint"):
            o = j.find("origin")
            xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None
                                                else "0 0 0").split()])
            rpy = np.array([float(v) for v in (o.get("rpy", "0 0 0") if o is not None
                                                else "0 0 0").split()])
            ax = j.find("axis")
            axis = np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0")
                             .split()])
            lim = j.find("limit")
            lower = float(lim.get("lower", "-inf")) if lim is not None else -np.inf
            upper = float(lim.get("upper", "inf")) if lim is not None else np.inf
            vel = float(lim.get("velocity", "inf")) if lim is not None else np.inf
            jt = Joint(j.get("name"), j.get("type"), j.find("parent").get("link"),
                       j.find("child").get("link"), make_pose(rpy_to_matrix(rpy), xyz),
                       axis / np.linalg.norm(axis), lower, upper, vel)
            by_child[jt.child] = jt
        path_joints = []
        link = tip
        while link in by_child:
            path_joints.append(by_child[link])
            link = by_child[link].parent
        if not path_joints:
            raise ConfigError(f"{path}: no joint leads to link '{tip}'")
        self.joints = path_joints[::-1]
        self.movable = [j for j in self.joints if j.kind != "fixed"]

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits of the movable joints (m or rad), (n,)."""
        return np.array([j.lower for j in self.movable])

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits (m or rad), (n,)."""
        return np.array([j.upper for j in self.movable])

    @property
    def velocity_limits(self) -> np.ndarray:
        """Velocity limits (m/s or rad/s), (n,)."""
        return np.array([j.velocity for j in self.movable])

    def fk(self, q: np.ndarray, upto: str | None = None) -> np.ndarray:
        """``base_from_link`` (4, 4) of the tip (or of link ``upto``) at joint positions ``q``."""
        q = np.asarray(q, dtype=float)
        t = np.eye(4)
        k = 0
        for j in self.joints:
            t = t @ j.origin
            if j.kind == "prismatic":
                t = t @ make_pose(np.eye(3), j.axis * q[k])
                k += 1
            elif j.kind in ("revolute", "continuous"):
                t = t @ make_pose(so3_exp(j.axis * q[k]), np.zeros(3))
                k += 1
            if upto is not None and j.child == upto:
                return t
        return t

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, n) of the tip origin in the base frame: rows (v, ω)."""
        q = np.asarray(q, dtype=float)
        t = np.eye(4)
        cols = []
        k = 0
        axes = []
        for j in self.joints:
            t = t @ j.origin
            if j.kind != "fixed":
                axes.append((j.kind, t[:3, :3] @ j.axis, t[:3, 3].copy()))
                step = make_pose(np.eye(3), j.axis * q[k]) if j.kind == "prismatic" else \
                    make_pose(so3_exp(j.axis * q[k]), np.zeros(3))
                t = t @ step
                k += 1
        tip = t[:3, 3]
        for kind, a, p in axes:
            if kind == "prismatic":
                cols.append(np.concatenate([a, np.zeros(3)]))
            else:
                cols.append(np.concatenate([np.cross(a, tip - p), a]))
        return np.array(cols).T


def gantry_ik(chain: Chain, base_from_tip: np.ndarray) -> np.ndarray:
    """Closed-form inverse kinematics of the gantry: joint positions (6,) placing the tip.

    The chain must be three prismatic joints along x, y, z, then revolute joints about z, x, y
    (intrinsic ``ZXY``) through one wrist centre, then fixed transforms to the tip.
    """
    from scipy.spatial.transform import Rotation

    js = chain.movable
    kinds = [j.kind for j in js]
    if kinds != ["prismatic"] * 3 + ["revolute"] * 3:
        raise ConfigError("gantry_ik needs 3 prismatic then 3 revolute joints")
    # tip = W(q1..q3) · R_wrist(q4..q6) · F, with F the fixed transforms after the last joint.
    f = np.eye(4)
    after = False
    for j in chain.joints:
        if after:
            f = f @ j.origin
        if j is js[-1]:
            after = True
    base_from_wrist = base_from_tip @ invert_pose(f)
    # the fixed origins before the wrist (translations only) and between wrist joints (none)
    q0 = np.zeros(6)
    w0 = chain.fk(q0, upto=js[3].child)          # wrist frame at q = 0
    rot = w0[:3, :3].T @ base_from_wrist[:3, :3]
    q4, q5, q6 = Rotation.from_matrix(rot).as_euler("ZXY")
    offset = base_from_wrist[:3, 3] - w0[:3, 3]
    q = np.array([offset @ js[0].axis, offset @ js[1].axis, offset @ js[2].axis, q4, q5, q6])
    return q
