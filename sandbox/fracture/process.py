"""One fracture pass, as the step loop calls it when the screen flag is up:

    detect (kernel)  ->  split the failing nodes, most severe first (host)  ->  separate thin joins
    ->  re-lump masses, recount fragments and cracks  ->  upload the new topology.
"""
from __future__ import annotations

import math

import numpy as np

from ..fem.model import lumped_mass
from .criteria import Criterion
from .islands import CrackCounter, fragment_labels
from .split import Topology


class Fracturing:
    """Fracture state of a Simulation: current topology on the host, thresholds, crack statistics."""

    def __init__(self, model, arrays, scene):
        import taichi as ti

        self.model, self.arrays, self.scene = model, arrays, scene
        self.tets = model.tets.copy()
        self.vertex_count = model.vertex_count
        self.origin = np.arange(model.vertex_count)                 # rest vertex each vertex came from
        self.pinned = model.vertex_pinned.copy()
        self.mass = model.vertex_mass.copy()
        self.labels = fragment_labels(self.tets)
        self.cracks = CrackCounter(model.tets, model.rest_pos)
        self.broken_faces, self.crack_area = 0, 0.0
        self.version = 0                                            # bumped at every topology change
        self.first_fracture_time = None
        self.splits = 0
        self.topology: Topology | None = None                        # built at the first split
        self.rng = np.random.default_rng([int(scene.seed), 104729])
        self.jitter = np.array([math.radians((b.fracture.direction_jitter if b.fracture else 0.0))
                                for b in scene.bodies])
        self.separation = any(b.fracture is not None and b.fracture.criterion is Criterion.SEPARATION_TENSOR
                              for b in scene.bodies)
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
        self.breakable = bool(np.isfinite(model.tet_strength).any())
        self.serial = False
        self.screen = None
        self._refresh()

    # ------------------------------------------------------------------------------------- thresholds
    def _refresh(self) -> None:
        """Node strengths (weakest incident tet), the per-tet screen, gravity, device copies."""
        v = self.vertex_count
        strength = np.full(v, np.inf)
        np.minimum.at(strength, self.tets.ravel(), np.repeat(self.model.tet_strength, 4))
        self.node_strength = strength
        screen = strength[self.tets].min(axis=1)
        tet_body = self.model.tet_body
        for index, body in enumerate(self.scene.bodies):
            if body.fracture is not None and body.fracture.criterion is Criterion.SEPARATION_TENSOR:
                # No per-tet bound of the separation tensor: check at every check interval.
                screen[(tet_body == index) & np.isfinite(screen)] = -np.inf
        if self.screen is not None:
            # Keep the levels the detection kernel re-armed (see compute_tet_fracture_stress).
            screen = np.maximum(screen, self.arrays.screen.to_numpy().astype(np.float64))
        self.screen = screen
        self.arrays.set_screen(screen)
        cap = self.model.vertex_capacity
        full = np.full(cap, np.inf)
        full[:v] = strength
        self.node_strength_arr.from_numpy(np.minimum(full, 1e300).astype(self.arrays.fp))
        crit = np.zeros(cap, dtype=np.int32)
        crit[:v] = self.model.vertex_criterion[self.origin]
        self.criterion.from_numpy(crit)
        self.gravity_scale = self._gravity_scale()

    @property
    def gravity_mode_active(self) -> bool:
        return self.scene.gravity_mode == "detached"

    def _gravity_scale(self) -> np.ndarray:
        """1 per vertex, or with gravity_mode "detached", 0 on fragments that hold a pinned vertex."""
        scale = np.ones(self.vertex_count)
        if self.scene.gravity_mode == "detached":
            held = np.zeros(self.labels.max() + 1, dtype=bool)
            vertex_label = np.zeros(self.vertex_count, dtype=np.int64)
            vertex_label[self.tets.ravel()] = np.repeat(self.labels, 4)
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
            self.corner_minus,
            a.adj_offset, a.adj_corner, self.criterion, self.node_strength_arr, self.floor_arr, self.node_sigma,
            self.severity, self.normal, a.flag)

    def severities(self) -> tuple[np.ndarray, np.ndarray]:
        """Severity (equivalent stress / strength) and crack normal per vertex, as of the last detect."""
        v = self.vertex_count
        return self.severity.to_numpy()[:v].astype(np.float64), self.normal.to_numpy()[:v].astype(np.float64)

    def process(self, time: float) -> int:
        """Split every node past its threshold, most severe first, each at most once. Returns splits."""
        if self.detect() == 0:
            return 0
        severity, normal = self.severities()
        failing = np.flatnonzero((severity >= 1.0) & (severity > self.floor[: self.vertex_count]))
        failing = failing[np.argsort(-severity[failing], kind="stable")]
        a = self.arrays
        if self.topology is None:
            self.topology = Topology(self.tets, self.vertex_count, self.model.vertex_capacity)
        topo = self.topology
        start = topo.vertex_count
        x = np.zeros((self.model.vertex_capacity, 3))
        x[: self.vertex_count] = a.positions()[: self.vertex_count]
        touched = set()
        unsplit = []
        for i in failing:
            if int(i) in touched:
                continue   # a split next to it changed its stress: judge it again at the next check
            n = self._jittered(normal[i], self.jitter[self.vertex_body[self.origin[i]]])
            j = topo.split_node(int(i), n, x)
            if j is None:
                unsplit.append(int(i))
                continue
            x[j] = x[i]
            touched |= topo.neighbourhood([int(i), j])
        for j in topo.separate_thin_joins(sorted(touched)):
            x[j] = x[topo.parent[j]]
        if unsplit:
            # Failed but cannot split (all its tets on one side, e.g. on a support): look again only
            # once its severity has grown by 5%.
            self.floor[unsplit] = 1.05 * severity[unsplit]
            self.floor_arr.from_numpy(self.floor.astype(a.fp))
        created = topo.vertex_count - start
        if created:
            self._apply(topo, start, x, time)
        return created

    def _jittered(self, n: np.ndarray, max_angle: float) -> np.ndarray:
        if max_angle <= 0.0:
            return n
        axis = np.cross(n, self.rng.normal(size=3))
        axis /= max(np.linalg.norm(axis), 1e-300)
        angle = self.rng.uniform(0.0, max_angle)
        # Rodrigues' rotation of n about an axis perpendicular to it.
        return n * math.cos(angle) + np.cross(axis, n) * math.sin(angle)

    def _apply(self, topo: Topology, start: int, x: np.ndarray, time: float) -> None:
        a = self.arrays
        new = [(j, topo.parent[j]) for j in range(start, topo.vertex_count)]
        v_old = self.vertex_count
        vel = a.velocities()[:v_old]
        # A copy inherits position, velocity, pinning and origin from its source (itself maybe new).
        full_vel = np.zeros((topo.vertex_count, 3))
        full_vel[:v_old] = vel
        origin = np.concatenate([self.origin, np.zeros(len(new), dtype=np.int64)])
        pinned = np.concatenate([self.pinned[:v_old], np.zeros(len(new), dtype=bool)])
        for (j, s) in new:
            full_vel[j] = full_vel[s]
            origin[j] = origin[s]
            pinned[j] = pinned[s]
        self.tets = topo.tets.copy()
        self.vertex_count = topo.vertex_count
        self.origin, self.pinned = origin, pinned
        mass = lumped_mass(self.tets, self.model.tet_mass, self.vertex_count)
        self.mass = mass
        self.labels = fragment_labels(self.tets)
        self.broken_faces, self.crack_area = self.cracks.stats(self.tets, self.origin)
        self._refresh()
        a.set_topology(self.tets, self.vertex_count, mass, pinned, x[: self.vertex_count], full_vel,
                       self.gravity_scale)
        self.splits += len(new)
        self.version += 1
        if self.first_fracture_time is None:
            self.first_fracture_time = time
