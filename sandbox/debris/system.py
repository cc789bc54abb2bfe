"""ParticleSystem: the debris of one Simulation, on the device, with host mirrors for what is static.

Device arrays (P = the particle budget):
    pos, vel (P,) vec3 [m], [m/s];  radius (P,) [m];  mass (P,) [kg]
    ledger (P,) vec3 [J]: kinetic energy taken out by air drag, contacts and the ground, so far
    rest (P,) i32: steps in a row each has been slower than particles.SLEEP_SPEED (asleep from SLEEP_STEPS);
    start (P,) vec3: positions at the step's start
    dpos, dvel, touched, hit_face, hit_gap, hit_normal, hit_impulse, hit_weight: per-step scratch of the collision passes
    cell_count, cell_start, cell_fill, sorted_index, sorted_cell, sorted_point: the particle hash (cells of
    the largest diameter; each listed particle with its cell, position and radius)
    face_cell_count, face_cell_start, face_cell_fill, face_entries: the hash of the bodies' boundary
        triangles (`Topology.face`), for particles against body surfaces
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from .. import runtime
from ..errors import BadInput
from ..fem import arrays as A

PARTICLE_DT = 1e-3      # s; particles have no stiffness limit, contacts are projected
RESTITUTION = 0.3       # between particles, and against bodies
FRICTION = 0.5          # particles against bodies


def _table(entries: int) -> int:
    """Hash table size: a power of two, at least twice the entries."""
    return 1 << max(4, int(math.ceil(math.log2(2 * max(entries, 1)))))


class ParticleSystem:
    def __init__(self, capacity: int, tet_count: int):
        import taichi as ti

        self.capacity = int(capacity)
        self.count = 0
        self.serial = not runtime.current().is_gpu      # order-dependent sums serialized on the CPU
        cap = max(self.capacity, 1)
        vec3, i32 = A.vec3, ti.i32
        self.pos, self.vel = A.new(vec3, cap), A.new(vec3, cap)
        self.radius, self.mass = A.new(None, cap), A.new(None, cap)
        self.dpos, self.dvel = A.new(vec3, cap), A.new(vec3, cap)
        self.touched, self.hit_face = A.new(i32, cap), A.new(i32, cap)
        self.hit_impulse, self.hit_weight = A.new(vec3, cap), A.new(vec3, cap)
        self.hit_gap, self.hit_normal = A.new(None, cap), A.new(vec3, cap)
        self.ledger = A.new(vec3, cap, fill=0.0)   # (drag, contact, ground) [J] each particle took out so far
        self.rest = A.new(i32, cap, fill=0)         # steps in a row slower than SLEEP_SPEED (asleep from SLEEP_STEPS)
        self.start = A.new(vec3, cap)               # positions at the step's start (a sleeper goes back there)
        self.steps = 0                              # particle steps taken (the sleepers' wake-up cadence)
        self.sleep = False                          # may particles sleep (particles.SLEEP_SPEED)? play: yes
        self.table_size = _table(cap)
        self.cell_count, self.cell_start = A.new(i32, self.table_size), A.new(i32, self.table_size + 1)
        self.cell_fill, self.sorted_index = A.new(i32, self.table_size), A.new(i32, cap)
        self.sorted_cell = A.new(A.ti.types.vector(3, i32), cap)   # the cell of each listed particle
        self.sorted_point = A.new(A.vec4, cap)                       # and its (position, radius)
        faces = 4 * tet_count
        self.face_table = _table(faces)
        self.face_cell_count, self.face_cell_start = A.new(i32, self.face_table), A.new(i32, self.face_table)
        self.face_cell_fill, self.face_entries = A.new(i32, self.face_table), A.new(i32, 8 * faces)
        self.face_plane = A.new(A.vec4, faces)                       # each boundary triangle's plane (n, n . a)
        self.face_cell = 1.0            # [m] the surface hash's cell, from the median triangle (set_faces)
        self.face_thickness = 0.0       # [m] deepest a particle may be behind a surface and still be pushed out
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

    def set_faces(self, size: float | None) -> None:
        """Size the surface hash from the boundary triangles' median size [m] (mesh.tetmesh.triangle_size;
        None: no triangles). The cell is 1.5x the median triangle, so a particle tests only the triangles
        near it (a cell sized for the largest triangle plus the margins held hundreds on coarse meshes);
        the contact thickness is half of it."""
        if size is None:
            return
        self.face_cell = 1.5 * size
        self.face_thickness = 0.5 * size

    def add(self, pos, vel, radius, mass, color) -> None:
        from . import particles

        n = len(radius)
        if n == 0:
            return
        if n > self.room():
            raise BadInput("particle budget exceeded")  # callers check room() first
        new = [np.ascontiguousarray(data, dtype=A.np_real()) for data in (pos, vel, radius, mass)]
        particles.write_particles(self.count, *new, self.pos, self.vel, self.radius, self.mass, self.rest,
                                  self.serial)
        self.count += n
        self.host_radius = np.concatenate([self.host_radius, radius])
        self.host_mass = np.concatenate([self.host_mass, mass])
        self.host_color = np.concatenate([self.host_color, color])

    def advance(self, seconds: float, gravity, ground, drag: bool) -> None:
        """Particles on their own (no bodies, no impactors): `seconds` in equal steps of at most PARTICLE_DT."""
        steps = max(1, math.ceil(seconds / PARTICLE_DT - 1e-9))
        for _ in range(steps):
            self.step(seconds / steps, gravity, ground, drag)

    def step(self, dt: float, gravity, ground, drag: bool, impactors=None, topology=None, state=None) -> None:
        """One step of `dt` seconds: gravity and drag, collisions among particles, impactors, body surfaces
        (the `topology`'s boundary triangles at the `state`'s positions), the ground last."""
        if self.count == 0 or dt <= 0:
            return
        from . import particles as k

        n = self.count
        table = min(self.table_size, _table(n))    # for the particles there are: it is cleared and scanned each step
        cell = 2.0 * float(self.host_radius.max())
        impactors = impactors if impactors is not None else self._no_impactors()
        wake = 2 if not self.sleep else int(self.steps % k.WAKE_EVERY == 0)
        self.steps += 1
        k.integrate_particles(n, dt, A.vec3(*gravity), int(drag), self.pos, self.vel, self.radius, self.mass,
                              self.ledger, self.rest, self.start, wake)
        k.build_hash(n, table, cell, self.pos, self.cell_count, self.cell_start, self.cell_fill,
                     self.sorted_index, self.sorted_cell, self.sorted_point, self.radius)
        k.collide_particles(n, table, cell, RESTITUTION, self.pos, self.vel, self.radius, self.mass,
                            self.cell_start, self.sorted_index, self.sorted_cell, self.sorted_point, self.dpos,
                            self.dvel, self.rest, wake)
        k.apply_corrections(self.serial, n, self.pos, self.vel, self.radius, self.mass, RESTITUTION, FRICTION,
                            self.dpos, self.dvel, impactors.count, impactors.table, impactors.impulse, self.touched,
                            self.ledger)
        if topology is not None and topology.face_count:
            margin = float(self.host_radius.max()) + self.face_thickness
            # Cells of a typical triangle's size: each triangle goes into every cell its box plus the
            # margin overlaps (27 or so), and a particle tests only the triangles near it.
            cell_b = max(self.face_cell, cell, margin)
            args = (topology.face_count, self.face_table, cell_b, margin, state.x, topology.face,
                    self.face_cell_count, self.face_cell_start, self.face_cell_fill)
            needed = k.build_face_hash(*args, self.face_entries, self.face_plane)
            if needed > self.face_entries.shape[0]:
                self.face_entries = A.new(A.ti.i32, int(1.25 * needed) + 16)
                k.build_face_hash(*args, self.face_entries, self.face_plane)
            k.collide_with_surfaces(self.serial, n, dt, self.face_table, cell_b, self.face_thickness, RESTITUTION,
                                    FRICTION, self.pos, self.start, self.vel, self.radius, self.mass, state.x, state.v,
                                    topology.vertex_mass, topology.vertex_pinned, topology.face,
                                    self.face_cell_count, self.face_cell_start, self.face_entries, self.face_plane,
                                    self.hit_face, self.hit_gap, self.hit_normal, self.hit_impulse, self.hit_weight,
                                    self.ledger)
        if ground is not None:
            # Ground last: nothing ends below it, whatever pushed the particle.
            k.ground_particles(n, ground.height, ground.friction, ground.restitution, self.pos, self.vel,
                               self.radius, self.mass, self.ledger)
        surfaces = -1 if not self.sleep else int(topology is not None and topology.face_count > 0)
        k.settle_particles(n, dt, A.vec3(*gravity), self.pos, self.vel, self.mass, self.start, self.rest, self.ledger,
                           surfaces, self.hit_face)

    def _no_impactors(self):
        if getattr(self, "_empty", None) is None:
            from ..impactors import ImpactorSet

            self._empty = ImpactorSet([])
        return self._empty

    def spent(self) -> dict:
        """Energy the particles' drag, contacts and ground took out so far [J]."""
        if self.count == 0:
            return {"drag": 0.0, "contact": 0.0, "ground": 0.0}
        total = A.read_rows(self.ledger, self.count).sum(axis=0)
        return {"drag": float(total[0]), "contact": float(total[1]), "ground": float(total[2])}

    def sleeping(self) -> int:
        """Particles asleep now (particles.SLEEP_SPEED)."""
        from .particles import SLEEP_STEPS

        return int((self.rest.to_numpy()[: self.count] >= SLEEP_STEPS).sum()) if self.count else 0

    def positions(self) -> np.ndarray:
        return A.read_rows(self.pos, self.count)

    def velocities(self) -> np.ndarray:
        return A.read_rows(self.vel, self.count)
