"""The cohesive law of an activated crack face, as the step evaluates it (Taichi functions).

Linear cohesive law (Camacho & Ortiz 1996; Ortiz & Pandolfi 1999, eqs. 29-33): per face corner, the
opening d = x(side 1) - x(side 0) is split along the face's current normal n into d_n = d.n and
d_s = d - d_n n, and reduced to the effective opening delta = sqrt(<d_n>^2 + beta^2 |d_s|^2). The
envelope rises with the stiffness k (about E / h) to the peak sigma_c at delta_0 = sigma_c / k, then
falls linearly to 0 at delta_c = 2 G_f / sigma_c: its area is G_f. Below the history delta_max the face
unloads to the origin on the secant T(delta_max) / delta_max. The traction vector is
T / delta (beta^2 d_s + <d_n> n), and a closing face (d_n < 0) gets the penalty of the potential
k <-d_n>^2 w / 2, faded out by w = (1 - |d|^2 / r^2)^2 towards r, a tenth of the face's size (REACH).
Each corner carries a third of the face's rest area.

Why the rising branch: the purely extrinsic law (T = sigma_c at delta = 0) has the tangent stiffness
T / delta in the direction of the traction, unbounded near delta = 0, and a face held at a small
opening (slow loading, shear under compression) then pumps energy into the explicit step. Bounding
every secant by k keeps the step stable at the mesh's own dt; it costs the continuity of the traction at
activation, sigma_c^2 / (2 k) per unit area of recoverable energy (1% of G_f for concrete at h = 1 cm).
"""
import taichi as ti

vec3 = ti.math.vec3

BETA = 1.0              # shear-to-normal weight of the effective opening (Ortiz & Pandolfi: beta ~ 1)
BETA2 = BETA * BETA
REACH = 0.1             # the closing penalty acts on corners opened less than this x sqrt(2 x face area)


@ti.func
def face_normal(ids, x: ti.template()):
    """The unit normal of an active face with corner vertices ids (side 0, side 1): through the corners'
    midpoints, side 0 towards side 1."""
    m0 = 0.5 * (x[ids[0]] + x[ids[3]])
    m1 = 0.5 * (x[ids[1]] + x[ids[4]])
    m2 = 0.5 * (x[ids[2]] + x[ids[5]])
    n = (m1 - m0).cross(m2 - m0)
    return n / ti.max(n.norm(), 1e-300)


@ti.func
def corner_law(d, n, dmax, sigma_c, delta_c, k):
    """A corner's opening d split along the face's normal n, its history dmax raised to its effective
    opening delta = sqrt(<d_n>^2 + beta^2 |d_s|^2), and the envelope's secant at that history (k on the
    rising branch, T(dmax) / dmax past it; both <= k): (d_n, d_s, history, secant)."""
    dn = d.dot(n)
    ds = d - dn * n
    dnp = ti.max(dn, 0.0)
    dmax = ti.max(dmax, ti.sqrt(dnp * dnp + BETA2 * ds.dot(ds)))
    d0 = sigma_c / k
    secant = k
    if dmax > d0:
        secant = sigma_c * ti.max((delta_c - dmax) / (delta_c - d0), 0.0) / dmax
    return dn, ds, dmax, secant


