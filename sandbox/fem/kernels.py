"""Taichi kernels of the explicit corotational FEM step. Math only; launchers live in explicit.py.

All arrays are `ti.ndarray`s passed as arguments, so one compiled kernel serves every mesh size.
Notation (SEED.md section 3; Sifakis & Barbic, "FEM simulation of 3D deformable solids", 2012):
    Ds = [x1-x0, x2-x0, x3-x0],  F = Ds Dm^-1,  F = R S (R from an always-proper rotation extraction),
    eps = sym(R^T F) - I,  sigma_local = lambda tr(eps) I + 2 mu eps,  P = R sigma_local,
    corner forces H = -W P Dm^-T (columns for vertices 1..3, vertex 0 gets minus their sum).
P is the exact gradient of the corotated energy psi = mu |F - R|^2 + lambda/2 tr(R^T F - I)^2
(McAdams et al. 2011), so the forces are conservative.
"""
import taichi as ti

from . import body_contact, contact

vec3 = ti.math.vec3
mat3 = ti.math.mat3
ivec4 = ti.types.vector(4, ti.i32)

V3 = ti.types.ndarray(dtype=vec3, ndim=1)
M3 = ti.types.ndarray(dtype=mat3, ndim=1)
I4 = ti.types.ndarray(dtype=ivec4, ndim=1)
F1 = ti.types.ndarray(ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
Q4 = ti.types.ndarray(dtype=ti.math.vec4, ndim=1)
T2 = ti.types.ndarray(ndim=2)                       # impactor table (K, contact.COLUMNS) and impulses (K, 6)
P2 = ti.types.ndarray(dtype=ti.math.vec3, ndim=2)   # kinematic impactor positions per substep (S, K)
L2 = ti.types.ndarray(dtype=ti.math.vec2, ndim=1)
I3 = ti.types.ndarray(dtype=ti.types.vector(3, ti.i32), ndim=1)


ROTATION_TOLERANCE = 1e-11   # rad; extraction stops when the correction is smaller


@ti.func
def quat_to_matrix(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return mat3([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                 [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                 [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@ti.func
def quat_mul(a, b):
    """Hamilton product a * b of quaternions (w, x, y, z)."""
    return ti.math.vec4(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@ti.func
def extract_rotation(F, q, iterations: ti.i32):
    """The rotation R of the polar decomposition F = R S, warm-started from the quaternion q.

    Newton's method on skew(R^T F) = 0 with R <- R exp([d]x): with S = R^T F and
    a = axial(skew(S)), the step solves (tr(S) I - S^T) d = 2 a (quadratic convergence, one or two
    iterations per substep when warm-started). Where that matrix is not positive definite (a badly
    inverted tet) it takes the always-convergent step of Mueller et al. (MIG 2016) instead,
    d = 2 a / |tr S|. R is always a proper rotation, so inverted tets are pushed back.
    """
    for _ in range(iterations):
        R = quat_to_matrix(q)
        S = R.transpose() @ F
        a = 0.5 * vec3(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1])
        tr = S.trace()
        A = tr * ti.Matrix.identity(float, 3) - S.transpose()
        d = vec3(0.0)
        det = A.determinant()
        if det > 1e-6 * ti.abs(tr) ** 3 and A[0, 0] > 0 and A[1, 1] > 0 and A[2, 2] > 0:
            d = 2.0 * (A.inverse() @ a)
        else:
            d = 2.0 * a / (ti.abs(tr) + 1e-12)
        angle = d.norm()
        if angle < ROTATION_TOLERANCE:
            break
        axis = d / angle
        half = 0.5 * ti.min(angle, 1.0)
        dq = ti.math.vec4(ti.cos(half), ti.sin(half) * axis[0], ti.sin(half) * axis[1], ti.sin(half) * axis[2])
        q = quat_mul(q, dq)       # local-frame increment: R <- R exp([d]x)
        q = q / q.norm()
    return q


@ti.func
def deformation(e, x: ti.template(), tet: ti.template(), Dm_inv: ti.template()):
    t = tet[e]
    x0 = x[t[0]]
    Ds = mat3(0.0)
    for j in ti.static(range(3)):
        d = x[t[j + 1]] - x0
        for i in ti.static(range(3)):
            Ds[i, j] = d[i]
    return Ds @ Dm_inv[e]


@ti.func
def local_stress(eps, lam, mu):
    """Hooke's law for an isotropic solid: lambda tr(eps) I + 2 mu eps."""
    return lam * eps.trace() * ti.Matrix.identity(float, 3) + 2.0 * mu * eps


@ti.func
def principal_extremes(A):
    """Largest and smallest eigenvalue of a symmetric 3x3 matrix in closed form (Smith 1961)."""
    q = A.trace() / 3.0
    p1 = A[0, 1] ** 2 + A[0, 2] ** 2 + A[1, 2] ** 2
    p2 = (A[0, 0] - q) ** 2 + (A[1, 1] - q) ** 2 + (A[2, 2] - q) ** 2 + 2.0 * p1
    s1, s3 = q, q
    if p2 > 1e-30 * (q * q + 1e-300):
        p = ti.sqrt(p2 / 6.0)
        B = (A - q * ti.Matrix.identity(float, 3)) / p
        r = ti.math.clamp(0.5 * B.determinant(), -1.0, 1.0)
        phi = ti.acos(r) / 3.0
        s1 = q + 2.0 * p * ti.cos(phi)
        s3 = q + 2.0 * p * ti.cos(phi + 2.0943951023931953)
    return s1, s3


@ti.func
def tet_equivalent_stress(sigma, criterion):
    """The element's own equivalent stress: Rankine s1, Tresca s1 - s3, von Mises sqrt(3 J2). The nodal
    stress is a weighted mean of its tets', and each criterion is convex, so the node's equivalent
    stress never exceeds the largest of its tets': a tet below its screen cannot make a node fail."""
    eq = 0.0
    if criterion == 2:
        p = sigma.trace() / 3.0
        dev = sigma - p * ti.Matrix.identity(float, 3)
        eq = ti.sqrt(1.5 * (dev * dev).sum())
    else:
        s1, s3 = principal_extremes(sigma)
        eq = s1
        if criterion == 1:
            eq = s1 - s3
    return eq


@ti.func
def tet_corner_forces(e, x: ti.template(), v: ti.template(), tet: ti.template(), Dm_inv: ti.template(),
                      rest_volume: ti.template(), lame: ti.template(), beta: ti.template(),
                      rotation: ti.template(), iterations, corner_force: ti.template(),
                      criterion: ti.template(), screen: ti.template(), flag: ti.template()):
    """Elastic + Rayleigh stiffness-damping forces of tet e into its four corner slots; raises `flag`
    when the stress may pass the fracture threshold `screen` of a node of the tet."""
    F = deformation(e, x, tet, Dm_inv)
    q = extract_rotation(F, rotation[e], iterations)
    rotation[e] = q
    R = quat_to_matrix(q)
    lam, mu = lame[e][0], lame[e][1]
    S = R.transpose() @ F
    eps = 0.5 * (S + S.transpose()) - ti.Matrix.identity(float, 3)
    sigma = local_stress(eps, lam, mu)
    if screen[e] < 1e300:
        # Cheap invariant bound first (s1 <= p + 2q/3, s1 - s3 <= 2q/sqrt 3), exact value only near it.
        mean = sigma.trace() / 3.0
        dev = sigma - mean * ti.Matrix.identity(float, 3)
        mises = ti.sqrt(1.5 * (dev * dev).sum())
        if ti.abs(mean) + 1.1547005383792517 * mises >= screen[e]:
            if tet_equivalent_stress(sigma, criterion[e]) >= screen[e]:
                flag[0] = 1
    # Stiffness-proportional damping: beta times the stress of the corotated strain rate.
    Fdot = deformation(e, v, tet, Dm_inv)
    rate = R.transpose() @ Fdot
    sigma += beta[e] * local_stress(0.5 * (rate + rate.transpose()), lam, mu)
    H = -rest_volume[e] * (R @ sigma) @ Dm_inv[e].transpose()
    f0 = vec3(0.0)
    for j in ti.static(range(3)):
        fj = vec3(H[0, j], H[1, j], H[2, j])
        corner_force[4 * e + j + 1] = fj
        f0 -= fj
    corner_force[4 * e] = f0


@ti.func
def vertex_update(i, dt, gravity, ground_height, ground_friction, ground_restitution, has_ground,
                  x: ti.template(), v: ti.template(), mass: ti.template(), gravity_scale: ti.template(),
                  pinned: ti.template(),
                  adj_offset: ti.template(), adj_corner: ti.template(), corner_force: ti.template(),
                  imp_count, imp: ti.template(), acc: ti.template(), vertex_contact: ti.template(),
                  contact_force: ti.template(), support: ti.template(), rest: ti.template(),
                  motion: ti.template(), step):
    """Symplectic Euler for vertex i: gather corner forces (CSR) and the body-contact force (then clear
    it), kick, drift, then ground and impactor contact. A pinned vertex stays put, or follows its
    body's prescribed support motion (rest + motion[step])."""
    if mass[i] > 0.0:
        f = contact_force[i]
        contact_force[i] = vec3(0.0)
        for k in range(adj_offset[i], adj_offset[i + 1]):
            f += corner_force[adj_corner[k]]
        vi = v[i] + dt * (f / mass[i] + gravity_scale[i] * gravity)
        if pinned[i] != 0:
            vi = vec3(0.0)
            if support[i] >= 0:
                vi = (rest[i] + motion[step, support[i]] - x[i]) / dt
        xi = x[i] + dt * vi
        if has_ground != 0 and pinned[i] == 0:
            xi, vi = contact.ground_response(xi, vi, 0.0, ground_height, ground_friction, ground_restitution)
        inv_m = 0.0 if pinned[i] != 0 else 1.0 / mass[i]
        for k in range(imp_count):
            xc, vc = contact.contact_impulse(imp, acc, k, xi, vi, inv_m, vertex_contact[i][0], vertex_contact[i][1], 0.0)
            if pinned[i] == 0:
                xi, vi = xc, vc
        v[i] = vi
        x[i] = xi


@ti.kernel
def compute_corner_forces(tet_count: ti.i32, x: V3, v: V3, tet: I4, Dm_inv: M3, rest_volume: F1,
                          lame: L2, beta: F1, rotation: Q4, iterations: ti.i32, corner_force: V3,
                          criterion: I1, screen: F1, flag: I1):
    for e in range(tet_count):
        tet_corner_forces(e, x, v, tet, Dm_inv, rest_volume, lame, beta, rotation, iterations, corner_force,
                          criterion, screen, flag)


@ti.kernel
def integrate_vertices(vertex_count: ti.i32, dt: float, gravity: vec3, ground_height: float,
                       ground_friction: float, ground_restitution: float, has_ground: ti.i32,
                       x: V3, v: V3, mass: F1, gravity_scale: F1, pinned: I1, adj_offset: I1, adj_corner: I1,
                       corner_force: V3, imp_count: ti.i32, imp: T2, acc: T2, vertex_contact: L2,
                       contact_force: V3, support: I1, rest: V3, motion: P2, step: ti.i32):
    for i in range(vertex_count):
        vertex_update(i, dt, gravity, ground_height, ground_friction, ground_restitution, has_ground,
                      x, v, mass, gravity_scale, pinned, adj_offset, adj_corner, corner_force, imp_count, imp, acc,
                      vertex_contact, contact_force, support, rest, motion, step)


@ti.kernel
def integrate_impactors(imp_count: ti.i32, dt: float, gravity: vec3, has_ground: ti.i32, ground_height: float,
                        ground_friction: float, ground_restitution: float, imp: T2, acc: T2, path: P2, step: ti.i32):
    ti.loop_config(serialize=True)
    for k in range(imp_count):
        contact.integrate_impactor(imp, acc, k, dt, gravity, has_ground, ground_height, ground_friction,
                                   ground_restitution, path, step)


@ti.kernel
def step_serial(substeps: ti.i32, check_every: ti.i32, tet_count: ti.i32, vertex_count: ti.i32, dt: float,
                gravity: vec3, ground_height: float, ground_friction: float, ground_restitution: float,
                has_ground: ti.i32, x: V3, v: V3, tet: I4, Dm_inv: M3, rest_volume: F1, lame: L2, beta: F1,
                rotation: Q4, iterations: ti.i32, mass: F1, gravity_scale: F1, pinned: I1, adj_offset: I1,
                adj_corner: I1, corner_force: V3, criterion: I1, screen: F1, flag: I1, imp_count: ti.i32, imp: T2,
                acc: T2, path: P2, vertex_contact: L2, contact_count: ti.i32, thickness: float, cv_vertex: I1,
                cv_normal: V3, cv_offset: I1, cand_face: I1, face: I3, vertex_omega: F1, depth_state: L2, slip: V3,
                contact_force: V3,
                support: I1, rest: V3, motion: P2) -> ti.i32:
    """Up to `substeps` whole substeps in one serial launch (small meshes are dominated by launch
    cost). Clears `flag`, then stops early, after a multiple of `check_every` substeps, once it is
    raised again. Returns the number of substeps done, negated when the flag is up."""
    flag[0] = 0
    done = 0
    while done < substeps:
        for e in range(tet_count):
            tet_corner_forces(e, x, v, tet, Dm_inv, rest_volume, lame, beta, rotation, iterations, corner_force,
                              criterion, screen, flag)
        for c in range(contact_count):
            body_contact.vertex_contact_force(c, dt, thickness, cv_vertex, cv_normal, cv_offset, cand_face, face, x, v, mass,
                                              pinned, vertex_contact, vertex_omega, depth_state, slip, contact_force)
        for i in range(vertex_count):
            vertex_update(i, dt, gravity, ground_height, ground_friction, ground_restitution, has_ground,
                          x, v, mass, gravity_scale, pinned, adj_offset, adj_corner, corner_force, imp_count, imp,
                          acc, vertex_contact, contact_force, support, rest, motion, done)
        for k in range(imp_count):
            contact.integrate_impactor(imp, acc, k, dt, gravity, has_ground, ground_height, ground_friction,
                                       ground_restitution, path, done)
        done += 1
        if flag[0] != 0 and done % check_every == 0:
            break
    result = done
    if flag[0] != 0:
        result = -done
    return result


@ti.kernel
def compute_stress_energy(tet_count: ti.i32, x: V3, tet: I4, Dm_inv: M3, rest_volume: F1,
                          lame: L2, rotation: Q4, iterations: ti.i32, stress: M3, energy: F1):
    """Cauchy stress sigma = P F^T / det F [Pa] and elastic energy W psi [J] per tet."""
    for e in range(tet_count):
        F = deformation(e, x, tet, Dm_inv)
        q = extract_rotation(F, rotation[e], iterations)
        rotation[e] = q
        R = quat_to_matrix(q)
        lam, mu = lame[e][0], lame[e][1]
        S = R.transpose() @ F
        eps = 0.5 * (S + S.transpose()) - ti.Matrix.identity(float, 3)
        P = R @ local_stress(eps, lam, mu)
        J = F.determinant()
        cauchy = R @ local_stress(eps, lam, mu) @ R.transpose()   # inverted tet: the rotated Hooke stress
        if J > 1e-12:
            cauchy = P @ F.transpose() / J
        stress[e] = cauchy
        energy[e] = rest_volume[e] * (mu * (eps @ eps).trace() + 0.5 * lam * eps.trace() ** 2)


@ti.kernel
def copy_rows(n: ti.i32, src: V3, dst: V3):
    """The first n rows of src into dst (a host array on the CPU: no full-buffer copy)."""
    for i in range(n):
        dst[i] = src[i]
