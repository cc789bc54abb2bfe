"""Shading kernels: sky gradient, gridded ground, Blinn-Phong with a shadow map, 2x2 downsampling.

Colours are linear RGB; the final downsample applies the sRGB transfer curve.
"""
import taichi as ti

from .raster import KEY_SCALE, F1, I2, L2, V3, pixel_ray, ray_sphere, to_light, unpack_id

vec3 = ti.math.vec3
U1 = ti.types.ndarray(dtype=ti.u8, ndim=1)
U3 = ti.types.ndarray(dtype=ti.u8, ndim=3)
SKY_ZENITH = vec3(0.20, 0.36, 0.66)
SKY_HORIZON = vec3(0.72, 0.78, 0.86)
GROUND = vec3(0.26, 0.25, 0.23)
AMBIENT = 0.32
DIFFUSE = 0.85
SPECULAR = 0.22
SRGB_LUT = 16384   # entries of the linear -> 8-bit sRGB table: under one level of error anywhere


@ti.func
def sky(d):
    u = ti.math.clamp(d.normalized()[2] * 1.6, 0.0, 1.0)
    return SKY_HORIZON * (1.0 - u) + SKY_ZENITH * u


@ti.func
def power48(x):
    """x^48, the Blinn-Phong exponent, by squaring: pow was the costliest operation per pixel."""
    x3 = x * x * x
    x6 = x3 * x3
    x12 = x6 * x6
    x24 = x12 * x12
    return x24 * x24


def srgb_table():
    """8-bit sRGB code of linear intensity (i + 0.5) / SRGB_LUT (IEC 61966-2-1 transfer curve)."""
    import numpy as np

    v = (np.arange(SRGB_LUT) + 0.5) / SRGB_LUT
    srgb = np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


