"""ParticleSystem: the debris of one Simulation, on the device, with host mirrors for what is static."""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..fem.state import read_rows
from ..errors import BadInput

PARTICLE_DT = 1e-3      # s; particles have no stiffness limit, contacts are projected
RESTITUTION = 0.3       # between particles, and against bodies
FRICTION = 0.5          # particles against bodies


class ParticleSystem:
    def __init__(self, capacity: int, fp):
        import taichi as ti

        self.capacity = int(capacity)
        self.count = 0
        self.fp = fp
        cap = max(self.capacity, 1)
        real = ti.f64 if fp is np.float64 else ti.f32
        self.pos = ti.ndarray(ti.math.vec3, cap)
        self.vel = ti.ndarray(ti.math.vec3, cap)
        self.radius = ti.ndarray(real, cap)
        self.mass = ti.ndarray(real, cap)
        self.dpos = ti.ndarray(ti.math.vec3, cap)
        self.dvel = ti.ndarray(ti.math.vec3, cap)
        self.table_size = 1 << max(4, int(math.ceil(math.log2(2 * cap))))
        self.cell_count = ti.ndarray(ti.i32, self.table_size)
        self.cell_start = ti.ndarray(ti.i32, self.table_size)
        self.cell_fill = ti.ndarray(ti.i32, self.table_size)
        self.sorted_index = ti.ndarray(ti.i32, cap)
        self.host_radius = np.zeros(0)
        self.host_mass = np.zeros(0)
        self.host_color = np.zeros((0, 3))
        self.dropped = 0
        self._warned = False

    def room(self) -> int:
        return self.capacity - self.count

    def note_dropped(self) -> None:
        self.dropped += 1
        if not self._warned:
            warnings.warn(f"debris particle budget of {self.capacity} is full: further debris becomes dust "
                          "(raise Scene(particle_budget=...))", RuntimeWarning, stacklevel=4)
            self._warned = True

    def add(self, pos, vel, radius, mass, color) -> None:
        import taichi as ti

        from . import particles

        n = len(radius)
        if n == 0:
            return
        if n > self.room():
            raise BadInput("particle budget exceeded")  # callers check room() first
        arrays = []
        for data, dtype in ((pos, ti.math.vec3), (vel, ti.math.vec3), (radius, None), (mass, None)):
            a = ti.ndarray(dtype or (ti.f64 if self.fp is np.float64 else ti.f32), n)
            a.from_numpy(np.asarray(data, dtype=self.fp))
            arrays.append(a)
        particles.write_particles(self.count, n, *arrays, self.pos, self.vel, self.radius, self.mass)
        self.count += n
        self.host_radius = np.concatenate([self.host_radius, radius])
        self.host_mass = np.concatenate([self.host_mass, mass])
        self.host_color = np.concatenate([self.host_color, color])

    def step(self, seconds: float, gravity, ground, drag: bool, impactors=None, bodies=None,
             overshoot: float = 0.0) -> None:
        """Advance the particles by `seconds` in equal steps of at most PARTICLE_DT (1 + overshoot).
        `bodies`: the Simulation's DeviceArrays, for collisions with body surfaces."""
        if self.count == 0 or seconds <= 0:
            return
        from ..fem.kernels import vec3
        from . import particles as k

        steps = max(1, math.ceil(seconds / PARTICLE_DT - overshoot - 1e-9))
        dt = seconds / steps
        n = self.count
        cell = 2.0 * float(self.host_radius.max())
        has, gh, gf, gr = (0, 0.0, 0.0, 0.0) if ground is None else (1, ground.height, ground.friction,
                                                                     ground.restitution)
        g = vec3(*gravity)
        imp = impactors if impactors is not None else self._no_impactors()
        for _ in range(steps):
            k.integrate_particles(n, dt, g, int(drag), self.pos, self.vel, self.radius, self.mass)
            k.build_hash(n, self.table_size, cell, self.pos, self.cell_count, self.cell_start, self.cell_fill,
                         self.sorted_index)
            k.collide_particles(n, self.table_size, cell, RESTITUTION, self.pos, self.vel, self.radius, self.mass,
                                self.cell_count, self.cell_start, self.sorted_index, self.dpos, self.dvel)
            k.apply_corrections(n, self.pos, self.vel, self.radius, self.mass, RESTITUTION, FRICTION, self.dpos, self.dvel,
                                imp.count, imp.table, imp.impulse)
            if bodies is not None and bodies.face_count:
                b = bodies
                margin = float(self.host_radius.max()) + b.face_thickness
                # Cells of a typical triangle's size: each triangle goes into every cell its box plus the
                # margin overlaps (27 or so), and a particle tests only the triangles near it.
                cell_b = max(b.face_cell, cell, margin)
                args = (b.face_count, b.face_table, cell_b, margin, b.x, b.face, b.face_cell_count,
                        b.face_cell_start, b.face_cell_fill)
                needed = k.build_face_hash(*args, b.face_entries)
                if needed > b.face_entries.shape[0]:
                    b.grow_face_entries(needed)
                    k.build_face_hash(*args, b.face_entries)
                k.collide_with_surfaces(n, b.face_table, cell_b, b.face_thickness, RESTITUTION, FRICTION, self.pos,
                                        self.vel,
                                        self.radius, self.mass, b.x, b.v, b.mass, b.pinned, b.face,
                                        b.face_cell_count, b.face_cell_start, b.face_entries)
            if has:
                # Ground last: nothing ends below it, whatever pushed the particle.
                k.ground_particles(n, gh, gf, gr, self.pos, self.vel, self.radius)

    def _no_impactors(self):
        if getattr(self, "_empty", None) is None:
            from ..impactors import ImpactorSet

            self._empty = ImpactorSet([], self.fp)
        return self._empty

    def positions(self) -> np.ndarray:
        return read_rows(self.pos, self.count, self.fp)

    def velocities(self) -> np.ndarray:
        return read_rows(self.vel, self.count, self.fp)
