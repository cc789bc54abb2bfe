"""Shading kernels: sky gradient, gridded ground, Blinn-Phong with a shadow map, multisample resolve.

Colours are linear RGB; the final downsample applies the sRGB transfer curve.
"""
import taichi as ti

from ..runtime import WORKER_SLOTS
from .raster import KEY_SCALE, F1, I1, I2, L2, V3, ray_sphere_closest, to_light, unpack_id

vec3 = ti.math.vec3
U1 = ti.types.ndarray(dtype=ti.u8, ndim=1)
U3 = ti.types.ndarray(dtype=ti.u8, ndim=3)
SKY_ZENITH = vec3(0.20, 0.36, 0.66)
SKY_HORIZON = vec3(0.72, 0.78, 0.86)
GROUND = vec3(0.26, 0.25, 0.23)
AMBIENT = 0.32
DIFFUSE = 0.85
SPECULAR = 0.22
GROUND_KEY = -3   # shade's group of a pixel's samples that see the ground
SRGB_LUT = 16384   # entries of the linear -> 8-bit sRGB table: under one level of error anywhere


@ti.func
def sky(dn):
    """The sky's colour along the unit direction dn."""
    u = ti.math.clamp(dn[2] * 1.6, 0.0, 1.0)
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


@ti.func
def sample_ray(sx, sy, right, up, forward, th, aspect, width, height):
    """Ray direction through the point (sx, sy) of the sample grid (a sample's centre is + 0.5), scaled
    so that dir . forward = 1."""
    u = 2.0 * sx / width - 1.0
    v = 1.0 - 2.0 * sy / height
    return forward + u * th * aspect * right + v * th * up


@ti.func
def ground_albedo(p, t_ground, grid):
    """The ground's colour at p: a faint grid, lines every `grid` metres, their width growing with the
    distance t_ground."""
    width_m = 0.012 * grid + 0.0015 * t_ground
    gx = ti.abs(p[0] / grid - ti.floor(p[0] / grid + 0.5)) * grid
    gy = ti.abs(p[1] / grid - ti.floor(p[1] / grid + 0.5)) * grid
    line = 1.0 if ti.min(gx, gy) < width_m else 0.0
    return GROUND * (1.0 - 0.18 * line)


@ti.func
def sees_ground(d, eye, has_ground, ground_height):
    """The distance along d to the ground, or -1 where the ray does not meet it from above."""
    t = -1.0
    if has_ground != 0 and d[2] < 0.0:
        t = (ground_height - eye[2]) / d[2]
    return t


@ti.func
def shade_group(hit, d, albedo, face_count, corners: ti.template(), corner_normals: ti.template(),
                face_color: ti.template(), center: ti.template(), radius: ti.template(),
                sphere_color: ti.template(), eye, has_ground, ground_height, grid, light_dir, light_right,
                light_up, origin, extent, height_lo, height_span, shadow: ti.template()):
    """The colour seen along d (through a sample, or the centroid of a pixel's samples that share one
    visible primitive): `hit` a triangle (< face_count), a sphere (face_count + its index) or -1 (the
    ground where d meets it, else the sky). `albedo`, for the ground, is its colour averaged over the
    group's samples (the grid lines stay antialiased); lighting and shadow are taken once, along d."""
    dn = d.normalized()
    t_obj = 1e30
    n = vec3(0.0, 0.0, 1.0)
    shiny = 1.0
    kind = hit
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
        t_obj = ray_sphere_closest(eye, d, center[s], radius[s])
        n = (eye + t_obj * d - center[s]).normalized()
        albedo = sphere_color[s]
        shiny = 1.6
    t_ground = sees_ground(d, eye, has_ground, ground_height)
    if 0.0 < t_ground < t_obj:
        if hit != -1:     # a primitive below the ground plane: the ground hides it
            albedo = ground_albedo(eye + t_ground * d, t_ground, grid)
        t_obj = t_ground
        n = vec3(0.0, 0.0, 1.0)
        shiny = 0.15
        kind = -2
    color = sky(dn)
    if kind != -1:
        p = eye + t_obj * d
        lit = shadow_factor(p, n, light_dir, light_right, light_up, origin, extent, height_lo,
                            height_span, shadow)
        diffuse = ti.max(n.dot(light_dir), 0.0)
        half = (light_dir - dn).normalized()
        spec = power48(ti.max(n.dot(half), 0.0)) * SPECULAR * shiny
        ambient = AMBIENT * (0.75 + 0.25 * n[2])
        color = albedo * (ambient + DIFFUSE * diffuse * lit) + spec * lit
        if kind == -2:
            # Distance haze on the ground so the horizon blends into the sky.
            fog = 1.0 - ti.exp(-0.012 * t_obj)
            color = color * (1.0 - fog) + sky(dn) * fog
    return color


