"""Backward Euler for the corotational model, linearised once per solve.

Mueller et al. 2002 ("stable real-time deformations"), Baraff & Witkin 1998: one solve of h is

    (M + K_c) dv = h (f + M g) - K_c v,   K_c = sum_e (h^2 + h beta_e) K_e,
    v' = v + dv,   x' = x + h v',

f the corotated elastic forces at x (SEED.md section 3: summing the elements gives the global
stiffness equation) and K_e each tet's linear stiffness over its present shape, frozen for the solve
(gradients Ds^-1, volume W det F: rotation invariant even when strained; a squashed or inverted tet
falls back to the warped R K0 R^T). K_c p is evaluated matrix-free by the tet loop, gathered through
the corner slots in a fixed order, and the system is solved by conjugate gradients with a 3x3
block-Jacobi preconditioner, warm-started from the previous solve's dv, in one serial kernel launch.
Constrained rows are filtered (Baraff & Witkin's modified PCG, as FEMFX's MPCG): pinned vertices take
their prescribed velocity; a vertex on the ground, or reaching it within the solve (speculative), is
held to end the solve on it, released (and the system solved once more) where the ground would have
to pull it, and slides with Coulomb friction bounded by that reaction after the solve. Impactors act
after the solve, as in the explicit step.

A step is split into solves so that no element turns more than `spin_angle` in one: a linearised
solve moves a spinning element along tangents, a ghost stretch of (omega h)^2 / 2. After the step the
rotations are converged at the new positions (the fracture pass reads stress with them).

Contact between bodies and fragments: the explicit step's pair lists, each pair a spring in the matrix
(k = m_eff (CONTACT_OMEGA_H / h)^2: stable because implicit) on the gap, and as stiff a tangential
spring on the step's sliding while the pair sticks; a pair whose tangential impulse would exceed mu
times its normal one slips instead, its kinetic friction impulse in the right-hand side, and the system
is solved again, up to FRICTION_PASSES times (friction in the system, so the bodies take it
elastically). A pair that separates within the step leaves the system; pairs are ranked at the step's
end; a depth the approach does not explain is pushed out at RECOVERY at most. A resting piece sinks
g h^2 / CONTACT_OMEGA_H^2 times its mass over its touching vertices'.

Cohesive crack faces are in the system (interface.face_springs): per face corner a linear spring on
the opening at the solve's frozen normal, the law's unloading secant for a corner that ends the solve
opening, the closing penalty for one that ends it closing (guessed from its velocity; a wrong guess is
switched and the system solved again). That is the law itself below the history and stiffer than it
while the face softens (so steps are split: OPEN_SHARE), never negative, so the system stays positive
definite. (Their force in b alone, a spring stepped explicitly at 1/120 s, flung pieces at 25 m/s and
blew a shaken scene up.)

It is unconditionally stable for the linear model and dissipative: an undamped free vibration loses
energy, contacts are inelastic, and stress waves, which the explicit step resolves, are smeared over a
step. The energy ledger books no damping, contact or moving-support work for implicit steps, and the
cohesive faces' share by their law (spent plus held), not by the solve's forces: backward Euler's own
loss goes to the balance's residual.
"""

import math
import time

import numpy as np
import taichi as ti

from . import arrays as A
from . import body_contact, contact, interface, kernels
from .explicit import EXACT_ITERATIONS, STEP_ITERATIONS, ExplicitStepper
from .kernels import F1, I1, I3, I4, I6, L2, M3, P2, Q4, V3, V4
from .tetmath import corner_forces_of, corotated_strain_stress, deformation, extract_rotation, local_stress, \
    quat_to_matrix

vec3 = ti.math.vec3
mat3 = ti.math.mat3

CONTACT_OMEGA_H = 10.0  # a contact spring's angular frequency x the step (explicit: sqrt(ALPHA) = 0.32)
SPIN_ANGLE = 0.014      # rad: a solve's turn at most by default, (omega h)^2 / 2 = 1e-4 of ghost stretch
MAX_SPLITS = 64         # solves per step at most
MIN_ITERATIONS = 20    # a time budget never caps a solve below this
TOLERANCE = 1e-6       # CG stops at |r| <= TOLERANCE |b| in the preconditioner's norm (relative)
MAX_ITERATIONS = 1000  # CG iterations per solve at most (the solve then goes on from there next step)
GROUND_SLACK = 1e-9    # m: a vertex this close above the ground at a step's start is on it
# A softening face corner's history may grow by at most this x max(delta_max, delta_0) in one solve: the solve
# holds the start's secant, and the face forces' work then exceeds the law's (a notched bar torn under gravity
# at 8.5 explicit substeps a step: 14% over G_f x area unsplit, 3% at 0.05, 2% at 0.03).
OPEN_SHARE = 0.05


# Friction passes per solve: each lets the sticking pairs whose Coulomb bound the last solve exceeded slip,
# and solves again (the load a slipping pair sheds goes to its neighbours, which may slip in turn).
FRICTION_PASSES = 4
# A contact pair that separates by more than this x the contact thickness within a step leaves the system.
RELEASE = 0.002
FRICTION_TOLERANCE = 0.05   # a slipping pair's impulse is renewed (and solved again) when it changes more

