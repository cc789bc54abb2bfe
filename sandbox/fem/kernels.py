"""Taichi kernels of the explicit corotational FEM step. Math only (the element in tetmath.py); each
kernel has one thin launcher in explicit.py that owns its argument list.

All arrays are `ti.ndarray`s passed as arguments, so one compiled kernel serves every mesh size.
Sums that a parallel loop would reorder are gathered in a fixed order (forces through the CSR
vertex -> corner adjacency) or run serialized on the CPU (`serial`), so a run is bitwise reproducible.
"""
import taichi as ti

from . import body_contact, contact, interface
from ..runtime import WORKER_SLOTS
from .arrays import PATH_SLOTS
from .tetmath import (corner_forces_of, corotated_strain_stress, deformation, extract_rotation, local_stress,
                      quat_to_matrix, rotation_stretch, stretch_strain_stress, tet_equivalent_stress)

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
I6 = ti.types.ndarray(dtype=ti.types.vector(6, ti.i32), ndim=1)
V4 = ti.types.ndarray(dtype=ti.math.vec4, ndim=1)

STEP_ITERATIONS = 8        # most Newton iterations of the rotation per substep (warm-started: one or two)
# The step's rotation update stops after a Newton correction below this [rad]: the error left is of
# the order of its square (1e-8 rad), the stress error that times the strain; read-outs converge fully.
STEP_ACCEPT = 1e-4
# The step takes a rotation correction to first order where what that leaves, |d| (|d| + strain), is
# below this [rad], the order of what Newton's step leaves at STEP_ACCEPT (for concrete: corrections up
# to about 7e-5 rad, most tets of a body at rest or moving, all but the fastest turning ones).
STEP_FIRST_ORDER = 1e-8


@ti.func
def screen_tet(e, sigma, criterion: ti.template(), screen: ti.template(), flag: ti.template()):
    """Raise `flag` when tet e's stress sigma may pass its fracture screen. A bound of every criterion
    first, without a root (each is at most sqrt(2) |sigma|_F: Tresca's (s1 - s3)^2 <= 2 (s1^2 + s3^2)),
    the exact value only near it."""
    if screen[e] < 1e300:
        if screen[e] <= 0.0 or 2.0 * (sigma * sigma).sum() >= screen[e] * screen[e]:
            if tet_equivalent_stress(sigma, criterion[e]) >= screen[e]:
                flag[0] = 1


@ti.func
def store_corner_forces(e, H, corner_force: ti.template()):
    """Tet e's corner forces: the columns of H for corners 1..3, minus their sum for corner 0."""
    f0 = vec3(0.0)
    for j in ti.static(range(3)):
        fj = vec3(H[0, j], H[1, j], H[2, j])
        corner_force[4 * e + j + 1] = fj
        f0 -= fj
    corner_force[4 * e] = f0


