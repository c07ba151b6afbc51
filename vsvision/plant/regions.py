"""The field regions a PyBullet render covers (pure geometry, no pybullet): the cube's image at
full fidelity, the regions of interest around the LEDs in fast mode, and when fast mode must
render a black world's field whole after all."""

from __future__ import annotations

import numpy as np

from ..camera import CameraIntrinsics
from .gl import NEAR_M
from .lens import CANVAS_PAD_PX
from .sensor import SensorModel

#: Regions of interest of the fast mode: half-size beyond each LED image's semi-axes, px (a
#: detection window's margin and background ring), and the least half-size ``(u, v)``, px (the
#: tracker's 15×11 window around a prediction up to 3 px off).
ROI_PAD_PX = 5
ROI_MIN_HALF_PX = (10, 8)
#: Extra half-size (u, v) of the regions of interest in a real scene (:mod:`.scene`), px.
SCENE_ROI_EXTRA_PX = (10, 7)
#: In a real scene, regions are also rendered around the LEDs turned away by up to this much
#: in facing cosine beyond the pipeline's -0.1 (which it applies at a pose a field old: the
#: cosine changes by under 0.01 a field in the experiments; the helix's far LEDs, at -0.15,
#: are not rendered).
SCENE_FACING_MARGIN = 0.04
#: A black world's field is rendered whole even in fast mode when the cube's grey (plus four
#: noise σ) reaches this fraction of the field's brightest LED pixel: the whole-field
#: detection's threshold (``DetectorParams.auto_fraction``) may then be under the side, which
#: a render of the regions around the LEDs alone would show only in patches.
FAST_FACE_FRACTION = 0.3

Region = tuple[int, int, int, int]


def cube_region(cam: CameraIntrinsics, cam_from_cube: np.ndarray, edge_m: float,
                second_offset_m: np.ndarray | None = None) -> Region | None:
    """The field region ``(x0, y0, w, h)`` px holding the cube's image: the bounding box of
    its projected corners (and of a second copy's, ``second_offset_m`` (3,) m away in the cube
    frame), 2 px wider; the whole field when a corner is near or behind the camera; None when
    the cube is out of the field. ``cam_from_cube`` (4, 4); ``edge_m`` the cube's edge, m."""
    half = edge_m / 2
    corners = np.array([[x, y, z] for x in (-half, half) for y in (-half, half)
                        for z in (-half, half)])
    if second_offset_m is not None:
        corners = np.r_[corners, corners + second_offset_m]
    pts = corners @ cam_from_cube[:3, :3].T + cam_from_cube[:3, 3]
    if (pts[:, 2] <= 2 * NEAR_M).any():
        return 0, 0, cam.width, cam.height
    uv = cam.project(pts)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 2
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 3
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, cam.width), min(y1, cam.height)
    if x1 <= x0 or y1 <= y0:
        return None
    return int(x0), int(y0), int(x1 - x0), int(y1 - y0)


def led_regions(cam: CameraIntrinsics, uv: np.ndarray, z_min_m: float | None,
                led_radius_m: float, scene: bool = False,
                lens_scale: float | None = None) -> list[Region]:
    """Fast mode's regions of interest ``(x0, y0, w, h)`` px, one around each LED image
    ``uv`` (M, 2) px (clipped to the field; those wholly outside it left out).

    Their half-size is the nearest drawn LED's image semi-axis (``z_min_m``, its depth, m;
    None: no LED drawn, zero) plus :data:`ROI_PAD_PX`, at least :data:`ROI_MIN_HALF_PX`; in a
    real scene (``scene``) :data:`SCENE_ROI_EXTRA_PX` more (the pipeline measures each LED in a
    window of its own around a prediction); through a lens (``lens_scale``: canvas pixels per
    field pixel) scaled, and :data:`.lens.CANVAS_PAD_PX` more (the resampling reads one pixel
    beyond)."""
    if z_min_m is None:
        hu = hv = 0
    else:
        hu = max(int(np.ceil(cam.fx * led_radius_m / z_min_m)) + ROI_PAD_PX, ROI_MIN_HALF_PX[0])
        hv = max(int(np.ceil(cam.fy * led_radius_m / z_min_m)) + ROI_PAD_PX, ROI_MIN_HALF_PX[1])
    if scene:
        hu, hv = hu + SCENE_ROI_EXTRA_PX[0], hv + SCENE_ROI_EXTRA_PX[1]
    if lens_scale is not None:
        hu = int(np.ceil(hu * lens_scale)) + CANVAS_PAD_PX
        hv = int(np.ceil(hv * lens_scale)) + CANVAS_PAD_PX
    out = []
    for cu, cv in np.rint(uv).astype(int).tolist():
        x0, y0 = max(cu - hu, 0), max(cv - hv, 0)
        x1, y1 = min(cu + hu + 1, cam.width), min(cv + hv + 1, cam.height)
        if x1 > x0 and y1 > y0:
            out.append((x0, y0, x1 - x0, y1 - y0))
    return out


def fast_renders_whole(sensor: SensorModel, brightest: float) -> bool:
    """Whether fast mode renders a black world's field whole: the cube's grey plus four noise
    σ reaches :data:`FAST_FACE_FRACTION` of the field's brightest LED pixel ``brightest``
    (grey levels, before noise; the saturation at most)."""
    return sensor.cube_grey + 4.0 * sensor.read_noise >= \
        FAST_FACE_FRACTION * min(float(brightest), sensor.saturation)


__all__ = ["FAST_FACE_FRACTION", "ROI_MIN_HALF_PX", "ROI_PAD_PX", "SCENE_FACING_MARGIN",
           "SCENE_ROI_EXTRA_PX", "cube_region", "fast_renders_whole", "led_regions"]