@ti.func
def scatter_pair(out: ti.template(), i, f, w, J):
    """J onto vertex i and -J onto its pair's point on triangle f, spread by the weights w."""
    out[i] += J
    for j in ti.static(range(3)):
        out[f[j]] -= w[j] * J


@ti.func
def pair_inverse_mass(i, f, w, mass: ti.template(), pinned: ti.template()):
    """1 / m_i + sum_j w_j^2 / m_j over the pair's free sides (lumped): the inverse of its effective mass."""
    inv = 0.0
    if pinned[i] == 0 and mass[i] > 0.0:
        inv = 1.0 / mass[i]
    for j in ti.static(range(3)):
        if pinned[f[j]] == 0 and mass[f[j]] > 0.0:
            inv += w[j] ** 2 / mass[f[j]]
    return inv


@ti.func
def stiffness_apply(tet_count, vertex_count, dt, p: ti.template(), out: ti.template(), tet: ti.template(),
                    Dm_inv: ti.template(), rest_volume: ti.template(), lame: ti.template(), damping: ti.template(),
                    frozen: ti.template(), corner: ti.template(), adj_offset: ti.template(),
                    adj_corner: ti.template(), mass: ti.template(), with_mass, pairs, cv_vertex: ti.template(),
                    face: ti.template(), pair_face: ti.template(), pair_normal: ti.template(),
                    pair_weight: ti.template(), pair_k: ti.template(), pair_kt: ti.template(), faces,
                    face_vertex: ti.template(), face_spring: ti.template()):
    """out = (with_mass M +) K_c p, K_c = sum_e (dt^2 + dt beta_e) K_e + dt^2 sum_pairs (k n n^T + kt (I - n n^T))
    (on the relative motion d = p_i - sum_j w_j p_j: the normal spring on the gap n . d, a sticking pair's
    tangential one, kt, on the rest) + the cohesive faces' corner springs (face_spring: dt^2 (area / 3) S on
    the opening p(side 1) - p(side 0), interface.face_springs), in a fixed order: each tet's -K_e p into its
    corner slots (the linear Hooke stress of sym(grad p) over the tet's present shape, `frozen`), the CSR
    gather, the pairs in list order, then the faces in list order."""
    for e in range(tet_count):
        G = deformation(e, p, tet, frozen)          # grad p over the present shape (frozen: its gradients)
        lam, mu = lame[e][0], lame[e][1]
        stress = local_stress(0.5 * (G + G.transpose()), lam, mu)
        c = dt * dt + dt * damping[e][0]
        kernels.store_corner_forces(e, corner_forces_of(c * rest_volume[e], stress, frozen[e]), corner)
    for i in range(vertex_count):
        s = vec3(0.0)
        for k in range(adj_offset[i], adj_offset[i + 1]):
            s -= corner[adj_corner[k]]
        if with_mass:
            s += mass[i] * p[i]
        out[i] = s
    for c in range(pairs):
        if pair_face[c] >= 0:
            i, f, n, w = cv_vertex[c], face[pair_face[c]], pair_normal[c], pair_weight[c]
            d = body_contact.pair_relative(p, i, f, w)
            gap = n.dot(d)
            scatter_pair(out, i, f, w, dt * dt * (pair_k[c] * gap * n + pair_kt[c] * (d - gap * n)))
    for c in range(faces):
        ids = face_vertex[c]
        for j in ti.static(range(3)):
            t = face_spring[4 * c + j] @ (p[ids[j + 3]] - p[ids[j]])
            out[ids[j]] -= t
            out[ids[j + 3]] += t


@ti.kernel
def largest_spin(tet_count: ti.i32, x: V3, v: V3, tet: I4, Dm_inv: M3, alive_volume: F1) -> float:
    """The largest spin |omega| [rad/s] of a live tet: the axial vector of skew(grad v), with the spatial
    velocity gradient grad v = F' F^-1 (F' = Dv Dm^-1 alone is [omega] R S: after a quarter turn its skew
    part is gone). A step of h linearised at its start moves a spinning element along tangents: a ghost
    stretch of (|omega| h)^2 / 2."""
    top = 0.0
    for e in range(tet_count):
        if alive_volume[e] > 0.0:
            F = deformation(e, x, tet, Dm_inv)
            if F.determinant() > 1e-6:
                L = deformation(e, v, tet, Dm_inv) @ F.inverse()
                spin = 0.5 * vec3(L[2, 1] - L[1, 2], L[0, 2] - L[2, 0], L[1, 0] - L[0, 1])
                ti.atomic_max(top, spin.norm())
    return top


@ti.kernel
def cohesive_springs(count: ti.i32, dt: float, x: V3, v: V3, vertex: I6, param: V4, history: V4, force: V3,
                     flag: I1, spring: M3):
    """The active faces' corner springs for a solve of dt and their forces at its start into `force` (their
    histories updated, the flag raised where one first breaks), in face order (serial; interface.face_springs)."""
    ti.loop_config(serialize=True)
    for c in range(count):
        interface.face_springs(c, dt, x, v, vertex, param, history, force, flag, spring)