@ti.func
def tet_corner_forces(e, dt, x: ti.template(), v: ti.template(), tet: ti.template(), Dm_inv: ti.template(),
                      rest_volume: ti.template(), lame: ti.template(), damping: ti.template(),
                      rotation: ti.template(), iterations, corner_force: ti.template(),
                      criterion: ti.template(), screen: ti.template(), flag: ti.template(),
                      damping_work: ti.template(), damping_stress: ti.template(), store: ti.template()):
    """Elastic + stiffness-damping forces of tet e into its four corner slots; raises `flag` when the
    stress may pass the fracture threshold `screen` of a node of the tet. The damping stress relaxes
    from the previous substep's, `damping_stress`, towards beta C eps_dot over tau (damping[e] = (beta, tau);
    tau = 0: Kelvin-Voigt, sigma_d = beta C eps_dot).
    `store`: keep the rotation as the next warm start and the damping stress, and book the damping's
    work at the substep's mean: dt W (sigma_d + sigma_d_previous) : eps_dot / 2 [J] into `damping_work`
    (the step does; a read-out does not, and gives the forces the next substep would apply)."""
    F = deformation(e, x, tet, Dm_inv)
    q, R, S = rotation_stretch(F, rotation[e], iterations, STEP_ACCEPT if ti.static(store) else 0.0,
                               STEP_FIRST_ORDER if ti.static(store) else 0.0)
    if ti.static(store):
        rotation[e] = q
    lam, mu = lame[e][0], lame[e][1]
    _, sigma = stretch_strain_stress(S, lam, mu)
    screen_tet(e, sigma, criterion, screen, flag)
    # Stiffness-proportional damping: beta times the stress of the corotated strain rate, relaxed over
    # tau where tau > 0 (exact update of tau sigma_d' + sigma_d = beta C eps' over the substep).
    beta, tau = damping[e][0], damping[e][1]
    if beta > 0.0:
        rate = R.transpose() @ deformation(e, v, tet, Dm_inv)
        rate_sym = 0.5 * (rate + rate.transpose())
        sigma_d = beta * local_stress(rate_sym, lam, mu)
        if tau > 0.0:
            keep = ti.exp(-dt / tau)
            sigma_d = keep * damping_stress[e] + (1.0 - keep) * sigma_d
        sigma += sigma_d
        if ti.static(store):
            damping_work[e] += 0.5 * dt * rest_volume[e] * ((sigma_d + damping_stress[e]) * rate_sym).sum()
            damping_stress[e] = sigma_d
    store_corner_forces(e, corner_forces_of(rest_volume[e], R @ sigma, Dm_inv[e]), corner_force)


@ti.func
def contact_loss(m, v0, v_free, v_after):
    """The energy a rigid contact took from a vertex of mass m in one substep [J]: its impulse
    m (v_after - v_free) at the mean of the substep's start and end velocity. A vertex held at rest by
    its forces against the contact, or sliding on it without friction, loses nothing (the kinetic energy
    before minus after would book, every substep, the kick its forces gave it and the contact took
    back); one landing at speed s loses 1/2 m s^2 (1 - e^2). Friction is booked only to first order:
    a light vertex in stick-slip, its velocity reversed within a substep, can show a gain."""
    return -m * (v_after - v_free).dot(0.5 * (v0 + v_after))


