"""Debris particle dynamics in Taichi kernels: gravity, air drag, ground, collisions among particles.

Particles are rigid spheres moved with symplectic Euler at their own time step (they have no stiffness
limit). Everything whose result depends on the order of a parallel loop (filling hash buckets, summing
impulses into body vertices and impactors) runs serialized on the CPU (`serial`), so runs repeat bitwise. Collisions are resolved by projection: overlapping pairs, found on a spatial hash (cell size
the largest diameter), are pushed apart in proportion to the other's mass and their approaching normal
velocity is reflected with the restitution; both sides of a pair use the same pre-step state, so
momentum is conserved. The ground projects particles onto z = height + r with Coulomb friction.
"""
import taichi as ti

from ..fem import contact
from ..fem.kernels import F1, I1, I3, T2, V3, V4
from ..fem.tetmath import coulomb_friction

vec3 = ti.math.vec3
AIR_DENSITY = 1.2     # kg/m^3, sea level
# Sleeping: a particle slower than SLEEP_SPEED after SLEEP_STEPS steps in a row is asleep: it is not moved
# and two sleepers do not collide, until a push leaves it faster than that. Every WAKE_EVERY steps the
# sleepers take one real step (gravity included) and, if they end it slower than SLEEP_SPEED and not
# falling (v_z above -g dt / 2: a supported particle's is projected to zero), go back to where they
# were: a particle whose support went away falls, and a pile does not creep. (The projected collisions
# leave a pile jittering at a few cm/s: a quarter of a settled pile above 3 cm/s.)
SLEEP_SPEED = 0.05    # m/s
SLEEP_STEPS = 20
WAKE_EVERY = 10
DRAG_COEFFICIENT = 0.47   # a sphere


@ti.func
def cell_of(p, cell_size):
    return ti.cast(ti.floor(p / cell_size), ti.i32)


@ti.func
def cell_hash(c, table_size):
    """Bucket of cell c (Teschner et al. 2003's primes); table_size is a power of two (system._table)."""
    h = (c[0] * 73856093) ^ (c[1] * 19349663) ^ (c[2] * 83492791)
    return h & (table_size - 1)


@ti.func
def bucket_starts(table_size, cell_count: ti.template(), cell_start: ti.template(), cell_fill: ti.template()):
    """Exclusive prefix sum of the bucket counts (serial), and the fill cursors at the starts."""
    ti.loop_config(serialize=True)
    for c in range(table_size):
        if c == 0:
            cell_start[0] = 0
        else:
            cell_start[c] = cell_start[c - 1] + cell_count[c - 1]
    for c in range(table_size):
        cell_fill[c] = cell_start[c]


@ti.func
def asleep(i, rest: ti.template(), wake):
    """wake: 1 on a sleepers' step, 2 when sleeping is off (nobody sleeps), else 0."""
    return rest[i] >= SLEEP_STEPS and wake == 0


@ti.kernel
def integrate_particles(n: ti.i32, dt: float, gravity: vec3, drag: ti.i32, pos: V3, vel: V3, radius: F1,
                        mass: F1, ledger: V3, rest: I1, start: V3, wake: ti.i32):
    """Kick with gravity and quadratic air drag, a = -3 rho_air C_d |v| v / (8 rho_p r), then drift (not a
    sleeper, unless `wake`: see SLEEP_SPEED). The kinetic energy drag takes goes to ledger[i][0]."""
    for i in range(n):
        start[i] = pos[i]
        if asleep(i, rest, wake):
            continue
        v = vel[i] + dt * gravity
        if drag != 0:
            rho_p = mass[i] / (4.0 / 3.0 * 3.141592653589793 * radius[i] ** 3)
            k = 3.0 * AIR_DENSITY * DRAG_COEFFICIENT / (8.0 * rho_p * radius[i])
            # Implicit in |v| so a tiny particle cannot reverse: v / (1 + dt k |v|).
            free = v.dot(v)
            v = v / (1.0 + dt * k * v.norm())
            ledger[i][0] += 0.5 * mass[i] * (free - v.dot(v))
        vel[i] = v
        pos[i] += dt * v


