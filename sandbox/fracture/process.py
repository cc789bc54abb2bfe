"""One fracture pass, as the step loop calls it when the screen flag is up:

    detect (kernel) -> crushed tets become debris -> split the failing nodes, most severe first
    -> separate thin joins -> small fragments become debris -> re-lump masses, recount fragments and
    cracks -> upload the new topology.
"""
from __future__ import annotations

import math

import numpy as np

from ..debris.convert import debris_from_tet
from ..materials import srgb_to_linear
from ..fem.model import lumped_mass
from .criteria import Criterion
from .islands import CrackCounter, fragment_labels
from .split import Topology


class Fracturing:
    """Fracture state of a Simulation: current topology on the host, thresholds, crack statistics."""

    def __init__(self, model, arrays, scene, particles, energy, contact=None):
        import taichi as ti

        self.model, self.arrays, self.scene = model, arrays, scene
        self.particles = particles            # ParticleSystem receiving debris
        self.energy = energy                  # () -> per-tet elastic energy [J], for the debris spread
        self.contact = contact                # BodyContact: told of every new surface
        self.tets = model.tets.copy()
        self.alive = np.ones(model.tet_count, dtype=bool)
        self.vertex_count = model.vertex_count
        self.origin = np.arange(model.vertex_count)                 # rest vertex each vertex came from
        self.pinned = model.vertex_pinned.copy()
        self.mass = model.vertex_mass.copy()
        self.labels = fragment_labels(self.tets)                    # per alive tet
        self.cracks = CrackCounter(model.tets, model.rest_pos)
        self.broken_faces, self.crack_area = 0, 0.0
        self.version = 0                                            # bumped at every topology change
        self.first_fracture_time = None
        self.splits = 0
        self.converted = 0
        self.debris_mass = 0.0
        self.dust_mass = 0.0
        self.dust_momentum = np.zeros(3)
        self.topology: Topology | None = None                        # built at the first split
        self.rng = np.random.default_rng([int(scene.seed), 104729])
        bodies = scene.bodies
        self.jitter = np.array([math.radians((b.fracture.direction_jitter if b.fracture else 0.0)) for b in bodies])
        self.separation = any(b.fracture is not None and b.fracture.criterion is Criterion.SEPARATION_TENSOR
                              for b in bodies)
        self.debris = [b.debris if b.fracture is not None else None for b in bodies]
        self.crush = np.array([d.threshold if d is not None else np.inf for d in self.debris])[model.tet_body]
        self.debris_color = srgb_to_linear(np.array([b.material.interior_color for b in bodies]))
        fp = arrays.fp
        cap, e = model.vertex_capacity, model.tet_count
        real = ti.f64 if fp is np.float64 else ti.f32
        self.tet_sigma = ti.ndarray(ti.math.mat3, e)
        self.tet_bound = ti.ndarray(real, e)
        corners = 4 * e if self.separation else 1
        self.corner_plus = ti.ndarray(ti.math.vec3, corners)
        self.corner_minus = ti.ndarray(ti.math.vec3, corners)
        self.node_sigma = ti.ndarray(ti.math.mat3, cap)
        self.severity = ti.ndarray(real, cap)
        self.normal = ti.ndarray(ti.math.vec3, cap)
        self.criterion = ti.ndarray(ti.i32, cap)
        self.node_strength_arr = ti.ndarray(real, cap)
        self.floor = np.zeros(cap)                       # severity floor of nodes that failed unsplit
        self.floor_arr = ti.ndarray(real, cap)
        self.floor_arr.from_numpy(self.floor.astype(arrays.fp))
        self.vertex_body = np.repeat(np.arange(len(model.bodies)),
                                     [b.vertex_stop - b.vertex_start for b in model.bodies])
        self.serial = False
        self.screen = None
        self._refresh()
        self._update_faces()

    @property
    def alive_tets(self) -> np.ndarray:
        return self.tets[self.alive]

    @property
    def gravity_mode_active(self) -> bool:
        return self.scene.gravity_mode == "detached"

    # ------------------------------------------------------------------------------------- thresholds
    def _refresh(self) -> None:
        """Node strengths (weakest incident tet), the per-tet screen, gravity, device copies."""
        v = self.vertex_count
        tets, alive = self.tets, self.alive
        strength = np.full(v, np.inf)
        np.minimum.at(strength, tets[alive].ravel(), np.repeat(self.model.tet_strength[alive], 4))
        self.node_strength = strength
        screen = strength[tets].min(axis=1)
        screen[~alive] = np.inf
        tet_body = self.model.tet_body
        for index, body in enumerate(self.scene.bodies):
            if body.fracture is not None and body.fracture.criterion is Criterion.SEPARATION_TENSOR:
                # No per-tet bound of the separation tensor: check at every check interval.
                screen[(tet_body == index) & np.isfinite(screen)] = -np.inf
        if self.screen is not None:
            # Keep the levels the detection kernel re-armed (see compute_tet_fracture_stress).
            screen = np.where(alive, np.maximum(screen, self.arrays.screen.to_numpy().astype(np.float64)), np.inf)
        self.screen = screen
        self.arrays.set_screen(screen)
        cap = self.model.vertex_capacity
        full = np.full(cap, 1e300)
        full[:v] = np.minimum(strength, 1e300)
        self.node_strength_arr.from_numpy(full.astype(self.arrays.fp))
        crit = np.zeros(cap, dtype=np.int32)
        crit[:v] = self.model.vertex_criterion[self.origin]
        self.criterion.from_numpy(crit)
        self.gravity_scale = self._gravity_scale()

    def _gravity_scale(self) -> np.ndarray:
        """1 per vertex, or with gravity_mode "detached", 0 on fragments that hold a pinned vertex."""
        scale = np.ones(self.vertex_count)
        if self.scene.gravity_mode == "detached" and len(self.labels):
            held = np.zeros(self.labels.max() + 1, dtype=bool)
            vertex_label = np.zeros(self.vertex_count, dtype=np.int64)
            vertex_label[self.alive_tets.ravel()] = np.repeat(self.labels, 4)
            held[vertex_label[self.pinned[: self.vertex_count]]] = True
            scale = np.where(held[vertex_label], 0.0, 1.0)
        return scale

    # ------------------------------------------------------------------------------------------- pass
    def detect(self) -> int:
        """Run the detection kernel; returns the number of failing vertices."""
        from . import stress

        a = self.arrays
        return stress.detect_fractures(
            self.serial, a.tet_count, self.vertex_count, int(self.separation), a.x, a.tet, a.Dm_inv, a.rest_volume,
            a.lame, a.rotation, self.tet_sigma, self.tet_bound, a.tet_criterion, a.screen, self.corner_plus,
            self.corner_minus, a.adj_offset, a.adj_corner, self.criterion, self.node_strength_arr, self.floor_arr,
            self.node_sigma, self.severity, self.normal, a.flag)

    def severities(self) -> tuple[np.ndarray, np.ndarray]:
        """Severity (equivalent stress / strength) and crack normal per vertex, as of the last detect."""
        v = self.vertex_count
        return self.severity.to_numpy()[:v].astype(np.float64), self.normal.to_numpy()[:v].astype(np.float64)

    def process(self, time: float) -> int:
        """Crush, split and clean up; returns the number of vertices created plus tets converted."""
        failing_count = self.detect()
        crushed = np.zeros(0, dtype=np.int64)
        if np.isfinite(self.crush).any():
            bound = self.tet_bound.to_numpy().astype(np.float64)
            crushed = np.flatnonzero(self.alive & (bound >= self.crush * self.model.tet_strength))
        if failing_count == 0 and len(crushed) == 0:
            return 0
        a = self.arrays
        if self.topology is None:
            self.topology = Topology(self.tets, self.vertex_count, self.model.vertex_capacity)
        topo = self.topology
        start = topo.vertex_count
        x = np.zeros((self.model.vertex_capacity, 3))
        x[: self.vertex_count] = a.positions()[: self.vertex_count]
        vel = np.zeros((self.model.vertex_capacity, 3))
        vel[: self.vertex_count] = a.velocities()[: self.vertex_count]
        converted = self._convert(crushed, x, vel)
        touched = set()
        if failing_count:
            severity, normal = self.severities()
            failing = np.flatnonzero((severity >= 1.0) & (severity > self.floor[: self.vertex_count]))
            failing = failing[np.argsort(-severity[failing], kind="stable")]
            unsplit = []
            for i in failing:
                if int(i) in touched:
                    continue   # a split next to it changed its stress: judge it again at the next check
                n = self._jittered(normal[i], self.jitter[self.vertex_body[self.origin[i]]])
                j = topo.split_node(int(i), n, x)
                if j is None:
                    unsplit.append(int(i))
                    continue
                x[j], vel[j] = x[i], vel[i]
                touched |= topo.neighbourhood([int(i), j])
            if unsplit:
                # Failed but cannot split (all its tets on one side, e.g. on a support): look again only
                # once its severity has grown by 5%.
                self.floor[unsplit] = 1.05 * severity[unsplit]
                self.floor_arr.from_numpy(self.floor.astype(a.fp))
        for j in topo.separate_thin_joins(sorted(touched)):
            x[j], vel[j] = x[topo.parent[j]], vel[topo.parent[j]]
        created = topo.vertex_count - start
        if created or converted:
            self.tets = topo.tets.copy()
            self.labels = fragment_labels(self.alive_tets)
            converted += self._convert(self._small_fragments(), x, vel)
            self._apply(topo, start, x, vel, time)
        return created + converted

    def _small_fragments(self) -> np.ndarray:
        """Alive tets in fragments of at most their body's min_fragment_tets tets."""
        limit = np.array([d.min_fragment_tets if d is not None else 0 for d in self.debris])
        alive_index = np.flatnonzero(self.alive)
        size = np.bincount(self.labels)[self.labels]
        small = size <= limit[self.model.tet_body[alive_index]]
        return alive_index[small]

    def _convert(self, tets: np.ndarray, x: np.ndarray, vel: np.ndarray) -> int:
        """Turn the given alive tets into debris particles and dust."""
        tets = [int(t) for t in tets if self.alive[t] and self.debris[self.model.tet_body[t]] is not None]
        if not tets:
            return 0
        energy = self.energy() if any(self.debris[self.model.tet_body[t]].spread > 0 for t in tets) else None
        ps = self.particles
        topo = self.topology
        batch = []      # one upload for the whole pass: a launch per tet would dominate
        room = ps.room()
        for t in tets:
            body = self.model.tet_body[t]
            corners = self.tets[t]
            mass = float(self.model.tet_mass[t])
            volume = float(self.model.tet_rest_volume[t])
            pieces = debris_from_tet(self.debris[body], tet_mass=mass, rest_volume=volume, x=x[corners],
                                     v=vel[corners], rng=self.rng,
                                     strain_energy=0.0 if energy is None else float(energy[t]))
            if len(pieces.radius) > room:
                ps.note_dropped()
                pieces = debris_from_tet(self.debris[body], tet_mass=mass, rest_volume=volume, x=x[corners],
                                         v=vel[corners], rng=self.rng, count=0)
            room -= len(pieces.radius)
            tint = 1.0 + 0.08 * self.rng.uniform(-1.0, 1.0, size=(len(pieces.radius), 1))
            batch.append((pieces, np.clip(self.debris_color[body] * tint, 0.0, 1.0)))
            self.debris_mass += float(pieces.mass.sum())
            self.dust_mass += pieces.dust_mass
            self.dust_momentum += pieces.dust_momentum
            self.alive[t] = False
            topo.remove_tet(t)
        if batch:
            ps.add(np.concatenate([p.pos for p, _ in batch]), np.concatenate([p.vel for p, _ in batch]),
                   np.concatenate([p.radius for p, _ in batch]), np.concatenate([p.mass for p, _ in batch]),
                   np.concatenate([c for _, c in batch]))
        self.converted += len(tets)
        return len(tets)

    def _update_faces(self) -> None:
        """Boundary triangles of the alive tets, for debris against body surfaces and for contact between
        pieces (each triangle and vertex labelled with its fragment)."""
        from ..mesh.tetmesh import boundary_with_owner

        alive_tets = self.alive_tets
        faces, owner = boundary_with_owner(alive_tets) if len(alive_tets) else (np.zeros((0, 3), np.int32),
                                                                                 np.zeros(0, np.int32))
        rest_corners = self.model.rest_pos[self.origin][faces]
        self.arrays.set_faces(faces, rest_corners)
        if self.contact is not None:
            vertex_label = np.full(self.vertex_count, -1, dtype=np.int32)
            vertex_label[alive_tets.ravel()] = np.repeat(self.labels, 4)
            self.contact.set_surfaces(faces, self.labels[owner], vertex_label, rest_corners)

    def _jittered(self, n: np.ndarray, max_angle: float) -> np.ndarray:
        if max_angle <= 0.0:
            return n
        axis = np.cross(n, self.rng.normal(size=3))
        axis /= max(np.linalg.norm(axis), 1e-300)
        angle = self.rng.uniform(0.0, max_angle)
        # Rodrigues' rotation of n about an axis perpendicular to it.
        return n * math.cos(angle) + np.cross(axis, n) * math.sin(angle)

    def _apply(self, topo: Topology, start: int, x: np.ndarray, vel: np.ndarray, time: float) -> None:
        a = self.arrays
        new = [(j, topo.parent[j]) for j in range(start, topo.vertex_count)]
        v_old = self.vertex_count
        # A copy inherits position, velocity, pinning and origin from its source (itself maybe new).
        origin = np.concatenate([self.origin, np.zeros(len(new), dtype=np.int64)])
        pinned = np.concatenate([self.pinned[:v_old], np.zeros(len(new), dtype=bool)])
        for (j, s) in new:
            origin[j] = origin[s]
            pinned[j] = pinned[s]
        self.tets = topo.tets.copy()
        self.vertex_count = topo.vertex_count
        self.origin, self.pinned = origin, pinned
        alive = self.alive
        # Vertices of converted tets keep their place but lose the mass that went to debris.
        self.mass = lumped_mass(self.tets[alive], self.model.tet_mass[alive], self.vertex_count)
        self.labels = fragment_labels(self.alive_tets)
        self.broken_faces, self.crack_area = self.cracks.stats(self.alive_tets, self.origin)
        volume = np.where(alive, self.model.tet_rest_volume, 0.0)   # dead tets exert no force
        a.rest_volume.from_numpy(volume.astype(a.fp))
        self._refresh()
        a.set_topology(self.tets, self.vertex_count, self.mass, pinned, x[: self.vertex_count],
                       vel[: self.vertex_count], self.gravity_scale, self.origin)
        self._update_faces()
        self.splits += len(new)
        self.version += 1
        if self.first_fracture_time is None:
            self.first_fracture_time = time
