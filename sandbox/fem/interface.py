"""The cohesive law of an activated crack face, as the step evaluates it (Taichi functions).

Extrinsic linear cohesive law (Camacho & Ortiz 1996; Ortiz & Pandolfi 1999, eqs. 29-33): per face
corner, the opening d = x(side 1) - x(side 0) is split along the face's current normal n into
d_n = d.n and d_s = d - d_n n, and reduced to the effective opening delta = sqrt(<d_n>^2 + beta^2 |d_s|^2).
On the loading envelope (delta >= delta_max, the history) the effective traction falls linearly from
sigma_c at delta = 0 to 0 at delta_c = 2 G_f / sigma_c; below it the face unloads to the origin with the
secant T(delta_max) / delta_max, capped at the stiffness k (about E / h) so that the explicit step stays
stable at the mesh's own dt. The traction vector is T / delta (beta^2 d_s + <d_n> n), the gradient
of a potential in delta, and a closing face (d_n < 0) gets the penalty k d_n n. Each corner carries a
third of the face's rest area.
"""
import taichi as ti

vec3 = ti.math.vec3

BETA = 1.0              # shear-to-normal weight of the effective opening (Ortiz & Pandolfi: beta ~ 1)
BETA2 = BETA * BETA


@ti.func
def face_force(c, x: ti.template(), vertex: ti.template(), param: ti.template(), history: ti.template(),
               force: ti.template(), flag: ti.template()):
    """Cohesive and closing forces of active face c into `force` (both sides), its history updated.
    vertex[c]: (side 0 corners, side 1 corners); param[c] = (area / 3 [m^2], sigma_c [Pa], delta_c [m],
    k [Pa/m]); history[c] = (delta_max per corner [m], broken mark). Raises `flag` when the face
    first passes delta_c at all three corners (a fracture pass then separates the fragments)."""
    ids = vertex[c]
    p = param[c]
    h = history[c]
    area, sigma_c, delta_c, k = p[0], p[1], p[2], p[3]
    m0 = 0.5 * (x[ids[0]] + x[ids[3]])
    m1 = 0.5 * (x[ids[1]] + x[ids[4]])
    m2 = 0.5 * (x[ids[2]] + x[ids[5]])
    n = (m1 - m0).cross(m2 - m0)
    n /= ti.max(n.norm(), 1e-300)
    broken = 1
    for j in ti.static(range(3)):
        a, b = ids[j], ids[j + 3]
        d = x[b] - x[a]
        dn = d.dot(n)
        ds = d - dn * n
        dnp = ti.max(dn, 0.0)
        delta = ti.sqrt(dnp * dnp + BETA2 * ds.dot(ds))
        dmax = h[j]
        secant = k
        if delta > dmax:
            # Loading envelope: T = sigma_c (1 - delta / delta_c).
            dmax = delta
            h[j] = delta
            secant = sigma_c * ti.max(1.0 - delta / delta_c, 0.0) / delta
        elif dmax > 0.0:
            secant = ti.min(sigma_c * ti.max(1.0 - dmax / delta_c, 0.0) / dmax, k)
        t = secant * (BETA2 * ds + dnp * n)
        if dn < 0.0:
            t += k * dn * n
        if dmax < delta_c:
            broken = 0
        f = area * t
        force[a] += f
        force[b] -= f
    if broken != 0 and h[3] == 0.0:
        h[3] = 1.0
        flag[0] = 1
    history[c] = h
