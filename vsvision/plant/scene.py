"""The real world around the cube: a textured room, LED-like distractors, a second cube,
vignetting (the experiment file's ``[scene]``).

The room is a box of half-side ``room_half_m`` centred on the cube, its six walls textured with
procedural images (a cluttered lab wall, bright windows, high-contrast posters). It is
composited in 2-D behind the rendered scene, per pixel, from the ray's first wall in front of
the camera — the same pixels whichever region of the field is rendered, so that fast mode
(regions of interest only) sees what a full render sees wherever it renders. Distractors are
emitters of the LEDs' own radius and brightness: on the walls, and on the cube's sides two LED
radii from an LED. ``backdrop = "none"`` with no distractors is the paper's black world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import CameraIntrinsics

BACKDROPS = ("none", "lab", "windows", "posters")
#: The six walls: outward axis (index, sign) in the cube frame.
_WALLS = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)]
_TEX_PX = 768                               # texture side per wall, px
_WALLS_ARR = np.array([(a, int(sg)) for a, sg in _WALLS], dtype=np.int64)


@dataclass(frozen=True)
class SceneSpec:
    """What surrounds the cube.

    Attributes
    ----------
    backdrop : ``none`` (black), ``lab`` (panels, windows, posters), ``windows`` (large
        over-exposed areas: an LED in front of one is lost, as it is to a real camera),
        ``posters`` (high-contrast stripes and checks); ``lab`` and ``posters`` at 75 % of the
        full scale.
    room_half_m : half-side of the room around the cube's centre, m.
    distractors : LED-like spots on the walls.
    near_distractors : LED-like spots on the cube's front and back sides, each 1.5 LED radii
        (edge to edge) in from an LED.
    second_target_offset_m : where a second copy of the cube stands (its centre, cube frame,
        m), or None.
    shading : the cube's sides lit by a light (diffuse and specular) instead of a flat grey.
    vignetting : fractional loss of light at the field's corners (0: none).
    seed : seed of the textures and of the distractors' positions.
    """

    backdrop: str = "none"
    room_half_m: float = 1.6
    distractors: int = 0
    near_distractors: int = 0
    second_target_offset_m: tuple[float, float, float] | None = None
    shading: bool = False
    vignetting: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        """Whether the scene differs from the black world."""
        return (self.backdrop != "none" or self.distractors > 0 or self.near_distractors > 0
                or self.second_target_offset_m is not None or self.shading
                or self.vignetting > 0)


def _texture(kind: str, rng: np.random.Generator) -> np.ndarray:
    from ..vision.synthetic import lab_wall

    s = (_TEX_PX, _TEX_PX)
    if kind == "windows":
        return lab_wall(rng, s, n_windows=5, n_posters=1, n_spots=6)
    if kind == "posters":
        return lab_wall(rng, s, n_windows=0, n_posters=10, n_spots=6)
    return lab_wall(rng, s, n_windows=2, n_posters=4, n_spots=10)


class Scene:
    """The room, distractors and second cube of a :class:`SceneSpec`, for one cube.

    Parameters
    ----------
    spec : the scene.
    cube : the LED cube (its points and radius place the near distractors).
    """

    def __init__(self, spec: SceneSpec, cube) -> None:
        self.spec, self.cube = spec, cube
        rng = np.random.default_rng(spec.seed)
        d = spec.room_half_m
        self.atlas = None
        if spec.backdrop != "none":
            tiles = [_texture(spec.backdrop, rng) for _ in _WALLS]
            # a lit room reads below the LEDs' level; only the windows backdrop saturates
            gain = 1.0 if spec.backdrop == "windows" else 0.75
            self.atlas = np.ascontiguousarray(np.concatenate(tiles, axis=1), np.float32) * gain
        pts = []
        for _ in range(spec.distractors):               # on the walls
            axis, sign = _WALLS[int(rng.integers(len(_WALLS)))]
            p = rng.uniform(-0.9 * d, 0.9 * d, 3)
            p[axis] = sign * (d - 0.002)
            pts.append(p)
        r = cube.led_radius_m
        half = cube.edge_m / 2
        for k in range(spec.near_distractors):          # beside LEDs, on a side of theirs
            i = k % cube.n_leds
            p = cube.points[i].copy()
            # on the LED's front/back side, 3.5 radii in from the LED (a gap of 1.5 radii,
            # within two radii of it), 1 mm proud of the side
            p[0] -= np.sign(p[0]) * 3.5 * r * (1 + k // cube.n_leds)
            p[2] = np.sign(p[2]) * (half + 0.001)
            pts.append(p)
        self.distractors_cube = np.array(pts).reshape(-1, 3)
        off = spec.second_target_offset_m
        self.second_cube_offset = None if off is None else np.asarray(off, dtype=float)
        self._vignetting: dict[tuple, np.ndarray] = {}

    def emitters_cube(self) -> np.ndarray:
        """Every extra emitter in the cube frame (M, 3), m: distractors, then the second cube's
        LEDs."""
        pts = [self.distractors_cube]
        if self.second_cube_offset is not None:
            pts.append(self.cube.points + self.second_cube_offset)
        return np.concatenate(pts).reshape(-1, 3)

    def emitters_in_camera(self, cam_from_cube: np.ndarray, cube_from_cam: np.ndarray,
                           drawn: np.ndarray) -> np.ndarray:
        """The extra emitters drawn in a view, camera frame (M', 3), m: in front of the camera;
        a near distractor only with its LED (``drawn`` (8,) bool: the LEDs drawn); the second
        cube's LEDs as the first's are (their sides facing the camera)."""
        extra = self.emitters_cube()
        if not len(extra):
            return extra
        pe = extra @ cam_from_cube[:3, :3].T + cam_from_cube[:3, 3]
        n_wall, n_near = self.spec.distractors, self.spec.near_distractors
        keep = pe[:, 2] > 0.05
        if n_near:
            keep[n_wall:n_wall + n_near] &= drawn[np.arange(n_near) % self.cube.n_leds]
        if self.second_cube_offset is not None:
            cube2_from_cam = cube_from_cam.copy()
            cube2_from_cam[:3, 3] -= self.second_cube_offset
            keep[n_wall + n_near:] &= self.cube.facing_cos(cube2_from_cam) > -0.05
        return pe[keep]

    def paint_backdrop(self, image: np.ndarray, depth: np.ndarray, cam: CameraIntrinsics,
                       cam_from_cube: np.ndarray, rois: list[tuple[int, int, int, int]],
                       empty_depth_m: float) -> None:
        """Paint the room into ``image`` (H, W) float32, in place, in each region of ``rois``
        (x0, y0, w, h) where the rendered ``depth`` (H, W) m is ``empty_depth_m`` or more."""
        if self.atlas is None:
            return
        for x0, y0, w, h in rois:
            bd = self.backdrop(cam, cam_from_cube, (x0, y0, w, h))
            sub = image[y0:y0 + h, x0:x0 + w]
            empty = depth[y0:y0 + h, x0:x0 + w] >= empty_depth_m
            sub[empty] = bd[empty]

    def backdrop(self, cam: CameraIntrinsics, cam_from_cube: np.ndarray,
                 roi: tuple[int, int, int, int]) -> np.ndarray | None:
        """Grey levels (h, w) float32 of the room in the field region ``roi`` = x0, y0, w, h
        (px), seen at ``cam_from_cube`` (4, 4); None without a backdrop."""
        if self.atlas is None:
            return None
        import cv2

        from . import _kernels as _k

        x0, y0, w, h = roi
        rot, t = cam_from_cube[:3, :3], cam_from_cube[:3, 3]
        p = -rot.T @ t                                     # camera centre, cube frame
        mx, my = _k.room_maps(int(x0), int(y0), int(w), int(h), cam.fx, cam.fy, cam.u0,
                              cam.v0, np.ascontiguousarray(rot), p, self.spec.room_half_m,
                              _WALLS_ARR, _TEX_PX)
        return cv2.remap(self.atlas, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def vignetting_map(self, cam: CameraIntrinsics) -> np.ndarray | None:
        """(H, W) float32 gain ``1 - vignetting·(r/r_corner)²`` about the principal point
        (computed once per camera); None without vignetting."""
        if self.spec.vignetting <= 0:
            return None
        key = (cam.fx, cam.fy, cam.u0, cam.v0, cam.width, cam.height)
        cached = self._vignetting.get(key)
        if cached is not None:
            return cached
        v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
        # a field's rows are twice as far apart as its columns' pixels (fy ≈ fx/2)
        r2 = ((u - cam.u0) / cam.fx) ** 2 + ((v - cam.v0) / cam.fy) ** 2
        corners = [((x - cam.u0) / cam.fx) ** 2 + ((y - cam.v0) / cam.fy) ** 2
                   for x in (0, cam.width - 1) for y in (0, cam.height - 1)]
        gain = (1.0 - self.spec.vignetting * r2 / max(corners)).astype(np.float32)
        self._vignetting[key] = gain
        return gain


__all__ = ["BACKDROPS", "Scene", "SceneSpec"]