@ti.kernel
def build_hash(n: ti.i32, table_size: ti.i32, cell_size: float, pos: V3, cell_count: I1, cell_start: I1,
               cell_fill: I1, sorted_index: I1, sorted_cell: I3, sorted_point: V4, radius: F1):
    """The particle hash: per bucket its particles in index order (sorted_index), with each one's cell
    and its position and radius (sorted_point), so a neighbour search reads a bucket's candidates
    in a row instead of each particle's arrays at random."""
    for c in range(table_size):
        cell_count[c] = 0
    for i in range(n):
        ti.atomic_add(cell_count[cell_hash(cell_of(pos[i], cell_size), table_size)], 1)
    bucket_starts(table_size, cell_count, cell_start, cell_fill)
    cell_start[table_size] = n          # bucket h is cell_start[h] .. cell_start[h + 1]: one read for both ends
    ti.loop_config(serialize=True)      # each bucket lists its particles in index order
    for i in range(n):
        c = cell_of(pos[i], cell_size)
        slot = ti.atomic_add(cell_fill[cell_hash(c, table_size)], 1)
        sorted_index[slot] = i
        sorted_cell[slot] = c
        sorted_point[slot] = ti.Vector([pos[i][0], pos[i][1], pos[i][2], radius[i]])


@ti.kernel
def collide_particles(n: ti.i32, table_size: ti.i32, cell_size: float, restitution: float, pos: V3, vel: V3,
                      radius: F1, mass: F1, cell_start: I1, sorted_index: I1, sorted_cell: I3, sorted_point: V4,
                      dpos: V3, dvel: V3, rest: I1, wake: ti.i32):
    for i in range(n):
        xi, vi, ri, mi = pos[i], vel[i], radius[i], mass[i]
        # A partner overlaps only within ri + r_max (cell_size = 2 r_max): the cells that box touches, two
        # per axis for most particles (27 around the particle's own cell would be 3.4 times as many).
        reach = ri + 0.5 * cell_size
        lo = cell_of(xi - reach, cell_size)
        hi = cell_of(xi + reach, cell_size)
        dx = vec3(0.0)
        dv = vec3(0.0)
        for a, b, c in ti.ndrange((lo[0], hi[0] + 1), (lo[1], hi[1] + 1), (lo[2], hi[2] + 1)):
            here = ti.Vector([a, b, c])
            h = cell_hash(here, table_size)
            for k in range(cell_start[h], cell_start[h + 1]):
                # Only the particles of this very cell: two neighbour cells may share a bucket, and a
                # pair must count once from each side (or momentum would not balance).
                if all(sorted_cell[k] == here):
                    q = sorted_point[k]
                    d = xi - ti.Vector([q[0], q[1], q[2]])
                    dist = d.norm()
                    overlap = ri + q[3] - dist
                    j = sorted_index[k]
                    if overlap > 0.0 and dist > 1e-12 and j != i and not (asleep(i, rest, wake) and
                                                                          asleep(j, rest, wake)):
                        nrm = d / dist
                        share = mass[j] / (mi + mass[j])
                        if asleep(j, rest, wake):
                            share = 1.0      # a sleeper is immovable to a slow neighbour (its push is undone)
                        dx += share * overlap * nrm
                        vn = (vi - vel[j]).dot(nrm)
                        if vn < 0.0:
                            dv -= share * (1.0 + restitution) * vn * nrm
        dpos[i] = dx
        dvel[i] = dv


