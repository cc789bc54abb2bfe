"""Taichi functions of the corotational tet element and of rigid contact, shared by every kernel.

Notation (SEED.md section 3; Sifakis & Barbic, "FEM simulation of 3D deformable solids", 2012):
    Ds = [x1-x0, x2-x0, x3-x0],  F = Ds Dm^-1,  F = R S (R from an always-proper rotation extraction),
    eps = sym(R^T F) - I,  sigma_local = lambda tr(eps) I + 2 mu eps,  P = R sigma_local,
    corner forces H = -W P Dm^-T (columns for vertices 1..3, vertex 0 gets minus their sum).
P is the exact gradient of the corotated energy psi = mu |F - R|^2 + lambda/2 tr(R^T F - I)^2
(McAdams et al. 2011), so the forces are conservative.
"""
import taichi as ti

from ..fracture import criteria
from ..fracture.criteria import Criterion

vec3 = ti.math.vec3
mat3 = ti.math.mat3

RANKINE = Criterion.RANKINE.value
TRESCA = Criterion.TRESCA.value
VON_MISES = Criterion.VON_MISES.value
SEPARATION_TENSOR = Criterion.SEPARATION_TENSOR.value
SPECTRAL = criteria.SPECTRAL   # the largest principal magnitude (cohesive and crushing screens)
ROTATION_TOLERANCE = 1e-11   # rad; extraction stops when the correction is smaller


