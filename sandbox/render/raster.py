"""Rasterizer kernels: triangles and true spheres into a depth + id buffer, and a shadow map.

Depth is stored as an integer key so that plain integer atomics (on every backend) resolve
visibility: perspective buffers store near / z (larger is nearer; linear in screen space, so exact
for triangles), the shadow map stores the height along the light direction. The camera's buffer packs
the key and the primitive's id into one 64-bit word, `key << 32 | id`, so that a single atomic max per
sample keeps both the nearest primitive and, at equal depth, the one with the larger id (the same
whatever order threads run in).
"""
import taichi as ti

vec3 = ti.math.vec3
KEY_SCALE = 1 << 30

V3 = ti.types.ndarray(dtype=vec3, ndim=1)
F1 = ti.types.ndarray(ndim=1)
I2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
L2 = ti.types.ndarray(dtype=ti.i64, ndim=2)
EMPTY = -1          # a sample nothing covers: below every packed key (keys and ids are >= 0)


@ti.func
def pack(key, index):
    return (ti.cast(key, ti.i64) << 32) | ti.cast(index, ti.i64)


@ti.func
def keep_max(buffer: ti.template(), y, x, value):
    """buffer[y, x] = max(buffer[y, x], value). The plain read first skips the atomic for the samples a
    primitive does not win (most of them, behind others): the stored value only ever grows, so a read at
    or above `value` is final."""
    if value > buffer[y, x]:
        ti.atomic_max(buffer[y, x], value)


@ti.func
def unpack_id(word):
    """The primitive id of a packed sample, or -1 where nothing covers it."""
    index = -1
    if word >= 0:
        index = ti.cast(word & 0x7FFFFFFF, ti.i32)
    return index


@ti.func
def edge(a, b, p):
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])


@ti.func
def pixel_box(a, b, c, width, height):
    """Pixels overlapped by the bounding box of the 2D triangle abc, clamped to the image."""
    x0 = ti.max(0, ti.cast(ti.floor(ti.min(a[0], b[0], c[0])), ti.i32))
    x1 = ti.min(width - 1, ti.cast(ti.floor(ti.max(a[0], b[0], c[0])), ti.i32))
    y0 = ti.max(0, ti.cast(ti.floor(ti.min(a[1], b[1], c[1])), ti.i32))
    y1 = ti.min(height - 1, ti.cast(ti.floor(ti.max(a[1], b[1], c[1])), ti.i32))
    return x0, x1, y0, y1


@ti.func
def barycentric(a, b, c, area, px, py):
    """Barycentric weights of the centre of pixel (px, py) in the 2D triangle abc (signed area `area`)."""
    p = ti.math.vec2(px + 0.5, py + 0.5)
    w0 = edge(b, c, p) / area
    w1 = edge(c, a, p) / area
    return w0, w1, 1.0 - w0 - w1


@ti.func
def to_screen(p, eye, right, up, forward, th, aspect, width, height):
    d = p - eye
    z = d.dot(forward)
    sx = d.dot(right) / (z * th * aspect)
    sy = d.dot(up) / (z * th)
    return ti.math.vec2((0.5 + 0.5 * sx) * width, (0.5 - 0.5 * sy) * height), z


@ti.func
def pixel_ray(px, py, right, up, forward, th, aspect, width, height):
    """Ray direction through the centre of pixel (px, py), scaled so that dir . forward = 1."""
    sx = 2.0 * (px + 0.5) / width - 1.0
    sy = 1.0 - 2.0 * (py + 0.5) / height
    return forward + sx * th * aspect * right + sy * th * up


@ti.func
def ray_sphere(origin, d, c, r):
    """Smallest positive t with |origin + t d - c| = r, or -1."""
    oc = origin - c
    a = d.dot(d)
    b = oc.dot(d)
    cc = oc.dot(oc) - r * r
    disc = b * b - a * cc
    t = -1.0
    if disc >= 0.0:
        t = (-b - ti.sqrt(disc)) / a
    return t


