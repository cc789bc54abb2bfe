"""Device arrays of one run: the model's static data and the per-step state, as Taichi ndarrays."""
from __future__ import annotations

import numpy as np
import taichi as ti

from .model import Model


def _fp() -> type:
    from .. import runtime

    return np.float64 if runtime.current().precision == "f64" else np.float32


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
        self.stress = ti.ndarray(dtype=mat3, shape=model.tet_count)
        self.energy = ti.ndarray(dtype=ti.f64 if fp is np.float64 else ti.f32, shape=model.tet_count)

    def positions(self) -> np.ndarray:
        return self.x.to_numpy()[: self.vertex_count].astype(np.float64)

    def velocities(self) -> np.ndarray:
        return self.v.to_numpy()[: self.vertex_count].astype(np.float64)

    def set_velocities(self, vel: np.ndarray) -> None:
        full = self.v.to_numpy()
        full[: self.vertex_count] = vel
        self.v.from_numpy(full.astype(self.fp))