@ti.func
def quat_to_matrix(q):
    """Rotation matrix of the unit quaternion q = (w, x, y, z)."""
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
def rotation_stretch(F, q, iterations: ti.i32, accept: float, first_order: float):
    """The rotation of the polar decomposition F = R S, warm-started from the quaternion q: returns
    (q, R, S), R = R(q) and S = R^T F, which the caller's stress reuses.

    Newton's method on skew(R^T F) = 0 with R <- R exp([d]x): with S = R^T F and
    a = axial(skew(S)), the step solves (tr(S) I - S^T) d = 2 a (quadratic convergence, one or two
    iterations per substep when warm-started). Where that matrix is not positive definite (a badly
    inverted tet) it takes the always-convergent step of Mueller et al. (MIG 2016) instead,
    d = 2 a / |tr S|. R is always a proper rotation, so inverted tets are pushed back.
    A correction smaller than `accept` [rad] ends the loop after it is applied: Newton's error after
    it is of the order of its square, so the check iteration that would follow is skipped (0: iterate
    to ROTATION_TOLERANCE). Where a first-order step would leave less than `first_order` [rad], it is
    taken instead of the solve (0: always solve): d = 2 a / (tr S - 1), A's isotropic part (A is
    (tr S - 1) I to first order in the strain E), leaves of the order of |d| (|d| + |E|).
    """
    R = quat_to_matrix(q)
    S = R.transpose() @ F
    for _ in range(iterations):
        a = 0.5 * vec3(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1])
        tr = S.trace()
        if tr > 1.0 and first_order > 0.0:
            d = 2.0 * a / (tr - 1.0)
            E = 0.5 * (S + S.transpose()) - ti.Matrix.identity(float, 3)
            dd = d.norm_sqr()
            if 2.0 * dd * (dd + (E * E).sum()) < first_order * first_order:   # (|d| (|d| + |E|))^2 at most
                # A small correction to a small strain: one step to first order, d = 2 a / (tr S - 1)
                # (A's isotropic part), R <- R (I + [d]x), S <- (I - [d]x) S. What is left is of the order
                # of |d| (|d| + |E|), without the solve or a new R^T F.
                K = mat3([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
                R = R + R @ K
                S = S - K @ S
                q = quat_mul(q, ti.math.vec4(1.0, 0.5 * d[0], 0.5 * d[1], 0.5 * d[2]))
                q = q / q.norm()
                break
        A = tr * ti.Matrix.identity(float, 3) - S.transpose()
        # A^-1 = adj(A) / det(A): the cofactors once, for both.
        adj = mat3(0.0)
        for i in ti.static(range(3)):
            for j in ti.static(range(3)):
                adj[j, i] = A[(i + 1) % 3, (j + 1) % 3] * A[(i + 2) % 3, (j + 2) % 3] \
                    - A[(i + 1) % 3, (j + 2) % 3] * A[(i + 2) % 3, (j + 1) % 3]
        det = A[0, 0] * adj[0, 0] + A[0, 1] * adj[1, 0] + A[0, 2] * adj[2, 0]
        d = vec3(0.0)
        if det > 1e-6 * ti.abs(tr) ** 3 and A[0, 0] > 0 and A[1, 1] > 0 and A[2, 2] > 0:
            d = (2.0 / det) * (adj @ a)
        else:
            d = 2.0 * a / (ti.abs(tr) + 1e-12)
        angle2 = d.norm_sqr()
        if angle2 < ROTATION_TOLERANCE ** 2:
            break
        # R <- R exp([d]x), with the quaternion (1, d / 2) normalised (a rotation by 2 atan(|d| / 2):
        # the same direction, shorter by |d|^3 / 12, which Newton's next step absorbs; no trigonometry).
        # Steps are capped at 1 rad.
        h = 0.5 * d
        if angle2 > 1.0:
            h = h / ti.sqrt(angle2)
        q = quat_mul(q, ti.math.vec4(1.0, h[0], h[1], h[2]))
        q = q / q.norm()
        R = quat_to_matrix(q)
        S = R.transpose() @ F
        if angle2 < accept * accept:
            break
    return q, R, S


@ti.func
def extract_rotation(F, q, iterations: ti.i32, accept: float):
    """The quaternion of rotation_stretch (iterated to ROTATION_TOLERANCE where accept is 0)."""
    qr, _, _ = rotation_stretch(F, q, iterations, accept, 0.0)
    return qr


@ti.func
def deformation(e, x: ti.template(), tet: ti.template(), Dm_inv: ti.template()):
    """F = Ds Dm^-1 of tet e (or its rate, with velocities for x)."""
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
def corotated_strain_stress(F, R, lam, mu):
    """The corotated strain eps = sym(R^T F) - I and the local (unrotated) stress of Hooke's law."""
    return stretch_strain_stress(R.transpose() @ F, lam, mu)


@ti.func
def stretch_strain_stress(S, lam, mu):
    """corotated_strain_stress from S = R^T F."""
    eps = 0.5 * (S + S.transpose()) - ti.Matrix.identity(float, 3)
    return eps, local_stress(eps, lam, mu)


@ti.func
def corner_forces_of(W, P, Dm_inv):
    """Corner forces H = -W P Dm^-T as columns 1..3 (vertex 0 takes minus their sum)."""
    return -W * P @ Dm_inv.transpose()


@ti.func
def von_mises(sigma):
    """Equivalent stress sqrt(3 J2) = sqrt(3/2 dev:dev) [Pa]."""
    dev = sigma - sigma.trace() / 3.0 * ti.Matrix.identity(float, 3)
    return ti.sqrt(1.5 * (dev * dev).sum())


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
    """The element's own equivalent stress: Rankine s1, Tresca s1 - s3, von Mises sqrt(3 J2), SPECTRAL
    max(s1, -s3) (bounds a cohesive face's effective traction and the crushing stress). The nodal
    stress is a weighted mean of its tets', and each criterion is convex, so the node's equivalent
    stress never exceeds the largest of its tets': a tet below its screen cannot make a node fail."""
    eq = 0.0
    if criterion == VON_MISES:
        eq = von_mises(sigma)
    else:
        s1, s3 = principal_extremes(sigma)
        eq = s1
        if criterion == TRESCA:
            eq = s1 - s3
        elif criterion == SPECTRAL:
            eq = ti.max(s1, -s3)
    return eq


@ti.func
def coulomb_friction(vt, inv_mass_t, mu, jn):
    """The tangential impulse [N s] that stops the sliding velocity vt (inverse effective mass
    inv_mass_t along it), at most mu jn (Coulomb); subtract it from the contact impulse."""
    speed = vt.norm()
    P = vec3(0.0)
    if speed > 1e-12:
        P = ti.min(speed / inv_mass_t, mu * jn) * vt / speed
    return P