@ti.func
def vertex_update(i, dt, gravity, ground_height, ground_friction, ground_restitution, has_ground,
                  ground_impedance, ground_stiffness, x: ti.template(), v: ti.template(), mass: ti.template(),
                  gravity_scale: ti.template(), pinned: ti.template(), adj_offset: ti.template(),
                  adj_corner: ti.template(), corner_force: ti.template(), contact_force: ti.template(),
                  support: ti.template(), rest: ti.template(), motion: ti.template(), footprint: ti.template(),
                  cohesive_force: ti.template(), ledger: ti.template(), support_impulse: ti.template(), step,
                  clear):
    """Symplectic Euler for vertex i: gather corner forces (CSR, fixed order), the body-contact and the
    cohesive force (then clear them, unless `clear` is 0: the impactor contacts do), kick, drift, then
    the ground (rigid: projection; with an impedance: implicit dashpot and spring on the vertex's
    `footprint`, computed before the vertex loop). A pinned vertex stays put, or follows its body's
    prescribed support motion (rest + motion[step]). What the ground takes (`contact_loss`), minus the
    work of the body-contact and the cohesive forces, and the work a moving support does go to
    ledger[i] = (ground, contact, cohesive, support) [J]; the support's impulse to support_impulse[i]."""
    if mass[i] > 0.0:
        fc = contact_force[i]
        fq = cohesive_force[i]
        if clear != 0:
            contact_force[i] = vec3(0.0)
            cohesive_force[i] = vec3(0.0)
        f = fc + fq
        for k in range(adj_offset[i], adj_offset[i + 1]):
            f += corner_force[adj_corner[k]]
        vi = v[i] + dt * (f / mass[i] + gravity_scale[i] * gravity)
        if pinned[i] != 0:
            vi = vec3(0.0)
            if support[i] >= 0:
                vi = (rest[i] + motion[step, support[i]] - x[i]) / dt
                # The support moves the vertex by dt vi against the forces on it, f + m g, and gives it its
                # change of kinetic energy: its reaction R = m (vi - v) / dt - f - m g, its work
                # 1/2 m (|vi|^2 - |v|^2) - dt (f + m g) . vi. The contact and cohesive forces' share is theirs.
                weight = mass[i] * gravity_scale[i] * gravity
                spent = ledger[i]
                spent[1] -= dt * fc.dot(vi)
                spent[2] -= dt * fq.dot(vi)
                spent[3] += 0.5 * mass[i] * (vi.dot(vi) - v[i].dot(v[i])) - dt * (f + weight).dot(vi)
                ledger[i] = spent
                support_impulse[i] += mass[i] * (vi - v[i]) - dt * (f + weight)
        xi = x[i] + dt * vi
        if pinned[i] == 0:
            spent = ledger[i]
            if has_ground != 0:
                free = vi
                if ground_impedance > 0.0:
                    if xi[2] < ground_height:
                        xi, vi = contact.compliant_ground(x[i], vi, mass[i], footprint[i], dt, ground_height,
                                                          ground_friction, ground_impedance, ground_stiffness)
                    spent[0] += contact_loss(mass[i], v[i], free, vi)
                else:
                    e = ground_restitution
                    if not contact.bounces(vi[2], vi[2] - v[i][2]):
                        e = 0.0
                    xi, vi = contact.ground_response(xi, vi, 0.0, ground_height, ground_friction, e)
                    spent[0] += contact_loss(mass[i], v[i], free, vi)
            # The body-contact and cohesive forces' work at the mean of the start and end velocity (after the
            # ground; the impactors correct it): the kinetic energy they gave, but none where a contact
            # takes their kick away every substep (a vertex held at rest on it).
            mean = 0.5 * (v[i] + vi)
            spent[1] -= dt * fc.dot(mean)
            spent[2] -= dt * fq.dot(mean)
            ledger[i] = spent
        v[i] = vi
        x[i] = xi


@ti.func
def touches_any(imp: ti.template(), imp_count, p):
    """Whether the point p is inside one of the impactors (the vertices the impactor contacts must visit)."""
    hit = 0
    for k in range(imp_count):
        if contact.touches(imp, k, p, 0.0):
            hit = 1
    return hit


@ti.func
def vertex_impactor_contact(i, dt, v0, fc, fq, x: ti.template(), v: ti.template(), mass: ti.template(),
                            pinned: ti.template(), imp_count, imp: ti.template(), acc: ti.template(),
                            vertex_contact: ti.template(), ledger: ti.template()):
    """Impactor contacts of vertex i, after its update from velocity v0 under the body-contact and
    cohesive forces fc, fq: impulses exchanged with the impactors (what they took, `contact_loss`, goes
    to ledger[i][1]; fc's and fq's work moves to the mean velocity after them, as on the ground). A
    pinned vertex is infinitely heavy: it pushes the impactor and stays put."""
    if mass[i] > 0.0 and imp_count > 0:
        xi, vi = x[i], v[i]
        inv_m = 0.0 if pinned[i] != 0 else 1.0 / mass[i]
        for k in range(imp_count):
            xc, vc = contact.contact_impulse(imp, acc, k, xi, vi, inv_m, vertex_contact[i][0], vertex_contact[i][1],
                                             0.0, v[i] - v0)
            if pinned[i] == 0:
                xi, vi = xc, vc
        if pinned[i] == 0:
            # Frame-independent: a kinematic impactor books -v_imp . P as its gain.
            spent = ledger[i]
            change = 0.5 * dt * (vi - v[i])
            spent[1] += contact_loss(mass[i], v0, v[i], vi) - fc.dot(change)
            spent[2] -= fq.dot(change)
            ledger[i] = spent
        v[i] = vi
        x[i] = xi


