"""Debris particle dynamics in Taichi kernels: gravity, air drag, ground, collisions among particles.

Particles are rigid spheres moved with symplectic Euler at their own time step (they have no stiffness
limit). Collisions are resolved by projection: overlapping pairs, found on a spatial hash (cell size
the largest diameter), are pushed apart in proportion to the other's mass and their approaching normal
velocity is reflected with the restitution; both sides of a pair use the same pre-step state, so
momentum is conserved. The ground projects particles onto z = height + r with Coulomb friction.
"""
import taichi as ti

from ..fem import contact
from ..fem.kernels import F1, I1, T2, V3

vec3 = ti.math.vec3
AIR_DENSITY = 1.2     # kg/m^3, sea level
DRAG_COEFFICIENT = 0.47   # a sphere


@ti.func
def cell_of(p, cell_size):
    return ti.cast(ti.floor(p / cell_size), ti.i32)


@ti.func
def cell_hash(c, table_size):
    h = (c[0] * 73856093) ^ (c[1] * 19349663) ^ (c[2] * 83492791)
    return (h % table_size + table_size) % table_size


@ti.kernel
def integrate_particles(n: ti.i32, dt: float, gravity: vec3, drag: ti.i32, pos: V3, vel: V3, radius: F1,
                        mass: F1):
    """Kick with gravity and quadratic air drag, a = -3 rho_air C_d |v| v / (8 rho_p r), then drift."""
    for i in range(n):
        v = vel[i] + dt * gravity
        if drag != 0:
            rho_p = mass[i] / (4.0 / 3.0 * 3.141592653589793 * radius[i] ** 3)
            k = 3.0 * AIR_DENSITY * DRAG_COEFFICIENT / (8.0 * rho_p * radius[i])
            # Implicit in |v| so a tiny particle cannot reverse: v / (1 + dt k |v|).
            v = v / (1.0 + dt * k * v.norm())
        vel[i] = v
        pos[i] += dt * v


@ti.kernel
def build_hash(n: ti.i32, table_size: ti.i32, cell_size: float, pos: V3, cell_count: I1, cell_start: I1,
               cell_fill: I1, sorted_index: I1):
    for c in range(table_size):
        cell_count[c] = 0
    for i in range(n):
        ti.atomic_add(cell_count[cell_hash(cell_of(pos[i], cell_size), table_size)], 1)
    ti.loop_config(serialize=True)
    for c in range(table_size):
        if c == 0:
            cell_start[0] = 0
        else:
            cell_start[c] = cell_start[c - 1] + cell_count[c - 1]
    for c in range(table_size):
        cell_fill[c] = cell_start[c]
    for i in range(n):
        h = cell_hash(cell_of(pos[i], cell_size), table_size)
        slot = ti.atomic_add(cell_fill[h], 1)
        sorted_index[slot] = i


@ti.kernel
def collide_particles(n: ti.i32, table_size: ti.i32, cell_size: float, restitution: float, pos: V3, vel: V3,
                      radius: F1, mass: F1, cell_count: I1, cell_start: I1, sorted_index: I1, dpos: V3, dvel: V3):
    for i in range(n):
        xi, vi, ri, mi = pos[i], vel[i], radius[i], mass[i]
        base = cell_of(xi, cell_size)
        dx = vec3(0.0)
        dv = vec3(0.0)
        hashes = ti.Vector([0] * 27, dt=ti.i32)
        for a in ti.static(range(27)):
            hashes[a] = cell_hash(base + ti.Vector([a // 9 - 1, (a // 3) % 3 - 1, a % 3 - 1]), table_size)
        for a in ti.static(range(27)):
            # Two neighbour cells may share a bucket: visit each bucket once, or a pair would be
            # counted twice from one side and once from the other (momentum would not balance).
            seen = 0
            for b in ti.static(range(a)):
                if hashes[b] == hashes[a]:
                    seen = 1
            h = hashes[a]
            if seen == 0:
                for k in range(cell_start[h], cell_start[h] + cell_count[h]):
                    j = sorted_index[k]
                    if j != i:
                        d = xi - pos[j]
                        dist = d.norm()
                        overlap = ri + radius[j] - dist
                        if overlap > 0.0 and dist > 1e-12:
                            nrm = d / dist
                            share = mass[j] / (mi + mass[j])
                            dx += share * overlap * nrm
                            vn = (vi - vel[j]).dot(nrm)
                            if vn < 0.0:
                                dv -= share * (1.0 + restitution) * vn * nrm
        dpos[i] = dx
        dvel[i] = dv


@ti.kernel
def apply_corrections(n: ti.i32, has_ground: ti.i32, ground_height: float, friction: float, restitution: float,
                      pos: V3, vel: V3, radius: F1, mass: F1, dpos: V3, dvel: V3, imp_count: ti.i32, imp: T2,
                      acc: T2):
    """Apply the collision corrections, then impactor contacts (impulses exchanged) and the ground."""
    for i in range(n):
        x = pos[i] + dpos[i]
        v = vel[i] + dvel[i]
        for k in range(imp_count):
            x, v = contact.contact_impulse(imp, acc, k, x, v, 1.0 / mass[i], restitution, friction, radius[i])
        if has_ground != 0 and x[2] - radius[i] < ground_height:
            x[2] = ground_height + radius[i]
            vn = v[2]
            if vn < 0.0:
                dvn = -(1.0 + restitution) * vn
                v[2] = -restitution * vn
                vt = ti.math.vec2(v[0], v[1])
                speed = vt.norm()
                if speed > 0.0:
                    scale = ti.max(0.0, 1.0 - friction * dvn / speed)
                    v[0] *= scale
                    v[1] *= scale
        pos[i] = x
        vel[i] = v


@ti.kernel
def write_particles(start: ti.i32, count: ti.i32, new_pos: V3, new_vel: V3, new_radius: F1, new_mass: F1,
                    pos: V3, vel: V3, radius: F1, mass: F1):
    for k in range(count):
        pos[start + k] = new_pos[k]
        vel[start + k] = new_vel[k]
        radius[start + k] = new_radius[k]
        mass[start + k] = new_mass[k]
