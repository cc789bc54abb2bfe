"""Rigid impactors and their contacts with vertices, in Taichi functions shared by the stepper kernels.

An impactor is one row of the float table `imp` (columns below) plus two accumulator rows of `acc`
(the linear and angular impulse it received this substep). Contacts are impulse based: a vertex inside
an impactor's signed distance field is projected onto its surface, and the relative normal velocity
is removed (restitution e) with Coulomb friction mu, the impulse shared by the effective inverse
masses of the vertex and the rigid body (Mirtich & Canny 1995). Sphere, box and capped cylinder
(local z axis) have exact distance fields.
"""
import taichi as ti

from .tetmath import coulomb_friction, quat_to_matrix

vec3 = ti.math.vec3
mat3 = ti.math.mat3

# Columns of the impactor table.
POS, QUAT, VEL, OMEGA, INV_MASS, INV_INERTIA, SHAPE, SIZE = 0, 3, 7, 10, 13, 14, 17, 18
RESTITUTION, FRICTION, KINEMATIC, HAS_PIVOT, PIVOT, ROD = 21, 22, 23, 24, 25, 28
COLUMNS = 32
# Columns of the accumulator rows beyond the impulse (0..5): energy ledger [J], never cleared.
GAINED, DRIVEN = 6, 7
ACC_COLUMNS = 8
SPHERE, BOX, CYLINDER = 0, 1, 2


@ti.func
def slide_on_ground(v, friction, dvn):
    """Coulomb friction on the ground: the normal velocity changed by dvn removes up to friction x dvn
    of the horizontal speed."""
    speed = ti.math.vec2(v[0], v[1]).norm()
    if speed > 0.0:
        scale = ti.max(0.0, 1.0 - friction * dvn / speed)
        v[0] *= scale
        v[1] *= scale
    return v


@ti.func
def ground_response(x, v, radius, height, friction, restitution):
    """Inelastic ground z = height: project a sphere of `radius` (0 for a vertex) onto it, reflect the
    normal velocity with the restitution; Coulomb friction removes up to mu times the normal impulse
    from the tangential velocity."""
    if x[2] - radius < height:
        x[2] = height + radius
        vn = v[2]
        if vn < 0.0:
            dvn = -(1.0 + restitution) * vn
            v[2] = -restitution * vn
            v = slide_on_ground(v, friction, dvn)
    return x, v


@ti.func
def ground_footprint(i, xs: ti.template(), face: ti.template(), face_offset: ti.template(), face_adj: ti.template()):
    """The area [m^2] vertex i presses on a ground below it: a third of the horizontal footprint of each
    of its boundary triangles that faces down, at the current positions."""
    area = 0.0
    for k in range(face_offset[i], face_offset[i + 1]):
        f = face[face_adj[k]]
        nz = (xs[f[1]] - xs[f[0]]).cross(xs[f[2]] - xs[f[0]])[2]    # twice the signed footprint
        if nz < 0.0:
            area -= nz / 6.0
    return area


@ti.func
def compliant_ground(x, v, m, area, dt, height, friction, impedance, stiffness):
    """One substep of a vertex (position x before the drift, velocity v after the kick) against an
    impedance ground: normal stress s = k p - Z v_z on its footprint A while it is below z = height
    (p the depth at the end of the step), never tensile. Implicit in v_z, so stable for any Z and k:
        m (v_z' - v_z) = dt A (k (height - x_z - dt v_z') - Z v_z')
    (Lysmer & Kuhlemeyer 1969's viscous boundary plus a spring for static support). Coulomb friction
    removes up to mu times the normal impulse from the tangential velocity. Returns x', v'."""
    if area > 0.0:
        vz = (m * v[2] + dt * area * stiffness * (height - x[2])) / (m + dt * area * (impedance + dt * stiffness))
        dvn = vz - v[2]
        if dvn > 0.0:
            v[2] = vz
            v = slide_on_ground(v, friction, dvn)
    return x + dt * v, v


