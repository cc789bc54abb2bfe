"""Simulation: one run of a Scene. The step loop reads like the algorithm; kernels hold the math."""
from __future__ import annotations

import math

import numpy as np

from . import runtime
from .fem.model import Model
from .errors import BadInput, SimulationUnstable


class Simulation:
    """Simulate `scene` on `arch` (cpu | cuda | vulkan | auto).

    `cfl` scales the stable time step (<= 1); `policy` picks the kernel launch strategy
    (auto | serial | parallel). `precision` is f64 or f32 (default: f64 on the CPU, f32 on a GPU).
    `spare_impactors` reserves room for impactors added while running (`add_impactor`).

    >>> import sandbox as sb
    >>> scene = sb.Scene(name="drop", duration=0.1)
    >>> _ = scene.add_body(sb.shapes.Box(size=(0.1, 0.1, 0.1), center=(0, 0, 1)),
    ...                    material=sb.materials.RUBBER, elements=64)
    >>> sim = sb.Simulation(scene)
    >>> sim.advance(0.1)
    >>> round(float(sim.snapshot()["vertex_pos"][:, 2].mean()), 3)   # 1 - g t^2 / 2
    0.951
    """

    def __init__(self, scene, arch: str = "cpu", *, cfl: float = 0.5, policy: str = "auto",
                 precision: str | None = None, spare_impactors: int = 0):
        if not (isinstance(cfl, (int, float)) and 0.0 < cfl <= 1.0):
            raise BadInput(f"cfl must be in (0, 1], got {cfl!r}")
        self.scene = scene
        self.runtime = runtime.ensure(arch, precision)
        from .fem.explicit import ExplicitStepper
        from .fem.state import DeviceArrays
        from .debris.system import PARTICLE_DT, ParticleSystem
        from .fracture.process import Fracturing

        self.model = Model.build(scene)
        self.arrays = DeviceArrays(self.model)
        from .impactors import ImpactorSet

        self.impactors = ImpactorSet(scene.impactors, self.arrays.fp, spare=spare_impactors)
        self.stepper = ExplicitStepper(self.arrays, gravity=scene.gravity, ground=scene.ground,
                                       impactors=self.impactors, policy=policy, is_gpu=self.runtime.is_gpu,
                                       check_every=self.model.check_every, contact=scene.body_contact)
        self.particles = ParticleSystem(scene.particle_budget, self.arrays.fp)
        self._particle_dt = PARTICLE_DT
        self._particle_lag = 0.0      # simulated time the particles are behind the bodies [s]
        self.fracture = Fracturing(self.model, self.arrays, scene, self.particles,
                                   energy=lambda: self.stepper.stress_energy()[1], contact=self.stepper.contact)
        # Detection does ~10x a step's work per tet: parallel pays off on far smaller meshes.
        self.fracture.serial = self.stepper.policy == "serial" and self.model.tet_count < 4000
        if self.fracture.gravity_mode_active:
            self.arrays.set_gravity_scale(self.fracture.gravity_scale)
        self.dt = self.model.stable_dt(cfl)
        self.time = 0.0
        self.steps = 0
        self.interrupt_requested = False   # set by run()'s signal handler; honoured between chunks
        self._speed_limit = max(1e3, 20.0 * float(self.model.tet_wave_speed.max()),
                                20.0 * float(np.abs(self.model.vertex_vel0).max(initial=0.0)))

    # ------------------------------------------------------------------------------------ stepping
    def advance(self, seconds: float, *, sync_particles: bool = True) -> None:
        """Advance the simulated time by `seconds`, in equal substeps no longer than `dt`.

        The debris particles step every PARTICLE_DT; `sync_particles` brings them up to the bodies' time
        at the end. Without it (the play window's short advances) they may stay up to PARTICLE_DT behind,
        and step when they fall due, in one step up to 5% longer than PARTICLE_DT rather than two halves.
        """
        if not (isinstance(seconds, (int, float)) and seconds >= 0 and math.isfinite(seconds)):
            raise BadInput(f"seconds must be a finite number >= 0, got {seconds!r}")
        if seconds == 0:
            return
        substeps = max(1, math.ceil(seconds / self.dt - 1e-9))
        h = seconds / substeps
        start = self.time
        done = 0
        while done < substeps:
            if self.interrupt_requested:
                self.time = start + done * h
                raise KeyboardInterrupt("interrupted")
            n = substeps - done
            if not sync_particles and self.particles.count:
                # Stop where the particles fall due, so that they take one step of PARTICLE_DT, not two halves.
                n = min(n, max(1, math.ceil((self._particle_dt - self._particle_lag) / h - 1e-9)))
            k = self._step(h, n)
            done += k
            self.time = start + done * h
            self._particle_lag += k * h
            if self._particle_lag >= self._particle_dt:
                self._step_particles(overshoot=0.0 if sync_particles else 0.05)
        self.time = start + seconds
        if sync_particles:
            self._step_particles()
        self._check_stable()

    def add_impactor(self, impactor) -> int:
        """Add a dynamic `Impactor` at the current time (a shot); returns its row in the impactor table.
        Needs `spare_impactors`; once they are used up, the oldest added impactor is replaced."""
        k = self.impactors.spawn(impactor)
        self.stepper.contact.stale = True     # a new fast body: the contact lists' safe window changes
        return k

    def _step_particles(self, overshoot: float = 0.0) -> None:
        """Bring the debris particles up to the bodies' time."""
        self.particles.step(self._particle_lag, self.scene.gravity, self.scene.ground, self.scene.air_drag,
                            self.impactors, self.arrays, overshoot=overshoot)
        self._particle_lag = 0.0

    def _step(self, h: float, substeps: int) -> int:
        """Up to `substeps` substeps; a fracture pass when the screen flag went up. Returns substeps done."""
        done, flagged = self.stepper.step(h, substeps)
        self.steps += done
        if flagged and self.arrays.screening:
            self.fracture.process(self.time + done * h)   # its kernel lowers the flag
        return done

    def settle(self, max_seconds: float = 5.0, tolerance: float = 1e-10, chunk: int = 10) -> float:
        """Static equilibrium by dynamic relaxation with kinetic damping (Cundall 1976).

        Steps without advancing `time`, zeroing every velocity each time the kinetic energy peaks,
        until it falls below `tolerance` x the elastic energy. Returns the pseudo-time spent [s].
        """
        previous, spent = 0.0, 0.0
        while spent < max_seconds:
            spent += self._step(self.dt, chunk) * self.dt
            kinetic = self._kinetic()
            if kinetic < previous:
                self.arrays.set_velocities(np.zeros((self.arrays.vertex_count, 3)))
                elastic = float(self.stepper.stress_energy()[1].sum())
                if kinetic <= tolerance * max(elastic, 1e-300):
                    break
                kinetic = 0.0
            previous = kinetic
        self.stepper.set_time(self.time)   # pseudo-time does not move kinematic impactors
        self._check_stable()
        return spent

    def _kinetic(self) -> float:
        v = self.arrays.velocities()
        return float(0.5 * np.sum(self.fracture.mass * np.sum(v * v, axis=1)))

    def _check_stable(self) -> None:
        x, v = self.arrays.positions(), self.arrays.velocities()
        speed = np.sqrt(np.sum(v * v, axis=1))
        bad = ~np.isfinite(speed) | ~np.all(np.isfinite(x), axis=1) | (speed > self._speed_limit)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            rest = self.fracture.origin[i]
            body = next(b for b in self.model.bodies if b.vertex_start <= rest < b.vertex_stop)
            raise SimulationUnstable(
                f"unstable at t={self.time:.6g} s: vertex {i} of body {body.name!r} ({body.material.name}) "
                f"reached speed {speed[i]:.3g} m/s (limit {self._speed_limit:.3g}); dt={self.dt:.3g} s, "
                f"min tet quality {body.min_quality:.3f}. Try a smaller cfl or a coarser/better mesh.")

    # ------------------------------------------------------------------------------------- reading
    def snapshot(self, stress: bool = True) -> dict[str, np.ndarray]:
        """Numpy copies of the state (see DESIGN.md section 5). `stress=False` leaves the per-tet stress
        at zero and skips its kernel (the play window in the colour modes that do not show it)."""
        fr, ps = self.fracture, self.particles
        alive = fr.alive
        tet_stress = self.stepper.stress_energy()[0][alive] if stress else np.zeros((int(alive.sum()), 3, 3))
        return {
            "time": self.time,
            "vertex_pos": self.arrays.positions(),
            "vertex_vel": self.arrays.velocities(),
            "vertex_mass": fr.mass.copy(),
            "vertex_origin": fr.origin.copy(),
            "tets": fr.tets[alive].copy(),
            "tet_body": self.model.tet_body[alive].copy(),
            "tet_stress": tet_stress,
            "fragment_id": fr.labels.copy(),
            "particle_pos": ps.positions(),
            "particle_vel": ps.velocities(),
            "particle_radius": ps.host_radius.copy(),
            "particle_mass": ps.host_mass.copy(),
            "particle_color": ps.host_color.copy(),
            **self._impactor_snapshot(),
        }

    def _impactor_snapshot(self) -> dict:
        im = self.impactors
        s = im.state() if im.count else {"pos": np.zeros((0, 3)), "vel": np.zeros((0, 3)),
                                         "quat": np.zeros((0, 4)), "omega": np.zeros((0, 3))}
        return {"impactor_pos": s["pos"], "impactor_vel": s["vel"], "impactor_quat": s["quat"],
                "impactor_omega": s["omega"], "impactor_radius": im.sphere_radius()}

    def metrics(self) -> dict:
        """Summary numbers of the current state: counts, energies [J], momenta, mass [kg]."""
        fr, ps = self.fracture, self.particles
        x, v, m = self.arrays.positions(), self.arrays.velocities(), fr.mass
        _, energy = self.stepper.stress_energy()
        energy = energy[fr.alive]
        fragment_masses = np.bincount(fr.labels, weights=self.model.tet_mass[fr.alive]) if len(fr.labels) \
            else np.zeros(0)
        g = np.array(self.scene.gravity)
        px, pv, pm = ps.positions(), ps.velocities(), ps.host_mass
        ik, ig, ip, il = self.impactors.energy_momentum(g)
        # Total mass: what the bodies still hold, the particles, and the dust.
        total_mass = float(m.sum() + pm.sum() + fr.dust_mass)
        expected = self.model.total_mass
        return {
            "scene": self.scene.name,
            "elements": self.model.tet_count,
            "vertices": self.model.vertex_count,
            "seed": int(self.scene.seed),
            "arch": self.runtime.actual,
            "time": self.time,
            "dt": self.dt,
            "steps": self.steps,
            "fragments": len(fragment_masses),
            "largest_fragment_fraction": float(fragment_masses.max() / self.model.total_mass)
            if len(fragment_masses) else 0.0,
            "fragment_masses": sorted(fragment_masses.tolist(), reverse=True),
            "broken_faces": fr.broken_faces,
            "crack_area": fr.crack_area,
            "first_fracture_time": fr.first_fracture_time,
            "total_mass": total_mass,
            "mass_error": abs(total_mass - expected) / expected,
            "debris_particles": ps.count,
            "debris_mass": fr.debris_mass,
            "dust_mass": fr.dust_mass,
            "debris_dropped": ps.dropped,
            "converted_tets": fr.converted,
            "energy": {
                "kinetic": float(0.5 * np.sum(m * np.sum(v * v, axis=1)) + 0.5 * np.sum(pm * np.sum(pv * pv, axis=1))
                                 + ik),
                "elastic": float(energy.sum()),
                "gravity": float(-np.sum(m * (x @ g)) - np.sum(pm * (px @ g)) + ig),
            },
            # Bodies, particles and dust (dust leaves the simulation with its momentum at conversion).
            "linear_momentum": ((m[:, None] * v).sum(axis=0) + (pm[:, None] * pv).sum(axis=0)
                                + fr.dust_momentum + ip).tolist(),
            "angular_momentum": (np.cross(x, m[:, None] * v).sum(axis=0)
                                 + np.cross(px, pm[:, None] * pv).sum(axis=0) + il).tolist(),
            "impactor_momentum": ip.tolist(),
            "min_tet_quality": float(min(b.min_quality for b in self.model.bodies)),
        }