@ti.func
def face_force(c, x: ti.template(), vertex: ti.template(), param: ti.template(), history: ti.template(),
               force: ti.template(), flag: ti.template()):
    """Cohesive and closing forces of active face c into `force` (both sides), its history updated.
    vertex[c]: (side 0 corners, side 1 corners); param[c] = (area / 3 [m^2], peak sigma_c [Pa],
    delta_c [m], k [Pa/m]); history[c] = (delta_max per corner [m], broken mark). Raises `flag` when the face
    first passes delta_c at all three corners (a fracture pass then separates the fragments)."""
    ids = vertex[c]
    p = param[c]
    h = history[c]
    area, sigma_c, delta_c, k = p[0], p[1], p[2], p[3]
    n = face_normal(ids, x)
    # The closing penalty acts within REACH x the face's size: a corner torn far open (its face still
    # held by the others) has no meaningful normal, and k d_n there would be an enormous force.
    reach2 = REACH * REACH * 6.0 * area
    broken = 1
    for j in ti.static(range(3)):
        a, b = ids[j], ids[j + 3]
        d = x[b] - x[a]
        dn, ds, dmax, secant = corner_law(d, n, h[j], sigma_c, delta_c, k)
        h[j] = dmax
        t = secant * (BETA2 * ds + ti.max(dn, 0.0) * n)
        if dn < 0.0 and d.dot(d) < reach2:
            # The penalty's potential k d_n^2 w / 2 fades out with w = (1 - |d|^2 / reach^2)^2, so a corner
            # that closed while torn beyond the reach and comes back is not struck at once by k d_n (a
            # dropped beam took 6.6 kJ in one substep so); -dU/dd also pushes such a corner back out.
            s2 = d.dot(d) / reach2
            t += k * dn * (1.0 - s2) * (1.0 - s2) * n - 2.0 * k * dn * dn * (1.0 - s2) / reach2 * d
        if dmax < delta_c:
            broken = 0
        f = area * t
        force[a] += f
        force[b] -= f
    if broken != 0 and h[3] == 0.0:
        h[3] = 1.0
        flag[0] = 1
    history[c] = h



@ti.func
def face_springs(c, dt, x: ti.template(), v: ti.template(), vertex: ti.template(), param: ti.template(),
                 history: ti.template(), force: ti.template(), flag: ti.template(), spring: ti.template()):
    """Face c's law as linear springs for a backward-Euler solve of dt (fem/implicit.py): per corner j the
    traction t = S d on the opening d at the solve's frozen normal n, its history updated at the start
    (as face_force does, the flag raised where the face first breaks). S is the unloading secant in the
    effective opening's metric, secant (beta^2 (I - n n^T) + n n^T), for a corner that ends the solve
    opening, and secant beta^2 (I - n n^T) + k w n n^T (the closing penalty, its fade w frozen) for one
    that ends it closing, as predicted from its present velocity (the solve corrects a wrong guess). S d
    is the law itself wherever the corner stays below its history and in its regime; on softening the
    solve holds the start's secant, stiffer than the law, and never negative, so the system stays
    positive definite (the softening tangent would not be).
    Writes spring[4c + j] = dt^2 (area / 3) S for the corners, spring[4c + 3] row j = (dt^2 (area / 3) x
    (secant, k w), closing 1 / 0), and each corner's start force (area / 3) S d into `force` (both sides)."""
    ids = vertex[c]
    p = param[c]
    h = history[c]
    area, sigma_c, delta_c, k = p[0], p[1], p[2], p[3]
    n = face_normal(ids, x)
    nn = n.outer_product(n)
    shear = ti.Matrix.identity(float, 3) - nn
    reach2 = REACH * REACH * 6.0 * area
    meta = ti.Matrix.zero(float, 3, 3)
    c2 = dt * dt * area
    broken = 1
    for j in ti.static(range(3)):
        a, b = ids[j], ids[j + 3]
        d = x[b] - x[a]
        dn, _, dmax, secant = corner_law(d, n, h[j], sigma_c, delta_c, k)
        h[j] = dmax
        if dmax < delta_c:
            broken = 0
        w = 0.0
        if d.dot(d) < reach2:
            s2 = d.dot(d) / reach2
            w = (1.0 - s2) * (1.0 - s2)
        closing = 0
        if dn + dt * (v[b] - v[a]).dot(n) < 0.0:
            closing = 1
        S = secant * BETA2 * shear + secant * nn
        if closing != 0:
            S = secant * BETA2 * shear + k * w * nn
        meta[j, 0] = c2 * secant
        meta[j, 1] = c2 * k * w
        meta[j, 2] = closing
        spring[4 * c + j] = c2 * S
        f = area * (S @ d)
        force[a] += f
        force[b] -= f
    spring[4 * c + 3] = meta
    if broken != 0 and h[3] == 0.0:
        h[3] = 1.0
        flag[0] = 1
    history[c] = h