@ti.func
def triangle_projection(p, a, b, c):
    """Point p against triangle abc: its signed distance d along the unit normal n (right-handed in
    a, b, c) and the barycentric coordinates w of its projection. A degenerate triangle gives d = 0 and
    w = -1, which no inside test accepts."""
    d, n, area2 = triangle_plane(p, a, b, c)
    return d, n, triangle_weights(p, d, n, area2, a, b, c)


@ti.func
def triangle_plane(p, a, b, c):
    """triangle_projection's first half: (d, n, twice the area); d = 0 and n = 0 if degenerate."""
    normal = (b - a).cross(c - a)
    area2 = normal.norm()
    n = vec3(0.0)
    d = 0.0
    if area2 > 1e-30:
        n = normal / area2
        d = (p - a).dot(n)
    return d, n, area2


@ti.func
def triangle_weights(p, d, n, area2, a, b, c):
    """triangle_projection's second half: the barycentric weights of p's projection (-1 if degenerate)."""
    w = vec3(-1.0)
    if area2 > 1e-30:
        q = p - d * n
        wb = (q - a).cross(c - a).dot(n) / area2
        wc = (b - a).cross(q - a).dot(n) / area2
        w = vec3(1.0 - wb - wc, wb, wc)
    return w


@ti.func
def row3(imp: ti.template(), k, c):
    return vec3(imp[k, c], imp[k, c + 1], imp[k, c + 2])


@ti.func
def set3(imp: ti.template(), k, c, v):
    imp[k, c], imp[k, c + 1], imp[k, c + 2] = v[0], v[1], v[2]


@ti.func
def rotation(imp: ti.template(), k):
    return quat_to_matrix(ti.math.vec4(imp[k, QUAT], imp[k, QUAT + 1], imp[k, QUAT + 2], imp[k, QUAT + 3]))


@ti.func
def inverse_inertia_world(imp: ti.template(), k, R):
    d = row3(imp, k, INV_INERTIA)
    return R @ mat3([[d[0], 0, 0], [0, d[1], 0], [0, 0, d[2]]]) @ R.transpose()


@ti.func
def local_sdf(shape, size, p):
    """Signed distance [m] and outward unit normal, in the impactor's frame."""
    phi = 0.0
    n = vec3(0.0, 0.0, 1.0)
    if shape == SPHERE:
        r = p.norm()
        phi = r - size[0]
        if r > 1e-12:
            n = p / r
    elif shape == BOX:
        q = ti.abs(p) - size
        outside = ti.max(q, 0.0)
        if outside.norm() > 0.0:
            phi = outside.norm()
            n = outside * ti.math.sign(p) / phi
        else:
            phi = ti.max(q[0], q[1], q[2])
            axis = 0
            if q[1] > q[axis]:
                axis = 1
            if q[2] > q[axis]:
                axis = 2
            n = vec3(0.0)
            n[axis] = 1.0 if p[axis] >= 0 else -1.0
    else:
        rho = ti.sqrt(p[0] * p[0] + p[1] * p[1])
        dr = rho - size[0]
        dz = ti.abs(p[2]) - size[1]
        radial = vec3(0.0, 0.0, 0.0)
        if rho > 1e-12:
            radial = vec3(p[0] / rho, p[1] / rho, 0.0)
        axial = vec3(0.0, 0.0, 1.0 if p[2] >= 0 else -1.0)
        if dr > 0.0 and dz > 0.0:
            phi = ti.sqrt(dr * dr + dz * dz)
            n = (dr * radial + dz * axial) / phi
        elif dr > dz:
            phi = dr
            n = radial
        else:
            phi = dz
            n = axial
    return phi, n


@ti.func
def impactor_sdf(imp: ti.template(), k, x):
    R = rotation(imp, k)
    c = row3(imp, k, POS)
    phi, n = local_sdf(ti.cast(imp[k, SHAPE], ti.i32), row3(imp, k, SIZE), R.transpose() @ (x - c))
    return phi, R @ n, R


