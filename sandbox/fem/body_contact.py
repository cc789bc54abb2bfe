"""Contact between bodies, and between the fragments of a body: vertex against surface triangle.

Broad phase (host, per chunk of substeps): every boundary vertex is paired with the boundary triangles
of *other* pieces (bodies or fragments) whose centroid lies within the triangle's radius plus a margin,
and the chunk is cut short so that no pair can close more than the margin before the next rebuild
(a Verlet list; Verlet 1967). A pair is listed only if the vertex was in front of the triangle (or
touching it) when the pair was first found, and it stays listed while it keeps being found: a vertex
that a crack leaves behind the other side's surface, or that reaches it from behind, is no contact.

Narrow phase (device, every substep): a vertex behind a listed triangle that faces it (the triangle's
normal not along the vertex's own outward normal, so that the far side of a thin piece does not catch
a vertex touching its near side), by less than the contact thickness and with its projection inside the
triangle, takes the shallowest such triangle and gets a penalty force along the triangle's normal; the reaction goes to the triangle's corners by barycentric
weight, so momentum is exchanged exactly. The spring is tuned to the substep: with the pair's effective
mass m, stiffness m (sqrt(ALPHA) / dt)^2 (or the softer side's own m (2 c / h)^2, if less) resolves the contact oscillation by ~20 substeps, and the
dashpot's damping ratio gives the materials' restitution, zeta = -ln e / sqrt(pi^2 + ln^2 e)
(spring-dashpot collision; Cundall & Strack 1979). Friction is Coulomb, with a tangential spring for
sticking and a tangential dashpot. Both dashpots stay weak per substep (explicit damping b = c dt / m beside an elastic mode of
a = (omega dt)^2 is stable only while a + 2 b <= 4, and two touching vertices make two pairs).
"""

import math

import numpy as np
import taichi as ti

from ..mesh.tetmesh import face_keys
from . import arrays as A
from . import contact

