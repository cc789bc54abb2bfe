"""Fracture detection kernels: per-tet corotated stress, nodal stress and the four criteria.

Per tet (SEED.md section 4): the corotated Cauchy stress sigma_w = R sigma_local R^T, and for the
separation tensor the tensile and compressive parts of the element's nodal forces, from the
eigen-split sigma_local = sigma+ + sigma- (O'Brien & Hodgins 1999, section 4).
Per node: the volume-weighted mean stress of the incident tets, its principal values and
directions (a symmetric 3x3 eigen solver), an equivalent stress per criterion, and the severity
equivalent / strength with the crack normal.
"""
import taichi as ti

from ..fem.kernels import F1, I1, I4, L2, M3, Q4, V3
from ..fem.tetmath import (SEPARATION_TENSOR, TRESCA, VON_MISES, corner_forces_of, corotated_strain_stress,
                           deformation, quat_to_matrix, tet_equivalent_stress, von_mises)

vec3 = ti.math.vec3
mat3 = ti.math.mat3


@ti.func
def outer_over_norm(a):
    """m(a) = a a^T / |a| (O'Brien & Hodgins 1999, eq. 14); zero for a = 0."""
    n = a.norm()
    m = mat3(0.0)
    if n > 0.0:
        m = a.outer_product(a) / n
    return m


@ti.func
def sorted_eigen(A):
    """Eigenvalues in decreasing order (s1 >= s2 >= s3) and the unit eigenvector of s1."""
    ev, vec = ti.sym_eig(A)
    i1 = 0
    if ev[1] > ev[i1]:
        i1 = 1
    if ev[2] > ev[i1]:
        i1 = 2
    i3 = 0
    if ev[1] < ev[i3]:
        i3 = 1
    if ev[2] < ev[i3]:
        i3 = 2
    s1, s3 = ev[i1], ev[i3]
    s2 = ev.sum() - s1 - s3
    n = vec3(vec[0, i1], vec[1, i1], vec[2, i1])
    return vec3(s1, s2, s3), n.normalized()


@ti.kernel
def principal_stresses(count: ti.i32, sigma: M3, values: V3, direction: V3):
    """Principal values (decreasing) and the direction of the largest, for `count` symmetric tensors."""
    for i in range(count):
        s, n = sorted_eigen(sigma[i])
        values[i] = s
        direction[i] = n


@ti.func
def tet_fracture_stress(e, separation, x: ti.template(), tet: ti.template(), Dm_inv: ti.template(),
                        rest_volume: ti.template(), lame: ti.template(), rotation: ti.template(),
                        tet_sigma: ti.template(), tet_bound: ti.template(), tet_criterion: ti.template(),
                        screen: ti.template(), corner_plus: ti.template(), corner_minus: ti.template()):
    """Corotated stress and the element's equivalent stress per tet. Tets that reached their screen get
    it raised to 5% above: they raise the flag again only once their stress has grown by that much."""
    F = deformation(e, x, tet, Dm_inv)
    R = quat_to_matrix(rotation[e])
    _, sigma = corotated_strain_stress(F, R, lame[e][0], lame[e][1])
    tet_sigma[e] = R @ sigma @ R.transpose()
    bound = tet_equivalent_stress(sigma, tet_criterion[e])
    tet_bound[e] = bound
    if bound >= screen[e] and screen[e] > -1e300:
        screen[e] = 1.05 * bound
    if separation != 0:
        ev, vec = ti.sym_eig(sigma)
        plus = mat3(0.0)
        for k in ti.static(range(3)):
            if ev[k] > 0.0:
                q = vec3(vec[0, k], vec[1, k], vec[2, k])
                plus += ev[k] * q.outer_product(q)
        Hp = corner_forces_of(rest_volume[e], R @ plus, Dm_inv[e])
        H = corner_forces_of(rest_volume[e], R @ sigma, Dm_inv[e])
        fp0 = vec3(0.0)
        fm0 = vec3(0.0)
        for j in ti.static(range(3)):
            fp = vec3(Hp[0, j], Hp[1, j], Hp[2, j])
            fm = vec3(H[0, j], H[1, j], H[2, j]) - fp
            corner_plus[4 * e + j + 1] = fp
            corner_minus[4 * e + j + 1] = fm
            fp0 -= fp
            fm0 -= fm
        corner_plus[4 * e] = fp0
        corner_minus[4 * e] = fm0


@ti.kernel
def detect_fractures(serial: ti.template(), tet_count: ti.i32, vertex_count: ti.i32, separation: ti.i32,
                     x: V3, tet: I4, Dm_inv: M3, rest_volume: F1, lame: L2, rotation: Q4, tet_sigma: M3,
                     tet_bound: F1, tet_criterion: I1, screen: F1, corner_plus: V3, corner_minus: V3, adj_offset: I1,
                     adj_corner: I1, criterion: I1, strength: F1, floor: F1, node_sigma: M3, severity: F1,
                     normal: V3, flag: I1) -> ti.i32:
    """Severity (equivalent stress / strength) and crack normal of every vertex; returns how many
    vertices fail: severity >= 1 and above their `floor` (set for nodes that failed but could not
    split). Lowers the screen flag."""
    ti.loop_config(serialize=serial)
    for e in range(tet_count):
        tet_fracture_stress(e, separation, x, tet, Dm_inv, rest_volume, lame, rotation, tet_sigma, tet_bound,
                            tet_criterion, screen, corner_plus, corner_minus)
    failing = 0
    flag[0] = 0
    ti.loop_config(serialize=serial)
    for i in range(vertex_count):
        sev = 0.0
        n = vec3(0.0, 0.0, 1.0)
        if adj_offset[i + 1] > adj_offset[i] and strength[i] < 1e300:
            sigma = mat3(0.0)
            weight = 0.0
            fp = vec3(0.0)
            fm = vec3(0.0)
            Mp = mat3(0.0)
            Mm = mat3(0.0)
            for k in range(adj_offset[i], adj_offset[i + 1]):
                c = adj_corner[k]
                e = c // 4
                sigma += rest_volume[e] * tet_sigma[e]
                weight += rest_volume[e]
                if criterion[i] == SEPARATION_TENSOR:
                    fp += corner_plus[c]
                    fm += corner_minus[c]
                    Mp += outer_over_norm(corner_plus[c])
                    Mm += outer_over_norm(corner_minus[c])
            sigma /= weight
            node_sigma[i] = sigma
            s, n1 = sorted_eigen(sigma)
            eq = s[0]
            n = n1
            if criterion[i] == TRESCA:
                eq = s[0] - s[2]
            elif criterion[i] == VON_MISES:
                eq = von_mises(sigma)
            elif criterion[i] == SEPARATION_TENSOR:
                # Separation tensor (O'Brien & Hodgins 1999, eq. 15), over the effective area.
                zeta = 0.5 * (-outer_over_norm(fp) + Mp + outer_over_norm(fm) - Mm)
                z, nz = sorted_eigen(zeta)
                eq = z[0] / (0.25 * weight) ** (2.0 / 3.0)
                n = nz
            sev = eq / strength[i]
        severity[i] = sev
        normal[i] = n
        if sev >= 1.0 and sev > floor[i]:
            failing += 1
    return failing