@ti.kernel
def clear_samples(samples: L2):
    for y in range(samples.shape[0]):          # rows in parallel, each row's pixels in order
        for x in range(samples.shape[1]):
            samples[y, x] = EMPTY


@ti.kernel
def rasterize_triangles(face_count: ti.i32, corners: V3, eye: vec3, right: vec3, up: vec3,
                        forward: vec3, th: float, aspect: float, near: float, samples: L2):
    """The nearest triangle per sample: its near/z key and index, packed."""
    height, width = samples.shape[0], samples.shape[1]
    for f in range(face_count):
        a, za = to_screen(corners[3 * f], eye, right, up, forward, th, aspect, width, height)
        b, zb = to_screen(corners[3 * f + 1], eye, right, up, forward, th, aspect, width, height)
        c, zc = to_screen(corners[3 * f + 2], eye, right, up, forward, th, aspect, width, height)
        area = edge(a, b, c)
        if ti.min(za, zb, zc) > near and ti.abs(area) > 1e-12:
            x0, x1, y0, y1 = pixel_box(a, b, c, width, height)
            for py in range(y0, y1 + 1):
                for px in range(x0, x1 + 1):
                    w0, w1, w2 = barycentric(a, b, c, area, px, py)
                    if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                        inv_z = w0 / za + w1 / zb + w2 / zc      # 1/z is linear in screen space
                        key = ti.cast(ti.min(near * inv_z, 1.0) * KEY_SCALE, ti.i32)
                        keep_max(samples, py, px, pack(key, f))


@ti.kernel
def rasterize_spheres(sphere_count: ti.i32, id_offset: ti.i32, center: V3, radius: F1,
                      eye: vec3, right: vec3, up: vec3, forward: vec3, th: float, aspect: float, near: float,
                      samples: L2):
    """Exact per-pixel ray-sphere depth over each sphere's screen-space bounding square, packed with
    the sphere's id (id_offset + its index)."""
    height, width = samples.shape[0], samples.shape[1]
    for s in range(sphere_count):
        c = center[s]
        r = radius[s]
        sc, z = to_screen(c, eye, right, up, forward, th, aspect, width, height)
        if z - r > near:
            # Screen radius bound: r / (z - r) in tangent units, widened for off-axis stretch.
            off = ti.sqrt(((sc[0] / width - 0.5) * 2 * aspect) ** 2 + ((sc[1] / height - 0.5) * 2) ** 2) * th
            rp = (r / (z - r)) * (1.0 + off) * height / (2.0 * th) + 1.0
            x0 = ti.max(0, ti.cast(ti.floor(sc[0] - rp), ti.i32))
            x1 = ti.min(width - 1, ti.cast(ti.floor(sc[0] + rp), ti.i32))
            y0 = ti.max(0, ti.cast(ti.floor(sc[1] - rp), ti.i32))
            y1 = ti.min(height - 1, ti.cast(ti.floor(sc[1] + rp), ti.i32))
            oc = eye - c
            cc = oc.dot(oc) - r * r
            du = (2.0 * th * aspect / width) * right       # the pixel ray d = d0 + px du along a row
            for py in range(y0, y1 + 1):
                lo, hi = x0, x1
                sy = 1.0 - 2.0 * (py + 0.5) / height
                d0 = forward + sy * th * up + (1.0 / width - 1.0) * th * aspect * right
                # The row's hits: disc(px) = (oc.d)^2 - (d.d) cc >= 0, a quadratic qa px^2 + 2 qb px + qc
                # (qa < 0 for a sphere wholly in front). Its roots, widened by a pixel against rounding,
                # bound the loop; the per-pixel test below still decides.
                b0, b1 = oc.dot(d0), oc.dot(du)
                a0, a1, a2 = d0.dot(d0), d0.dot(du), du.dot(du)
                qa = b1 * b1 - a2 * cc
                qb = b0 * b1 - a1 * cc
                qc = b0 * b0 - a0 * cc
                if qa < 0.0:
                    root = qb * qb - qa * qc
                    if root < 0.0:
                        hi = lo - 1
                    else:
                        root = ti.sqrt(root)
                        lo = ti.max(x0, ti.cast(ti.floor((-qb + root) / qa), ti.i32) - 1)
                        hi = ti.min(x1, ti.cast(ti.floor((-qb - root) / qa), ti.i32) + 1)
                for px in range(lo, hi + 1):
                    # ray_sphere along the row: t = (-b - sqrt(disc)) / a, so the key near / t is
                    # near a / (-b - sqrt(disc)), with a, b and disc polynomials in px.
                    disc = (qa * px + 2.0 * qb) * px + qc
                    if disc >= 0.0:
                        a = a0 + (2.0 * a1 + a2 * px) * px
                        far = -(b0 + b1 * px) - ti.sqrt(disc)        # t a
                        if far > near * a:
                            key = ti.cast(ti.min(near * a / far, 1.0) * KEY_SCALE, ti.i32)
                            keep_max(samples, py, px, pack(key, id_offset + s))