@ti.kernel
def apply_corrections(serial: ti.template(), n: ti.i32, pos: V3, vel: V3, radius: F1, mass: F1, restitution: float,
                      friction: float, dpos: V3, dvel: V3, imp_count: ti.i32, imp: T2, acc: T2, touched: I1,
                      ledger: V3):
    """Apply the collision corrections, then impactor contacts (impulses exchanged): the particles that
    touch an impactor are found in parallel and resolved in index order on the CPU (`serial`). The
    kinetic energy each particle loses goes to ledger[i][1]."""
    for i in range(n):
        x = pos[i] + dpos[i]
        pos[i] = x
        v = vel[i] + dvel[i]
        ledger[i][1] += 0.5 * mass[i] * (vel[i].dot(vel[i]) - v.dot(v))
        vel[i] = v
        hit = 0
        for k in range(imp_count):
            if contact.touches(imp, k, x, radius[i]):
                hit = 1
        touched[i] = hit
    ti.loop_config(serialize=serial)
    for i in range(n):
        if touched[i] != 0:
            x, v = pos[i], vel[i]
            for k in range(imp_count):
                x, v = contact.contact_impulse(imp, acc, k, x, v, 1.0 / mass[i], restitution, friction, radius[i],
                                                 vec3(0.0))
            ledger[i][1] += 0.5 * mass[i] * (vel[i].dot(vel[i]) - v.dot(v))
            pos[i] = x
            vel[i] = v


@ti.kernel
def settle_particles(n: ti.i32, dt: float, gravity: vec3, pos: V3, vel: V3, mass: F1, start: V3, rest: I1,
                     ledger: V3, surfaces: ti.i32, hit_face: I1):
    """After the step: count the steps each particle has been slower than SLEEP_SPEED (and not falling);
    a sleeper still that slow goes back to where the step found it, at rest (the kinetic energy that
    takes, below m SLEEP_SPEED^2 / 2, to ledger[i][1]); a faster one is awake, and so is one a body's
    surface pushed this step (`surfaces` 1: hit_face is this step's), so a body never meets an immovable
    particle. `surfaces` -1: sleeping is off."""
    for i in range(n):
        v = vel[i]
        if surfaces < 0 or (surfaces != 0 and hit_face[i] >= 0):
            rest[i] = 0
        elif v.norm() < SLEEP_SPEED and v.dot(gravity) < 0.5 * dt * gravity.dot(gravity):
            if rest[i] >= SLEEP_STEPS:
                ledger[i][1] += 0.5 * mass[i] * v.dot(v)
                pos[i] = start[i]
                vel[i] = vec3(0.0)
            else:
                rest[i] += 1
        else:
            rest[i] = 0


@ti.kernel
def write_particles(start: ti.i32, new_pos: ti.types.ndarray(), new_vel: ti.types.ndarray(),
                    new_radius: ti.types.ndarray(), new_mass: ti.types.ndarray(), pos: V3, vel: V3, radius: F1,
                    mass: F1, rest: I1, serial: ti.template()):
    """New particles from host arrays (n, 3), (n, 3), (n,), (n,) into rows start ... start + n - 1
    (`serial` on the CPU: a parallel loop's launch costs more than the copy)."""
    ti.loop_config(serialize=serial)
    for k in range(new_radius.shape[0]):
        rest[start + k] = 0
        pos[start + k] = vec3(new_pos[k, 0], new_pos[k, 1], new_pos[k, 2])
        vel[start + k] = vec3(new_vel[k, 0], new_vel[k, 1], new_vel[k, 2])
        radius[start + k] = new_radius[k]
        mass[start + k] = new_mass[k]


@ti.func
def face_cells(x: ti.template(), t, margin, cell):
    """First and last hash cell of the triangle t's bounding box grown by `margin`."""
    lo = ti.min(x[t[0]], x[t[1]], x[t[2]]) - margin
    hi = ti.max(x[t[0]], x[t[1]], x[t[2]]) + margin
    return cell_of(lo, cell), cell_of(hi, cell)


@ti.func
def valid_span(a, b):
    """A triangle box covering at most 16 cells per axis (cells are about a typical triangle's size, so
    that is over 20 times the median); a blown-up or non-finite triangle is left out instead of looping
    over garbage ranges."""
    d = b - a
    return d[0] >= 0 and d[1] >= 0 and d[2] >= 0 and d[0] <= 15 and d[1] <= 15 and d[2] <= 15