@ti.kernel
def largest_opening(count: ti.i32, h: float, x: V3, v: V3, vertex: I6, param: V4, history: V4) -> float:
    """The largest growth of an active face corner's history over a step of h at its present relative
    velocity, |d + h v_rel| - delta_max (|d| bounds the effective opening, beta = 1), in units of
    OPEN_SHARE x max(delta_max, delta_0), for corners short of delta_c: how many solves the step needs
    for each to hold its start's secant over little of the softening (face_springs)."""
    top = 0.0
    for c in range(count):
        ids = vertex[c]
        p = param[c]
        hist = history[c]
        d0 = p[1] / p[3]
        for j in ti.static(range(3)):
            if hist[j] < p[2]:
                a, b = ids[j], ids[j + 3]
                grow = (x[b] - x[a] + h * (v[b] - v[a])).norm() - hist[j]
                ti.atomic_max(top, grow / (OPEN_SHARE * ti.max(hist[j], d0)))
    return top


@ti.kernel
def update_rotations(tet_count: ti.i32, x: V3, tet: I4, Dm_inv: M3, rotation: Q4, iterations: ti.i32):
    """Each tet's rotation converged at the present positions: after a long step the stored warm start
    lags by the step's turn, and the fracture pass reads stress with it (sym(R^T F) with R a turn of
    theta behind takes about theta^2 / 2 off the strain across the turn)."""
    for e in range(tet_count):
        rotation[e] = extract_rotation(deformation(e, x, tet, Dm_inv), rotation[e], iterations, 0.0)


@ti.func
def filter_row(i, r, pinned: ti.template(), on_ground: ti.template()):
    """The row with its constrained components removed: all three at a pinned vertex, z on the ground."""
    keep = vec3(1.0)
    if pinned[i] != 0:
        keep = vec3(0.0)
    elif on_ground[i] != 0:
        keep = vec3(1.0, 1.0, 0.0)
    return r * keep


@ti.kernel
def contact_pairs(count: ti.i32, dt: float, thickness: float, cv_vertex: I1, cv_normal: V3, cv_offset: I1,
                  cand_face: I1, face: I3, x: V3, v: V3, mass: F1, pinned: I1, vertex_contact: L2, vertex_omega: F1,
                  pair_face: I1, pair_normal: V3, pair_weight: V3, pair_depth: F1, pair_k: F1, pair_mu: F1):
    """Each listed contact vertex's pair for this step: the shallowest listed triangle it is behind, by
    the explicit narrow phase's rules (body_contact.vertex_contact_force) but ranked at the step's end
    (shallowest_triangle's lookahead), with the penetration, the
    normal, the barycentric weights, the friction coefficient and a spring k = m_eff (CONTACT_OMEGA_H /
    h)^2 (at most the softer side's own element frequency), which enters the step's matrix: stable at
    any stiffness, so a resting piece sinks only g h^2 / CONTACT_OMEGA_H^2 times its mass over the
    touching vertices' into the one below. pair_face = -1: no pair."""
    for c in range(count):
        i = cv_vertex[c]
        best, best_d, best_n, best_w = body_contact.shallowest_triangle(c, thickness, cv_vertex, cv_normal, cv_offset,
                                                                        cand_face, face, x, v, dt)
        pair_face[c] = -1
        if best >= 0:
            f = face[best]
            inv = pair_inverse_mass(i, f, best_w, mass, pinned)
            if inv > 0.0:
                omega = ti.min(CONTACT_OMEGA_H / dt, vertex_omega[i], vertex_omega[f[0]])
                pair_face[c] = best
                pair_normal[c] = best_n
                pair_weight[c] = best_w
                # A depth its approach does not explain (crack faces split overlapping, a vertex slid
                # onto a deeper triangle) is pushed out at RECOVERY m/s at most, as the explicit step
                # absorbs it: in full, a step's spring flung a crumbling column's pieces at 16 m/s.
                approach = -best_n.dot(body_contact.pair_relative(v, i, f, best_w))
                pair_depth[c] = ti.min(-best_d, dt * (ti.max(approach, 0.0) + body_contact.RECOVERY))
                pair_k[c] = omega * omega / inv
                pair_mu[c] = ti.sqrt(vertex_contact[i][1] * vertex_contact[f[0]][1])


