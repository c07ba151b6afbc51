"""The LED cube target: LED positions, ids, faces and visibility.

Cube frame: origin at the centre, y down (the camera's y when it faces a side upright), sides with
outward normals -z ("front", the paper's side 1), +x ("right", side 2), +z ("back"), -x ("left").
LED ids 0–7 are fixed; facing the front upright, the paper's per-view order X1 (upper right),
X2 (upper left), X3 (lower right), X4 (lower left) is ids 0, 1, 2, 3; facing the back, 4, 5, 6, 7.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._facing import side_cos
from .geometry import invert_pose

#: Outward normals of the four sides that carry LEDs, in the cube frame.
FACE_NORMALS = {
    "front": np.array([0.0, 0.0, -1.0]),
    "right": np.array([1.0, 0.0, 0.0]),
    "back": np.array([0.0, 0.0, 1.0]),
    "left": np.array([-1.0, 0.0, 0.0]),
}
FACES = tuple(FACE_NORMALS)

# Signs (x, y, z) of each LED, by id.
_SIGNS = np.array([
    [+1, -1, -1], [-1, -1, -1], [+1, +1, -1], [-1, +1, -1],   # front: X1..X4 facing it
    [-1, -1, +1], [+1, -1, +1], [-1, +1, +1], [+1, +1, +1],   # back:  X1..X4 facing it
], dtype=float)
_LED_FACES = np.stack([np.stack([np.zeros(8), np.zeros(8), _SIGNS[:, 2]], -1),
                       np.stack([_SIGNS[:, 0], np.zeros(8), np.zeros(8)], -1)], 1)
_LED_FACES.setflags(write=False)
_EDGE_SIGNS = [(int(sx), int(sz)) for sx, _, sz in _SIGNS]      # each LED's sides (±1)
_EDGE_SIGNS_ARR = np.array(_EDGE_SIGNS, dtype=float)


@dataclass(frozen=True)
class LedCube:
    """The paper's 25 cm cube with 8 LEDs (section 3.1).

    Attributes
    ----------
    edge_m : float
        Edge length, m.
    led_y_m : float
        ``|y|`` of the LEDs, m.
    led_offset_m : float
        Outward push of each LED along its edge's bisector, m (emitter centres).
    led_radius_m : float
        Emitter radius, m.
    """

    edge_m: float = 0.25
    led_y_m: float = 0.075
    led_offset_m: float = 0.0
    led_radius_m: float = 0.004

    def __post_init__(self) -> None:
        from .errors import ConfigError

        for name in ("edge_m", "led_y_m", "led_radius_m"):
            val = getattr(self, name)
            if not np.isfinite(val) or val <= 0:
                raise ConfigError(f"cube '{name}' must be a finite number > 0, got {val!r}")
        if not np.isfinite(self.led_offset_m) or not 0 <= self.led_offset_m < self.edge_m / 2:
            raise ConfigError(f"cube 'led_offset_m' must be in [0, edge_m/2), "
                              f"got {self.led_offset_m!r}")
        if self.led_y_m >= self.edge_m / 2:
            raise ConfigError(f"cube 'led_y_m' must be < edge_m/2, got {self.led_y_m!r}")

    @property
    def n_leds(self) -> int:
        """Number of LEDs (8)."""
        return 8

    @property
    def points(self) -> np.ndarray:
        """LED centres in the cube frame, (8, 3), m, row i is LED id i (read-only)."""
        pts = self.__dict__.get("_points")
        if pts is None:
            h = self.edge_m / 2 + self.led_offset_m / np.sqrt(2.0)
            pts = _SIGNS * np.array([h, self.led_y_m, h])
            pts.setflags(write=False)
            object.__setattr__(self, "_points", pts)      # cached (the dataclass is frozen)
        return pts


    def led_faces(self) -> np.ndarray:
        """Outward normals of the two sides each LED's edge joins, (8, 2, 3)."""
        return _LED_FACES.copy()

    def face_leds(self, face: str) -> np.ndarray:
        """Ids of the four LEDs on side ``face`` (one of :data:`FACES`), (4,) int."""
        n = FACE_NORMALS[face]
        return np.flatnonzero(_SIGNS @ n > 0)

    def facing_cos(self, cube_from_cam: np.ndarray) -> np.ndarray:
        """Per LED, the largest cosine between one of its two sides' normals and the direction
        from that side's plane towards the camera; (8,). Positive: at least one side faces the
        camera; small: grazing view.

        Parameters
        ----------
        cube_from_cam : (..., 4, 4) pose(s) of the camera in the cube frame.

        Returns
        -------
        (..., 8) cosines.
        """
        cam = np.asarray(cube_from_cam, dtype=float)[..., :3, 3]
        half = self.edge_m / 2                              # each side's plane: n·p = half
        if cam.ndim == 1:
            # one pose: the four sides of the vertical edges (±x, ±z), on floats
            x, y, z = cam.tolist()
            r2h = x * x + y * y + z * z + half * half
            cx = (0.0, side_cos(x, r2h, half), side_cos(-x, r2h, half))   # [1]: +, [-1]: -
            cz = (0.0, side_cos(z, r2h, half), side_cos(-z, r2h, half))
            return np.array([max(cz[sz], cx[sx]) for sx, sz in _EDGE_SIGNS])
        else:
            nc = (cam @ _LED_FACES.reshape(16, 3).T).reshape(*cam.shape[:-1], 8, 2)
            r2 = (cam * cam).sum(axis=-1)[..., None, None]
        # side_cos vectorised over poses and LEDs (a twin of vsvision._facing.side_cos for
        # arrays, tested equal; numpy per element would be slower than this one pass):
        # |cam - half·n|² = |cam|² - 2·half·n·cam + half²
        dist = np.sqrt(np.maximum(r2 - 2 * half * nc + half * half, 1e-24))
        cos = (nc - half) / dist
        return np.maximum(cos[..., 0], cos[..., 1])       # (faster than max over a 2-axis)

    def visible(self, cam_from_cube: np.ndarray, min_facing_cos: float = 0.0, *,
                cube_from_cam: np.ndarray | None = None,
                points_cam: np.ndarray | None = None) -> np.ndarray:
        """Which LEDs a camera sees: in front of it and on a side that faces it; (8,) bool.

        Parameters
        ----------
        cam_from_cube : (..., 4, 4) pose(s) of the cube in the camera frame.
        min_facing_cos : float
            An LED whose best side is seen more obliquely than this cosine is counted hidden.
        cube_from_cam, points_cam : the inverse pose and the LEDs in the camera frame, when
            the caller has them already (saves their computation).
        """
        cam_from_cube = np.asarray(cam_from_cube, dtype=float)
        pc = self.points_in_camera(cam_from_cube) if points_cam is None else points_cam
        inv = invert_pose(cam_from_cube) if cube_from_cam is None else cube_from_cam
        return (pc[..., 2] > 0) & (self.facing_cos(inv) > min_facing_cos)

    def image(self, cam_from_cube: np.ndarray, cam, margin_px: float = 0.0, *,
              cube_from_cam: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """LED images seen by a camera: pixels (..., 8, 2) and visibility (..., 8) bool — in
        front of it, on a side that faces it, and inside the image by ``margin_px``.

        Parameters
        ----------
        cam_from_cube : (..., 4, 4) pose(s) of the cube in the camera frame.
        cam : CameraIntrinsics of the image.
        """
        if cube_from_cam is not None and np.ndim(cam_from_cube) == 2:
            from ._jit import led_image_one  # one pose: the same tests, compiled

            lo = -0.5 + margin_px
            return led_image_one(np.ascontiguousarray(cam_from_cube, dtype=float),
                                 np.ascontiguousarray(cube_from_cam, dtype=float), self.points,
                                 _EDGE_SIGNS_ARR, self.edge_m / 2, cam.fx, cam.fy, cam.u0,
                                 cam.v0, lo, cam.width - 0.5 - margin_px,
                                 cam.height - 0.5 - margin_px)
        pc = self.points_in_camera(cam_from_cube)
        uv = cam.project(pc)
        vis = self.visible(cam_from_cube, cube_from_cam=cube_from_cam, points_cam=pc)
        return uv, vis & cam.in_image(uv, margin_px)

    def points_in_camera(self, cam_from_cube: np.ndarray) -> np.ndarray:
        """LED centres in the camera frame for poses (..., 4, 4) → (..., 8, 3), m."""
        t = np.asarray(cam_from_cube, dtype=float)
        if t.ndim == 2:
            return self.points @ t[:3, :3].T + t[:3, 3]
        lead = t.shape[:-2]
        rot = np.ascontiguousarray(t[..., :3, :3]).reshape(-1, 3)       # one BLAS product
        pts = (rot @ self.points.T).reshape(*lead, 3, len(self.points))
        return np.swapaxes(pts, -1, -2) + t[..., None, :3, 3]

    def nominal_view(self, face: str, distance_m: float = 0.675,
                     yaw_rad: float = 0.0) -> np.ndarray:
        """``cube_from_cam`` of an upright camera facing side ``face`` at ``distance_m`` from it,
        on its normal through the cube's centre, turned by ``yaw_rad`` about the cube's y axis
        around the centre (positive: towards the next side to the camera's right)."""
        from .geometry import look_at, so3_exp

        n = FACE_NORMALS[face]
        rot = so3_exp(np.array([0.0, -yaw_rad, 0.0]))
        eye = rot @ (n * (self.edge_m / 2 + distance_m))
        return look_at(eye, np.zeros(3), np.array([0.0, 1.0, 0.0]))