@ti.func
def sample_key(samples: ti.template(), y, x, eye, right, up, forward, th, aspect, has_ground, ground_height,
               grid):
    """What sample (y, x) sees, as a key that groups a pixel's samples for shading: the primitive's id,
    GROUND_KEY where no primitive covers it and its ray meets the ground, -1 for the sky; and, on the
    ground, the ground's colour there (ground_albedo)."""
    key = unpack_id(samples[y, x])
    albedo = vec3(0.0)
    if key == -1:
        d = sample_ray(x + 0.5, y + 0.5, right, up, forward, th, aspect, samples.shape[1], samples.shape[0])
        t = sees_ground(d, eye, has_ground, ground_height)
        if t > 0.0:
            key = GROUND_KEY
            albedo = ground_albedo(eye + t * d, t, grid)
    return key, albedo


@ti.func
def shade_pixel(ss: ti.template(), py, px, samples: ti.template(), face_count, corners: ti.template(),
                corner_normals: ti.template(), face_color: ti.template(), center: ti.template(),
                radius: ti.template(), sphere_color: ti.template(), eye, right, up, forward, th, aspect,
                has_ground, ground_height, grid, light_dir, light_right, light_up, origin, extent, height_lo,
                height_span, shadow: ti.template(), lut: ti.template(), out: ti.template()):
    """Pixel (py, px)'s colour from its ss x ss samples, encoded into `out`. Shading is per thing seen
    in the pixel, as in multisample antialiasing: the samples that see the same triangle or sphere (or
    the ground, or the sky) are shaded once, along the ray through their centroid, weighted by their
    count. Coverage, and so every silhouette, stays antialiased at the sample rate, and so do the
    ground's grid lines (their colour is averaged per sample); lighting and shadow are taken at one
    point of each primitive per pixel (the shadow is filtered over 3x3 texels anyway). At 3x3 and 4x4
    samples each sample is shaded on its own."""
    height, width = samples.shape[0], samples.shape[1]
    acc = vec3(0.0)
    if ti.static(ss > 2):
        # 3x3 and 4x4: every sample shaded on its own (unrolling the groups of 9 or 16 samples took over a
        # minute to compile).
        for j in range(ss * ss):
            y, x = py * ss + j // ss, px * ss + j % ss
            key, albedo = sample_key(samples, y, x, eye, right, up, forward, th, aspect, has_ground,
                                     ground_height, grid)
            acc += shade_group(key if key != GROUND_KEY else -1,
                               sample_ray(x + 0.5, y + 0.5, right, up, forward, th, aspect, width, height),
                               albedo, face_count, corners, corner_normals, face_color, center, radius,
                               sphere_color, eye, has_ground, ground_height, grid, light_dir, light_right,
                               light_up, origin, extent, height_lo, height_span, shadow)
    else:
        acc = shade_groups(ss, py, px, samples, face_count, corners, corner_normals, face_color, center,
                           radius, sphere_color, eye, right, up, forward, th, aspect, has_ground, ground_height,
                           grid, light_dir, light_right, light_up, origin, extent, height_lo, height_span,
                           shadow)
    encode(acc / (ss * ss), lut, out, py, px)