@ti.kernel
def build_face_hash(face_count: ti.i32, table_size: ti.i32, cell: float, margin: float, x: V3, face: I3,
                    cell_count: I1, cell_start: I1, cell_fill: I1, entries: I1, plane: V4) -> ti.i32:
    """Insert each body boundary triangle into the hash cells its bounding box (+ margin) overlaps, and
    note its plane (unit normal, offset n . a; 0 if degenerate) for collide_with_surfaces' first test.
    Returns the entries needed; those beyond `entries` are dropped (the caller grows it and rebuilds)."""
    for c in range(table_size):
        cell_count[c] = 0
    for f in range(face_count):
        t = face[f]
        _, n, _ = contact.triangle_plane(x[t[0]], x[t[0]], x[t[1]], x[t[2]])
        plane[f] = ti.Vector([n[0], n[1], n[2], n.dot(x[t[0]])])
    for f in range(face_count):
        a, b = face_cells(x, face[f], margin, cell)
        if valid_span(a, b):
            for i, j, k in ti.ndrange((a[0], b[0] + 1), (a[1], b[1] + 1), (a[2], b[2] + 1)):
                ti.atomic_add(cell_count[cell_hash(ti.Vector([i, j, k]), table_size)], 1)
    bucket_starts(table_size, cell_count, cell_start, cell_fill)
    ti.loop_config(serialize=True)      # each bucket lists its triangles in index order
    for f in range(face_count):
        a, b = face_cells(x, face[f], margin, cell)
        if valid_span(a, b):
            for i, j, k in ti.ndrange((a[0], b[0] + 1), (a[1], b[1] + 1), (a[2], b[2] + 1)):
                slot = ti.atomic_add(cell_fill[cell_hash(ti.Vector([i, j, k]), table_size)], 1)
                if slot < entries.shape[0]:
                    entries[slot] = f
    return cell_start[table_size - 1] + cell_count[table_size - 1]


@ti.func
def nearest_surface(p, p0, r, dt, table_size, cell, thickness, x: ti.template(), v: ti.template(), face: ti.template(),
                    cell_count: ti.template(), cell_start: ti.template(), entries: ti.template(), plane: ti.template()):
    """The boundary triangle a particle at p of radius r penetrates most (closer than r in front of it, or
    up to `thickness` behind it, having come from in front of it: its centre at the step's start, p0, in
    front of where the triangle was then, x - dt v): (face or -1, gap < 0, barycentric weights, normal).
    A particle already behind a triangle at the start (inside a piece, or lodged in a crack) is not
    thrown out through it: each such throw lifted it by up to `thickness`, and a particle in a crevice
    gained that height again and again, never came to rest and kept nudging the pieces around it."""
    h = cell_hash(cell_of(p, cell), table_size)
    best = -1
    best_gap = 0.0
    best_b = vec3(0.0)
    best_n = vec3(0.0)
    for s in range(cell_start[h], ti.min(cell_start[h] + cell_count[h], entries.shape[0])):
        f = entries[s]
        # Most candidates are out of reach of their plane: a test on the plane noted this step (with
        # a nanometre for its rounding), then the exact one from the corners for the others.
        q = plane[f]
        near = p[0] * q[0] + p[1] * q[1] + p[2] * q[2] - q[3]
        if near - r < best_gap + 1e-9 and near > -thickness - 1e-9:
            t = face[f]
            a, b, c = x[t[0]], x[t[1]], x[t[2]]
            d, nrm, area2 = contact.triangle_plane(p, a, b, c)
            gap = d - r
            # Edges belong to both sides (the 1e-6 slack).
            if gap < 0.0 and d > -thickness and gap < best_gap:
                w = contact.triangle_weights(p, d, nrm, area2, a, b, c)
                if w.min() >= -1e-6:
                    d0 = d
                    if d < 0.0:
                        d0, _, _ = contact.triangle_plane(p0, a - dt * v[t[0]], b - dt * v[t[1]], c - dt * v[t[2]])
                    if d0 >= 0.0:
                        best, best_gap, best_b, best_n = f, gap, w, nrm
    return best, best_gap, best_b, best_n


