"""One fracture pass, as the step loop calls it when the screen flag is up:

    detect (kernel) -> crushed tets become debris -> activate cohesive faces (COHESIVE) / split the
    failing nodes, most severe first (BRITTLE) -> split vertices along activated faces and separate
    thin joins -> small fragments become debris -> re-lump masses, recount fragments and cracks ->
    upload the new topology and the active cohesive faces.
Crushing: BRITTLE keeps the talk's rule (the criterion's stress past Debris.threshold x the strength);
COHESIVE crushes by Mohr-Coulomb, s1 / f_t - s3 / f_c >= 1 where compression dominates
(-s3 / f_c >= s1 / f_t; tension is the cohesive faces' business), and pays for the new surface
(debris/convert.py: crushed_tets).
"""
from __future__ import annotations

import math

import numpy as np

from ..debris.convert import corner_kinetic, crushed_tets, debris_from_tets, dust_of, gather
from ..fem import arrays as A
from ..materials import srgb_to_linear
from ..mesh.tetmesh import FaceTable, triangle_size
from .criteria import Criterion
from .cohesive import ACTIVE, CohesiveFaces
from .islands import CrackCounter, fragment_labels
from .split import NodeSplitter

NEVER = np.iinfo(np.int64).max    # _crush: the position of a tet that does not convert


class Screen:
    """The fracture screen inside the step: a per-tet threshold of the invariant stress bound [Pa] (inf:
    the tet cannot trigger a check) and the flag the step raises when one may be passed.
        threshold (E,) [Pa];  flag (1,) i32
    """

    def __init__(self, tet_count: int):
        self.threshold = A.new(None, tet_count, fill=np.inf)
        self.flag = A.new(A.ti.i32, 1, fill=0)
        self.active = False          # is any threshold finite?

    def set(self, threshold: np.ndarray) -> None:
        A.upload(self.threshold, threshold)
        self.active = bool((threshold < np.inf).any())

    def read(self) -> np.ndarray:
        return A.read(self.threshold)

    def clear(self) -> None:
        self.flag.fill(0)

    def raised(self) -> bool:
        return bool(self.flag[0])      # one element: ~10 us, where to_numpy costs ~0.15 ms