@ti.kernel
def implicit_step(tet_count: ti.i32, vertex_count: ti.i32, dt: float, gravity: vec3, ground_height: float,
                  ground_friction: float, ground_restitution: float, has_ground: ti.i32, x: V3, v: V3, tet: I4,
                  Dm_inv: M3, rest_volume: F1, lame: L2, damping: L2, rotation: Q4, iterations: ti.i32,
                  mass: F1, gravity_scale: F1, pinned: I1, adj_offset: I1, adj_corner: I1, corner: V3,
                  criterion: I1, screen: F1, flag: I1, support: I1, rest: V3, motion: P2, dv: V3, cg_b: V3, cg_r: V3,
                  cg_z: V3, cg_p: V3, cg_q: V3, block: M3, vblock: M3, frozen: M3, on_ground: I1, tolerance: float,
                  max_iterations: ti.i32, pairs: ti.i32, cv_vertex: I1, face: I3, pair_face: I1,
                  pair_normal: V3, pair_weight: V3, pair_depth: F1, pair_k: F1, pair_mu: F1, pair_kt: F1,
                  pair_p: V3, release_gap: float, faces: ti.i32, face_vertex: I6, face_spring: M3, cohesive_force: V3,
                  stats: F1):
    """One backward-Euler step (module docstring), serial on the CPU so its sums repeat bitwise. The active
    cohesive faces enter with their corner springs and those springs' force at the step's start in
    cohesive_force (cleared here), both from cohesive_springs. stats = (CG iterations, final relative
    residual, solves, vertices released from the ground)."""
    ti.loop_config(serialize=True)
    for _once in range(1):
        # Rotations at the step's start (warm-started), the elastic forces f into the corner slots, the
        # fracture screen on this stress (the previous solve's result), and each corner's diagonal block.
        for e in range(tet_count):
            F = deformation(e, x, tet, Dm_inv)
            qe = extract_rotation(F, rotation[e], iterations, kernels.STEP_ACCEPT)
            rotation[e] = qe
            R = quat_to_matrix(qe)
            # The stiffness of the present shape: gradients Ds^-1 = Dm^-1 F^-1, scaled by sqrt(det F) so that
            # the rest volume W stands for the present one. It is rotation invariant even when strained (a
            # rigidly spinning strained tet has sym(grad v) = 0); the warped stiffness R K0 R^T is not
            # (sym([omega] S) != 0: stepped at 1/120 s, a spinning concrete block's stress grew tenfold
            # every few steps). A squashed or inverted tet (det F < 0.2) falls back to it, Dm^-1 R^T.
            J = F.determinant()
            gradients = Dm_inv[e] @ R.transpose()
            if J > 0.2:
                gradients = ti.sqrt(J) * (Dm_inv[e] @ F.inverse())
            frozen[e] = gradients
            lam, mu = lame[e][0], lame[e][1]
            _, sigma = corotated_strain_stress(F, R, lam, mu)
            kernels.screen_tet(e, sigma, criterion, screen, flag)
            kernels.store_corner_forces(e, corner_forces_of(rest_volume[e], R @ sigma, Dm_inv[e]), corner)
            # Diagonal block of (dt^2 + dt beta) K_e at corner a: W c [mu |g|^2 I + (lam + mu) g g^T].
            c = (dt * dt + dt * damping[e][0]) * rest_volume[e]
            Di = gradients
            g0 = vec3(0.0)
            for a in ti.static((1, 2, 3, 0)):
                g = -g0
                if ti.static(a > 0):
                    g = vec3(Di[a - 1, 0], Di[a - 1, 1], Di[a - 1, 2])
                    g0 += g
                block[4 * e + a] = c * (mu * g.dot(g) * ti.Matrix.identity(float, 3) + (lam + mu) * g.outer_product(g))
        # Right-hand side dt (f + M g) (the K_c v term below), constraints, the preconditioner's blocks.
        for i in range(vertex_count):
            f = vec3(0.0)
            D = mass[i] * ti.Matrix.identity(float, 3)
            for k in range(adj_offset[i], adj_offset[i + 1]):
                f += corner[adj_corner[k]]
                D += block[adj_corner[k]]
            cg_b[i] = dt * (f + cohesive_force[i] + mass[i] * gravity_scale[i] * gravity)
            on_ground[i] = 0
            # On the ground, or reaching it within the step at its present velocity (a speculative contact:
            # projecting a vertex that landed 1 cm deep, after the solve, compressed its tets by 10%).
            if has_ground != 0 and pinned[i] == 0 and mass[i] > 0.0 and \
                    x[i][2] + dt * ti.min(v[i][2], 0.0) <= ground_height + GROUND_SLACK:
                on_ground[i] = 1
            vblock[i] = D
        # The contact springs: their force at the step's start into b, their stiffness into the blocks.
        for c in range(pairs):
            if pair_face[c] >= 0:
                i, f, n, w = cv_vertex[c], face[pair_face[c]], pair_normal[c], pair_weight[c]
                push = dt * pair_k[c] * pair_depth[c] * n
                # Every pair sticks at first: a tangential spring as stiff as the normal one on the step's
                # sliding; the friction pass below lets the pairs whose Coulomb bound it exceeds slip.
                pair_kt[c] = pair_k[c]
                pair_p[c] = vec3(0.0)
                nn = dt * dt * pair_k[c] * ti.Matrix.identity(float, 3)
                scatter_pair(cg_b, i, f, w, push)
                vblock[i] += nn
                for j in ti.static(range(3)):
                    vblock[f[j]] += w[j] * w[j] * nn
        for c in range(faces):
            ids = face_vertex[c]
            for j in ti.static(range(3)):
                vblock[ids[j]] += face_spring[4 * c + j]
                vblock[ids[j + 3]] += face_spring[4 * c + j]
        for i in range(vertex_count):
            D = vblock[i]
            vblock[i] = mat3(0.0)
            if mass[i] > 0.0:
                vblock[i] = D.inverse()
        stiffness_apply(tet_count, vertex_count, dt, v, cg_q, tet, Dm_inv, rest_volume, lame, damping, frozen, corner,
                        adj_offset, adj_corner, mass, False, pairs, cv_vertex, face, pair_face,
                        pair_normal, pair_weight, pair_k, pair_kt, faces, face_vertex, face_spring)
        for i in range(vertex_count):
            cg_b[i] -= cg_q[i]
            # The constrained values: a pinned vertex's prescribed velocity, zero normal velocity on the ground.
            if pinned[i] != 0:
                target = vec3(0.0)
                if support[i] >= 0:
                    target = (rest[i] + motion[0, support[i]] - x[i]) / dt
                dv[i] = target - v[i]
            elif on_ground[i] != 0:
                held = dv[i]      # the normal velocity that ends the step on the ground (0 when on it)
                held[2] = ti.min((ground_height - x[i][2]) / dt, 0.0) - v[i][2]
                dv[i] = held
            if mass[i] <= 0.0:
                dv[i] = vec3(0.0)
        total = 0
        residual = 0.0
        solves = 0
        released = 0
        again = 1
        friction = 0
        while again != 0 and solves < 2 + FRICTION_PASSES:
            again = 0
            solves += 1
            # Preconditioned CG on the free rows, from the warm start dv.
            stiffness_apply(tet_count, vertex_count, dt, dv, cg_q, tet, Dm_inv, rest_volume, lame, damping, frozen,
                            corner, adj_offset, adj_corner, mass, True, pairs, cv_vertex, face,
                            pair_face, pair_normal, pair_weight, pair_k, pair_kt, faces, face_vertex, face_spring)
            rz = 0.0
            bnorm = 0.0
            for i in range(vertex_count):
                cg_r[i] = filter_row(i, cg_b[i] - cg_q[i], pinned, on_ground)
                cg_z[i] = filter_row(i, vblock[i] @ cg_r[i], pinned, on_ground)
                cg_p[i] = cg_z[i]
                rz += cg_r[i].dot(cg_z[i])
                bb = filter_row(i, cg_b[i], pinned, on_ground)
                bnorm += bb.dot(vblock[i] @ bb)
            goal = tolerance * tolerance * ti.max(bnorm, 1e-300)
            it = 0
            while it < max_iterations and rz > goal:
                stiffness_apply(tet_count, vertex_count, dt, cg_p, cg_q, tet, Dm_inv, rest_volume, lame, damping, frozen,
                                corner, adj_offset, adj_corner, mass, True, pairs, cv_vertex, face,
                                pair_face, pair_normal, pair_weight, pair_k, pair_kt, faces, face_vertex, face_spring)
                pq = 0.0
                for i in range(vertex_count):
                    cg_q[i] = filter_row(i, cg_q[i], pinned, on_ground)
                    pq += cg_p[i].dot(cg_q[i])
                alpha = rz / ti.max(pq, 1e-300)
                rz_new = 0.0
                for i in range(vertex_count):
                    dv[i] += alpha * cg_p[i]
                    cg_r[i] -= alpha * cg_q[i]
                    cg_z[i] = filter_row(i, vblock[i] @ cg_r[i], pinned, on_ground)
                    rz_new += cg_r[i].dot(cg_z[i])
                beta = rz_new / ti.max(rz, 1e-300)
                rz = rz_new
                for i in range(vertex_count):
                    cg_p[i] = cg_z[i] + beta * cg_p[i]
                it += 1
            total += it
            residual = ti.sqrt(rz / ti.max(bnorm, 1e-300))
            # The ground's reaction, (A dv - cg_b)_z: a vertex it would have to pull is released.
            if solves == 1 and has_ground != 0:
                stiffness_apply(tet_count, vertex_count, dt, dv, cg_q, tet, Dm_inv, rest_volume, lame, damping, frozen,
                                corner, adj_offset, adj_corner, mass, True, pairs, cv_vertex, face,
                                pair_face, pair_normal, pair_weight, pair_k, pair_kt, faces, face_vertex, face_spring)
                for i in range(vertex_count):
                    if on_ground[i] != 0 and cg_q[i][2] - cg_b[i][2] < 0.0:
                        on_ground[i] = 0
                        released += 1
                        again = 1
            # A cohesive face corner that ends the solve in the other regime than its springs assumed (a corner
            # that closes gets the closing penalty, one that opens its secant) is switched and the system
            # solved again: an opening corner that closed within an 8 ms step went deep under its secant alone,
            # and the penalty then threw it out (pillar_quake: 0.45 mm deep and 507 J held, against 21 um, 2.2 J).
            if solves < 2 + FRICTION_PASSES - 1:
                for c in range(faces):
                    ids = face_vertex[c]
                    meta = face_spring[4 * c + 3]
                    n = interface.face_normal(ids, x)
                    for j in ti.static(range(3)):
                        a, b = ids[j], ids[j + 3]
                        d0 = x[b] - x[a]
                        rel = v[b] - v[a]
                        closing = 0
                        if (d0 + dt * (rel + dv[b] - dv[a])).dot(n) < 0.0:
                            closing = 1
                        dk = meta[j, 1] - meta[j, 0]
                        if closing == 0:
                            dk = -dk
                        # A corner whose two regimes are alike (torn past delta_c and beyond the penalty's
                        # reach: both nothing) needs no new solve.
                        if closing != int(meta[j, 2]) and dk != 0.0:
                            dS = dk * n.outer_product(n)
                            face_spring[4 * c + j] += dS
                            # Its share of b, dt f + the -K_c v term: dS (v_rel + d / dt).
                            push = dS @ (rel + d0 / dt)
                            cg_b[a] += push
                            cg_b[b] -= push
                            meta[j, 2] = closing
                            again = 1
                    face_spring[4 * c + 3] = meta
            # Coulomb friction at the contact pairs: a sticking pair's tangential spring took the impulse
            # dt^2 kt |v_t| (v_t the solved relative sliding); where that exceeds mu times the solved normal
            # impulse dt k (depth - dt v_n), the pair slips instead: no tangential spring, the kinetic
            # friction impulse against v_t into b, and the system is solved again (at most FRICTION_PASSES
            # times). (Friction applied to single vertices after the solve kicked a shaken column's top
            # vertices 0.2 mm off their neighbours in one 1/120 s step: 42 MPa under its cap.)
            if again == 0 and friction < FRICTION_PASSES and pairs > 0:
                friction += 1
                for c in range(pairs):
                    if pair_face[c] >= 0:
                        i, f, n, w = cv_vertex[c], face[pair_face[c]], pair_normal[c], pair_weight[c]
                        rv = body_contact.pair_relative(v, i, f, w)      # at the step's start (the -K_c v term)
                        rel = rv + body_contact.pair_relative(dv, i, f, w)    # solved
                        vn = rel.dot(n)
                        vt = rel - vn * n
                        if dt * vn - pair_depth[c] > release_gap:
                            # The pair separates within the step by more than release_gap, so its spring
                            # pulls: it leaves the system, its share of b with it (a bilateral spring held a
                            # block sliding off a vertex by its rear face and stopped it; releasing every
                            # pair that pulls at all let resting pieces chatter down into each other).
                            rn = rv.dot(n)
                            scatter_pair(cg_b, i, f, w, dt * dt * (pair_k[c] * rn * n + pair_kt[c] * (rv - rn * n))
                                         - dt * pair_k[c] * pair_depth[c] * n + pair_p[c])
                            pair_face[c] = -1
                            again = 1
                            continue
                        # The normal impulse this solve delivered, dt k (depth - dt v_n).
                        jn = dt * pair_k[c] * ti.max(pair_depth[c] - dt * vn, 0.0)
                        jt = dt * dt * pair_kt[c] * vt.norm()
                        if pair_kt[c] > 0.0 and jt > pair_mu[c] * jn:
                            # Its tangential spring leaves the matrix and b (the -K_c v term's share).
                            scatter_pair(cg_b, i, f, w, dt * dt * pair_kt[c] * (rv - rv.dot(n) * n))
                            pair_kt[c] = 0.0
                            again = 1
                        if pair_kt[c] == 0.0:
                            # Slipping: the kinetic impulse mu jn against the sliding, at most what stops the
                            # sliding the pair would have without it (|v_t| + |P| inv, lumped, with P the one
                            # in b now, or the spring's jt when it just let go): friction never reverses it.
                            # Each pass renews it from that solve's jn (a sticking pass's pull on a sliding
                            # piece's base tipped it into the spring and tripled jn).
                            P = vec3(0.0)
                            if vt.norm() > 0.0:
                                inv = pair_inverse_mass(i, f, w, mass, pinned)
                                held = ti.max(pair_p[c].norm(), jt)
                                P = ti.min(pair_mu[c] * jn, vt.norm() / ti.max(inv, 1e-300) + held) * vt.normalized()
                            change = P - pair_p[c]
                            if change.norm() > FRICTION_TOLERANCE * (P.norm() + pair_p[c].norm()) + 1e-300:
                                again = 1
                                scatter_pair(cg_b, i, f, w, -change)
                                pair_p[c] = P
        # The ground's reaction needs q = A dv of the solved dv: the release check left it there after a single
        # solve; after the second, q is CG's last A p.
        if has_ground != 0 and solves > 1:
            stiffness_apply(tet_count, vertex_count, dt, dv, cg_q, tet, Dm_inv, rest_volume, lame, damping, frozen,
                            corner, adj_offset, adj_corner, mass, True, pairs, cv_vertex, face,
                            pair_face, pair_normal, pair_weight, pair_k, pair_kt, faces, face_vertex, face_spring)
        # The update, the ground's reaction impulse as friction, new contacts projected.
        for i in range(vertex_count):
            if mass[i] > 0.0:
                vi = v[i] + dv[i]
                xi = x[i] + dt * vi
                if pinned[i] == 0 and has_ground != 0:
                    if on_ground[i] != 0:
                        # The normal impulse J = (A dv - b)_z held the vertex: friction up to mu J.
                        vi = contact.slide_on_ground(vi, ground_friction, ti.max(cg_q[i][2] - cg_b[i][2], 0.0) / mass[i])
                        xi = x[i] + dt * vi
                        xi[2] = ti.max(xi[2], ground_height)
                    else:
                        xi, vi = contact.ground_response(xi, vi, 0.0, ground_height, ground_friction,
                                                         ground_restitution)
                v[i] = vi
                x[i] = xi
            cohesive_force[i] = vec3(0.0)
        stats[0] = total
        stats[1] = residual
        stats[2] = solves
        stats[3] = released


