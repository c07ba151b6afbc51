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
        # |cam - half·n|² = (|cam|² + half²) - 2·half·n·cam, summed in side_cos's order (a
        # camera near a side's plane: the difference cancels, and another order differs there)
        dist = np.sqrt(np.maximum((r2 + half * half) - 2 * half * nc, 1e-24))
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


#: Point kinds of a target file: a light source, or a mark painted or printed on the body.
POINT_KINDS = ("emitter", "painted")
POLARITIES = ("bright", "dark")


@dataclass(frozen=True, eq=False)
class PointTarget:
    """A target of N points seen as blobs: the model every vision function takes.

    Attributes
    ----------
    name : str
        The target's name.
    ids : (N,) int array
        Point ids (unique, ≥ 0), the ``led_id`` of extraction rows.
    points : (N, 3) float array
        Point centres in the target frame, m.
    normals : (N, 2, 3) float array
        One or two outward unit normals per point (the second row NaN when there is one); a
        point is visible when one of them faces the camera.
    radius_m : (N,) float array
        Point radii, m (NaN: not given).
    kind : tuple of str
        Per point, ``emitter`` or ``painted``.
    polarity : tuple of str
        Per point, ``bright`` (brighter than its surround) or ``dark``.
    body : dict
        The body carrying the points, for rendering: ``kind`` (``box``, ``plate``, ``none``),
        ``size_m`` (3 floats) and ``albedo`` (0–1). A ``plate`` is also evidence for
        acquisition: plain plate lies between its points.
    """

    name: str
    ids: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    radius_m: np.ndarray
    kind: tuple[str, ...]
    polarity: tuple[str, ...]
    body: dict

    def __post_init__(self) -> None:
        from .errors import ConfigError

        n = len(self.points)
        if self.points.shape != (n, 3) or self.normals.shape != (n, 2, 3) or \
                self.ids.shape != (n,) or self.radius_m.shape != (n,):
            raise ConfigError(f"target '{self.name}': inconsistent point arrays")
        if n < 4:
            raise ConfigError(f"target '{self.name}': needs at least 4 points, got {n}")
        if len(np.unique(self.ids)) != n:
            dup = sorted({int(i) for i in self.ids if (self.ids == i).sum() > 1})
            raise ConfigError(f"target '{self.name}': duplicate point id(s) {dup}")
        for a in (self.ids, self.points, self.normals, self.radius_m):
            a.setflags(write=False)

    @property
    def n_points(self) -> int:
        """Number of points N."""
        return len(self.points)

    @property
    def is_planar(self) -> bool:
        """Whether the points lie in one plane (within 1 mm)."""
        cached = self.__dict__.get("_planar")
        if cached is None:
            c = self.points - self.points.mean(axis=0)
            cached = bool(np.linalg.svd(c, compute_uv=False)[-1] / np.sqrt(self.n_points)
                          < 1e-3)
            object.__setattr__(self, "_planar", cached)
        return cached

    def plane_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Two unit axes (3,) of the points' best-fit plane in the target frame: principal
        directions, the second turned towards the target frame's +y, the pair ordered so that
        the side the normals face sees them as image x (right) and y (down), unmirrored."""
        cached = self.__dict__.get("_plane_axes")
        if cached is not None:
            return cached
        c = self.points - self.points.mean(axis=0)
        _, _, vt = np.linalg.svd(c)
        e1, e2 = vt[0], vt[1]
        if e2[1] < 0 or (e2[1] == 0 and e1[1] > 0):
            e2 = -e2
        n = np.mean(np.nan_to_num(self.normals[:, 0]), axis=0)
        if np.cross(e1, e2) @ n > 0:
            e1 = -e1
        e1.setflags(write=False)
        e2.setflags(write=False)
        object.__setattr__(self, "_plane_axes", (e1, e2))
        return e1, e2

    def plane_coords(self) -> np.ndarray:
        """(N, 2) coordinates of the points along :meth:`plane_axes`, m (for homographies)."""
        e1, e2 = self.plane_axes()
        c = self.points - self.points.mean(axis=0)
        return np.stack([c @ e1, c @ e2], axis=1)

    def plane_rotations(self, tol_m: float = 1e-6) -> list[np.ndarray]:
        """The rotations about its centre, in its plane, that map a planar target onto itself
        (each point onto one alike: radius, kind, polarity, normals), as permutations (N,) —
        ``perm[i]`` the point that point ``i`` goes to; the identity first (a square: four, a
        rectangle: two, most targets: the identity alone)."""
        cached = self.__dict__.get("_plane_rotations")
        if cached is not None:
            return cached
        n = self.n_points
        out = [np.arange(n)]
        if self.is_planar:
            q = self.plane_coords()
            r = np.hypot(q[:, 0], q[:, 1])
            i0 = int(np.argmax(r))
            a0 = np.arctan2(q[i0, 1], q[i0, 0])
            for j in range(n):
                if j == i0 or abs(r[j] - r[i0]) > tol_m:
                    continue
                t = np.arctan2(q[j, 1], q[j, 0]) - a0
                rot = q @ np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
                d = np.hypot(*(rot[:, None] - q[None]).transpose(2, 0, 1))
                perm = d.argmin(axis=1)
                alike = [np.array_equal(np.nan_to_num(self.normals[i]),
                                        np.nan_to_num(self.normals[perm[i]]))
                         and self.kind[i] == self.kind[perm[i]]
                         and self.polarity[i] == self.polarity[perm[i]]
                         and np.array_equal(self.radius_m[i], self.radius_m[perm[i]],
                                            equal_nan=True) for i in range(n)]
                if d[np.arange(n), perm].max() <= tol_m and \
                        len(set(perm.tolist())) == n and all(alike):
                    out.append(perm)
        object.__setattr__(self, "_plane_rotations", out)
        return out

    def facets(self, tol_m: float = 1e-3, min_points: int = 4) -> list[tuple[np.ndarray,
                                                                              np.ndarray]]:
        """The target's planar faces: maximal sets of ``min_points`` or more points within
        ``tol_m`` of one plane, each with a normal within 60° of the plane's one side.

        Returns
        -------
        list of ``(idx, normal)``: row indices (K,) and the face's outward unit normal (3,),
        largest first (a planar target: one, all its points).
        """
        cached = self.__dict__.get("_facets")
        if cached is not None:
            return cached
        p = self.points
        n = len(p)
        found: dict[frozenset, np.ndarray] = {}
        for i in range(n):
            for j in range(i + 1, n):
                for k in range(j + 1, n):
                    nv = np.cross(p[j] - p[i], p[k] - p[i])
                    norm = np.linalg.norm(nv)
                    if norm < 1e-9:
                        continue
                    nv = nv / norm
                    members = np.flatnonzero(np.abs((p - p[i]) @ nv) <= tol_m)
                    key = frozenset(members.tolist())
                    if len(members) < min_points or key in found:
                        continue
                    # every point faces out of one side (a normal within 60 deg of it)
                    dots = np.nan_to_num(self.normals[members] @ nv, nan=0.0)   # (K, 2)
                    if (dots.max(axis=1) >= 0.5).all():
                        found[key] = nv
                    elif (dots.min(axis=1) <= -0.5).all():
                        found[key] = -nv
        keys = [k for k in found if not any(k < other for other in found)]
        out = [(np.array(sorted(k)), found[k]) for k in keys]
        out.sort(key=lambda f: (-len(f[0]), f[0].tolist()))
        object.__setattr__(self, "_facets", out)
        return out

    def subset(self, idx: np.ndarray, name: str | None = None,
               normal: np.ndarray | None = None) -> PointTarget:
        """The points ``idx`` (K ≥ 4) as a target of their own (ids kept); ``normal`` (3,):
        one normal for all of them (a face of the body), else their own."""
        idx = np.asarray(idx, dtype=int)
        normals = self.normals[idx].copy()
        if normal is not None:
            normals[:] = np.nan
            normals[:, 0] = normal
        return PointTarget(name or f"{self.name} face", self.ids[idx].copy(),
                           self.points[idx].copy(), normals, self.radius_m[idx].copy(),
                           tuple(self.kind[i] for i in idx),
                           tuple(self.polarity[i] for i in idx), dict(self.body))

    def index_of(self, ids: np.ndarray) -> np.ndarray:
        """Row indices (M,) of point ids (M,); ``ValueError`` for an unknown id."""
        pos = {int(i): k for k, i in enumerate(self.ids)}
        try:
            return np.array([pos[int(i)] for i in np.asarray(ids).ravel()], dtype=int)
        except KeyError as exc:
            raise ValueError(f"target '{self.name}' has no point id {exc.args[0]}") from None

    def points_in_camera(self, cam_from_target: np.ndarray) -> np.ndarray:
        """Points in the camera frame for a pose (4, 4) → (N, 3), m."""
        t = np.asarray(cam_from_target, dtype=float)
        return self.points @ t[:3, :3].T + t[:3, 3]

    def visible(self, cam_from_target: np.ndarray) -> np.ndarray:
        """(N,) bool: in front of the camera, with a normal facing it."""
        t = np.asarray(cam_from_target, dtype=float)
        pc = self.points_in_camera(t)
        nc = self.normals @ t[:3, :3].T                       # (N, 2, 3)
        facing = (nc * pc[:, None, :]).sum(-1) < 0           # (a NaN normal: False)
        return (pc[:, 2] > 0) & facing.any(axis=1)

    def image(self, cam_from_target: np.ndarray, cam, margin_px: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
        """Point images (N, 2) px and visibility (N,) bool (in view, facing, inside the image
        by ``margin_px``)."""
        pc = self.points_in_camera(cam_from_target)
        uv = cam.project(pc)
        return uv, self.visible(cam_from_target) & cam.in_image(uv, margin_px)


def cube_target(cube: LedCube, name: str = "led_cube") -> PointTarget:
    """The LED cube as a :class:`PointTarget` (ids 0–7, two normals per LED)."""
    return PointTarget(name, np.arange(8), cube.points.copy(), cube.led_faces(),
                       np.full(8, cube.led_radius_m), ("emitter",) * 8, ("bright",) * 8,
                       {"kind": "box", "size_m": (cube.edge_m,) * 3, "albedo": 0.2})


def cube_from_target(target: PointTarget) -> LedCube | None:
    """The :class:`LedCube` a target describes, or ``None`` when it is not the cube's layout:
    a box body with equal sides and 8 LEDs with ids 0–7 at ``(±h, ±y, ±h)`` as
    :data:`_SIGNS` orders them. Its points are the file's own numbers."""
    b = target.body
    if target.n_points != 8 or b.get("kind") != "box" or not np.array_equal(target.ids,
                                                                           np.arange(8)):
        return None
    size = np.asarray(b.get("size_m", (0, 0, 0)), dtype=float)
    if not np.allclose(size, size[0]) or size[0] <= 0:
        return None
    p = target.points
    h, y = abs(p[0, 0]), abs(p[0, 1])
    if not np.allclose(p, _SIGNS * np.array([h, y, h]), atol=1e-9, rtol=0):
        return None
    r = target.radius_m[0]
    offset = round(max((h - size[0] / 2) * np.sqrt(2.0), 0.0), 12)
    try:
        cube = LedCube(float(size[0]), float(y), float(offset),
                       float(r) if np.isfinite(r) else 0.004)
    except Exception:
        return None
    pts = p.copy()
    pts.setflags(write=False)
    object.__setattr__(cube, "_points", pts)
    return cube