@ti.func
def contact_impulse(imp: ti.template(), acc: ti.template(), k, x, v, inv_m, e_other, mu_other, radius, kick):
    """Push the point x (a sphere of `radius`, inverse mass inv_m, velocity v, of which `kick` came from
    this substep's forces) out of impactor k and exchange the contact impulse. Returns the corrected
    position and velocity."""
    if near(imp, k, x, radius):
        x, v = _contact_impulse(imp, acc, k, x, v, inv_m, e_other, mu_other, radius, kick)
    return x, v


@ti.func
def bounces(vn, kick_n):
    """Whether an approach at normal speed -vn rebounds with the restitution: only faster than twice
    what this substep's forces gave it (kick_n), so a resting or sliding contact, which its forces
    press in every substep, is inelastic instead of bouncing in place (a restitution threshold, as in
    Guendelman, Bridson & Fedkiw 2003)."""
    return -vn > 2.0 * ti.abs(kick_n)


@ti.func
def near(imp: ti.template(), k, x, radius):
    """Broad phase: whether a sphere of `radius` at x reaches impactor k's bounding sphere (|size| bounds
    a box's half-diagonal and a cylinder's (radius, half height) corner; a sphere's size[0] is its
    radius). Outside it, nothing touches and the signed distance need not be evaluated."""
    size = row3(imp, k, SIZE)
    reach = size.norm() + radius
    if ti.cast(imp[k, SHAPE], ti.i32) == SPHERE:
        reach = size[0] + radius
    d = x - row3(imp, k, POS)
    return d.dot(d) <= reach * reach


@ti.func
def touches(imp: ti.template(), k, x, radius):
    """Whether a sphere of `radius` at x overlaps impactor k."""
    hit = False
    if near(imp, k, x, radius):
        phi, _normal, _rotation = impactor_sdf(imp, k, x)
        hit = phi < radius
    return hit


@ti.func
def _contact_impulse(imp: ti.template(), acc: ti.template(), k, x, v, inv_m, e_other, mu_other, radius, kick):
    phi, n, R = impactor_sdf(imp, k, x)
    phi -= radius
    if phi < 0.0:
        x = x - phi * n
        c = row3(imp, k, POS)
        r = x - c
        v_imp = row3(imp, k, VEL) + row3(imp, k, OMEGA).cross(r)
        rel = v - v_imp
        vn = rel.dot(n)
        if vn < 0.0:
            dynamic = 1.0 - imp[k, KINEMATIC]
            Iw = inverse_inertia_world(imp, k, R)
            rn = r.cross(n)
            w = inv_m + dynamic * (imp[k, INV_MASS] + rn.dot(Iw @ rn))
            if w > 0.0:
                e = 0.0
                if bounces(vn, kick.dot(n)):
                    e = ti.sqrt(imp[k, RESTITUTION] * e_other)
                mu = ti.sqrt(imp[k, FRICTION] * mu_other)
                jn = -(1.0 + e) * vn / w
                vt = rel - vn * n
                rt = r.cross(vt / ti.max(vt.norm(), 1e-30))
                wt = inv_m + dynamic * (imp[k, INV_MASS] + rt.dot(Iw @ rt))
                P = jn * n - coulomb_friction(vt, wt, mu, jn)
                v = v + inv_m * P
                if dynamic == 0.0:
                    # A kinematic impactor keeps its path: book the work it receives, v_imp . (-P).
                    received = -v_imp.dot(P)
                    ti.atomic_add(acc[k, GAINED], received)
                    ti.atomic_add(acc[k, DRIVEN], received)
                if dynamic > 0.0:
                    for a in ti.static(range(3)):
                        ti.atomic_add(acc[k, a], -P[a])
                    L = r.cross(-P)
                    for a in ti.static(range(3)):
                        ti.atomic_add(acc[k, 3 + a], L[a])
    return x, v