@ti.func
def shade_groups(ss: ti.template(), py, px, samples: ti.template(), face_count, corners: ti.template(),
                 corner_normals: ti.template(), face_color: ti.template(), center: ti.template(),
                 radius: ti.template(), sphere_color: ti.template(), eye, right, up, forward, th, aspect,
                 has_ground, ground_height, grid, light_dir, light_right, light_up, origin, extent, height_lo,
                 height_span, shadow: ti.template()):
    """The summed colour of pixel (py, px)'s ss x ss samples (ss of 1 or 2), each group of samples that
    see the same thing shaded once (shade_pixel)."""
    height, width = samples.shape[0], samples.shape[1]
    seen = [sample_key(samples, py * ss + j // ss, px * ss + j % ss, eye, right, up, forward, th, aspect,
                       has_ground, ground_height, grid) for j in ti.static(range(ss * ss))]
    keys = [seen[j][0] for j in ti.static(range(ss * ss))]
    acc = vec3(0.0)
    for j in ti.static(range(ss * ss)):
        first = 1        # only the first sample of each group shades it
        for i in ti.static(range(j)):
            if keys[i] == keys[j]:
                first = 0
        if first == 1:
            count = 0
            cx, cy = 0.0, 0.0
            albedo = vec3(0.0)
            for i in ti.static(range(j, ss * ss)):
                if keys[i] == keys[j]:
                    count += 1
                    cx += px * ss + i % ss + 0.5
                    cy += py * ss + i // ss + 0.5
                    albedo += seen[i][1]
            d = sample_ray(cx / count, cy / count, right, up, forward, th, aspect, width, height)
            hit = keys[j] if keys[j] != GROUND_KEY else -1
            acc += count * shade_group(hit, d, albedo / count, face_count, corners, corner_normals,
                                       face_color, center, radius, sphere_color, eye, has_ground,
                                       ground_height, grid, light_dir, light_right, light_up, origin,
                                       extent, height_lo, height_span, shadow)
    return acc


@ti.kernel
def shade(workers: ti.template(), ss: ti.template(), claim: I1, samples: L2, face_count: ti.i32, corners: V3,
          corner_normals: V3, face_color: V3, center: V3, radius: F1, sphere_color: V3,
          eye: vec3, right: vec3, up: vec3, forward: vec3, th: float, aspect: float,
          has_ground: ti.i32, ground_height: float, grid: float,
          light_dir: vec3, light_right: vec3, light_up: vec3, origin: vec3, extent: float,
          height_lo: float, height_span: float, shadow: I2, lut: U1, out: U3):
    """Every pixel (shade_pixel). On the CPU (`workers` > 0) each worker claims rows until none is left
    (a row through debris costs far more than one of sky, and Taichi's CPU loops hand out fixed
    ranges); on a GPU, a pixel a thread."""
    if ti.static(workers == 0):
        for py, px in ti.ndrange(out.shape[0], out.shape[1]):
            shade_pixel(ss, py, px, samples, face_count, corners, corner_normals, face_color, center, radius,
                        sphere_color, eye, right, up, forward, th, aspect, has_ground, ground_height, grid,
                        light_dir, light_right, light_up, origin, extent, height_lo, height_span, shadow, lut,
                        out)
    else:
        ti.loop_config(serialize=True)
        for _ in range(1):
            claim[0] = 0
        for slot in range(workers * WORKER_SLOTS):
            if slot % WORKER_SLOTS == 0:
                py = ti.atomic_add(claim[0], 1)
                while py < out.shape[0]:
                    for px in range(out.shape[1]):
                        shade_pixel(ss, py, px, samples, face_count, corners, corner_normals, face_color,
                                    center, radius, sphere_color, eye, right, up, forward, th, aspect,
                                    has_ground, ground_height, grid, light_dir, light_right, light_up, origin,
                                    extent, height_lo, height_span, shadow, lut, out)
                    py = ti.atomic_add(claim[0], 1)


@ti.func
def encode(c, lut: ti.template(), out: ti.template(), y, x):
    """Linear colour -> 8-bit sRGB through the table `srgb_table`."""
    for k in ti.static(range(3)):
        i = ti.cast(ti.math.clamp(c[k], 0.0, 1.0) * SRGB_LUT, ti.i32)
        out[y, x, k] = lut[ti.min(i, SRGB_LUT - 1)]
