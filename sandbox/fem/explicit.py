"""Explicit symplectic Euler stepper: thin launchers of the kernels in kernels.py.

Policy by mesh size (measured by `sandbox bench`): meshes below SERIAL_BELOW run many whole substeps in one
serial kernel launch (launch and thread-pool wake-up cost dominate); large meshes run two parallel
kernels per substep.
"""
from __future__ import annotations

import numpy as np

from . import body_contact, kernels
from .state import DeviceArrays
from ..errors import BadInput

SERIAL_BELOW = 40000       # tets; below this one fused serial launch beats two parallel ones (sandbox bench)
SERIAL_CHUNK = 256         # substeps per serial launch, so Ctrl-C is seen between launches
STEP_ITERATIONS = 8        # most Newton iterations of the rotation per substep (warm-started: one or two)
EXACT_ITERATIONS = 64      # for stress, energy and force read-outs: converged rotation
POLICIES = ("auto", "serial", "parallel")


class ExplicitStepper:
    def __init__(self, arrays: DeviceArrays, *, gravity, ground, impactors, policy: str = "auto",
                 is_gpu: bool = False, check_every: int = 1, contact: bool = True):
        if policy not in POLICIES:
            raise BadInput(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}")
        if policy == "auto":
            policy = "serial" if (arrays.tet_count < SERIAL_BELOW and not is_gpu) else "parallel"
        self.policy = policy
        self.a = arrays
        self.gravity = np.asarray(gravity, dtype=np.float64)
        self.ground = ground
        self.check_every = int(check_every)
        self.impactors = impactors
        self.time = 0.0      # simulated time of the state, for kinematic impactor paths
        self.contact = body_contact.BodyContact(arrays, enabled=contact)
        self._contact_until = -np.inf   # the contact pair lists hold until this time [s]

    def set_time(self, t: float) -> None:
        self.time = float(t)
        self.contact.stale = True

    def _window(self, dt: float, n: int) -> int:
        """Substeps (at most n) the next launch may run: the contact pair lists must stay valid."""
        c = self.contact
        if not c.active:
            return n
        if c.stale or self._contact_until - self.time < dt:
            # Rebuilt at least every chunk; within one, gravity and impactors can speed a point up.
            bound = float(np.linalg.norm(self.gravity)) * SERIAL_CHUNK * dt + self.impactors.max_speed()
            self._contact_until = self.time + min(c.refresh(self.a.positions(), self.a.velocities(), bound),
                                                  SERIAL_CHUNK * dt)
        return max(1, min(n, int((self._contact_until - self.time) / dt + 1e-9)))

    def _contact_args(self):
        c, a = self.contact, self.a
        return (c.count, c.thickness, c.cv_vertex, c.cv_normal, c.cv_offset, c.cand_face, a.face, a.vertex_omega,
                c.depth_state, c.slip, c.contact_force)

    def _ground_args(self):
        g = self.ground
        if g is None:
            return 0.0, 0.0, 0.0, 0
        return float(g.height), float(g.friction), float(g.restitution), 1

    def step(self, dt: float, substeps: int) -> tuple[int, bool]:
        """Advance up to `substeps` substeps of `dt` seconds. Returns how many were done (fewer when the
        fracture screen raised its flag, checked every `check_every` substeps) and whether it is up."""
        a = self.a
        gh, gf, gr, has = self._ground_args()
        gravity = kernels.vec3(*self.gravity)
        done = 0
        im = self.impactors
        if self.policy == "serial":
            while done < substeps:
                n = self._window(dt, min(SERIAL_CHUNK, substeps - done))
                im.prepare_path(self.time, dt, n)
                a.supports.prepare(self.time, dt, n)
                k = kernels.step_serial(n, self.check_every, a.tet_count, a.vertex_count, dt, gravity, gh, gf, gr,
                                        has, a.x, a.v, a.tet, a.Dm_inv, a.rest_volume, a.lame, a.beta, a.rotation,
                                        STEP_ITERATIONS, a.mass, a.gravity_scale, a.pinned, a.adj_offset,
                                        a.adj_corner, a.corner_force, a.tet_criterion, a.screen, a.flag, im.count,
                                        im.table, im.impulse, im.path, a.vertex_contact, *self._contact_args(),
                                        a.support, a.rest, a.supports.path)
                done += abs(k)
                self.time += abs(k) * dt
                if k < 0:
                    return done, True
            return done, False
        c = self.contact
        chunk_end = 0
        while done < substeps:
            if done == chunk_end:
                n = self._window(dt, min(SERIAL_CHUNK, substeps - done))
                im.prepare_path(self.time, dt, n)
                a.supports.prepare(self.time, dt, n)
                chunk_start, chunk_end = done, done + n
            if c.count:
                body_contact.compute_contact_forces(c.count, dt, c.thickness, c.cv_vertex, c.cv_normal, c.cv_offset, c.cand_face,
                                                    a.face, a.x, a.v, a.mass, a.pinned, a.vertex_contact,
                                                    a.vertex_omega, c.depth_state, c.slip, c.contact_force)
            kernels.compute_corner_forces(a.tet_count, a.x, a.v, a.tet, a.Dm_inv, a.rest_volume, a.lame,
                                          a.beta, a.rotation, STEP_ITERATIONS, a.corner_force, a.tet_criterion, a.screen,
                                          a.flag)
            kernels.integrate_vertices(a.vertex_count, dt, gravity, gh, gf, gr, has, a.x, a.v, a.mass,
                                       a.gravity_scale, a.pinned, a.adj_offset, a.adj_corner, a.corner_force,
                                       im.count, im.table, im.impulse, a.vertex_contact, c.contact_force,
                                       a.support, a.rest, a.supports.path, done - chunk_start)
            if im.count:
                kernels.integrate_impactors(im.count, dt, gravity, has, gh, gf, gr, im.table, im.impulse, im.path,
                                            done - chunk_start)
            done += 1
            self.time += dt
            if a.screening and done % self.check_every == 0 and a.flag_raised():
                return done, True
        return done, False

    def corner_forces(self) -> np.ndarray:
        """Elastic + damping forces per tet corner [N], (E, 4, 3), at the current state."""
        a = self.a
        kernels.compute_corner_forces(a.tet_count, a.x, a.v, a.tet, a.Dm_inv, a.rest_volume, a.lame,
                                      a.beta, a.rotation, EXACT_ITERATIONS, a.corner_force, a.tet_criterion,
                                      a.no_screen, a.scratch_flag)
        return a.corner_force.to_numpy().reshape(-1, 4, 3).astype(np.float64)

    def stress_energy(self) -> tuple[np.ndarray, np.ndarray]:
        """Cauchy stress (E, 3, 3) [Pa] and elastic energy (E,) [J] per tet."""
        a = self.a
        kernels.compute_stress_energy(a.tet_count, a.x, a.tet, a.Dm_inv, a.rest_volume, a.lame, a.rotation,
                                      EXACT_ITERATIONS, a.stress, a.energy)
        return a.stress.to_numpy().astype(np.float64), a.energy.to_numpy().astype(np.float64)
