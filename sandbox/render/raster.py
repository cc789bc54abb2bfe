"""Rasterizer kernels: triangles and true spheres into a depth + id buffer, and a shadow map.

Depth is stored as an integer key so that plain integer atomics (on every backend) resolve
visibility: perspective buffers store near / z (larger is nearer; linear in screen space, so exact
for triangles), the shadow map stores the height along the light direction. The camera's buffer packs
the key and the primitive's id into one 64-bit word, `key << 32 | id`, so that a single atomic max per
sample keeps both the nearest primitive and, at equal depth, the one with the larger id (the same
whatever order threads run in).
"""
import taichi as ti

from ..runtime import WORKER_SLOTS

vec3 = ti.math.vec3
KEY_SCALE = 1 << 30

V3 = ti.types.ndarray(dtype=vec3, ndim=1)
F1 = ti.types.ndarray(ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
I2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
L1 = ti.types.ndarray(dtype=ti.i64, ndim=1)
L2 = ti.types.ndarray(dtype=ti.i64, ndim=2)
B4 = ti.types.ndarray(dtype=ti.types.vector(4, ti.i32), ndim=1)   # sample boxes (x0, x1, y0, y1)
ivec4 = ti.types.vector(4, ti.i32)
TILE = 32           # samples (texels) per side of the tiles spheres are binned to
SHELL_GAPS = (701, 301, 132, 57, 23, 10, 4, 1)   # Ciura's gap sequence (sort_tile)
SUBTILE = 16        # samples per side of the parts of a tile whose farthest sample culls spheres
SUBTILES = (TILE // SUBTILE) ** 2
RENEW_EVERY = 4     # every 4th sphere drawn in a tile renews the floors of the subtiles it meets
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
def barycentric(a, b, c, inv_area, px, py):
    """Barycentric weights of the centre of pixel (px, py) in the 2D triangle abc (1 / its signed area
    `inv_area`)."""
    p = ti.math.vec2(px + 0.5, py + 0.5)
    w0 = edge(b, c, p) * inv_area
    w1 = edge(c, a, p) * inv_area
    return w0, w1, 1.0 - w0 - w1


@ti.func
def to_screen(p, eye, right, up, forward, th, aspect, width, height):
    d = p - eye
    z = d.dot(forward)
    sx = d.dot(right) / (z * th * aspect)
    sy = d.dot(up) / (z * th)
    return ti.math.vec2((0.5 + 0.5 * sx) * width, (0.5 - 0.5 * sy) * height), z


@ti.func
def ray_sphere_closest(origin, d, c, r):
    """The smallest t with |origin + t d - c| = r; for a ray that misses by rounding (a sample that
    rasterization counted in), the t of its closest approach."""
    oc = origin - c
    a = d.dot(d)
    b = oc.dot(d)
    cc = oc.dot(oc) - r * r
    return (-b - ti.sqrt(ti.max(b * b - a * cc, 0.0))) / a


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
            inv_area = 1.0 / area
            x0, x1, y0, y1 = pixel_box(a, b, c, width, height)
            for py in range(y0, y1 + 1):
                for px in range(x0, x1 + 1):
                    w0, w1, w2 = barycentric(a, b, c, inv_area, px, py)
                    if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                        inv_z = w0 / za + w1 / zb + w2 / zc      # 1/z is linear in screen space
                        key = ti.cast(ti.min(near * inv_z, 1.0) * KEY_SCALE, ti.i32)
                        keep_max(samples, py, px, pack(key, f))


@ti.func
def store_max(buffer: ti.template(), y, x, value):
    """buffer[y, x] = max(buffer[y, x], value), for a sample only this thread writes (its tile's)."""
    if value > buffer[y, x]:
        buffer[y, x] = value


@ti.func
def camera_sphere_box(c, r, eye, right, up, forward, th, aspect, near, width, height):
    """The samples (x0, x1, y0, y1) that sphere (c, r) may cover, empty (x1 < x0) unless it lies wholly
    beyond the near plane, and its centre's depth z along `forward`."""
    sc, z = to_screen(c, eye, right, up, forward, th, aspect, width, height)
    box = ivec4(0, -1, 0, -1)
    if z - r > near:
        # Screen radius bound: r / (z - r) in tangent units, widened for off-axis stretch.
        off = ti.sqrt(((sc[0] / width - 0.5) * 2 * aspect) ** 2 + ((sc[1] / height - 0.5) * 2) ** 2) * th
        rp = (r / (z - r)) * (1.0 + off) * height / (2.0 * th) + 1.0
        box = ivec4(ti.max(0, ti.cast(ti.floor(sc[0] - rp), ti.i32)),
                    ti.min(width - 1, ti.cast(ti.floor(sc[0] + rp), ti.i32)),
                    ti.max(0, ti.cast(ti.floor(sc[1] - rp), ti.i32)),
                    ti.min(height - 1, ti.cast(ti.floor(sc[1] + rp), ti.i32)))
    return box, z


@ti.kernel
def camera_sphere_boxes(sphere_count: ti.i32, center: V3, radius: F1, eye: vec3, right: vec3, up: vec3,
                        forward: vec3, th: float, aspect: float, near: float, width: ti.i32, height: ti.i32,
                        box: B4, bound: I1):
    """Each sphere's sample box, and the largest depth key any of its samples can have (that of its
    nearest point, z - r, plus two against rounding)."""
    for s in range(sphere_count):
        c, r = center[s], radius[s]
        b, z = camera_sphere_box(c, r, eye, right, up, forward, th, aspect, near, width, height)
        box[s] = b
        bound[s] = ti.cast(ti.min(near / ti.max(z - r, near), 1.0) * KEY_SCALE, ti.i32) + 2


@ti.func
def box_tiles(b):
    """The range of tiles (tx0, tx1, ty0, ty1) that sample box b overlaps (empty for an empty box)."""
    t = ivec4(0, -1, 0, -1)
    if b[1] >= b[0] and b[3] >= b[2]:
        t = ivec4(b[0] // TILE, b[1] // TILE, b[2] // TILE, b[3] // TILE)
    return t


@ti.kernel
def count_bins(count: ti.i32, box: B4, tiles_x: ti.i32, tile_count: I1):
    """How many of the `count` boxes overlap each tile (tile_count, cleared first)."""
    for t in range(tile_count.shape[0]):
        tile_count[t] = 0
    for s in range(count):
        t = box_tiles(box[s])
        for ty in range(t[2], t[3] + 1):
            for tx in range(t[0], t[1] + 1):
                ti.atomic_add(tile_count[ty * tiles_x + tx], 1)


@ti.kernel
def scan_bins(tile_count: I1, tile_start: I1, claim: I1) -> ti.i32:
    """Each tile's first slot in the item list; tile_count is zeroed to serve as fill_bins' cursor, and
    the tile loop's claim counter too. Returns the number of items."""
    total = 0
    ti.loop_config(serialize=True)
    for t in range(tile_count.shape[0]):
        tile_start[t] = total
        total += tile_count[t]
        tile_count[t] = 0
    claim[0] = 0
    return total


@ti.kernel
def fill_bins(count: ti.i32, box: B4, bound: I1, tiles_x: ti.i32, tile_start: I1, tile_count: I1, items: L1):
    """Each box into the slots of every tile it overlaps, as `bound << 32 | index` (filled in any
    order; sort_tile then orders a tile's items by their bound, and the index makes every item
    distinct, so the order is the same in every run)."""
    for s in range(count):
        t = box_tiles(box[s])
        item = pack(bound[s], s)
        for ty in range(t[2], t[3] + 1):
            for tx in range(t[0], t[1] + 1):
                k = ty * tiles_x + tx
                items[tile_start[k] + ti.atomic_add(tile_count[k], 1)] = item


@ti.func
def sort_tile(items: ti.template(), start, count):
    """Order a tile's items largest first, so that the spheres nearest to the eye (or the light) are
    drawn first and those behind them fail the cheap per-sample test against their bound. Shell sort
    with Ciura's gaps: a tile holds from a few to thousands of items."""
    for g in ti.static(range(len(SHELL_GAPS))):
        gap = SHELL_GAPS[g]
        for i in range(start + gap, start + count):
            v = items[i]
            j = i
            while j >= start + gap and items[j - gap] < v:
                items[j] = items[j - gap]
                j -= gap
            items[j] = v


@ti.func
def renew_floors(buffer: ti.template(), floors: ti.template(), k, tx, ty, sx0, sx1, sy0, sy1):
    """The smallest value (the farthest sample, or the lowest texel) of each subtile (sx0..sx1,
    sy0..sy1) of tile k at (tx, ty), into `floors`. A subtile wholly outside the image gets the
    largest value, but no box (clamped to the image) reaches it."""
    for sy in range(sy0, sy1 + 1):
        for sx in range(sx0, sx1 + 1):
            x0, y0 = tx + sx * SUBTILE, ty + sy * SUBTILE
            lo = ti.i64(0x7FFFFFFFFFFFFFFF)
            for y in range(y0, ti.min(y0 + SUBTILE, buffer.shape[0])):
                for x in range(x0, ti.min(x0 + SUBTILE, buffer.shape[1])):
                    lo = ti.min(lo, ti.cast(buffer[y, x], ti.i64))
            floors[k * SUBTILES + sy * (TILE // SUBTILE) + sx] = lo


@ti.func
def floor_over(floors: ti.template(), k, sx0, sx1, sy0, sy1):
    """The smallest of the floors of subtiles (sx0..sx1, sy0..sy1) of tile k."""
    lo = ti.i64(0x7FFFFFFFFFFFFFFF)
    for sy in range(sy0, sy1 + 1):
        for sx in range(sx0, sx1 + 1):
            lo = ti.min(lo, floors[k * SUBTILES + sy * (TILE // SUBTILE) + sx])
    return lo


@ti.func
def tile_item(items: ti.template(), slot, box: ti.template(), tx, ty):
    """A tile's item at `slot`: the item (bound << 32 | index), the sphere's index, its box clipped to
    the tile at (tx, ty) (x0, x1, y0, y1) and the subtiles that box meets (sx0, sx1, sy0, sy1)."""
    item = items[slot]
    s = ti.cast(item & 0x7FFFFFFF, ti.i32)
    b = box[s]
    x0, x1 = ti.max(b[0], tx), ti.min(b[1], tx + TILE - 1)
    y0, y1 = ti.max(b[2], ty), ti.min(b[3], ty + TILE - 1)
    return (item, s, x0, x1, y0, y1, (x0 - tx) // SUBTILE, (x1 - tx) // SUBTILE, (y0 - ty) // SUBTILE,
            (y1 - ty) // SUBTILE)


@ti.func
def draw_camera_tile(k, tiles_x, tile_start: ti.template(), tile_count: ti.template(), items: ti.template(),
                     floors: ti.template(), box: ti.template(), id_offset, center: ti.template(),
                     radius: ti.template(), eye, right, up, forward, th, aspect, near, samples: ti.template()):
    """Exact per-sample ray-sphere depth of the spheres binned to tile k, packed with the sphere's id
    (id_offset + its index)."""
    height, width = samples.shape[0], samples.shape[1]
    tx, ty = (k % tiles_x) * TILE, (k // tiles_x) * TILE
    sort_tile(items, tile_start[k], tile_count[k])
    # Spheres nearest first: a sphere wholly behind the farthest sample of every subtile its box meets
    # is skipped whole (hidden by those drawn before it). Every RENEW_EVERY-th sphere drawn renews the
    # floors of the subtiles it meets; a floor not renewed is only lower than the truth (culls less).
    last = TILE // SUBTILE - 1
    renew_floors(samples, floors, k, tx, ty, 0, last, 0, last)
    drawn = 0
    for n in range(tile_count[k]):
        item, s, x0, x1, y0, y1, sx0, sx1, sy0, sy1 = tile_item(items, tile_start[k] + n, box, tx, ty)
        if (item >> 32) <= (floor_over(floors, k, sx0, sx1, sy0, sy1) >> 32):
            continue
        beaten = (item >> 32) << 32      # a sample already as near as the sphere's nearest point is lost
        c = center[s]
        r = radius[s]
        oc = eye - c
        cc = oc.dot(oc) - r * r
        # The sample ray d = d00 + px du + py dv (pixel_ray); along row py, d = d0 + px du with
        # d0 = d00 + py dv, so b = oc.d and a = d.d are polynomials in px whose coefficients are
        # polynomials in py, set up once per sphere.
        du = (2.0 * th * aspect / width) * right
        dv = (-2.0 * th / height) * up
        d00 = forward + (1.0 - 1.0 / height) * th * up + (1.0 / width - 1.0) * th * aspect * right
        b00, b1, bv = oc.dot(d00), oc.dot(du), oc.dot(dv)
        a00, a0v, avv = d00.dot(d00), d00.dot(dv), dv.dot(dv)
        a10, auv, a2 = d00.dot(du), du.dot(dv), du.dot(du)
        # The row's hits: disc(px) = b^2 - a cc >= 0, a quadratic qa px^2 + 2 qb px + qc (qa < 0 for a
        # sphere wholly in front). Its roots, widened by a pixel against rounding, bound the loop; the
        # per-sample test still decides.
        qa = b1 * b1 - a2 * cc
        inv_qa = 1.0 / qa if qa < 0.0 else 0.0
        for py in range(y0, y1 + 1):
            lo, hi = x0, x1
            b0 = b00 + py * bv
            a0 = a00 + (2.0 * a0v + avv * py) * py
            a1 = a10 + auv * py
            qb = b0 * b1 - a1 * cc
            qc = b0 * b0 - a0 * cc
            if qa < 0.0:
                root = qb * qb - qa * qc
                if root < 0.0:
                    hi = lo - 1
                else:
                    root = ti.sqrt(root)
                    lo = ti.max(x0, ti.cast(ti.floor((root - qb) * inv_qa), ti.i32) - 1)
                    hi = ti.min(x1, ti.cast(ti.floor((-qb - root) * inv_qa), ti.i32) + 1)
            for px in range(lo, hi + 1):
                # ray_sphere along the row: t = (-b - sqrt(disc)) / a, so the key near / t is
                # near a / (-b - sqrt(disc)), with a, b and disc polynomials in px.
                disc = (qa * px + 2.0 * qb) * px + qc
                if disc >= 0.0 and samples[py, px] < beaten:
                    a = a0 + (2.0 * a1 + a2 * px) * px
                    far = -(b0 + b1 * px) - ti.sqrt(disc)        # t a
                    if far > near * a:
                        key = ti.cast(ti.min(near * a / far, 1.0) * KEY_SCALE, ti.i32)
                        store_max(samples, py, px, pack(key, id_offset + s))
        drawn += 1
        if drawn % RENEW_EVERY == 0:
            renew_floors(samples, floors, k, tx, ty, sx0, sx1, sy0, sy1)


@ti.kernel
def rasterize_spheres(workers: ti.template(), tiles_x: ti.i32, tile_start: I1, tile_count: I1, claim: I1,
                      items: L1, floors: L1, box: B4, id_offset: ti.i32, center: V3, radius: F1, eye: vec3,
                      right: vec3, up: vec3, forward: vec3, th: float, aspect: float, near: float, samples: L2):
    """The spheres binned to tiles (count_bins, scan_bins, fill_bins) into the samples, tile by tile:
    each tile's samples are written by one thread (no atomics) and stay in its cache. On the CPU
    (`workers` > 0) each worker claims tiles until none is left (dense tiles cost far more than empty
    ones, and Taichi's CPU loops hand out fixed ranges); on a GPU, a tile a thread."""
    if ti.static(workers == 0):
        for k in range(tile_start.shape[0]):
            draw_camera_tile(k, tiles_x, tile_start, tile_count, items, floors, box, id_offset, center, radius,
                             eye, right, up, forward, th, aspect, near, samples)
    else:
        for slot in range(workers * WORKER_SLOTS):
            if slot % WORKER_SLOTS == 0:
                k = ti.atomic_add(claim[0], 1)
                while k < tile_start.shape[0]:
                    draw_camera_tile(k, tiles_x, tile_start, tile_count, items, floors, box, id_offset, center,
                                     radius, eye, right, up, forward, th, aspect, near, samples)
                    k = ti.atomic_add(claim[0], 1)


@ti.func
def to_light(p, light_right, light_up, light_dir, origin, extent, height_lo, height_span, res):
    """Shadow-map texel coordinates and height key of p (orthographic along the light)."""
    d = p - origin
    return ti.math.vec2(d.dot(light_right) / extent * res, d.dot(light_up) / extent * res), \
        (p.dot(light_dir) - height_lo) / height_span


@ti.kernel
def rasterize_shadow(face_count: ti.i32, corners: V3, light_dir: vec3, light_right: vec3, light_up: vec3,
                     origin: vec3, extent: float,
                     height_lo: float, height_span: float, shadow: I2):
    """Orthographic depth of the triangles from the light: the largest height along light_dir per texel
    wins (the spheres: rasterize_shadow_spheres)."""
    res = shadow.shape[0]
    for f in range(face_count):
        a, ha = to_light(corners[3 * f], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        b, hb = to_light(corners[3 * f + 1], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        c, hc = to_light(corners[3 * f + 2], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        area = edge(a, b, c)
        if ti.abs(area) > 1e-12:
            inv_area = 1.0 / area
            x0, x1, y0, y1 = pixel_box(a, b, c, res, res)
            for py in range(y0, y1 + 1):
                for px in range(x0, x1 + 1):
                    w0, w1, w2 = barycentric(a, b, c, inv_area, px, py)
                    if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                        h = ti.math.clamp(w0 * ha + w1 * hb + w2 * hc, 0.0, 1.0)
                        keep_max(shadow, py, px, ti.cast(h * KEY_SCALE, ti.i32))


@ti.kernel
def shadow_sphere_boxes(sphere_count: ti.i32, center: V3, radius: F1, light_dir: vec3, light_right: vec3,
                        light_up: vec3, origin: vec3, extent: float, height_lo: float, height_span: float,
                        res: ti.i32, box: B4, bound: I1):
    """Each sphere's texel box, and the largest height key any of its texels can have (its top's, plus
    two against rounding)."""
    for s in range(sphere_count):
        q, hq = to_light(center[s], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        rt = radius[s] / extent * res
        bound[s] = ti.cast(ti.math.clamp(hq + radius[s] / height_span, 0.0, 1.0) * KEY_SCALE, ti.i32) + 2
        box[s] = ivec4(ti.max(0, ti.cast(ti.floor(q[0] - rt), ti.i32)),
                       ti.min(res - 1, ti.cast(ti.floor(q[0] + rt), ti.i32)),
                       ti.max(0, ti.cast(ti.floor(q[1] - rt), ti.i32)),
                       ti.min(res - 1, ti.cast(ti.floor(q[1] + rt), ti.i32)))


@ti.func
def draw_shadow_tile(k, tiles_x, tile_start: ti.template(), tile_count: ti.template(), items: ti.template(),
                     floors: ti.template(), box: ti.template(), center: ti.template(), radius: ti.template(),
                     light_dir, light_right, light_up, origin, extent, height_lo, height_span,
                     shadow: ti.template()):
    """The heights along the light of the spheres binned to texel tile k."""
    res = shadow.shape[0]
    tx, ty = (k % tiles_x) * TILE, (k // tiles_x) * TILE
    sort_tile(items, tile_start[k], tile_count[k])
    last = TILE // SUBTILE - 1       # highest spheres first, the rest culled as in draw_camera_tile
    renew_floors(shadow, floors, k, tx, ty, 0, last, 0, last)
    drawn = 0
    for n in range(tile_count[k]):
        item, s, x0, x1, y0, y1, sx0, sx1, sy0, sy1 = tile_item(items, tile_start[k] + n, box, tx, ty)
        top = ti.cast(item >> 32, ti.i32)        # a texel already this high is lost
        if top <= floor_over(floors, k, sx0, sx1, sy0, sy1):
            continue
        q, hq = to_light(center[s], light_right, light_up, light_dir, origin, extent, height_lo, height_span, res)
        rt = radius[s] / extent * res
        for py in range(y0, y1 + 1):
            # The row's chord of the disc, widened by a pixel against rounding (the test below decides).
            half = ti.sqrt(ti.max(rt * rt - (py + 0.5 - q[1]) ** 2, 0.0))
            lo = ti.max(x0, ti.cast(ti.floor(q[0] - 0.5 - half), ti.i32))
            hi = ti.min(x1, ti.cast(ti.floor(q[0] - 0.5 + half), ti.i32) + 1)
            for px in range(lo, hi + 1):
                d2 = (px + 0.5 - q[0]) ** 2 + (py + 0.5 - q[1]) ** 2
                if d2 <= rt * rt and shadow[py, px] < top:
                    lift = ti.sqrt(rt * rt - d2) / res * extent / height_span
                    h = ti.math.clamp(hq + lift, 0.0, 1.0)
                    store_max(shadow, py, px, ti.cast(h * KEY_SCALE, ti.i32))
        drawn += 1
        if drawn % RENEW_EVERY == 0:
            renew_floors(shadow, floors, k, tx, ty, sx0, sx1, sy0, sy1)


@ti.kernel
def rasterize_shadow_spheres(workers: ti.template(), tiles_x: ti.i32, tile_start: I1, tile_count: I1,
                             claim: I1, items: L1, floors: L1, box: B4, center: V3, radius: F1, light_dir: vec3,
                             light_right: vec3, light_up: vec3, origin: vec3, extent: float, height_lo: float,
                             height_span: float, shadow: I2):
    """The spheres' heights into the shadow map, tile by tile as rasterize_spheres."""
    if ti.static(workers == 0):
        for k in range(tile_start.shape[0]):
            draw_shadow_tile(k, tiles_x, tile_start, tile_count, items, floors, box, center, radius, light_dir,
                             light_right, light_up, origin, extent, height_lo, height_span, shadow)
    else:
        for slot in range(workers * WORKER_SLOTS):
            if slot % WORKER_SLOTS == 0:
                k = ti.atomic_add(claim[0], 1)
                while k < tile_start.shape[0]:
                    draw_shadow_tile(k, tiles_x, tile_start, tile_count, items, floors, box, center, radius,
                                     light_dir, light_right, light_up, origin, extent, height_lo, height_span,
                                     shadow)
                    k = ti.atomic_add(claim[0], 1)


@ti.kernel
def clear_shadow(shadow: I2):
    for y in range(shadow.shape[0]):
        for x in range(shadow.shape[1]):
            shadow[y, x] = 0
