"""Topology: the mesh as fracture leaves it, on the host (numpy, the source of truth) and the device.

Node splitting appends vertices (up to the capacity fixed at build, 4 x tets) and rewrites tet->vertex
indices; debris conversion kills tets (their rest volume goes to 0, so they exert no force). A new
vertex inherits everything per-vertex from the rest vertex it was split from (`origin`), so a new
per-vertex quantity is one entry of `Topology._inherited`.

Device arrays (shapes: E tets, C = vertex capacity):
    tet                (E,) ivec4   vertex indices of each tet
    tet_rest_volume    (E,) [m^3]   rest volume W, 0 for dead tets
    adj_offset         (C+1,) i32   CSR vertex -> tet corners (4 e + k) of the alive topology
    adj_corner         (4E,) i32
    vertex_mass        (C,) [kg]    lumped mass of the alive tets (0: unused slot)
    vertex_pinned      (C,) i32     1: held by a support
    vertex_gravity     (C,)         gravity scale (0 on fragments held by a support with gravity_mode "detached")
    vertex_contact     (C,) vec2    restitution, friction of the vertex's material
    vertex_omega       (C,) [rad/s] mean 2 c / h of the rest vertex's tets (the softer-side contact cap)
    vertex_support     (C,) i32     which support motion moves this pinned vertex (-1: fixed or free)
    vertex_rest        (C,) vec3    [m] rest position of the origin vertex (support motion is rest + d(t))
    face               (4E,) ivec3  boundary triangles of the alive tets (first `face_count`), outward wound
    face_offset        (C+1,) i32   CSR vertex -> its boundary triangles (`face_adj`, 3F), for the area an
    face_adj           (3F,) i32    impedance ground acts on (a third of each downward triangle's footprint)
"""
from __future__ import annotations

import numpy as np

from ..mesh.tetmesh import vertex_corner_csr
from . import arrays as A
from .model import lumped_mass


class Topology:
    def __init__(self, model):
        self.model = model
        e, cap = model.tet_count, model.vertex_capacity
        # host
        self.tets = model.tets.copy()                        # (E, 4) current indices (dead tets keep theirs)
        self.alive = np.ones(e, dtype=bool)                  # (E,) tets not turned into debris
        self.vertex_count = model.vertex_count
        self.origin = np.arange(model.vertex_count)          # (V,) rest vertex each vertex came from
        self.pinned = model.vertex_pinned.copy()             # (V,) bool
        self.mass = model.vertex_mass.copy()                 # (V,) [kg]
        self.gravity_scale = np.ones(model.vertex_count)     # (V,)
        self.version = 0                                     # bumped by every upload after a change
        # device
        self.tet = A.new(A.ivec4, e)
        self.tet_rest_volume = A.new(None, e)
        # Vertex rows are written below vertex_count only (`upload`); the rest keep these fills: an
        # offset past the last vertex is the corner count, as a CSR's tail must be.
        self.adj_offset = A.new(A.ti.i32, cap + 1, fill=4 * e)
        self.adj_corner = A.new(A.ti.i32, 4 * e)
        self.vertex_mass = A.new(None, cap, fill=0.0)
        self.vertex_pinned = A.new(A.ti.i32, cap, fill=0)
        self.vertex_gravity = A.new(None, cap, fill=1.0)
        for name, (dtype, _) in self._inherited().items():
            setattr(self, name, A.new(dtype, cap, fill=0))
        self.face = A.new(A.ivec3, 4 * e)
        self.face_offset = A.new(A.ti.i32, cap + 1, fill=0)
        self.face_adj = A.new(A.ti.i32, 12 * e)
        self.faces = np.zeros((0, 3), np.int32)               # (F, 3) host copy of the boundary triangles
        self.face_owner = np.zeros(0, np.int32)               # (F,) alive-tet index owning each
        self._uploaded = 0                                    # vertices whose inherited rows are on the device
        self._alive_uploaded = None                           # the alive mask the rest volumes were sent for
        self._tets_uploaded = None                            # the tet rows on the device
        self.update_faces()
        self.upload()

    @property
    def tet_count(self) -> int:
        return len(self.tets)

    @property
    def alive_tets(self) -> np.ndarray:
        return self.tets[self.alive]

    def _inherited(self) -> dict:
        """Per-vertex device arrays that a split copy takes from its rest vertex:
        name -> (Taichi type, values per rest vertex). One entry here adds one such array."""
        m = self.model
        return {"vertex_contact": (A.vec2, m.vertex_contact), "vertex_omega": (None, m.vertex_omega),
                "vertex_rest": (A.vec3, m.rest_pos), "vertex_support": (A.ti.i32, m.vertex_support)}

    def upload(self) -> None:
        """Mirror the host topology to the device (after build and after every fracture pass): only the
        rows that can have changed. The kernels read vertex rows below vertex_count, and a vertex's
        pinning and inherited values never change once it exists, so those go up for new vertices only."""
        m, v, new = self.model, self.vertex_count, self._uploaded
        if self._tets_uploaded is None:
            A.upload(self.tet, self.tets)
        else:
            changed = np.flatnonzero(np.any(self.tets != self._tets_uploaded, axis=1))
            A.upload_at(self.tet, changed, self.tets[changed])
        self._tets_uploaded = self.tets.copy()
        if self._alive_uploaded is None or not np.array_equal(self._alive_uploaded, self.alive):
            A.upload(self.tet_rest_volume, np.where(self.alive, m.tet_rest_volume, 0.0))
            self._alive_uploaded = self.alive.copy()
        # All tets, dead ones included: their volume is 0, so their corner forces are 0.
        offset, corner = vertex_corner_csr(self.tets, v)
        A.upload(self.adj_corner, corner)
        A.upload_rows(self.adj_offset, offset)
        A.upload_rows(self.vertex_mass, self.mass[:v])
        A.upload_rows(self.vertex_gravity, self.gravity_scale[:v])
        A.upload_rows(self.vertex_pinned, self.pinned[new:v].astype(np.int32), new)
        for name, (_, rest_values) in self._inherited().items():
            A.upload_rows(getattr(self, name), rest_values[self.origin[new:v]], new)
        self._uploaded = v
        self.version += 1

    @property
    def face_count(self) -> int:
        return len(self.faces)

    def update_faces(self, table=None) -> None:
        """Boundary triangles of the alive tets, each with its owner (an index into the alive tets).
        `table`: the alive tets' FaceTable (mesh/tetmesh.py), if the fracture pass made one."""
        from ..mesh.tetmesh import FaceTable

        alive = self.alive_tets
        if len(alive):
            self.faces, self.face_owner = (table if table is not None else FaceTable(alive)).boundary()
        else:
            self.faces, self.face_owner = np.zeros((0, 3), np.int32), np.zeros(0, np.int32)
        # The kernels read the rows below the face and vertex counts only.
        A.upload_rows(self.face, self.faces)
        offset, slot = vertex_corner_csr(self.faces, self.vertex_count)   # slots 3 f + k
        A.upload_rows(self.face_offset, offset)
        A.upload_rows(self.face_adj, slot // 3)

    def relump(self) -> None:
        """Vertex masses from the alive tets (a converted tet's mass has gone to debris)."""
        self.mass = lumped_mass(self.tets[self.alive], self.model.tet_mass[self.alive], self.vertex_count)