class Fracturing:
    """Fracture of a Simulation: thresholds, the detection pass, splitting and debris conversion on the
    host `Topology`, crack statistics. Owns the screen and the detection arrays:
        tet_sigma (E,) mat3 [Pa], tet_bound (E,) [Pa]: corotated stress and equivalent stress per tet
        corner_plus, corner_minus (4E,) vec3 [N]: tensile / compressive corner forces (separation tensor)
        node_sigma (C,) mat3 [Pa], severity (C,), normal (C,) vec3, node_criterion (C,) i32,
        node_strength (C,) [Pa], node_floor (C,): per vertex, as of the last detection
    """

    def __init__(self, model, tets, topology, state, particles, stress_energy, contact=None):
        self.model, self.tets, self.topology, self.state = model, tets, topology, state
        self.particles = particles            # ParticleSystem receiving debris
        self.stress_energy = stress_energy    # () -> (stress, energy) per tet at the current state (a read-out)
        self.contact = contact                # BodyContact: told of every new surface
        self.cohesive = CohesiveFaces(model)
        self.spring_dt = None           # [s] the explicit substep cohesive springs must stay stable at (None: state.dt)
        self.labels = fragment_labels(topology.tets)                  # per alive tet
        self.crushing_energy = 0.0      # [J] taken out of the bodies by debris conversion (surface, heat, dust)
        self.cracks = CrackCounter(model.tets, model.rest_pos)
        self.broken_faces, self.crack_area = 0, 0.0
        self.first_fracture_time = None
        self.splits = 0
        self.converted = 0
        self.debris_mass = 0.0
        self.dust_mass = 0.0
        self.dust_momentum = np.zeros(3)
        # Vertex -> tet incidence, built with the run (not in the first fracture pass, which it slowed by a
        # third) where any body can break.
        self.splitter: NodeSplitter | None = None
        if any(f is not None for f in model.body_fracture):
            self.splitter = self._new_splitter()
        self.rng = np.random.default_rng([int(model.seed), 104729])
        fractures = model.body_fracture
        self.jitter = np.array([math.radians(f.direction_jitter if f is not None else 0.0) for f in fractures])
        self.separation = any(f is not None and f.criterion is Criterion.SEPARATION_TENSOR for f in fractures)
        self.debris = list(model.body_debris)
        self.crush = np.array([d.threshold if d is not None else np.inf for d in self.debris])[model.tet_body]
        self.crush[self.cohesive.tet_is_cohesive] = np.inf                 # Mohr-Coulomb instead
        materials = [b.material for b in model.bodies]
        self.f_t = np.array([m.tensile_strength for m in materials])[model.tet_body]
        self.f_c = np.array([m.compressive_strength for m in materials])[model.tet_body]
        self.fracture_energy = np.array([m.fracture_energy or 0.0 for m in materials])[model.tet_body]
        crushes = self.cohesive.tet_is_cohesive & np.array([d is not None for d in self.debris])[model.tet_body]
        self.mohr_coulomb = crushes & np.isfinite(self.f_c)
        self.debris_color = srgb_to_linear(np.array([b.material.interior_color for b in model.bodies]))
        cap, e = model.vertex_capacity, model.tet_count
        self.screen = Screen(e)
        self.screen_off = Screen(e)                     # for read-outs: never raises
        self.tet_sigma = A.new(A.mat3, e)
        self.tet_bound = A.new(None, e)
        corners = 4 * e if self.separation else 1
        self.corner_plus = A.new(A.vec3, corners)
        self.corner_minus = A.new(A.vec3, corners)
        self.node_sigma = A.new(A.mat3, cap)
        self.severity = A.new(None, cap)
        self.normal = A.new(A.vec3, cap)
        self.node_criterion = A.new(A.ti.i32, cap, fill=0)
        self.node_strength = A.new(None, cap, fill=1e300)
        self.floor = np.zeros(cap)                       # severity floor of nodes that failed unsplit
        self.node_floor = A.from_numpy(None, self.floor)
        self.vertex_body = np.repeat(np.arange(len(model.bodies)),
                                     [b.vertex_stop - b.vertex_start for b in model.bodies])
        self.serial = False
        self._threshold = None
        self._refresh()
        if model.gravity_mode == "detached":
            topology.upload()          # the gravity scales _refresh set; the rest went up at build
        self._publish_surfaces()

    @property
    def vertex_count(self) -> int:
        return self.topology.vertex_count

    @property
    def alive(self) -> np.ndarray:
        return self.topology.alive

    # ------------------------------------------------------------------------------------- thresholds
    def _refresh(self) -> None:
        """Node strengths (weakest incident tet), the per-tet screen, gravity scales (host)."""
        topo, model = self.topology, self.model
        v, tets, alive = topo.vertex_count, topo.tets, topo.alive
        strength = np.full(v, np.inf)
        np.minimum.at(strength, tets[alive].ravel(), np.repeat(model.tet_strength[alive], 4))
        self.node_strength_host = strength
        s = strength[tets]
        threshold = np.minimum(np.minimum(s[:, 0], s[:, 1]), np.minimum(s[:, 2], s[:, 3]))
        co = self.cohesive
        if co.any:
            # Cohesive tets: their weakest intact face, or half the compressive strength (Mohr-Coulomb
            # crushing needs -s3 >= f_c / 2), against the screen's max(s1, -s3).
            crush = np.where(self.mohr_coulomb, 0.5 * self.f_c, np.inf)
            threshold = np.where(co.tet_is_cohesive, np.minimum(co.tet_threshold(alive), crush), threshold)
        threshold[~alive] = np.inf
        for index, f in enumerate(model.body_fracture):
            if f is not None and f.criterion is Criterion.SEPARATION_TENSOR:
                # No per-tet bound of the separation tensor: check at every check interval.
                threshold[(model.tet_body == index) & np.isfinite(threshold)] = -np.inf
        if self._threshold is not None:
            # Keep the levels the detection kernel re-armed (see tet_fracture_stress).
            threshold = np.where(alive, np.maximum(threshold, self.screen.read()), np.inf)
        self._threshold = threshold
        self.screen.set(threshold)
        # Rows below the vertex count: the detection kernel reads no others.
        A.upload_rows(self.node_strength, np.minimum(strength, 1e300))
        A.upload_rows(self.node_criterion, model.vertex_criterion[topo.origin[:v]])
        topo.gravity_scale = self._gravity_scale()

    def _gravity_scale(self) -> np.ndarray:
        """1 per vertex, or with gravity_mode "detached", 0 on fragments that hold a pinned vertex."""
        topo = self.topology
        scale = np.ones(topo.vertex_count)
        if self.model.gravity_mode == "detached" and len(self.labels):
            held = np.zeros(self.labels.max() + 1, dtype=bool)
            vertex_label = np.zeros(topo.vertex_count, dtype=np.int64)
            vertex_label[topo.alive_tets.ravel()] = np.repeat(self.labels, 4)
            held[vertex_label[topo.pinned[: topo.vertex_count]]] = True
            scale = np.where(held[vertex_label], 0.0, 1.0)
        return scale

    # ------------------------------------------------------------------------------------------- pass
    def detect(self) -> int:
        """Run the detection kernel; returns the number of failing vertices. Lowers the screen's flag."""
        from . import stress

        m, t, st = self.tets, self.topology, self.state
        return stress.detect_fractures(
            self.serial, m.tet_count, t.vertex_count, int(self.separation), st.x, t.tet, m.Dm_inv, t.tet_rest_volume,
            m.lame, st.rotation, self.tet_sigma, self.tet_bound, m.criterion, self.screen.threshold,
            self.corner_plus, self.corner_minus, t.adj_offset, t.adj_corner, self.node_criterion, self.node_strength,
            self.node_floor, self.node_sigma, self.severity, self.normal, self.screen.flag)

    def severities(self) -> tuple[np.ndarray, np.ndarray]:
        """Severity (equivalent stress / strength) and crack normal per vertex, as of the last detect."""
        v = self.vertex_count
        return A.read(self.severity, v), A.read(self.normal, v)

    def process(self, time: float) -> int:
        """Crush, split and clean up; returns the number of vertices created plus tets converted."""
        failing_count = self.detect()
        topo, co = self.topology, self.cohesive
        crushed = np.zeros(0, dtype=np.int64)
        bound = None
        if np.isfinite(self.crush).any() or self.mohr_coulomb.any():
            bound = A.read(self.tet_bound)
            crushed = np.flatnonzero(topo.alive & (bound >= self.crush * self.model.tet_strength))
        new_faces = broken = np.zeros(0, dtype=np.int64)
        if co.any:
            tet_sigma = A.read(self.tet_sigma)
            if self.mohr_coulomb.any():
                crushed = np.union1d(crushed, self._mohr_coulomb(tet_sigma, bound))
            standing = topo.alive.copy()
            standing[crushed] = False
            new_faces = co.activate(tet_sigma, self.state.positions(topo.vertex_count), topo.tets, standing)
            broken = co.poll_broken()
        if failing_count == 0 and len(crushed) == 0 and len(new_faces) == 0 and len(broken) == 0:
            return 0
        cap = self.model.vertex_capacity
        if self.splitter is None:
            self.splitter = self._new_splitter()
        splitter = self.splitter
        start = splitter.vertex_count
        x, vel = np.zeros((cap, 3)), np.zeros((cap, 3))
        x[: topo.vertex_count] = self.state.positions(topo.vertex_count)
        vel[: topo.vertex_count] = self.state.velocities(topo.vertex_count)
        converted = self._convert(crushed, x, vel)
        # A crushed tet may have been the face that held two parts of a piece together: its corners
        # are checked for thin joins with the split neighbourhoods.
        joins = {int(v) for t in crushed for v in topo.tets[t]}
        joins |= {int(v) for v in co.corners_now(new_faces, splitter.tets).ravel()}
        touched = set()
        if failing_count:
            severity, normal = self.severities()
            failing = np.flatnonzero((severity >= 1.0) & (severity > self.floor[: topo.vertex_count]))
            failing = failing[np.argsort(-severity[failing], kind="stable")]
            unsplit = []
            for i in failing:
                if int(i) in touched:
                    continue   # a split next to it changed its stress: judge it again at the next check
                n = self._jittered(normal[i], self.jitter[self.vertex_body[topo.origin[i]]])
                j = splitter.split_node(int(i), n, x)
                if j is None:
                    unsplit.append(int(i))
                    continue
                x[j], vel[j] = x[i], vel[i]
                touched |= splitter.neighbourhood([int(i), j])
            if unsplit:
                # Failed but cannot split (all its tets on one side, e.g. on a support): look again only
                # once its severity has grown by 5%.
                self.floor[unsplit] = 1.05 * severity[unsplit]
                A.upload(self.node_floor, self.floor)
        for j in splitter.separate_thin_joins(sorted(touched | joins)):
            x[j], vel[j] = x[splitter.parent[j]], vel[splitter.parent[j]]
        created = splitter.vertex_count - start
        if created or converted or len(new_faces) or len(broken):
            topo.tets = splitter.tets.copy()
            table = FaceTable(topo.alive_tets)      # one face sort for the fragments and the boundary
            self.labels = self._fragment_labels(table)
            was = topo.alive.copy()
            small = self._convert(self._small_fragments(), x, vel)
            if small:
                # The alive tets were renumbered. Where whole fragments went, the others stay as they were.
                keep = topo.alive[was]
                lost = np.unique(self.labels[~keep])
                if np.isin(self.labels[keep], lost).any():
                    table = FaceTable(topo.alive_tets)
                    self.labels = self._fragment_labels(table)
                else:
                    table = table.take(keep)
                    self.labels = np.unique(self.labels[keep], return_inverse=True)[1].astype(np.int32)
            converted += small
            self._apply(start, x, vel, time, new_faces, table)
        return created + converted

    def _new_splitter(self) -> NodeSplitter:
        topo, co = self.topology, self.cohesive
        return NodeSplitter(topo.tets, topo.vertex_count, self.model.vertex_capacity, cut=co.cut if co.any else None)

    def _fragment_labels(self, table=None) -> np.ndarray:
        """Per alive tet; tets across a cohesive face that still holds belong to one fragment."""
        topo = self.topology
        joined = None
        if self.cohesive.any:
            index = np.cumsum(topo.alive) - 1
            joined = index[self.cohesive.joined_pairs(topo.alive)]
        return fragment_labels(topo.alive_tets, joined, table)

    def _mohr_coulomb(self, tet_sigma: np.ndarray, bound: np.ndarray) -> np.ndarray:
        """Cohesive tets that crush: s1 / f_t - s3 / f_c >= 1 with compression dominating."""
        cand = np.flatnonzero(self.topology.alive & self.mohr_coulomb & (bound >= 0.5 * self.f_c))
        if not len(cand):
            return cand
        s = np.linalg.eigvalsh(tet_sigma[cand])
        s1, s3 = s[:, 2] / self.f_t[cand], -s[:, 0] / self.f_c[cand]
        return cand[(s1 + s3 >= 1.0) & (s3 >= s1)]

    def _small_fragments(self) -> np.ndarray:
        """Alive tets in fragments of at most their body's min_fragment_tets tets."""
        limit = np.array([d.min_fragment_tets if d is not None else 0 for d in self.debris])
        alive_index = np.flatnonzero(self.alive)
        size = np.bincount(self.labels)[self.labels]
        small = size <= limit[self.model.tet_body[alive_index]]
        return alive_index[small]

    def _convert(self, tets: np.ndarray, x: np.ndarray, vel: np.ndarray) -> int:
        """Turn the given alive tets into debris particles and dust, in the order given: a cohesive
        tet's faces against tets converted before it count as free surface; a tet whose particles do not
        fit in the budget goes to dust."""
        topo, model = self.topology, self.model
        tets = np.asarray(tets, dtype=np.int64)
        tets = tets[topo.alive[tets]]
        tets = tets[[self.debris[b] is not None for b in model.tet_body[tets]]]
        if not len(tets):
            return 0
        energy = self.stress_energy()[1][tets]      # Simulation._readout: computed once per state
        corners = topo.tets[tets]
        xs, vs = x[corners], vel[corners]
        mass, volume = model.tet_mass[tets], model.tet_rest_volume[tets]
        body = model.tet_body[tets]
        cohesive = self.cohesive.tet_is_cohesive[tets]
        parts: list = [None] * len(tets)             # (batch, index in it) per tet that converts
        spent = np.full(len(tets), np.nan)           # nan: taken from the kinetic energy below
        for b in np.unique(body):
            k = np.flatnonzero((body == b) & ~cohesive)
            if len(k):
                made = debris_from_tets(self.debris[b], tet_mass=mass[k], rest_volume=volume[k], x=xs[k], v=vs[k],
                                        rng=self.rng, strain_energy=energy[k])
                for j, i in enumerate(k):
                    parts[i] = (made, j)
            k = np.flatnonzero((body == b) & cohesive)
            if len(k):
                self._crush(b, k, tets, parts, spent, mass, volume, xs, vs, energy)
        # The particle budget, in order: a tet that does not fit goes to dust.
        counts = {}
        for p in parts:
            if p is not None and id(p[0]) not in counts:
                counts[id(p[0])] = p[0].counts()
        count = np.array([0 if p is None else counts[id(p[0])][p[1]] for p in parts])
        room = self.particles.room()
        dropped = np.zeros(len(tets), dtype=bool)
        for i in np.flatnonzero([p is not None for p in parts]):
            if count[i] > room:
                self.particles.note_dropped()
                dropped[i] = True
            else:
                room -= count[i]
        if dropped.any():
            k = np.flatnonzero(dropped)
            dust = dust_of(mass[k], vs[k])
            for j, i in enumerate(k):
                parts[i] = (dust, j)
            spent[k] = np.nan
        done = np.flatnonzero([p is not None for p in parts])
        if not len(done):
            return 0
        pieces = gather([parts[i] for i in done])
        loose = np.isnan(spent[done])
        spent[done[loose]] = corner_kinetic(mass[done[loose]], vs[done[loose]]) + energy[done[loose]] \
            - pieces.kinetic()[loose]
        self.crushing_energy += float(spent[done].sum())
        tint = 1.0 + 0.08 * self.rng.uniform(-1.0, 1.0, size=(len(pieces.radius), 1))
        color = np.clip(self.debris_color[body[done][pieces.owner]] * tint, 0.0, 1.0)
        self.debris_mass += float(pieces.mass.sum())
        self.dust_mass += float(pieces.dust_mass.sum())
        self.dust_momentum += pieces.dust_momentum.sum(axis=0)
        converted = tets[done]
        topo.alive[converted] = False
        for t in converted.tolist():
            self.splitter.remove_tet(t)
        if len(pieces.radius):
            self.particles.add(pieces.pos, pieces.vel, pieces.radius, pieces.mass, color)
        self.converted += len(converted)
        return len(converted)

    def _crush(self, b, k, tets, parts, spent, mass, volume, xs, vs, energy) -> None:
        """crushed_tets of body b's cohesive tets at positions k of `tets`, each crediting the faces it
        shares with the tets that convert before it; those that cannot pay stay (parts[i] None)."""
        co, alive = self.cohesive, self.topology.alive
        gone_at = np.full(len(alive), NEVER, dtype=np.int64)     # the position at which a tet converts
        gone_at[tets] = np.arange(len(tets))
        used = np.zeros(len(tets))
        todo = k
        while len(todo):
            used[todo] = co.free_areas(tets[todo], alive, gone_at, todo)
            made, paid, taken, _ = crushed_tets(self.debris[b], tet_mass=mass[todo], rest_volume=volume[todo],
                                                x=xs[todo], v=vs[todo], rng=self.rng, strain_energy=energy[todo],
                                                fracture_energy=self.fracture_energy[tets[todo]],
                                                free_surface=used[todo])
            for j, i in enumerate(todo[paid]):
                parts[i] = (made, j)
            spent[todo[paid]] = taken
            if paid.all():
                return
            gone_at[tets[todo[~paid]]] = NEVER
            # A tet that paid with the credit of a face against one that did not pays again without it.
            kept = k[[parts[i] is not None for i in k]]
            todo = kept[co.free_areas(tets[kept], alive, gone_at, kept) < used[kept]]
            for i in todo:
                parts[i] = None

    def _publish_surfaces(self) -> None:
        """The topology's boundary triangles to debris (against body surfaces) and to contact between
        pieces (each triangle and vertex labelled with its fragment)."""
        topo = self.topology
        size = triangle_size(self.model.rest_pos[topo.origin[topo.faces]]) if len(topo.faces) else None
        self.particles.set_faces(size)
        if self.contact is not None:
            vertex_label = np.full(topo.vertex_count, -1, dtype=np.int32)
            vertex_label[topo.alive_tets.ravel()] = np.repeat(self.labels, 4)
            self.contact.set_surfaces(topo.faces, self.labels[topo.face_owner], vertex_label, size)

    def _jittered(self, n: np.ndarray, max_angle: float) -> np.ndarray:
        if max_angle <= 0.0:
            return n
        axis = np.cross(n, self.rng.normal(size=3))
        axis /= max(np.linalg.norm(axis), 1e-300)
        angle = self.rng.uniform(0.0, max_angle)
        # Rodrigues' rotation of n about an axis perpendicular to it.
        return n * math.cos(angle) + np.cross(axis, n) * math.sin(angle)

    def _apply(self, start: int, x: np.ndarray, vel: np.ndarray, time: float, new_faces: np.ndarray,
               table) -> None:
        """The host topology after a pass: new vertices inherit origin and pinning from their source
        (itself maybe new); masses re-lumped (converted tets' mass went to debris); then one upload.
        `table`: the alive tets' FaceTable."""
        topo, splitter = self.topology, self.splitter
        new = [(j, splitter.parent[j]) for j in range(start, splitter.vertex_count)]
        v_old = topo.vertex_count
        origin = np.concatenate([topo.origin, np.zeros(len(new), dtype=np.int64)])
        pinned = np.concatenate([topo.pinned[:v_old], np.zeros(len(new), dtype=bool)])
        for (j, s) in new:
            origin[j] = origin[s]
            pinned[j] = pinned[s]
        topo.vertex_count = splitter.vertex_count
        topo.origin, topo.pinned = origin, pinned
        topo.relump()
        co = self.cohesive
        holding = None
        if co.any:
            tet_label = np.full(topo.tet_count, -1, dtype=np.int64)
            tet_label[topo.alive] = self.labels
            co.sync(new_faces, topo.tets, topo.origin, topo.alive, tet_label, topo.mass,
                    self.spring_dt or self.state.dt)
            holding = co.rest_keys[co.active[co.state[co.active] == ACTIVE]]
        self._refresh()
        topo.update_faces(table)
        self._publish_surfaces()
        self.broken_faces, self.crack_area = self.cracks.stats(topo.faces, topo.origin, holding)
        topo.upload()
        # Only the new vertices' rows changed (copies of their sources).
        self.state.set_rows(start, x[start: topo.vertex_count], vel[start: topo.vertex_count])
        self.splits += len(new)
        if self.first_fracture_time is None:
            self.first_fracture_time = time