@ti.func
def support_point(imp: ti.template(), k, R, direction):
    """The point of impactor k farthest along `direction` (world)."""
    shape = ti.cast(imp[k, SHAPE], ti.i32)
    size = row3(imp, k, SIZE)
    d = R.transpose() @ direction
    p = vec3(0.0)
    if shape == SPHERE:
        p = size[0] * d.normalized()
    elif shape == BOX:
        p = size * ti.math.sign(d)
    else:
        rho = ti.sqrt(d[0] * d[0] + d[1] * d[1])
        if rho > 1e-12:
            p[0], p[1] = size[0] * d[0] / rho, size[0] * d[1] / rho
        p[2] = size[1] if d[2] >= 0 else -size[1]
    return row3(imp, k, POS) + R @ p


@ti.func
def integrate_impactor(imp: ti.template(), acc: ti.template(), k, dt, gravity, has_ground, ground_height,
                       ground_friction, ground_restitution, path: ti.template(), step):
    """Apply the impulses of this substep, gravity, the pivot rod and the ground; then move. The energy
    the contact impulses (J, L) gave the impactor, v.J + |J|^2 / 2m + w.L + L.I^-1 L / 2, adds to
    acc[k, GAINED] (a kinematic impactor's, v_imp . J, is booked per contact in contact_impulse, to
    acc[k, DRIVEN] too)."""
    R = rotation(imp, k)
    c = row3(imp, k, POS)
    J = vec3(acc[k, 0], acc[k, 1], acc[k, 2])
    L = vec3(acc[k, 3], acc[k, 4], acc[k, 5])
    if imp[k, KINEMATIC] != 0.0:
        target = path[step, k]
        set3(imp, k, VEL, (target - c) / dt)
        set3(imp, k, POS, target)
    else:
        Iw = inverse_inertia_world(imp, k, R)
        v0, w0 = row3(imp, k, VEL), row3(imp, k, OMEGA)
        acc[k, GAINED] += (v0.dot(J) + 0.5 * imp[k, INV_MASS] * J.dot(J) + w0.dot(L) + 0.5 * L.dot(Iw @ L))
        v = v0 + imp[k, INV_MASS] * J + dt * gravity
        w = w0 + Iw @ L
        if has_ground != 0:
            low = support_point(imp, k, R, vec3(0.0, 0.0, -1.0))
            if low[2] < ground_height:
                c[2] += ground_height - low[2]
                low[2] = ground_height
                r = low - c
                vc = v + w.cross(r)
                if vc[2] < 0.0:
                    n = vec3(0.0, 0.0, 1.0)
                    rn = r.cross(n)
                    jn = -(1.0 + ground_restitution) * vc[2] / (imp[k, INV_MASS] + rn.dot(Iw @ rn))
                    vt = vc - vc[2] * n
                    rt = r.cross(vt / ti.max(vt.norm(), 1e-30))
                    P = jn * n - coulomb_friction(vt, imp[k, INV_MASS] + rt.dot(Iw @ rt), ground_friction, jn)
                    v += imp[k, INV_MASS] * P
                    w += Iw @ r.cross(P)
        c = c + dt * v
        if imp[k, HAS_PIVOT] != 0.0:
            # Rigid rod: back onto the sphere around the pivot, radial velocity removed.
            pivot = row3(imp, k, PIVOT)
            d = c - pivot
            u = d.normalized()
            c = pivot + imp[k, ROD] * u
            v -= v.dot(u) * u
        set3(imp, k, VEL, v)
        set3(imp, k, OMEGA, w)
        set3(imp, k, POS, c)
    # Orientation: dq/dt = 1/2 (0, omega) q.
    w = row3(imp, k, OMEGA)
    q = ti.math.vec4(imp[k, QUAT], imp[k, QUAT + 1], imp[k, QUAT + 2], imp[k, QUAT + 3])
    dq = 0.5 * dt * ti.math.vec4(-w[0] * q[1] - w[1] * q[2] - w[2] * q[3],
                                 w[0] * q[0] + w[1] * q[3] - w[2] * q[2],
                                 -w[0] * q[3] + w[1] * q[0] + w[2] * q[1],
                                 w[0] * q[2] - w[1] * q[1] + w[2] * q[0])
    q = (q + dq).normalized()
    for a in ti.static(range(4)):
        imp[k, QUAT + a] = q[a]
    for a in ti.static(range(6)):
        acc[k, a] = 0.0