class ImplicitStepper(ExplicitStepper):
    """The explicit stepper's arrays and read-outs, stepped by backward Euler (module docstring). One
    step of state.dt per substep; impactors act after each solve, as in the explicit step."""

    def __init__(self, *args, tolerance: float = TOLERANCE, max_iterations: int = MAX_ITERATIONS, **kwargs):
        super().__init__(*args, **kwargs)
        cap, E = self.model.vertex_capacity, self.model.tet_count
        self.tolerance, self.max_iterations = float(tolerance), int(max_iterations)
        self.dv = A.new(A.vec3, cap, fill=0.0)          # (C,) [m/s] the last step's velocity change: warm start
        self.work = [A.new(A.vec3, cap, fill=0.0) for _ in range(5)]   # b, r, z, p, q of CG
        self.block = A.new(A.mat3, 4 * E, fill=0.0)     # (4E,) each corner's diagonal block of K_c
        self.vblock = A.new(A.mat3, cap, fill=0.0)      # (C,) the preconditioner: inverse diagonal blocks
        self.frozen = A.new(A.mat3, E, fill=0.0)        # (E,) shape gradients of the step's stiffness
        self.on_ground = A.new(A.ti.i32, cap, fill=0)
        self.stats = A.new(None, 4, fill=0.0)
        self.face_spring = A.new(A.mat3, 4 * max(1, len(self.cohesive.tet0)), fill=0.0)  # (4K,) face_springs
        self._grow_pairs(64)
        self.last = {"iterations": 0, "residual": 0.0, "solves": 0, "released": 0}
        self.iterations_total, self.solves_total, self.implicit_steps = 0, 0, 0
        # A wall-time budget per step [s] (None: none): the iteration cap follows from the measured cost
        # of an iteration (the next steps, warm-started from this one's dv, go on converging).
        self.budget = None
        self._iteration_cost = None
        self.spin_angle = SPIN_ANGLE    # rad an element may turn in one solve (Simulation sets it per scene)
        self.splits_total = 0           # solves over all steps
        self._contact_time = -math.inf  # [s] until when the contact pair lists hold
        self.implicit = True       # False: ExplicitStepper's step (a hybrid run's explicit phase)
        self.cohesive_taken = 0.0  # [J] the active faces' spent + stored energy gained over implicit steps

    def _cohesive_account(self, state) -> float:
        """What the active faces have spent and hold now by their law [J] (CohesiveFaces.dissipated + stored)."""
        co = self.cohesive
        return co.dissipated() + co.stored(state.positions(self.topology.vertex_count))

    def spent(self) -> dict:
        """ExplicitStepper.spent, the cohesive forces' share of implicit steps booked by the faces' law:
        the forces of the linearised solve are not the law's (a corner predicted to close is pulled shut
        from where it starts, a softening one holds its start's secant), and their work read as the law's
        booked -115 J of fracture in pillar_quake."""
        out = super().spent()
        out["cohesive"] += self.cohesive_taken
        return out

    def reset_ledger(self) -> None:
        super().reset_ledger()
        self.cohesive_taken = 0.0

    def largest_spin(self, state) -> float:
        """The largest spin of a live tet [rad/s] (largest_spin)."""
        return largest_spin(self.tets.tet_count, state.x, state.v, self.topology.tet, self.tets.Dm_inv,
                                 self.topology.tet_rest_volume)

    def _grow_pairs(self, n: int) -> None:
        """Room for n contact pairs: face (-1: none), normal, weights, depth [m], spring [N/m], friction."""
        self.pair_face = A.new(A.ti.i32, n, fill=-1)
        self.pair_normal, self.pair_weight = A.new(A.vec3, n, fill=0.0), A.new(A.vec3, n, fill=0.0)
        self.pair_depth, self.pair_k, self.pair_mu, self.pair_kt = (A.new(None, n, fill=0.0) for _ in range(4))
        self.pair_p = A.new(A.vec3, n, fill=0.0)      # a slipping pair's kinetic friction impulse in b [N s]

    def splits(self, state, h: float | None = None) -> int:
        """Solves a step of h (default state.dt) takes: enough that no element turns more than
        `spin_angle` in one (largest_spin), and no softening cohesive face corner opens by more than
        OPEN_SHARE of its history in one (largest_opening)."""
        h = state.dt if h is None else h
        k = self.largest_spin(state) * h / self.spin_angle
        co = self.cohesive
        if co.count:
            k = max(k, largest_opening(co.count, h, state.x, state.v, co.vertex, co.param, co.history))
        return int(min(MAX_SPLITS, max(1, math.ceil(k - 1e-9))))

    def step(self, state, substeps: int) -> tuple[int, bool]:
        """Up to `substeps` implicit steps of state.dt, each split into `splits` solves of state.dt / k
        (a spinning element, stepped along tangents, would stretch by (omega h)^2 / 2); stops after a
        step whose stress raised the fracture screen's flag (checked after every step: a step is long)."""
        if not self.implicit:
            return ExplicitStepper.step(self, state, substeps)
        co = self.cohesive
        held = self._cohesive_account(state) if co.count else 0.0     # no pass runs between these steps
        for s in range(substeps):
            k = self.splits(state)
            h = state.dt / k
            for j in range(k):
                self._solve(state, state.time + j * h, h)
            update_rotations(self.tets.tet_count, state.x, self.topology.tet, self.tets.Dm_inv, state.rotation,
                             EXACT_ITERATIONS)
            if co.count:
                # The faces' histories at the step's end (a face broken in it raises the flag now), and what
                # they took by their law's account.
                kernels.compute_cohesive_forces(self.serial_sums, co.count, state.x, co.vertex, co.param,
                                                co.history, self.cohesive_force, self.screen.flag)
                self.cohesive_force.fill(0.0)
                now = self._cohesive_account(state)
                self.cohesive_taken += now - held
                held = now
            self.splits_total += k
            self.implicit_steps += 1
            state.step += 1
            if self.screen.active and self.screen.raised():
                return s + 1, True
        return substeps, False

    def _solve(self, state, t0: float, h: float) -> None:
        """One backward-Euler solve of h from time t0: paths, contact pairs, the step,
        impactors."""
        m, t, im, sc = self.tets, self.topology, self.impactors, self.screen
        gh, gf, gr, has, _, _ = self.ground
        b, r, z, p, q = self.work
        c = self.contact
        self.impactors.prepare_path(t0, h, 1)
        self.supports.prepare(t0, h, 1)
        if c.active and (c.stale or t0 >= self._contact_time):
            # The pair lists hold while no two points can close the margin (BodyContact.refresh).
            n = t.vertex_count
            bound = float(np.linalg.norm(self.model.gravity)) * h + self.impactors.max_speed()
            self._contact_time = t0 + c.refresh(state.positions(n), state.velocities(n), bound)
            self._contact_until = -1        # the explicit step's own window starts over
        pairs = c.count if c.active else 0
        if pairs:
            if self.pair_face.shape[0] < pairs:
                self._grow_pairs(2 * pairs)
            contact_pairs(pairs, h, c.thickness, c.cv_vertex, c.cv_normal, c.cv_offset, c.cand_face, t.face,
                          state.x, state.v, t.vertex_mass, t.vertex_pinned, t.vertex_contact, t.vertex_omega, self.pair_face,
                          self.pair_normal, self.pair_weight, self.pair_depth, self.pair_k, self.pair_mu)
        co = self.cohesive
        faces = co.count
        if faces:
            cohesive_springs(faces, h, state.x, state.v, co.vertex, co.param, co.history, self.cohesive_force,
                             sc.flag, self.face_spring)
        cap = self.max_iterations
        if self.budget is not None and self._iteration_cost:
            cap = int(min(cap, max(MIN_ITERATIONS, self.budget / self._iteration_cost)))
        start = time.perf_counter()
        implicit_step(m.tet_count, t.vertex_count, h, self.gravity, gh, gf, gr, has, state.x, state.v,
                      t.tet, m.Dm_inv, t.tet_rest_volume, m.lame, m.damping, state.rotation, STEP_ITERATIONS,
                      t.vertex_mass, t.vertex_gravity, t.vertex_pinned, t.adj_offset, t.adj_corner,
                      self.corner_force, m.criterion, sc.threshold, sc.flag, t.vertex_support, t.vertex_rest,
                      self.supports.path, self.dv, b, r, z, p, q, self.block, self.vblock, self.frozen,
                      self.on_ground, self.tolerance, cap, pairs, c.cv_vertex, t.face, self.pair_face,
                      self.pair_normal, self.pair_weight, self.pair_depth, self.pair_k, self.pair_mu, self.pair_kt,
                      self.pair_p, RELEASE * c.thickness, faces, co.vertex, self.face_spring, self.cohesive_force,
                      self.stats)
        if im.count:
            kernels.collide_vertices_impactors(self.serial_sums, t.vertex_count, h, state.x, state.v, t.vertex_mass,
                                               t.vertex_pinned, im.count, im.table, im.impulse,
                                               t.vertex_contact, self.touched, self.ledger, state.v,
                                               self.cohesive_force, c.contact_force)
            kernels.integrate_impactors(im.count, h, self.gravity, has, gh, gf, gr, im.table, im.impulse,
                                        im.path, 0)
        stats = self.stats.to_numpy()
        if stats[0] > 0:
            cost = (time.perf_counter() - start) / stats[0]
            self._iteration_cost = cost if self._iteration_cost is None else 0.7 * self._iteration_cost + 0.3 * cost
        self.last = {"iterations": int(stats[0]), "residual": float(stats[1]), "solves": int(stats[2]),
                     "released": int(stats[3])}
        if not math.isfinite(self.last["residual"]):
            from ..errors import SimulationUnstable

            raise SimulationUnstable(f"the implicit step diverged at t={t0:.6g} s (h={h:.3g} s): its solve "
                                     "returned a non-finite residual")
        self.iterations_total += self.last["iterations"]
        self.solves_total += self.last["solves"]
