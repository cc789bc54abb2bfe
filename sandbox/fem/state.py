"""Device arrays of one run: the model's static data and the per-step state, as Taichi ndarrays."""
from __future__ import annotations

import numpy as np
import taichi as ti

from .model import Model


def _fp() -> type:
    from .. import runtime

    return np.float64 if runtime.current().precision == "f64" else np.float32


def read_rows(arr, n: int, fp) -> np.ndarray:
    """The first n rows of a vec3 ndarray as float64 (n, 3), copying only those rows."""
    from .kernels import copy_rows

    out = np.empty((n, 3), dtype=fp)
    if n:
        copy_rows(n, arr, out)
    return out.astype(np.float64, copy=False)


def _array(dtype, data: np.ndarray, capacity: int | None = None):
    shape = capacity if capacity is not None else len(data)
    arr = ti.ndarray(dtype=dtype, shape=shape)
    if capacity is None or capacity == len(data):
        arr.from_numpy(data)
    else:
        full = np.zeros((capacity,) + data.shape[1:], dtype=data.dtype)
        full[: len(data)] = data
        arr.from_numpy(full)
    return arr


def vertex_corner_csr(tets: np.ndarray, vertex_capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR adjacency vertex -> flat corner slots (4 e + k) of the tets that use it."""
    flat = tets.ravel().astype(np.int64)
    order = np.argsort(flat, kind="stable").astype(np.int32)
    counts = np.bincount(flat, minlength=vertex_capacity)
    offset = np.zeros(vertex_capacity + 1, dtype=np.int32)
    np.cumsum(counts, out=offset[1:])
    return offset, order


class DeviceArrays:
    """Model mirrors (read-only during a step) and state (vertex positions, velocities, forces)."""

    def __init__(self, model: Model):
        fp = _fp()
        vec3, mat3 = ti.math.vec3, ti.math.mat3
        cap = model.vertex_capacity
        self.fp = fp
        self.tet_count = model.tet_count
        self.vertex_count = model.vertex_count
        # model
        self.Dm_inv = _array(mat3, model.tet_Dm_inv.astype(fp))
        self.rest_volume = _array(ti.f64 if fp is np.float64 else ti.f32, model.tet_rest_volume.astype(fp))
        self.lame = _array(ti.math.vec2, model.tet_lame.astype(fp))
        self.beta = _array(ti.f64 if fp is np.float64 else ti.f32, model.tet_beta.astype(fp))
        self.mass = _array(ti.f64 if fp is np.float64 else ti.f32, model.vertex_mass.astype(fp), cap)
        self.pinned = _array(ti.i32, model.vertex_pinned.astype(np.int32), cap)
        # state
        self.tet = _array(ti.types.vector(4, ti.i32), model.tets.astype(np.int32))
        self.x = _array(vec3, model.rest_pos.astype(fp), cap)
        self.v = _array(vec3, model.vertex_vel0.astype(fp), cap)
        identity = np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=fp), (model.tet_count, 1))
        self.rotation = _array(ti.math.vec4, identity)   # per-tet rotation quaternion (w, x, y, z), warm start
        self.corner_force = ti.ndarray(dtype=vec3, shape=4 * model.tet_count)
        offset, corner = vertex_corner_csr(model.tets, cap)
        self.adj_offset = _array(ti.i32, offset)
        self.adj_corner = _array(ti.i32, corner)
        real = ti.f64 if fp is np.float64 else ti.f32
        # Fracture screen: per-tet threshold of the invariant stress bound (inf: never), and its flag.
        self.screen = _array(real, np.full(model.tet_count, np.inf, dtype=fp))
        self.no_screen = _array(real, np.full(model.tet_count, np.inf, dtype=fp))
        self.flag = _array(ti.i32, np.zeros(1, dtype=np.int32))
        self.scratch_flag = _array(ti.i32, np.zeros(1, dtype=np.int32))
        self.screening = False
        self.tet_criterion = _array(ti.i32, model.vertex_criterion[model.tets[:, 0]].astype(np.int32))
        self.gravity_scale = _array(real, np.ones(cap, dtype=fp))
        # Contact coefficients (restitution, friction) of each vertex's material.
        self.vertex_contact_host = model.vertex_contact
        self.vertex_contact = _array(ti.math.vec2, model.vertex_contact.astype(fp), cap)
        self.vertex_omega_host = model.vertex_omega
        self.vertex_omega = _array(real, model.vertex_omega.astype(fp), cap)
        self.stress = ti.ndarray(dtype=mat3, shape=model.tet_count)
        # Boundary triangles of the bodies, for debris against body surfaces (set by set_faces).
        faces = 4 * model.tet_count
        self.face = ti.ndarray(ti.types.vector(3, ti.i32), faces)
        self.face_count = 0
        self.face_cell = 1.0
        self.face_thickness = 0.0
        self.face_table = 1 << max(4, int(np.ceil(np.log2(2 * faces))))
        self.face_cell_count = ti.ndarray(ti.i32, self.face_table)
        self.face_cell_start = ti.ndarray(ti.i32, self.face_table)
        self.face_cell_fill = ti.ndarray(ti.i32, self.face_table)
        self.face_entries = ti.ndarray(ti.i32, 8 * faces)
        self.energy = ti.ndarray(dtype=ti.f64 if fp is np.float64 else ti.f32, shape=model.tet_count)
        # Prescribed support motion: per vertex, which motion moves it (-1: none) and its rest position.
        from .supports import SupportMotion

        self.supports = SupportMotion(model.support_motions, fp)
        self.support_host = model.vertex_support
        self.support = _array(ti.i32, model.vertex_support.astype(np.int32), cap)
        self.rest_host = model.rest_pos
        self.rest = _array(vec3, model.rest_pos.astype(fp), cap)

    def positions(self) -> np.ndarray:
        return read_rows(self.x, self.vertex_count, self.fp)

    def velocities(self) -> np.ndarray:
        return read_rows(self.v, self.vertex_count, self.fp)

    def set_screen(self, threshold: np.ndarray) -> None:
        """Per-tet threshold of the fracture screen [Pa] (inf: the tet cannot trigger a check)."""
        self.screen.from_numpy(threshold.astype(self.fp))
        self.screening = bool((threshold < np.inf).any())

    def clear_flag(self) -> None:
        self.flag.from_numpy(np.zeros(1, dtype=np.int32))

    def flag_raised(self) -> bool:
        return bool(self.flag.to_numpy()[0])

    def set_topology(self, tets: np.ndarray, vertex_count: int, mass: np.ndarray, pinned: np.ndarray,
                     x: np.ndarray, v: np.ndarray, gravity_scale: np.ndarray, origin: np.ndarray) -> None:
        """Upload a rewritten topology (same tet count, vertices appended) and its vertex data."""
        cap = self.x.shape[0]
        self.vertex_count = vertex_count
        self.tet.from_numpy(tets.astype(np.int32))
        offset, corner = vertex_corner_csr(tets, cap)
        self.adj_offset.from_numpy(offset)
        self.adj_corner.from_numpy(corner)

        def padded(a, dtype):
            full = np.zeros((cap,) + a.shape[1:], dtype=dtype)
            full[: len(a)] = a
            return full

        self.mass.from_numpy(padded(mass, self.fp))
        self.pinned.from_numpy(padded(pinned.astype(np.int32), np.int32))
        self.x.from_numpy(padded(x, self.fp))
        self.v.from_numpy(padded(v, self.fp))
        self.gravity_scale.from_numpy(padded(gravity_scale, self.fp))
        self.vertex_contact.from_numpy(padded(self.vertex_contact_host[origin], self.fp))
        self.vertex_omega.from_numpy(padded(self.vertex_omega_host[origin], self.fp))
        self.support.from_numpy(padded(np.where(pinned, self.support_host[origin], -1).astype(np.int32), np.int32))
        self.rest.from_numpy(padded(self.rest_host[origin], self.fp))

    def set_faces(self, faces: np.ndarray, rest_corners: np.ndarray) -> None:
        """Boundary triangles (F, 3) for particle contact. The hash cell is 1.5x the median triangle at
        rest, so a particle tests only the triangles near it (a cell sized for the largest triangle plus
        the margins held hundreds on coarse meshes); the contact thickness is half the median size."""
        self.face_count = len(faces)
        if not len(faces):
            return
        full = np.zeros((self.face.shape[0], 3), dtype=np.int32)
        full[: len(faces)] = faces
        self.face.from_numpy(full)
        extent = np.ptp(rest_corners, axis=1).max(axis=1)
        self.face_cell = float(1.5 * np.median(extent))
        self.face_thickness = float(0.5 * np.median(extent))

    def grow_face_entries(self, needed: int) -> None:
        """Room for `needed` triangle-in-cell entries (large triangles span many cells)."""
        self.face_entries = ti.ndarray(ti.i32, int(1.25 * needed) + 16)

    def set_gravity_scale(self, scale: np.ndarray) -> None:
        full = np.ones(self.x.shape[0], dtype=self.fp)
        full[: len(scale)] = scale
        self.gravity_scale.from_numpy(full)

    def set_velocities(self, vel: np.ndarray) -> None:
        full = self.v.to_numpy()
        full[: self.vertex_count] = vel
        self.v.from_numpy(full.astype(self.fp))