vec3 = ti.math.vec3
V3 = ti.types.ndarray(dtype=vec3, ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
I3 = ti.types.ndarray(dtype=ti.types.vector(3, ti.i32), ndim=1)
F1 = ti.types.ndarray(ndim=1)
L2 = ti.types.ndarray(dtype=ti.math.vec2, ndim=1)

ALPHA = 0.1               # (contact angular frequency x dt)^2: a spring ~0.4 E h, beside the tets' ~E h
MAX_ZETA = 0.5            # the normal dashpot's damping ratio at most (e below ~0.16 acts as 0.16)
STICK = 0.1               # the friction dashpot removes at most this fraction of the sliding per substep
BARY_TOLERANCE = 0.02     # a projection this far outside a triangle (in barycentric units) still counts
MARGIN = 0.5              # broad-phase margin, in median boundary-triangle sizes
THICKNESS = 0.5           # deepest penetration handled, in median boundary-triangle sizes
FACING = 0.3              # a triangle faces a vertex when n_face . n_vertex < FACING (not from behind it)
TOUCHING = 0.05           # a new pair counts if the vertex is at most this x thickness behind the triangle
RECOVERY = 0.1            # m/s: how fast an absorbed penetration is pushed out
TANGENTIAL = 0.5          # tangential spring stiffness / normal spring stiffness


@ti.func
def pair_relative(p: ti.template(), i, f, w):
    """p at vertex i less p at its pair's point on triangle f (barycentric weights w): the pair's relative
    position, velocity or step."""
    return p[i] - w[0] * p[f[0]] - w[1] * p[f[1]] - w[2] * p[f[2]]


@ti.func
def shallowest_triangle(c, thickness, cv_vertex: ti.template(), cv_normal: ti.template(), cv_offset: ti.template(),
                        cand_face: ti.template(), face: ti.template(), x: ti.template(), v: ti.template(),
                        lookahead):
    """The shallowest listed triangle contact vertex c is behind (by less than `thickness`), facing it,
    its projection inside: (face id or -1, signed distance, normal, barycentric weights). With a
    `lookahead` [s] (an implicit step's length; 0: none), shallowest after moving that long at the
    present velocities: a vertex a sliding piece's front face has just reached lies in that face's plane
    and just behind its bottom, and the front face, shallower now, would sweep over it within the step."""
    i = cv_vertex[c]
    xi = x[i]
    best = -1
    best_d = -thickness
    best_key = -1e30
    best_n = vec3(0.0)
    best_w = vec3(0.0)
    for k in range(cv_offset[c], cv_offset[c + 1]):
        f = face[cand_face[k]]
        d, n, w = contact.triangle_projection(xi, x[f[0]], x[f[1]], x[f[2]])
        if d < 0.0 and d > -thickness and n.dot(cv_normal[c]) < FACING and w.min() >= -BARY_TOLERANCE:
            w = ti.max(w, 0.0)
            w = w / w.sum()
            key = d
            if lookahead > 0.0:
                key += lookahead * n.dot(pair_relative(v, i, f, w))
            if key > best_key:
                best, best_d, best_n, best_w, best_key = cand_face[k], d, n, w, key
    return best, best_d, best_n, best_w


@ti.func
def vertex_contact_force(c, dt, thickness, cv_vertex: ti.template(), cv_normal: ti.template(),
                         cv_offset: ti.template(), cand_face: ti.template(), face: ti.template(), x: ti.template(),
                         v: ti.template(), mass: ti.template(), pinned: ti.template(), vertex_contact: ti.template(),
                         vertex_omega: ti.template(), depth_state: ti.template(), slip: ti.template(),
                         contact_force: ti.template()):
    """Penalty force between contact vertex c and the shallowest listed triangle it is behind.

    depth_state[i] = (penetration last substep, absorbed depth): penetration that appears faster than
    the relative velocity explains (the vertex slid past an edge onto a deeper triangle, or a crack
    opened next to it) is absorbed and let go at RECOVERY m/s, so the spring never fires a stored
    depth at once; an approach from in front meets the full spring.
    slip[i]: the tangential spring's stretch since the contact began (Cundall & Strack's tangential
    spring), so static friction holds a piece on a slope instead of letting it creep; past mu f_n the
    contact slides and the stretch stays at the Coulomb limit."""
    i = cv_vertex[c]
    best, best_d, best_n, best_w = shallowest_triangle(c, thickness, cv_vertex, cv_normal, cv_offset, cand_face, face,
                                                       x, v, 0.0)
    state = ti.math.vec2(0.0)
    stretch = vec3(0.0)
    if best >= 0:
        f = face[best]
        # Effective mass of the pair: the smaller of the constraint's own, 1 / (1/m_i + sum w_j^2 / m_j), which
        # bounds how fast the dashpots change the relative velocity, and the vertex's in series with the
        # triangle's interpolated mass sum w_j m_j, which keeps a corner of near-zero weight from taking
        # the whole push. Pinned sides are infinitely heavy.
        free_i = pinned[i] == 0 and mass[i] > 0.0
        inv_i = 1.0 / mass[i] if free_i else 0.0
        inv_w2, m_face = 0.0, 0.0
        v_face = vec3(0.0)
        for j in ti.static(range(3)):
            if pinned[f[j]] == 0 and mass[f[j]] > 0.0:
                inv_w2 += best_w[j] ** 2 / mass[f[j]]
                m_face += best_w[j] * mass[f[j]]
            v_face += best_w[j] * v[f[j]]
        inv_f = 1.0 / m_face if m_face > 0.0 else 0.0
        rel = v[i] - v_face
        vn = rel.dot(best_n)
        depth = -best_d
        last, absorbed = depth_state[i][0], depth_state[i][1]
        absorbed = ti.max(absorbed - RECOVERY * dt, depth - last - 2.0 * rel.norm() * dt, 0.0)
        absorbed = ti.min(absorbed, depth)
        state = ti.math.vec2(depth, absorbed)
        if inv_i + inv_f > 0.0:
            m_eff = ti.min(1.0 / (inv_i + inv_f), 1.0 / (inv_i + inv_w2))
            # Never stiffer than the softer side's own elements (omega_mat = 2 c / h): a vertex of a
            # soft body is stopped over its material's time, not over a few substeps of a stiff one's.
            omega = ti.min(ti.sqrt(ALPHA) / dt, vertex_omega[i], vertex_omega[f[0]])
            e = ti.max(ti.sqrt(vertex_contact[i][0] * vertex_contact[f[0]][0]), 1e-6)
            mu = ti.sqrt(vertex_contact[i][1] * vertex_contact[f[0]][1])
            log_e = ti.log(e)
            zeta = ti.min(-log_e / ti.sqrt(math.pi ** 2 + log_e * log_e), MAX_ZETA)
            fn = m_eff * (omega * omega * (depth - absorbed) - 2.0 * zeta * omega * vn)
            if fn > 0.0:
                vt = rel - vn * best_n
                stretch = slip[i]
                stretch = stretch - stretch.dot(best_n) * best_n + vt * dt
                k_t = TANGENTIAL * m_eff * omega * omega
                tangential = -k_t * stretch - STICK * m_eff / dt * vt
                size = tangential.norm()
                if size > mu * fn:
                    tangential *= mu * fn / size
                    stretch = -tangential / k_t
                force = fn * best_n + tangential
                contact_force[i] += force
                for j in ti.static(range(3)):
                    contact_force[f[j]] -= best_w[j] * force
    depth_state[i] = state
    slip[i] = stretch


@ti.kernel
def compute_contact_forces(serial: ti.template(), count: ti.i32, dt: float, thickness: float, cv_vertex: I1, cv_normal: V3, cv_offset: I1,
                           cand_face: I1, face: I3, x: V3, v: V3, mass: F1, pinned: I1, vertex_contact: L2,
                           vertex_omega: F1, depth_state: L2, slip: V3, contact_force: V3):
    # The reactions sum into shared vertices: in index order on the CPU (`serial`), so runs repeat.
    ti.loop_config(serialize=serial)
    for c in range(count):
        vertex_contact_force(c, dt, thickness, cv_vertex, cv_normal, cv_offset, cand_face, face, x, v, mass, pinned,
                             vertex_contact, vertex_omega, depth_state, slip, contact_force)


def _rows_in(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each row (vertex, face key) of the int64 (N, 2) array a: is it a row of b? The face keys are
    ranked among both arrays' and packed with the vertex into one int64 (np.isin of a structured view
    sorts by a generic compare, ten times slower)."""
    if not len(a) or not len(b):
        return np.zeros(len(a), dtype=bool)
    keys, rank = np.unique(np.concatenate([a[:, 1], b[:, 1]]), return_inverse=True)
    shift = max(len(keys) - 1, 1).bit_length()
    vertex = np.concatenate([a[:, 0], b[:, 0]])
    if int(vertex.max()).bit_length() + shift > 62:
        view = np.dtype([("v", np.int64), ("f", np.int64)])
        return np.isin(np.ascontiguousarray(a).view(view).ravel(), np.ascontiguousarray(b).view(view).ravel())
    packed = (vertex << shift) | rank.ravel()
    return np.isin(packed[: len(a)], packed[len(a):])


class BodyContact:
    """Pairs of boundary vertices and other pieces' boundary triangles, rebuilt between chunks."""

    """Device arrays (C = vertex capacity; N listed vertices, P pairs, grown as needed):
        contact_force (C,) vec3 [N]  penalty force of this substep, zeroed by the vertex update
        depth_state   (C,) vec2 [m]  penetration last substep and absorbed depth (see vertex_contact_force)
        slip          (C,) vec3 [m]  the tangential spring's stretch
        cv_vertex (N,) i32, cv_normal (N,) vec3, cv_offset (N+1,) i32, cand_face (P,) i32: the pair lists,
        indexing the boundary triangles `Topology.face`
    """

    def __init__(self, vertex_capacity: int, enabled: bool = True):
        self.enabled = enabled
        self.contact_force = A.new(vec3, vertex_capacity, fill=0.0)
        self.depth_state = A.new(ti.math.vec2, vertex_capacity, fill=0.0)
        self.slip = A.new(vec3, vertex_capacity, fill=0.0)
        self.count = 0                   # contact vertices listed now
        self.pairs = 0                   # vertex-triangle pairs listed now
        self.active = False              # are there two pieces at all?
        self.stale = True                # the lists must be rebuilt before the next substep
        self.thickness = 0.0
        self.margin = 0.0
        self.rebuilds = 0
        self.listed = np.zeros((0, 2), dtype=np.int64)   # (vertex, face key) of the pairs listed now
        self.state_vertices = np.zeros(0, dtype=np.int64)  # the listed vertices: the only ones with a history
        self.cv_vertex = A.new(ti.i32, 1, fill=0)
        self.cv_normal = A.new(vec3, 1, fill=0.0)
        self.cv_offset = A.new(ti.i32, 2, fill=0)
        self.cand_face = A.new(ti.i32, 1, fill=0)

    def set_surfaces(self, faces: np.ndarray, face_label: np.ndarray, vertex_label: np.ndarray,
                     size: float | None) -> None:
        """The boundary triangles (F, 3), the piece of each, the piece of every vertex (-1: none) and the
        triangles' median size at rest [m] (mesh.tetmesh.triangle_size) for the length scales."""
        self.faces = faces
        self.face_label = face_label
        self.vertex_label = vertex_label
        self.boundary = np.unique(faces) if len(faces) else np.zeros(0, np.int64)
        self.active = self.enabled and len(faces) > 0 and len(np.unique(face_label)) > 1
        if len(faces):
            self.thickness = THICKNESS * size
            self.margin = MARGIN * size
        self.stale = True
        if not self.active:
            self.count = self.pairs = 0

    def refresh(self, x: np.ndarray, v: np.ndarray, speed_bound: float = 0.0) -> float:
        """Rebuild the pair lists at positions x; returns how long [s] they stay valid: until two points
        moving at the fastest boundary speed (or `speed_bound`, e.g. an impactor's) close the margin."""
        from scipy.spatial import cKDTree

        self.stale = False
        if not self.active:
            self.count = self.pairs = 0
            self.listed = self.listed[:0]
            return math.inf
        self.rebuilds += 1
        corners = x[self.faces]
        centroid = corners.mean(axis=1)
        radius = np.linalg.norm(corners - centroid[:, None, :], axis=2).max(axis=1)
        reach = radius + self.margin
        verts = self.boundary
        tree_v, tree_f = cKDTree(x[verts]), cKDTree(centroid)
        near = tree_v.sparse_distance_matrix(tree_f, float(reach.max()), output_type="ndarray")
        iv, jf, dist = near["i"], near["j"], near["v"]
        keep = (dist <= reach[jf]) & (self.vertex_label[verts[iv]] != self.face_label[jf])
        iv, jf = iv[keep], jf[keep]
        # Outward vertex normals: area-weighted sums of the adjacent boundary triangles' normals.
        face_normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        vertex_normal = np.zeros((len(x), 3))
        for k in range(3):
            np.add.at(vertex_normal, self.faces[:, k], face_normal)
        vertex_normal /= np.maximum(np.linalg.norm(vertex_normal, axis=1, keepdims=True), 1e-300)
        unit = face_normal / np.maximum(np.linalg.norm(face_normal, axis=1, keepdims=True), 1e-300)
        facing = np.einsum("ij,ij->i", unit[jf], vertex_normal[verts[iv]]) < FACING + 0.2   # slack: a chunk's turning
        iv, jf = iv[facing], jf[facing]
        # Persistence: new pairs only from in front; known pairs whatever their depth.
        depth = np.einsum("ij,ij->i", x[verts[iv]] - corners[jf, 0], unit[jf])
        key = np.stack([verts[iv].astype(np.int64), face_keys(self.faces[jf])], axis=1)
        known = _rows_in(key, self.listed)
        keep = known | (depth >= -TOUCHING * self.thickness)
        iv, jf = iv[keep], jf[keep]
        self.listed = key[keep]
        order = np.lexsort((jf, iv))
        iv, jf = iv[order], jf[order]
        listed, counts = np.unique(iv, return_counts=True)
        offset = np.zeros(len(listed) + 1, dtype=np.int32)
        np.cumsum(counts, out=offset[1:])
        self._upload(verts[listed].astype(np.int32), vertex_normal[verts[listed]], offset, jf.astype(np.int32))
        # A vertex no longer listed forgets its penetration history (only listed vertices write one).
        dropped = np.setdiff1d(self.state_vertices, verts[listed])
        A.upload_at(self.depth_state, dropped, np.zeros((len(dropped), 2)))
        A.upload_at(self.slip, dropped, np.zeros((len(dropped), 3)))
        self.state_vertices = verts[listed]
        speed = max(np.sqrt((v[verts] ** 2).sum(axis=1)).max(initial=0.0), speed_bound)
        return self.margin / max(2.0 * speed, 1e-12)

    def _upload(self, vertex: np.ndarray, normal: np.ndarray, offset: np.ndarray, face: np.ndarray) -> None:
        self.count, self.pairs = len(vertex), len(face)
        if len(vertex) > self.cv_vertex.shape[0]:       # grown with room to spare
            self.cv_vertex = A.new(ti.i32, 2 * len(vertex))
            self.cv_offset = A.new(ti.i32, 2 * len(vertex) + 1)
            self.cv_normal = A.new(vec3, 2 * len(vertex))
        if len(face) > self.cand_face.shape[0]:
            self.cand_face = A.new(ti.i32, 2 * len(face))
        # The kernels read the first count (+ 1) and pairs rows only.
        A.upload_rows(self.cv_vertex, vertex)
        A.upload_rows(self.cv_offset, offset)
        A.upload_rows(self.cv_normal, normal)
        A.upload_rows(self.cand_face, face)
