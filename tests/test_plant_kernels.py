"""The compiled sensor kernels give, bit for bit, the numpy formulations they replace (written
out here as the reference)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsvision.plant import _kernels as k
from vsvision.plant.sensor import NoiseSource, SensorModel, finish


def _finish_ref(image, sensor, n1, n2):
    img = image
    if sensor.read_noise > 0:
        img = img + sensor.read_noise * n1
    if sensor.shot_gain > 0:
        img = img + np.sqrt(np.maximum(image, 0.0) / sensor.shot_gain) * n2
    out = np.clip(img, 0.0, sensor.saturation)
    return np.rint(out, out=out).astype(np.uint16 if sensor.bit_depth == 16 else np.uint8)


@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([0.0, 0.7, 2.0]),
       st.sampled_from([0.0, 0.5, 3.0]), st.sampled_from([(8, 255.0), (16, 4095.0)]),
       st.booleans())
def test_finish_is_the_numpy_formula(seed, read, shot, depth, pool):
    rng = np.random.default_rng(seed)
    shape = (23, 41)
    scene = (rng.random(shape) * 1.2 * depth[1] - 10).astype(np.float32)
    scene.flat[:6] = [0.5, 1.5, 2.5, -0.5, depth[1] + 0.5, depth[1] - 0.5]   # ties and clips
    sensor = SensorModel(read_noise=read, shot_gain=shot, bit_depth=depth[0],
                         saturation=depth[1])
    a = finish(scene, sensor, NoiseSource(shape, np.random.default_rng(seed), pool))
    ref_noise = NoiseSource(shape, np.random.default_rng(seed), pool)
    n1 = ref_noise.normal().copy() if read > 0 else None
    n2 = ref_noise.normal().copy() if shot > 0 else None
    assert np.array_equal(a, _finish_ref(scene, sensor, n1, n2))
    assert a.dtype == (np.uint16 if depth[0] == 16 else np.uint8)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.3, 6), st.floats(0.3, 6),
       st.sampled_from([1, 3, 8]))
def test_coverage_is_the_numpy_supersampling(du, dv, ru, rv, n):
    uv = np.array([[20.0 + du, 15.0 + dv], [31.2, 9.9]])
    radii = np.array([[ru, rv], [rv, ru]])
    origins = np.array([[10, 6], [22, 1]])
    wh, ww = 19, 21
    offs = (np.arange(n) + 0.5) / n - 0.5
    su = (np.arange(ww)[:, None] + offs).ravel()
    sv = (np.arange(wh)[:, None] + offs).ravel()
    a = (origins[:, 0, None] + su[None, :] - uv[:, 0, None]) / radii[:, 0, None]
    b = (origins[:, 1, None] + sv[None, :] - uv[:, 1, None]) / radii[:, 1, None]
    inside = (a[:, None, :] ** 2 + b[:, :, None] ** 2) <= 1.0
    ref = inside.reshape(2, wh, n, ww, n).mean(axis=(2, 4), dtype=np.float32)
    assert np.array_equal(k.led_coverage(uv, radii, origins, wh, ww, n), ref)


def test_paste_and_composite_are_the_numpy_formulas(rng):
    rgba = rng.integers(0, 256, (7, 9, 4), dtype=np.uint8)
    buf = rng.random((7, 9)).astype(np.float32)
    grey = np.zeros((20, 30), np.float32)
    depth = np.full((20, 30), 5.0, np.float32)
    k.paste_scene(rgba, buf, grey, depth, 4, 3, 0.05, 5.0)
    assert np.array_equal(grey[3:10, 4:13], (255.0 - rgba[:, :, 0]).astype(np.float32))
    assert np.array_equal(depth[3:10, 4:13], 5.0 * 0.05 / (5.0 - (5.0 - 0.05) * buf))
    assert (grey[:3] == 0).all() and (depth[10:] == 5.0).all()
    # composite: clipped at the image's edges, hidden where the scene is nearer
    cov = rng.random((2, 6, 8)).astype(np.float32)
    org = np.array([[-3, 2], [25, 16]])
    z_front = np.array([1.0, 1.0])
    depth[:, 26:] = 0.5
    img = rng.random((20, 30)).astype(np.float32) * 50
    ref = img.copy()
    for i in range(2):
        x0, y0 = org[i]
        xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + 8, 30), min(y0 + 6, 20)
        c = cov[i, ya - y0:yb - y0, xa - x0:xb - x0] * (depth[ya:yb, xa:xb] >= z_front[i])
        region = ref[ya:yb, xa:xb]
        region += c * (np.float32(200.0) - region)
    k.composite(img, cov, org, depth, True, z_front, 0, 0, 200.0, True)
    assert np.array_equal(img, ref)


def test_noise_window_is_the_pooled_view():
    a = NoiseSource((5, 7), np.random.default_rng(4))
    b = NoiseSource((5, 7), np.random.default_rng(4))
    src, y, x = a.normal_window()
    assert np.array_equal(src[y:y + 5, x:x + 7], b.normal())
    fresh, y, x = NoiseSource((5, 7), np.random.default_rng(4), pool=False).normal_window()
    assert fresh.shape == (5, 7) and (y, x) == (0, 0)


@pytest.mark.parametrize("pool", [True, False])
def test_finish_of_a_field_is_seeded(pool):
    scene = np.full((256, 512), 40.0, np.float32)
    s = SensorModel(read_noise=1.5, shot_gain=2.0)
    a = finish(scene, s, NoiseSource(scene.shape, np.random.default_rng(9), pool))
    b = finish(scene, s, NoiseSource(scene.shape, np.random.default_rng(9), pool))
    assert np.array_equal(a, b) and 3.0 < a.std() < 6.0


@given(st.integers(1, 8), st.integers(0, 2 ** 32 - 1), st.integers(0, 6))
def test_led_layout_is_the_numpy_formula(m, seed, pad):
    from vsvision.camera import CameraIntrinsics
    from vsvision.plant.sensor import led_windows

    cam = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256)
    rng = np.random.default_rng(seed)
    c = np.column_stack([rng.uniform(-0.3, 0.3, (m, 2)), rng.uniform(0.2, 1.5, m)])
    org, uv, radii, wh, ww = led_windows(cam, c, 0.004, pad)
    z = c[:, 2]
    ref_uv = c[:, :2] / c[:, 2:] * cam._f + cam._c
    ref_radii = np.stack([cam.fx * 0.004 / z, cam.fy * 0.004 / z], -1)
    half = np.ceil(ref_radii.max(axis=0)).astype(int) + pad
    assert np.array_equal(uv, ref_uv) and np.array_equal(radii, ref_radii)
    assert np.array_equal(org, np.rint(ref_uv).astype(int) - half)
    assert (ww, wh) == (2 * half[0] + 1, 2 * half[1] + 1)


def test_led_layout_rejects_leds_behind_the_camera():
    from vsvision.camera import CameraIntrinsics
    from vsvision.plant.sensor import led_windows

    cam = CameraIntrinsics(495.0, 330.0, 256.0, 128.0, 512, 256)
    with pytest.raises(ValueError, match="in front of the camera"):
        led_windows(cam, np.array([[0.0, 0.0, -0.5]]), 0.004)
    assert led_windows(cam, np.empty((0, 3)), 0.004)[3:] == (0, 0)


def test_room_maps_are_the_numpy_ray_wall_formula():
    """Each pixel's ray meets the nearest wall of the room; its texture coordinates, compiled,
    are those of the plain numpy formula (to 1e-3 texels: the order of a sum aside)."""
    from vsvision.geometry import se3_exp
    from vsvision.plant import scene as sc

    rng = np.random.default_rng(2)
    d, tex = 1.5, sc._TEX_PX
    for _ in range(20):
        pose = se3_exp(rng.uniform(-0.3, 0.3, 6), 1.0)
        pose[:3, 3] += [0.0, 0.0, 0.7]
        rot, t = pose[:3, :3], pose[:3, 3]
        p = -rot.T @ t
        x0, y0, w, h = int(rng.integers(0, 400)), int(rng.integers(0, 200)), 37, 23
        mx, my = k.room_maps(x0, y0, w, h, 495.0, 330.0, 256.0, 128.0, rot.copy(), p, d,
                              sc._WALLS_ARR, tex)
        u, v = np.meshgrid(np.arange(x0, x0 + w, dtype=float),
                           np.arange(y0, y0 + h, dtype=float))
        rays = np.stack([(u - 256.0) / 495.0, (v - 128.0) / 330.0, np.ones_like(u)], -1)
        dirs = np.einsum("...i,ij->...j", rays, rot)
        best, wall = np.full(u.shape, np.inf), np.zeros(u.shape, int)
        for kw, (axis, sign) in enumerate(sc._WALLS):
            den = sign * dirs[..., axis]
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.where(den > 1e-9, (d - sign * p[axis]) / den, np.inf)
            wall, best = np.where(s < best, kw, wall), np.minimum(s, best)
        hit = p + dirs * best[..., None]
        ex, ey = np.empty(u.shape, np.float32), np.empty(u.shape, np.float32)
        for kw, (axis, _) in enumerate(sc._WALLS):
            a, b = [i for i in range(3) if i != axis]
            sel = wall == kw
            ex[sel] = (hit[..., a][sel] + d) * ((tex - 1) / (2 * d)) + kw * tex
            ey[sel] = (hit[..., b][sel] + d) * ((tex - 1) / (2 * d))
        assert np.allclose(mx, ex, rtol=0, atol=1e-3) and np.allclose(my, ey, rtol=0, atol=1e-3)
