"""Compiled kernels of the sensor model (numba; no PyBullet here): the rendered scene pasted
into a field, the LED windows' layout, LED coverage by supersampling, occlusion and "over"
compositing, and noise, saturation and quantisation in one pass.

Each does, in float32 where the numpy formulation it replaces did, exactly that formulation's
arithmetic (the results are bit-identical); see :mod:`.sensor` for the definitions.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def paste_scene(rgba, depth_buf, grey, depth_m, x0, y0, near_m, far_m):
    """Write a rendered region into a field: grey ``255 - red`` (the scene is drawn inverted
    on TinyRenderer's white clear colour) and camera-frame depth in m from the OpenGL depth
    buffer, at ``(x0, y0)`` of ``grey`` and ``depth_m`` (H, W) float32."""
    h, w = depth_buf.shape
    a = np.float32(far_m * near_m)
    b = np.float32(far_m - near_m)
    f = np.float32(far_m)
    for y in range(h):
        for x in range(w):
            grey[y0 + y, x0 + x] = np.float32(255.0) - np.float32(rgba[y, x, 0])
            depth_m[y0 + y, x0 + x] = a / (f - b * depth_buf[y, x])


@nb.njit(**_JIT)
def led_coverage(uv, radii, origins, wh, ww, supersample):
    """Fraction of each window pixel covered by each LED's ellipse, ``(M, wh, ww)`` float32:
    ``n × n`` sub-samples per pixel (``n = supersample``) at offsets ``(i + 0.5)/n - 0.5``."""
    m = uv.shape[0]
    n = supersample
    out = np.zeros((m, wh, ww), np.float32)
    offs = np.empty(n)
    for i in range(n):
        offs[i] = (i + 0.5) / n - 0.5
    nn = np.float32(n * n)
    for k in range(m):
        for y in range(wh):
            for sy in range(n):
                dv = (origins[k, 1] + (y + offs[sy]) - uv[k, 1]) / radii[k, 1]
                dv2 = dv * dv
                if dv2 > 1.0:
                    continue
                for x in range(ww):
                    c = 0
                    for sx in range(n):
                        du = (origins[k, 0] + (x + offs[sx]) - uv[k, 0]) / radii[k, 0]
                        if du * du + dv2 <= 1.0:
                            c += 1
                    out[k, y, x] += np.float32(c)
        for y in range(wh):
            for x in range(ww):
                out[k, y, x] /= nn
    return out


@nb.njit(**_JIT)
def finish(image, read_noise, noise_read, y1, x1, shot_gain, noise_shot, y2, x2, saturation,
           out):
    """Noise, saturation and quantisation into ``out`` (H, W) uint8 or uint16:
    ``rint(clip(image + read_noise·n₁ + √(max(image, 0)/shot_gain)·n₂, 0, saturation))``, in
    float32, with ``n₁`` the window of ``noise_read`` at ``(y1, x1)`` and ``n₂`` that of
    ``noise_shot`` at ``(y2, x2)``; a zero ``read_noise`` or ``shot_gain`` leaves its term
    out. Row by row, one simple loop per operation (each vectorises)."""
    h, w = image.shape
    rn = np.float32(read_noise)
    sg = np.float32(shot_gain)
    sat = np.float32(saturation)
    zero = np.float32(0.0)
    tmp = np.empty(w, np.float32)
    read, shot = read_noise > 0, shot_gain > 0
    for y in range(h):
        a = image[y]
        o = out[y]
        n1 = noise_read[y1 + y, x1:x1 + w] if read else noise_read[0]
        n2 = noise_shot[y2 + y, x2:x2 + w] if shot else noise_shot[0]
        if read and not shot:                     # the usual case: one fused loop
            for x in range(w):
                v = a[x] + rn * n1[x]
                v = zero if v < zero else v
                tmp[x] = sat if v > sat else v
        else:
            for x in range(w):
                v0 = a[x]
                v = v0
                if read:
                    v = v + rn * n1[x]
                if shot:
                    v = v + np.sqrt((v0 if v0 > zero else zero) / sg) * n2[x]
                v = zero if v < zero else v
                tmp[x] = sat if v > sat else v
        for x in range(w):
            o[x] = np.int32(np.rint(tmp[x]))
    return out


@nb.njit(**_JIT)
def composite(image, cov, origins, depth_m, use_depth, z_front, x0i, y0i, led_peak, blend):
    """LED coverage windows ``cov`` (M, wh, ww) at ``origins`` (M, 2) over ``image`` (H, W)
    float32 whose pixel (0, 0) is field pixel ``(x0i, y0i)``: each window is clipped to the
    image, hidden where the scene's ``depth_m`` (H, W) is nearer than the LED's front
    ``z_front`` (M,) (if ``use_depth``), then either blended over the image ("over":
    ``image += c·(led_peak - image)``, if ``blend``) or left masked in ``cov``."""
    h, w = image.shape
    m, wh, ww = cov.shape
    pk = np.float32(led_peak)
    for i in range(m):
        x0, y0 = origins[i, 0] - x0i, origins[i, 1] - y0i
        xa, ya = max(x0, 0), max(y0, 0)
        xb, yb = min(x0 + ww, w), min(y0 + wh, h)
        for y in range(ya, yb):
            for x in range(xa, xb):
                c = cov[i, y - y0, x - x0]
                if use_depth and not depth_m[y, x] >= z_front[i]:
                    c = np.float32(0.0)
                if blend:
                    image[y, x] = image[y, x] + c * (pk - image[y, x])
                else:
                    cov[i, y - y0, x - x0] = c


@nb.njit(**_JIT)
def led_layout(centres, fx, fy, u0, v0, radius_m, pad_px):
    """Window layout of LED images (see :func:`vsvision.plant.sensor.led_windows`): centres
    (M, 3) in front of the camera, m → origins (M, 2), uv (M, 2) and semi-axes (M, 2) in px,
    and the common window height and width."""
    m = centres.shape[0]
    uv = np.empty((m, 2))
    radii = np.empty((m, 2))
    ru = rv = 0.0
    for i in range(m):
        x, y, z = centres[i, 0], centres[i, 1], centres[i, 2]
        uv[i, 0] = x / z * fx + u0
        uv[i, 1] = y / z * fy + v0
        radii[i, 0] = fx * radius_m / z
        radii[i, 1] = fy * radius_m / z
        ru = radii[i, 0] if i == 0 or radii[i, 0] > ru else ru
        rv = radii[i, 1] if i == 0 or radii[i, 1] > rv else rv
    hu = int(np.ceil(ru)) + pad_px
    hv = int(np.ceil(rv)) + pad_px
    origins = np.empty((m, 2), np.int64)
    for i in range(m):
        origins[i, 0] = int(np.rint(uv[i, 0])) - hu
        origins[i, 1] = int(np.rint(uv[i, 1])) - hv
    return origins, uv, radii, 2 * hv + 1, 2 * hu + 1


@nb.njit(**_JIT)
def room_maps(x0, y0, w, h, fx, fy, u0, v0, rot, p, half_m, walls, tex_px):
    """Texture coordinates (h, w) float32 ``mx``, ``my`` of the room's walls seen in the field
    region (x0, y0, w, h): each pixel's ray (camera frame ``((u - u0)/fx, (v - v0)/fy, 1)``,
    turned into the cube frame by ``rot``ᵀ, from the camera centre ``p``) meets the nearest
    wall of the cube ``|x_axis| = half_m`` (``walls`` (K, 2): axis, sign), whose texture is
    tile ``k`` of an atlas of ``tex_px``-pixel tiles (see :meth:`.scene.Scene.backdrop`)."""
    mx = np.empty((h, w), np.float32)
    my = np.empty((h, w), np.float32)
    scale = (tex_px - 1) / (2 * half_m)
    dirs = np.empty(3)
    for yy in range(h):
        ry = (y0 + yy - v0) / fy
        for xx in range(w):
            rx = (x0 + xx - u0) / fx
            for j in range(3):
                dirs[j] = rx * rot[0, j] + ry * rot[1, j] + rot[2, j]
            best = np.inf
            wall = 0
            for k in range(walls.shape[0]):
                axis = walls[k, 0]
                sign = np.float64(walls[k, 1])
                den = sign * dirs[axis]
                if den > 1e-9:
                    s = (half_m - sign * p[axis]) / den
                    if s < best:
                        best = s
                        wall = k
            axis = walls[wall, 0]
            a = 1 if axis == 0 else 0
            b = 1 if axis == 2 else 2
            mx[yy, xx] = (p[a] + dirs[a] * best + half_m) * scale + wall * tex_px
            my[yy, xx] = (p[b] + dirs[b] * best + half_m) * scale
    return mx, my