@ti.kernel
def collide_with_surfaces(serial: ti.template(), n: ti.i32, dt: float, table_size: ti.i32, cell: float,
                          thickness: float, restitution: float, friction: float, pos: V3, start: V3, vel: V3,
                          radius: F1, mass: F1, x: V3, v: V3,
                          vertex_mass: F1, pinned: I1, face: I3, cell_count: I1, cell_start: I1, entries: I1,
                          plane: V4, hit_face: I1, hit_gap: F1, hit_normal: V3, hit_impulse: V3, hit_weight: V3,
                          ledger: V3):
    """Particles against body surfaces: a particle closer than its radius to the front of a boundary
    triangle (or up to `thickness` behind it) is moved out to touching, and the approaching normal
    velocity is exchanged with the triangle's corners by their barycentric weights (momentum exact;
    only the particle is moved, so the body gains no energy from the projection). Each particle's
    triangle is found in parallel (from positions only). On the CPU (`serial`) the particles are then
    resolved one after another in index order (Gauss-Seidel: each sees the surface velocity the ones
    before it left); on a GPU each sees the velocity before the pass and the reactions are summed
    after it. hit_face[i]: the triangle that pushed particle i this step, or -1. The kinetic energy the
    pair loses goes to the particle's ledger[i][1]. hit_gap, hit_normal, hit_weight (the triangle's
    barycentric weights, then on a GPU times its corners' inverse masses) and hit_impulse: scratch."""
    for i in range(n):
        best, gap, b, nrm = nearest_surface(pos[i], start[i], radius[i], dt, table_size, cell, thickness, x, v, face,
                                            cell_count, cell_start, entries, plane)
        hit_face[i] = best
        hit_gap[i] = gap
        hit_weight[i] = b
        hit_normal[i] = nrm
    ti.loop_config(serialize=serial)
    for i in range(n):
        best = hit_face[i]
        if best >= 0:
            best_gap, best_b, best_n = hit_gap[i], hit_weight[i], hit_normal[i]
            t = face[best]
            pos[i] -= best_gap * best_n
            wp = 1.0 / mass[i]
            wt = vec3(0.0)
            for k in ti.static(range(3)):
                if pinned[t[k]] == 0 and vertex_mass[t[k]] > 0.0:
                    wt[k] = 1.0 / vertex_mass[t[k]]
            surface_v = best_b[0] * v[t[0]] + best_b[1] * v[t[1]] + best_b[2] * v[t[2]]
            rel = vel[i] - surface_v
            vn = rel.dot(best_n)
            hit_face[i] = -1
            if vn < 0.0:
                w = wp + (best_b * best_b * wt).sum()
                jn = -(1.0 + restitution) * vn / w
                P = jn * best_n - coulomb_friction(rel - vn * best_n, w, friction, jn)
                before = vel[i].dot(vel[i])
                vel[i] += wp * P
                ledger[i][1] += 0.5 * mass[i] * (before - vel[i].dot(vel[i]))
                hit_face[i] = best
                if ti.static(serial):
                    for k in ti.static(range(3)):
                        if wt[k] > 0.0:
                            vk = v[t[k]] - best_b[k] * wt[k] * P
                            ledger[i][1] += 0.5 * vertex_mass[t[k]] * (v[t[k]].dot(v[t[k]]) - vk.dot(vk))
                            v[t[k]] = vk
                else:
                    hit_impulse[i] = P
                    hit_weight[i] = best_b * wt
    if ti.static(not serial):
        for i in range(n):
            if hit_face[i] >= 0:
                t = face[hit_face[i]]
                for k in ti.static(range(3)):
                    if hit_weight[i][k] > 0.0:
                        vk = v[t[k]] - hit_weight[i][k] * hit_impulse[i]
                        ledger[i][1] += 0.5 * vertex_mass[t[k]] * (v[t[k]].dot(v[t[k]]) - vk.dot(vk))
                        v[t[k]] = vk


@ti.kernel
def ground_particles(n: ti.i32, ground_height: float, friction: float, restitution: float, pos: V3, vel: V3,
                     radius: F1, mass: F1, ledger: V3):
    """The ground, last: projection onto z = height + r, restitution and Coulomb friction (the kinetic
    energy lost to ledger[i][2])."""
    for i in range(n):
        x, v = contact.ground_response(pos[i], vel[i], radius[i], ground_height, friction, restitution)
        ledger[i][2] += 0.5 * mass[i] * (vel[i].dot(vel[i]) - v.dot(v))
        pos[i] = x
        vel[i] = v
