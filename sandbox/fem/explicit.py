"""Explicit symplectic Euler stepper: one thin launcher per kernel of kernels.py, each owning its
argument list once, fed from the bundles (model, topology, state, contact, impactors, supports, screen).

Policies (measured by `sandbox bench`): on the CPU, many whole substeps run in one launch of
`kernels.step_threads`, on every CPU thread ("threads") or on one ("serial", and meshes below
THREADS_FROM tets): a launch, and the thread pool's wake-up, cost more than a small mesh's substep, so
the workers meet at spin barriers inside the launch instead of at launches. Both give the same result
bit for bit, on any number of threads. A GPU runs a few parallel kernels per substep ("parallel"). Either
way the result does not depend on how substeps are grouped into launches: checks, paths and the contact
lists' windows all count substeps from the run's start.
"""
from __future__ import annotations

import numpy as np

from .. import runtime
from ..errors import BadInput
from . import arrays as A
from . import body_contact, kernels
from .kernels import STEP_ITERATIONS

THREADS_FROM = 128         # tets; smaller meshes step faster on one thread (sandbox bench: 60 tets 0.9x, 252 1.2x)
TETS_PER_WORKER = 1024     # a worker more per this many tets beyond two (at most one per CPU thread)
SERIAL_CHUNK = A.PATH_SLOTS  # substeps per launch (so Ctrl-C is seen between launches); paths fit
EXACT_ITERATIONS = 64      # for stress, energy and force read-outs: converged rotation
POLICIES = ("auto", "serial", "threads", "parallel")