@ti.kernel
def compute_corner_forces(tet_count: ti.i32, dt: float, x: V3, v: V3, tet: I4, Dm_inv: M3, rest_volume: F1,
                          lame: L2, damping: L2, rotation: Q4, iterations: ti.i32, corner_force: V3,
                          criterion: I1, screen: F1, flag: I1, damping_work: F1, damping_stress: M3,
                          store: ti.template()):
    for e in range(tet_count):
        tet_corner_forces(e, dt, x, v, tet, Dm_inv, rest_volume, lame, damping, rotation, iterations, corner_force,
                          criterion, screen, flag, damping_work, damping_stress, store)


@ti.kernel
def compute_cohesive_forces(serial: ti.template(), count: ti.i32, x: V3, vertex: I6, param: V4, history: V4,
                            force: V3, flag: I1):
    """The active cohesive faces' forces (interface.py), summed in face order on the CPU (`serial`)."""
    ti.loop_config(serialize=serial)
    for c in range(count):
        interface.face_force(c, x, vertex, param, history, force, flag)


@ti.kernel
def integrate_vertices(vertex_count: ti.i32, dt: float, gravity: vec3, ground_height: float,
                       ground_friction: float, ground_restitution: float, has_ground: ti.i32, ground_impedance: float,
                       ground_stiffness: float, x: V3, v: V3, mass: F1, gravity_scale: F1, pinned: I1,
                       adj_offset: I1, adj_corner: I1, corner_force: V3, contact_force: V3, support: I1, rest: V3,
                       motion: P2, footprint: F1, cohesive_force: V3, ledger: V4, support_impulse: V3, step: ti.i32,
                       keep_start: ti.i32, start_v: V3):
    """The vertex update; with keep_start, each vertex's velocity before it goes to start_v and its
    cohesive and body-contact forces are kept (for the impactor contacts, which clear them)."""
    for i in range(vertex_count):
        if keep_start != 0:
            start_v[i] = v[i]
        vertex_update(i, dt, gravity, ground_height, ground_friction, ground_restitution, has_ground,
                      ground_impedance, ground_stiffness, x, v, mass, gravity_scale, pinned, adj_offset, adj_corner,
                      corner_force, contact_force, support, rest, motion, footprint, cohesive_force, ledger,
                      support_impulse, step, 1 - keep_start)


@ti.kernel
def compute_footprints(vertex_count: ti.i32, x: V3, face: I3, face_offset: I1, face_adj: I1, footprint: F1):
    """Each vertex's footprint on an impedance ground, from the positions before the vertex update."""
    for i in range(vertex_count):
        footprint[i] = contact.ground_footprint(i, x, face, face_offset, face_adj)


@ti.kernel
def collide_vertices_impactors(serial: ti.template(), vertex_count: ti.i32, dt: float, x: V3, v: V3, mass: F1,
                               pinned: I1, imp_count: ti.i32, imp: T2, acc: T2, vertex_contact: L2, touched: I1,
                               ledger: V4, start_v: V3, cohesive_force: V3, contact_force: V3):
    """Impactor contacts of all vertices, updated from the velocities start_v under the cohesive forces
    (cleared here with the body-contact forces). The impulses sum into the impactors' accumulators, so
    on the CPU (`serial`) the vertices that touch one (found first in parallel) are resolved in index
    order."""
    for i in range(vertex_count):
        touched[i] = touches_any(imp, imp_count, x[i])
    ti.loop_config(serialize=serial)
    for i in range(vertex_count):
        if touched[i] != 0:
            vertex_impactor_contact(i, dt, start_v[i], contact_force[i], cohesive_force[i], x, v, mass, pinned,
                                    imp_count, imp, acc, vertex_contact, ledger)
    for i in range(vertex_count):
        cohesive_force[i] = vec3(0.0)
        contact_force[i] = vec3(0.0)