@ti.func
def shadow_factor(p, n, light_dir, light_right, light_up, origin, extent, height_lo, height_span,
                  shadow: ti.template()):
    """Fraction of the light reaching p: 3x3 percentage-closer filtering with a slope-scaled bias."""
    res = shadow.shape[0]
    q, h = to_light(p, light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
    texel = extent / res
    slope = ti.sqrt(ti.max(1.0 - n.dot(light_dir) ** 2, 0.0)) / ti.max(ti.abs(n.dot(light_dir)), 0.2)
    bias = (1.5 + 2.0 * slope) * texel / height_span
    # The 3x3 texels' corner and the depth key they are compared with, once; most samples' block lies
    # inside the map, which skips the bounds tests.
    x0 = ti.cast(ti.floor(q[0]), ti.i32) - 1
    y0 = ti.cast(ti.floor(q[1]), ti.i32) - 1
    key = ti.max(ti.cast((h + bias) * KEY_SCALE, ti.i32), 0)     # a stored 0: nothing towards the light
    blocked = 0
    if 0 <= x0 and x0 + 2 < res and 0 <= y0 and y0 + 2 < res:
        for dy, dx in ti.static(ti.ndrange(3, 3)):
            blocked += ti.cast(shadow[y0 + dy, x0 + dx] > key, ti.i32)
    else:
        for dy, dx in ti.static(ti.ndrange(3, 3)):
            x, y = x0 + dx, y0 + dy
            if 0 <= x < res and 0 <= y < res:
                blocked += ti.cast(shadow[y, x] > key, ti.i32)
    lit = 9.0 - blocked
    return lit / 9.0


@ti.kernel
def shade(samples: L2, face_count: ti.i32, corners: V3, corner_normals: V3, face_color: V3,
          center: V3, radius: F1, sphere_color: V3,
          eye: vec3, right: vec3, up: vec3, forward: vec3, th: float, aspect: float,
          has_ground: ti.i32, ground_height: float, grid: float,
          light_dir: vec3, light_right: vec3, light_up: vec3, origin: vec3, extent: float,
          height_lo: float, height_span: float, shadow: I2, image: V3, direct: ti.template(), lut: U1, out: U3):
    """Colour per sample into `image`; with `direct` (one sample per pixel), encoded straight into `out`."""
    height, width = samples.shape[0], samples.shape[1]
    for py, px in ti.ndrange(height, width):
        d = pixel_ray(px, py, right, up, forward, th, aspect, width, height)
        dn = d.normalized()
        hit = unpack_id(samples[py, px])
        t_obj = 1e30
        n = vec3(0.0, 0.0, 1.0)
        albedo = vec3(0.0)
        shiny = 1.0
        if hit >= 0 and hit < face_count:
            a, b, c = corners[3 * hit], corners[3 * hit + 1], corners[3 * hit + 2]
            fn = (b - a).cross(c - a)
            t_obj = fn.dot(a - eye) / fn.dot(d)
            p = eye + t_obj * d
            # Barycentric weights of p for the corner normals (smooth where the surface is smooth).
            area = fn.dot(fn)
            w0 = (c - b).cross(p - b).dot(fn) / area
            w1 = (a - c).cross(p - c).dot(fn) / area
            w2 = 1.0 - w0 - w1
            n = (w0 * corner_normals[3 * hit] + w1 * corner_normals[3 * hit + 1]
                 + w2 * corner_normals[3 * hit + 2]).normalized()
            if n.dot(dn) > 0.0:
                n = -n
            albedo = face_color[hit]
        elif hit >= face_count:
            s = hit - face_count
            t_obj = ray_sphere(eye, d, center[s], radius[s])
            n = (eye + t_obj * d - center[s]).normalized()
            albedo = sphere_color[s]
            shiny = 1.6
        color = sky(d)
        if has_ground != 0 and d[2] < 0.0:
            t_ground = (ground_height - eye[2]) / d[2]
            if 0.0 < t_ground < t_obj:
                t_obj = t_ground
                n = vec3(0.0, 0.0, 1.0)
                p = eye + t_ground * d
                # A faint grid: lines every `grid` metres, width growing with distance.
                width_m = 0.012 * grid + 0.0015 * t_ground
                gx = ti.abs(p[0] / grid - ti.floor(p[0] / grid + 0.5)) * grid
                gy = ti.abs(p[1] / grid - ti.floor(p[1] / grid + 0.5)) * grid
                line = 1.0 if ti.min(gx, gy) < width_m else 0.0
                albedo = GROUND * (1.0 - 0.18 * line)
                shiny = 0.15
                hit = -2
        if hit != -1:
            p = eye + t_obj * d
            lit = shadow_factor(p, n, light_dir, light_right, light_up, origin, extent, height_lo,
                                height_span, shadow)
            diffuse = ti.max(n.dot(light_dir), 0.0)
            half = (light_dir - dn).normalized()
            spec = power48(ti.max(n.dot(half), 0.0)) * SPECULAR * shiny
            ambient = AMBIENT * (0.75 + 0.25 * n[2])
            color = albedo * (ambient + DIFFUSE * diffuse * lit) + spec * lit
            if hit == -2:
                # Distance haze on the ground so the horizon blends into the sky.
                fog = 1.0 - ti.exp(-0.012 * t_obj)
                color = color * (1.0 - fog) + sky(d) * fog
        if ti.static(direct):
            encode(color, lut, out, py, px)
        else:
            image[py * width + px] = color


@ti.func
def encode(c, lut: ti.template(), out: ti.template(), y, x):
    """Linear colour -> 8-bit sRGB through the table `srgb_table`."""
    for k in ti.static(range(3)):
        i = ti.cast(ti.math.clamp(c[k], 0.0, 1.0) * SRGB_LUT, ti.i32)
        out[y, x, k] = lut[ti.min(i, SRGB_LUT - 1)]


@ti.kernel
def downsample(ss: ti.i32, width: ti.i32, image: V3, lut: U1, out: U3):
    """Average ss x ss samples per pixel, then encode with the sRGB curve into 8 bits."""
    for y in range(out.shape[0]):
        for x in range(out.shape[1]):
            acc = vec3(0.0)
            for j, i in ti.ndrange(ss, ss):
                acc += image[(y * ss + j) * width + x * ss + i]
            encode(acc / (ss * ss), lut, out, y, x)