@ti.func
def to_light(p, light_right, light_up, light_dir, origin, extent, height_lo, height_span, res):
    """Shadow-map texel coordinates and height key of p (orthographic along the light)."""
    d = p - origin
    return ti.math.vec2(d.dot(light_right) / extent * res, d.dot(light_up) / extent * res), \
        (p.dot(light_dir) - height_lo) / height_span


@ti.kernel
def rasterize_shadow(face_count: ti.i32, corners: V3, sphere_count: ti.i32, center: V3, radius: F1,
                     light_dir: vec3, light_right: vec3, light_up: vec3, origin: vec3, extent: float,
                     height_lo: float, height_span: float, shadow: I2):
    """Orthographic depth from the light: the largest height along light_dir per texel wins."""
    res = shadow.shape[0]
    for f in range(face_count):
        a, ha = to_light(corners[3 * f], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        b, hb = to_light(corners[3 * f + 1], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        c, hc = to_light(corners[3 * f + 2], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        area = edge(a, b, c)
        if ti.abs(area) > 1e-12:
            x0, x1, y0, y1 = pixel_box(a, b, c, res, res)
            for py in range(y0, y1 + 1):
                for px in range(x0, x1 + 1):
                    w0, w1, w2 = barycentric(a, b, c, area, px, py)
                    if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                        h = ti.math.clamp(w0 * ha + w1 * hb + w2 * hc, 0.0, 1.0)
                        keep_max(shadow, py, px, ti.cast(h * KEY_SCALE, ti.i32))
    for s in range(sphere_count):
        q, hq = to_light(center[s], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        rt = radius[s] / extent * res
        x0 = ti.max(0, ti.cast(ti.floor(q[0] - rt), ti.i32))
        x1 = ti.min(res - 1, ti.cast(ti.floor(q[0] + rt), ti.i32))
        y0 = ti.max(0, ti.cast(ti.floor(q[1] - rt), ti.i32))
        y1 = ti.min(res - 1, ti.cast(ti.floor(q[1] + rt), ti.i32))
        for py in range(y0, y1 + 1):
            # The row's chord of the disc, widened by a pixel against rounding (the test below decides).
            half = ti.sqrt(ti.max(rt * rt - (py + 0.5 - q[1]) ** 2, 0.0))
            lo = ti.max(x0, ti.cast(ti.floor(q[0] - 0.5 - half), ti.i32))
            hi = ti.min(x1, ti.cast(ti.floor(q[0] - 0.5 + half), ti.i32) + 1)
            for px in range(lo, hi + 1):
                d2 = (px + 0.5 - q[0]) ** 2 + (py + 0.5 - q[1]) ** 2
                if d2 <= rt * rt:
                    lift = ti.sqrt(rt * rt - d2) / res * extent / height_span
                    h = ti.math.clamp(hq + lift, 0.0, 1.0)
                    keep_max(shadow, py, px, ti.cast(h * KEY_SCALE, ti.i32))


@ti.kernel
def clear_shadow(shadow: I2):
    for y in range(shadow.shape[0]):
        for x in range(shadow.shape[1]):
            shadow[y, x] = 0
