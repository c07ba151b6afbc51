import numpy as np

from vsvision.camera import CameraIntrinsics
from vsvision.geometry import make_pose
from vsvision.plant.regions import (
    ROI_MIN_HALF_PX,
    ROI_PAD_PX,
    SCENE_ROI_EXTRA_PX,
    cube_region,
    fast_renders_whole,
    led_regions,
)
from vsvision.plant.sensor import SensorModel

CAM = CameraIntrinsics(fx=495.0, fy=330.0, u0=256.0, v0=128.0, width=512, height=256)


def test_the_cube_region_bounds_its_corners_or_is_the_field_or_none():
    ahead = make_pose(np.eye(3), np.array([0.0, 0.0, 1.0]))
    x0, y0, w, h = cube_region(CAM, ahead, 0.25)
    # the near face at 0.875 m: ±0.125 m → ±70.7 px in u, ±47.1 px in v, 2 px wider
    assert (x0, y0) == (256 - 71 - 2, 128 - 48 - 2)
    assert x0 + w <= 256 + 71 + 3 and y0 + h <= 128 + 48 + 3
    assert cube_region(CAM, make_pose(np.eye(3), np.array([0.0, 0.0, 0.1])), 0.25) == \
        (0, 0, 512, 256)                              # a corner behind the camera
    assert cube_region(CAM, make_pose(np.eye(3), np.array([5.0, 0.0, 1.0])), 0.25) is None
    two = cube_region(CAM, ahead, 0.25, np.array([0.4, 0.0, 0.0]))
    assert two[2] > w                                 # the second copy widens it


def test_led_regions_are_sized_by_the_nearest_led_and_clipped_to_the_field():
    uv = np.array([[100.0, 100.0], [3.0, 250.0], [-100.0, 50.0]])
    rois = led_regions(CAM, uv, 0.7, 0.004)
    assert len(rois) == 2                             # the third lies wholly outside
    hu = max(int(np.ceil(495 * 0.004 / 0.7)) + ROI_PAD_PX, ROI_MIN_HALF_PX[0])
    hv = max(int(np.ceil(330 * 0.004 / 0.7)) + ROI_PAD_PX, ROI_MIN_HALF_PX[1])
    assert rois[0] == (100 - hu, 100 - hv, 2 * hu + 1, 2 * hv + 1)
    assert rois[1][:2] == (0, 250 - hv) and rois[1][1] + rois[1][3] == 256
    wide = led_regions(CAM, uv[:1], 0.7, 0.004, scene=True)[0]
    assert wide[2:] == (2 * (hu + SCENE_ROI_EXTRA_PX[0]) + 1, 2 * (hv + SCENE_ROI_EXTRA_PX[1]) + 1)
    assert led_regions(CAM, uv[:1], None, 0.004) == [(100, 100, 1, 1)]


def test_fast_mode_renders_a_field_whole_when_the_side_reaches_the_threshold():
    s = SensorModel(cube_grey=50.0, read_noise=1.0)
    assert not fast_renders_whole(s, 230.0)           # 54 < 0.3 · 230
    assert fast_renders_whole(s, 150.0)               # 54 ≥ 45
    assert fast_renders_whole(SensorModel(cube_grey=50.0, read_noise=5.0), 230.0)