class ExplicitStepper:
    def __init__(self, model, tets, topology, impactors, supports, contact, screen, cohesive, *,
                 policy: str = "auto", is_gpu: bool = False):
        if policy not in POLICIES:
            raise BadInput(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}")
        if policy == "threads" and is_gpu:
            raise BadInput("policy 'threads' runs on the CPU only (a GPU runs the 'parallel' policy)")
        threads = 1 if is_gpu else runtime.current().threads     # Taichi's thread pool (runtime.ensure)
        if policy == "auto":
            policy = "parallel" if is_gpu else "threads" if threads > 1 and model.tet_count >= THREADS_FROM else "serial"
        self.policy = policy
        # step_threads: its workers (one per thread, fewer on small meshes), its counters and its scalars
        self.workers = 1 if policy == "serial" else max(1, min(threads, max(2, model.tet_count // TETS_PER_WORKER)))
        self.sync = A.new(A.ti.i32, kernels.THREAD_SYNC)
        self.params = A.new(None, len(kernels.THREAD_PARAMS))
        self._params = None
        self.serial_sums = not is_gpu          # order-dependent sums serialized on the CPU
        self.model, self.tets, self.topology = model, tets, topology
        self.impactors, self.supports, self.contact, self.screen = impactors, supports, contact, screen
        self.cohesive = cohesive                                  # CohesiveFaces: the active list
        self.gravity = A.vec3(*model.gravity)
        g = model.ground
        # (height, friction, restitution, present, impedance Z [Pa s/m], spring k [Pa/m]); Z = 0: rigid
        self.ground = (0.0, 0.0, 0.0, 0, 0.0, 0.0) if g is None else (
            float(g.height), float(g.friction), float(g.restitution), 1, float(g.impedance), float(g.stiffness))
        self.check_every = int(model.check_every)
        self.corner_force = A.new(A.vec3, 4 * model.tet_count)    # (4E,) [N] per tet corner, per substep
        self.touched = A.new(A.ti.i32, model.vertex_capacity)    # (C,) vertices touching an impactor
        self.footprint = A.new(None, model.vertex_capacity, fill=0.0)  # (C,) [m^2] on an impedance ground
        self.stress = A.new(A.mat3, model.tet_count)             # (E,) [Pa] read-out
        self.cohesive_force = A.new(A.vec3, model.vertex_capacity, fill=0.0)  # (C,) [N], cleared each substep
        # Energy ledger, summed since the start [J]: damping per tet; per vertex, what the ground took and
        # minus the work of the body-contact and cohesive forces.
        self.damping_work = A.new(None, model.tet_count, fill=0.0)   # (E,)
        self.damping_stress = A.new(A.mat3, model.tet_count, fill=0.0)  # (E,) [Pa] the last substep's
        self.ledger = A.new(A.vec4, model.vertex_capacity, fill=0.0)  # (C,) (ground, contact, cohesive, support)
        self.support_impulse = A.new(A.vec3, model.vertex_capacity, fill=0.0)  # (C,) [N s] a moving support's
        self.start_v = A.new(A.vec3, model.vertex_capacity, fill=0.0)  # (C,) [m/s] before the vertex update
        self.energy = A.new(None, model.tet_count)               # (E,) [J] read-out
        self._contact_until = -1          # substep up to which the contact pair lists hold

    def _window(self, state, n: int) -> int:
        """Substeps (at most n) the next launch may run: the contact pair lists must stay valid."""
        c = self.contact
        if not c.active:
            return n
        if c.stale or self._contact_until <= state.step:
            # Rebuilt at least every chunk; within one, gravity and impactors can speed a point up.
            dt = state.dt
            v = self.topology.vertex_count
            x, vel = state.positions(v), state.velocities(v)
            horizon = SERIAL_CHUNK * dt
            fall = float(np.linalg.norm(self.model.gravity)) * horizon
            # Impactors that cannot reach the bodies' box within the longest window do not bound it.
            body = float(np.sqrt((vel * vel).sum(axis=1)).max(initial=0.0)) + fall
            near = self.impactors.max_speed((x.min(axis=0), x.max(axis=0)), horizon, body) if v else 0.0
            window = min(c.refresh(x, vel, fall + near), horizon)
            self._contact_until = state.step + max(1, int(window / dt + 1e-9))
        return max(1, min(n, self._contact_until - state.step))

    def _prepare_paths(self, state, n: int) -> None:
        self.impactors.prepare_path(state.time, state.dt, n)
        self.supports.prepare(state.time, state.dt, n)

    def step(self, state, substeps: int) -> tuple[int, bool]:
        """Advance `state` by up to `substeps` substeps of state.dt. Returns how many were done (fewer when
        the fracture screen's flag was up at a check, every `check_every` substeps) and whether it was."""
        done = 0
        while done < substeps:
            n = self._window(state, min(SERIAL_CHUNK, substeps - done))
            self._prepare_paths(state, n)
            k = self._launch_parallel(state, n) if self.policy == "parallel" else self._launch_threads(state, n)
            done += abs(k)
            state.step += abs(k)
            if k < 0:
                return done, True
        return done, False

    def _launch_threads(self, state, n: int) -> int:
        """n substeps in one launch of step_threads on self.workers threads (one: the serial policy); stops
        after a check that finds the flag up (negated count)."""
        m, t, c, im, sc, co = self.tets, self.topology, self.contact, self.impactors, self.screen, self.cohesive
        gh, gf, gr, has, gz, gk = self.ground
        params = (state.dt, *self.gravity, c.thickness, gh, gf, gr, has, gz, gk, STEP_ITERATIONS)
        if params != self._params:
            A.upload(self.params, np.array(params, dtype=np.float64))
            self._params = params
        return kernels.step_threads(
            self.workers, self.sync, self.touched, self.start_v, self.params, n, state.step, self.check_every, m.tet_count,
            t.vertex_count, state.x, state.v, t.tet, m.Dm_inv, t.tet_rest_volume, m.lame, m.damping, state.rotation,
            t.vertex_mass, t.vertex_gravity, t.vertex_pinned, t.adj_offset, t.adj_corner, self.corner_force,
            m.criterion, sc.threshold, sc.flag, im.count, im.table, im.impulse, im.path, t.vertex_contact, c.count,
            c.cv_vertex, c.cv_normal, c.cv_offset, c.cand_face, t.face, t.vertex_omega, c.depth_state, c.slip,
            c.contact_force, t.vertex_support, t.vertex_rest, self.supports.path, t.face_offset, t.face_adj,
            self.footprint, self.damping_work, self.damping_stress, co.count, co.vertex, co.param, co.history,
            self.cohesive_force, self.ledger, self.support_impulse)

    def _launch_parallel(self, state, n: int) -> int:
        """n substeps of a few parallel kernels each (contact, forces, footprints on an impedance ground,
        the vertex update, impactors); stops after a check that finds the flag up (negated count)."""
        t, c, im, sc, co = self.topology, self.contact, self.impactors, self.screen, self.cohesive
        gh, gf, gr, has, gz, gk = self.ground
        for s in range(n):
            if c.count:
                body_contact.compute_contact_forces(
                    self.serial_sums, c.count, state.dt, c.thickness, c.cv_vertex, c.cv_normal, c.cv_offset,
                    c.cand_face, t.face, state.x, state.v, t.vertex_mass, t.vertex_pinned, t.vertex_contact,
                    t.vertex_omega, c.depth_state, c.slip, c.contact_force)
            self.compute_corner_forces(state, STEP_ITERATIONS, sc, store=True)
            if co.count:
                kernels.compute_cohesive_forces(self.serial_sums, co.count, state.x, co.vertex, co.param, co.history,
                                                self.cohesive_force, sc.flag)
            if gz > 0.0:
                kernels.compute_footprints(t.vertex_count, state.x, t.face, t.face_offset, t.face_adj,
                                           self.footprint)
            kernels.integrate_vertices(
                t.vertex_count, state.dt, self.gravity, gh, gf, gr, has, gz, gk, state.x, state.v, t.vertex_mass,
                t.vertex_gravity, t.vertex_pinned, t.adj_offset, t.adj_corner, self.corner_force, c.contact_force,
                t.vertex_support, t.vertex_rest, self.supports.path, self.footprint, self.cohesive_force, self.ledger,
                self.support_impulse, s, int(im.count > 0), self.start_v)
            if im.count:
                kernels.collide_vertices_impactors(self.serial_sums, t.vertex_count, state.dt, state.x, state.v,
                                                   t.vertex_mass, t.vertex_pinned, im.count, im.table, im.impulse,
                                                   t.vertex_contact, self.touched, self.ledger, self.start_v,
                                                   self.cohesive_force, c.contact_force)
                kernels.integrate_impactors(im.count, state.dt, self.gravity, has, gh, gf, gr, im.table, im.impulse,
                                            im.path, s)
            if sc.active and (state.step + s + 1) % self.check_every == 0 and sc.raised():
                return -(s + 1)
        return n

    def compute_corner_forces(self, state, iterations: int, screen, store: bool) -> None:
        m, t = self.tets, self.topology
        kernels.compute_corner_forces(m.tet_count, state.dt, state.x, state.v, t.tet, m.Dm_inv, t.tet_rest_volume,
                                      m.lame, m.damping, state.rotation, iterations, self.corner_force, m.criterion,
                                      screen.threshold, screen.flag, self.damping_work, self.damping_stress, store)

    # ------------------------------------------------------------------------------------ read-outs
    # None of these changes the state: the rotation is converged from the warm start, not stored.
    def corner_forces(self, state, screen_off) -> np.ndarray:
        """Elastic + damping forces per tet corner [N], (E, 4, 3), at `state`."""
        self.compute_corner_forces(state, EXACT_ITERATIONS, screen_off, store=False)
        return A.read(self.corner_force).reshape(-1, 4, 3)

    def reset_ledger(self) -> None:
        """Start the energy ledger over (after `Simulation.settle`, whose velocity resets book nothing)."""
        for arr in (self.damping_work, self.damping_stress, self.ledger, self.support_impulse):
            arr.fill(0.0)

    def spent(self) -> dict:
        """Energy the step has taken out so far [J]: Rayleigh damping, the ground, body and impactor
        contact (the vertices' side; the impactors' side is theirs), and minus the cohesive forces' work
        (the faces' spent plus stored energy); and the work moving supports did."""
        ledger = A.read_rows(self.ledger, self.topology.vertex_count)
        return {"damping": float(A.read(self.damping_work).sum()), "ground": float(ledger[:, 0].sum()),
                "contact": float(ledger[:, 1].sum()), "cohesive": float(ledger[:, 2].sum()),
                "supports": float(ledger[:, 3].sum())}

    def support_loads(self, motions: int) -> tuple[np.ndarray, np.ndarray]:
        """Per support motion, summed in vertex order over its pinned vertices since the start: the work it
        did (motions,) [J] and the impulse it gave (motions, 3) [N s], so that the mean reaction over an
        interval is the impulse's change over the interval's length."""
        n = self.topology.vertex_count
        which = self.model.vertex_support[self.topology.origin[:n]]
        work, impulse = np.zeros(motions), np.zeros((motions, 3))
        ledger, given = A.read_rows(self.ledger, n)[:, 3], A.read_rows(self.support_impulse, n)
        for k in range(motions):
            mine = which == k
            work[k], impulse[k] = ledger[mine].sum(), given[mine].sum(axis=0)
        return work, impulse

    def stress_energy(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Cauchy stress (E, 3, 3) [Pa] and elastic energy (E,) [J] per tet, at `state`."""
        m, t = self.tets, self.topology
        kernels.compute_stress_energy(m.tet_count, state.x, t.tet, m.Dm_inv, t.tet_rest_volume, m.lame,
                                      state.rotation, EXACT_ITERATIONS, self.stress, self.energy)
        return A.read(self.stress), A.read(self.energy)