@ti.kernel
def integrate_impactors(imp_count: ti.i32, dt: float, gravity: vec3, has_ground: ti.i32, ground_height: float,
                        ground_friction: float, ground_restitution: float, imp: T2, acc: T2, path: P2, step: ti.i32):
    ti.loop_config(serialize=True)
    for k in range(imp_count):
        contact.integrate_impactor(imp, acc, k, dt, gravity, has_ground, ground_height, ground_friction,
                                   ground_restitution, path, step)


# step_threads' scratch (PATH_SLOTS substeps at most): per substep and phase a claim and a done counter,
# then one flag mark per substep and the result.
THREAD_PHASES = 3
THREAD_SYNC = (2 * THREAD_PHASES + 1) * PATH_SLOTS + 1
THREAD_PARAMS = ("dt", "gravity x", "gravity y", "gravity z", "contact thickness", "ground height", "ground friction",
                 "ground restitution", "has ground", "ground impedance", "ground stiffness", "rotation iterations")


@ti.func
def wait_for(done: ti.template(), k, total):
    """Spin until phase k's `total` work items are done (each was claimed by a worker busy with it)."""
    while ti.atomic_add(done[k], 0) < total:
        pass


@ti.kernel
def step_threads(workers: ti.template(), sync: I1, touched: I1, start_v: V3, params: F1, substeps: ti.i32,
                 first_step: ti.i32, check_every: ti.i32, tet_count: ti.i32, vertex_count: ti.i32, x: V3, v: V3,
                 tet: I4, Dm_inv: M3,
                 rest_volume: F1, lame: L2, damping: L2, rotation: Q4, mass: F1, gravity_scale: F1, pinned: I1,
                 adj_offset: I1, adj_corner: I1, corner_force: V3, criterion: I1, screen: F1, flag: I1,
                 imp_count: ti.i32, imp: T2, acc: T2, path: P2, vertex_contact: L2, contact_count: ti.i32,
                 cv_vertex: I1, cv_normal: V3, cv_offset: I1, cand_face: I1, face: I3, vertex_omega: F1,
                 depth_state: L2, slip: V3, contact_force: V3, support: I1, rest: V3, motion: P2, face_offset: I1,
                 face_adj: I1, footprint: F1, damping_work: F1, damping_stress: M3, cohesive_count: ti.i32,
                 cohesive_vertex: I6, cohesive_param: V4, cohesive_history: V4, cohesive_force: V3, ledger: V4,
                 support_impulse: V3) -> ti.i32:
    """Up to `substeps` whole substeps in one launch, on `workers` CPU threads (small meshes are dominated
    by launch cost, and Taichi's thread pool takes about 0.05 ms to start a parallel loop here). Stops early
    once the fracture flag is up at a check: a substep count (from the run's start, `first_step` + done)
    that is a multiple of `check_every`, so where a check falls does not depend on how substeps are grouped
    into launches. Returns the substeps done, negated when it stopped.

    Each substep has up to three phases: (A) the tets' forces in chunks of `chunk` tets, the cohesive
    faces and the body contacts (each one serial item, as their sums are order-dependent) and the
    ground footprints; (B) the vertex update in chunks (item 0 notes the fracture flag, which only (A)
    raises); (C, with impactors) the impactor contacts in vertex order and the impactors' own step.
    A worker claims a phase's items by an atomic counter and, once none is left, spins until every
    claimed item is done before the next phase. It only ever waits for items another worker is busy
    with, so it never deadlocks, whatever threads Taichi runs the workers on (one thread runs all the
    items itself). Which worker does an item does not change what it computes, so the result is the same
    bit for bit on any number of workers (one: the serial policy).
    params: THREAD_PARAMS (a launch takes at most 64 argument elements: the scalars go in one array).
    sync: the counters (THREAD_SYNC); touched: per vertex, whether it touches an impactor (scratch)."""
    ti.loop_config(serialize=True)
    for k in range(THREAD_SYNC):
        sync[k] = 0
    for slot in range(workers * WORKER_SLOTS):
        if slot % WORKER_SLOTS == 0:
            dt, gravity, thickness = params[0], vec3(params[1], params[2], params[3]), params[4]
            ground_height, ground_friction, ground_restitution = params[5], params[6], params[7]
            has_ground, ground_impedance, ground_stiffness = ti.cast(params[8], ti.i32), params[9], params[10]
            iterations = ti.cast(params[11], ti.i32)     # a run-time bound: LLVM would unroll a constant one
            chunk = ti.min(ti.max(tet_count // 32, 32), 256)
            if ti.static(workers == 1):
                chunk = ti.max(tet_count, vertex_count, 1)
            done_at = THREAD_PHASES * PATH_SLOTS         # sync[done_at + phase]: items done
            marks = 2 * THREAD_PHASES * PATH_SLOTS       # sync[marks + s]: the flag after substep s
            tchunks = (tet_count + chunk - 1) // chunk
            vchunks = (vertex_count + chunk - 1) // chunk
            fchunks = vchunks if ground_impedance > 0.0 else 0
            s = 0
            stop = 0
            while s < substeps and stop == 0:
                # (A) forces: the two serial items first, so that they do not end the phase alone.
                k = THREAD_PHASES * s
                total = 2 + fchunks + tchunks
                c = ti.atomic_add(sync[k], 1)
                while c < total:
                    if c == 0:
                        for f in range(cohesive_count):
                            interface.face_force(f, x, cohesive_vertex, cohesive_param, cohesive_history,
                                                 cohesive_force, flag)
                    elif c == 1:
                        for q in range(contact_count):
                            body_contact.vertex_contact_force(q, dt, thickness, cv_vertex, cv_normal, cv_offset,
                                                              cand_face, face, x, v, mass, pinned, vertex_contact,
                                                              vertex_omega, depth_state, slip, contact_force)
                    elif c < 2 + fchunks:
                        for i in range((c - 2) * chunk, ti.min((c - 1) * chunk, vertex_count)):
                            footprint[i] = contact.ground_footprint(i, x, face, face_offset, face_adj)
                    else:
                        first = (c - 2 - fchunks) * chunk
                        for e in range(first, ti.min(first + chunk, tet_count)):
                            tet_corner_forces(e, dt, x, v, tet, Dm_inv, rest_volume, lame, damping, rotation,
                                              iterations, corner_force, criterion, screen, flag, damping_work,
                                              damping_stress, True)
                    ti.atomic_add(sync[done_at + k], 1)
                    c = ti.atomic_add(sync[k], 1)
                wait_for(sync, done_at + k, total)
                # (B) vertices. With impactors, a vertex that touches one keeps its start velocity and forces
                # for (C), which clears them.
                k += 1
                total = 1 + vchunks
                c = ti.atomic_add(sync[k], 1)
                while c < total:
                    if c == 0:
                        sync[marks + s] = flag[0]
                    else:
                        for i in range((c - 1) * chunk, ti.min(c * chunk, vertex_count)):
                            v0 = v[i]
                            vertex_update(i, dt, gravity, ground_height, ground_friction, ground_restitution,
                                          has_ground, ground_impedance, ground_stiffness, x, v, mass, gravity_scale,
                                          pinned, adj_offset, adj_corner, corner_force, contact_force, support, rest,
                                          motion, footprint, cohesive_force, ledger, support_impulse, s,
                                          1 if imp_count == 0 else 0)
                            if imp_count > 0:
                                hit = touches_any(imp, imp_count, x[i]) if mass[i] > 0.0 else 0
                                touched[i] = hit
                                if hit != 0:
                                    start_v[i] = v0
                                else:
                                    contact_force[i] = vec3(0.0)
                                    cohesive_force[i] = vec3(0.0)
                    ti.atomic_add(sync[done_at + k], 1)
                    c = ti.atomic_add(sync[k], 1)
                wait_for(sync, done_at + k, total)
                # (C) impactors: one item, in vertex order (their impulses sum into the impactors).
                if imp_count > 0:
                    k += 1
                    c = ti.atomic_add(sync[k], 1)
                    if c == 0:
                        for i in range(vertex_count):
                            if touched[i] != 0:
                                vertex_impactor_contact(i, dt, start_v[i], contact_force[i], cohesive_force[i], x, v,
                                                        mass, pinned, imp_count, imp, acc, vertex_contact, ledger)
                                contact_force[i] = vec3(0.0)
                                cohesive_force[i] = vec3(0.0)
                        for m in range(imp_count):
                            contact.integrate_impactor(imp, acc, m, dt, gravity, has_ground, ground_height,
                                                       ground_friction, ground_restitution, path, s)
                        ti.atomic_add(sync[done_at + k], 1)
                    wait_for(sync, done_at + k, 1)
                s += 1
                if sync[marks + s - 1] != 0 and (first_step + s) % check_every == 0:
                    stop = 1
            sync[THREAD_SYNC - 1] = -s if stop != 0 else s
    return sync[THREAD_SYNC - 1]


@ti.kernel
def compute_stress_energy(tet_count: ti.i32, x: V3, tet: I4, Dm_inv: M3, rest_volume: F1,
                          lame: L2, rotation: Q4, iterations: ti.i32, stress: M3, energy: F1):
    """Cauchy stress sigma = P F^T / det F [Pa] and elastic energy W psi [J] per tet. A read-out: the
    rotation is converged from the warm start but not stored, so reading never changes the run."""
    for e in range(tet_count):
        F = deformation(e, x, tet, Dm_inv)
        R = quat_to_matrix(extract_rotation(F, rotation[e], iterations, 0.0))
        lam, mu = lame[e][0], lame[e][1]
        eps, sigma = corotated_strain_stress(F, R, lam, mu)
        J = F.determinant()
        cauchy = R @ sigma @ R.transpose()   # inverted tet: the rotated Hooke stress
        if J > 1e-12:
            cauchy = (R @ sigma) @ F.transpose() / J
        stress[e] = cauchy
        energy[e] = rest_volume[e] * (mu * (eps @ eps).trace() + 0.5 * lam * eps.trace() ** 2)


@ti.kernel
def read_rows(n: ti.i32, src: ti.types.ndarray(), dst: ti.types.ndarray(), width: ti.template(),
              serial: ti.template()):
    """The first n rows of src, scalar (width 0) or vector, into the host array dst (n,) or (n, width)
    (arrays.read and read_rows: no full-buffer copy). `serial` on the CPU: a parallel loop's launch
    costs ~0.1 ms more here than the copy of a few thousand rows."""
    ti.loop_config(serialize=serial)
    for i in range(n):
        if ti.static(width == 0):
            dst[i] = src[i]
        else:
            for j in ti.static(range(width)):
                dst[i, j] = src[i][j]


@ti.kernel
def write_rows(rows: ti.types.ndarray(), src: ti.types.ndarray(), dst: ti.types.ndarray(), width: ti.template(),
               serial: ti.template()):
    """Rows of the host array src (n,) or (n, width) into dst[rows[i]] (arrays.upload, upload_rows,
    upload_at); `serial` as in read_rows."""
    ti.loop_config(serialize=serial)
    for i in range(src.shape[0]):
        if ti.static(width == 0):
            dst[rows[i]] = src[i]
        else:
            for j in ti.static(range(width)):
                dst[rows[i]][j] = src[i, j]

