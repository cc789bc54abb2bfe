"""Simulation: one run of a Scene. The step loop reads like the algorithm; kernels hold the math."""
from __future__ import annotations

import math

import numpy as np

from . import runtime
from .errors import BadInput, SimulationUnstable, is_integer, is_real
from .fem.model import Model


FRAME_QUANTUM = 1.0 / 1200.0   # s: the frame intervals of 10, 12, 15, 20, 24, 25, 30, 48, 50, 60, 100, 120,
                               # 240 fps are whole multiples of it


def substep(stable: float) -> float:
    """The run's substep [s]: the longest that is at most the `stable` step and divides FRAME_QUANTUM, so
    frames at the common rates fall exactly on substeps (at most 1/n shorter, n = quantum / stable
    substeps, about 1% here); a stable step longer than the quantum is used as it is."""
    if stable >= FRAME_QUANTUM:
        return stable
    return FRAME_QUANTUM / math.ceil(FRAME_QUANTUM / stable - 1e-9)


INTEGRATORS = ("explicit", "implicit", "hybrid")
IMPLICIT_DT = 1.0 / 120.0   # s: the implicit step; divides FRAME_QUANTUM's frame intervals of 10 to 120 fps
HYBRID_HOLD = 0.05          # s: the hybrid stays explicit this long after a fracture pass or an impactor's approach
HYBRID_SPLITS = 8           # solves per implicit step beyond which the hybrid goes explicit (a solve at 1k tets: 3-10 ms;
                            # the explicit substeps of a 1/120 s step: ~110 ms; the margin is for finer meshes)
HYBRID_LOOK = 0.01          # s: while explicit, the hybrid looks at the scene this often (each look reads the state)
GHOST_SHARE = 0.1           # an implicit solve may stretch a spinning element by this x its cracking strain
GHOST_UNBREAKABLE = 1e-4    # ... or by this strain in a scene with nothing breakable

def check_integrator(name) -> None:
    """BadInput unless `name` is one of INTEGRATORS."""
    if name not in INTEGRATORS:
        raise BadInput(f"integrator must be one of {', '.join(INTEGRATORS)}, got {name!r}")


FRAGMENT_SIEVE = 0.005   # the share of the mass from which metrics()["large_fragments"] counts a fragment
CFL = 0.9           # default share of the stable step's bound taken (LS-DYNA's default scale factor of its element step)
STEP_FLOOR = 1e-9   # s: a stable step below this is a mesh problem (a sliver, a micron-sized body), not a run


def _worst_tet(model, dt: np.ndarray) -> tuple:
    """The tet that sets the step (least of the per-tet limits `dt`), described: body, index in it,
    place, altitude and quality: (body, text)."""
    from .mesh.tetmesh import tet_quality

    worst = int(np.argmin(dt))
    body = model.bodies[int(model.tet_body[worst])]
    q = float(tet_quality(model.rest_pos, model.tets[worst:worst + 1])[0])
    at = model.rest_pos[model.tets[worst]].mean(axis=0)
    return body, (f"tet {worst - body.tet_start} at ({at[0]:.3g}, {at[1]:.3g}, {at[2]:.3g}) m (altitude "
                  f"{model.tet_altitude[worst]:.3g} m, quality {q:.3g})")


def _check_step_floor(model, dt: np.ndarray) -> None:
    """BadInput naming the body and its worst tet when the stable step (the least of the per-tet limits
    `dt`) falls below STEP_FLOOR: such a run would take hours to days for a fraction of a second and
    says nothing while it does."""
    if dt.min() >= STEP_FLOOR:
        return
    body, tet = _worst_tet(model, dt)
    raise BadInput(f"body {body.name!r}: its stable time step is {dt.min():.3g} s, below the floor of {STEP_FLOOR:g} s "
                   f"({tet}); remesh it with fewer elements, scale it up, or remove the sliver")


SLOW_MESH = 10.0    # warn when the mesh's stable step is this many times shorter than a regular mesh's


def _warn_slow_mesh(model, cfl: float, dt: np.ndarray) -> None:
    """Warn when the worst element makes the stable step (the least of the per-tet limits `dt`)
    SLOW_MESH times shorter than the same bodies meshed regularly at the same counts would (Kuhn cubes
    of the mean tet volume, altitude a / sqrt 2 for a = (6 V)^(1/3)), naming that element: the run
    costs that many times more and says why."""
    step, regular = float(dt.min()), model.stable_dt(cfl, regular=True)
    if regular < SLOW_MESH * step:
        return
    import warnings

    body, tet = _worst_tet(model, dt)
    warnings.warn(f"body {body.name!r}: the stable step is {step:.3g} s, {regular / step:.0f}x shorter than a regular "
                  f"mesh of the same count would give ({regular:.3g} s), so the run takes {regular / step:.0f}x longer; "
                  f"the worst element is {tet}", stacklevel=3)


class Simulation:
    """Simulate `scene` on `arch` (cpu | cuda | vulkan | auto).

    `cfl` is the share of the stable step's bound taken (<= 1; fem/frequency.py; cohesive bodies take at
    most COHESIVE_CFL = 0.67 of theirs, fem/model.py); `policy` picks the kernel launch strategy
    (auto | serial | threads | parallel). `precision` is f64 or f32 (default: f64 on the CPU, f32 on a GPU).
    `spare_impactors` reserves room for impactors added while running (`add_impactor`).
    `integrator`: "explicit" (symplectic Euler at the stable step: stress waves, the default),
    "implicit" (backward Euler at `implicit_dt`, fem/implicit.py: unconditionally stable, dissipative),
    "hybrid" (explicit substeps while something is happening: an impactor near a body, a fracture
    pass in the last HYBRID_HOLD seconds, pieces in contact, fast spin or cohesive faces opening fast;
    implicit steps otherwise;
    `mode` says which runs now).

    >>> import sandbox as sb
    >>> scene = sb.Scene(name="drop", duration=0.1)
    >>> _ = scene.add_body(sb.shapes.Box(size=(0.1, 0.1, 0.1), center=(0, 0, 1)),
    ...                    material=sb.materials.RUBBER, elements=64)
    >>> sim = sb.Simulation(scene)
    >>> sim.advance(0.1)
    >>> round(float(sim.snapshot()["vertex_pos"][:, 2].mean()), 3)   # 1 - g t^2 / 2
    0.951
    """

    def __init__(self, scene, arch: str = "cpu", *, cfl: float = CFL, policy: str = "auto",
                 precision: str | None = None, spare_impactors: int = 0, integrator: str = "explicit",
                 implicit_dt: float = IMPLICIT_DT):
        if not (is_real(cfl) and 0.0 < cfl <= 1.0):
            raise BadInput(f"cfl must be in (0, 1], got {cfl!r}")
        check_integrator(integrator)
        if not (is_real(implicit_dt) and 1e-6 <= implicit_dt <= 0.1):
            raise BadInput(f"implicit_dt must be in [1e-06, 0.1] s, got {implicit_dt!r}")
        self.integrator = integrator
        self.scene = scene            # as given; after build the simulation reads only the model
        self.runtime = runtime.ensure(arch, precision)
        from .debris.system import ParticleSystem
        from .fem.body_contact import BodyContact
        from .fem.explicit import ExplicitStepper
        from .fem.model import ModelArrays
        from .fem.state import State
        from .fem.supports import SupportMotion
        from .fem.topology import Topology
        from .fracture.process import Fracturing
        from .impactors import ImpactorSet

        model = self.model = Model.build(scene)
        tet_dt = model.tet_stable_dt(cfl)
        if integrator != "implicit":
            _check_step_floor(model, tet_dt)
            _warn_slow_mesh(model, cfl, tet_dt)
        self.tets = ModelArrays(model)                 # static per-tet data on the device
        self.topology = Topology(model)                # what fracture rewrites
        self.state = State(model, substep(float(tet_dt.min())) if integrator == "explicit" else float(implicit_dt))
        self.impactors = ImpactorSet(model.impactors, spare=spare_impactors)
        self.supports = SupportMotion(model.support_motions)
        self.contact = BodyContact(model.vertex_capacity, enabled=model.body_contact)
        self.particles = ParticleSystem(model.particle_budget, model.tet_count)
        self.fracture = Fracturing(model, self.tets, self.topology, self.state, self.particles,
                                   stress_energy=self._readout, contact=self.contact)
        if integrator != "explicit":
            from .fem.implicit import ImplicitStepper
            stepper = ImplicitStepper
        else:
            stepper = ExplicitStepper
        self.stepper = stepper(model, self.tets, self.topology, self.impactors, self.supports, self.contact,
                               self.fracture.screen, self.fracture.cohesive, policy=policy,
                               is_gpu=self.runtime.is_gpu)
        # The two steps of a hybrid run; it starts explicit and looks at the scene before every chunk.
        self._explicit_dt, self._implicit_dt = substep(float(tet_dt.min())), float(implicit_dt)
        # Cohesive springs are kept within the explicit substep whichever step runs (a hybrid run may go explicit).
        self.fracture.spring_dt = self._explicit_dt
        self._last_event = -math.inf       # when the last fracture pass ran [s]
        self._next_look = 0.0              # when an explicit hybrid run looks at the scene next [s]
        if integrator != "explicit":
            cracking = [b.material.tensile_strength / b.material.E for b in model.bodies
                        if math.isfinite(b.material.tensile_strength)]
            ghost = GHOST_SHARE * min(cracking) if cracking else GHOST_UNBREAKABLE
            self.stepper.spin_angle = math.sqrt(2.0 * ghost)    # [rad] per solve (ImplicitStepper.splits)
        if integrator == "hybrid":
            self._switch(implicit=False)
        # Detection does ~10x a step's work per tet: parallel pays off on far smaller meshes.
        self.fracture.serial = self.stepper.policy != "parallel" and model.tet_count < 4000
        self.steps = 0                     # substeps taken, pseudo-time (settle) included
        self._target = 0.0                 # the time advance() was last asked to reach [s]
        self._cache_key, self._cache = None, None
        self._speed_limit = max(1e3, 20.0 * float(model.tet_wave_speed.max()),
                                20.0 * float(np.abs(model.vertex_vel0).max(initial=0.0)))

    @property
    def interrupt_requested(self) -> bool:
        """Ctrl-C or SIGTERM asked the run to stop (sandbox.interrupt); honoured between substep chunks."""
        from . import interrupt

        return interrupt.requested()

    @property
    def dt(self) -> float:
        """The substep [s]: the stable step of the mesh times `cfl`, shortened to divide FRAME_QUANTUM
        (`substep`). Fixed for a run, whatever the frame rate, so the state at a given time does not
        depend on how often it is looked at."""
        return self.state.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self.state.dt = value

    @property
    def time(self) -> float:
        """Simulated time of the state [s]: a whole number of substeps."""
        return self.state.time

    @property
    def particle_every(self) -> int:
        """Body substeps per debris-particle step (particles step every ~PARTICLE_DT, on the same clock)."""
        from .debris.system import PARTICLE_DT

        return max(1, int(round(PARTICLE_DT / self.dt)))

    # ------------------------------------------------------------------------------------ stepping
    def advance(self, seconds: float) -> None:
        """Advance the simulated time by `seconds`: to the substep nearest to the time asked for so far.

        Substeps are always `dt` long, and the debris particles step every `particle_every` substeps
        counted from the start, so the state after a given time is the same however it was reached.
        """
        if not (is_real(seconds) and seconds >= 0 and math.isfinite(seconds)):
            raise BadInput(f"seconds must be a finite number >= 0, got {seconds!r}")
        self.advance_to(self._target + seconds)

    def advance_to(self, t: float) -> None:
        """Advance to the substep nearest to simulated time `t` [s] (nothing if that is not ahead)."""
        if not (is_real(t) and math.isfinite(t)):
            raise BadInput(f"t must be a finite time [s], got {t!r}")
        from .fem.explicit import SERIAL_CHUNK

        self._target = max(self._target, float(t))
        while True:
            limit = self._choose_mode() if self.integrator == "hybrid" else SERIAL_CHUNK
            remaining = self.state.steps_until(self._target)
            if remaining <= 0:
                break
            if self.interrupt_requested:
                self._target = self.time
                raise KeyboardInterrupt("interrupted")
            n = min(remaining, SERIAL_CHUNK, limit)
            every = self.particle_every
            if self.particles.count:
                n = min(n, every - self.state.step % every)    # stop where the particles fall due
            self._step(n)
            if self.particles.count and self.state.step % every == 0:
                self._step_particles(every * self.dt)
        self._check_stable()

    @property
    def integrator_text(self) -> str:
        """The HUD's words for the integrator: explicit, implicit, or hybrid with the one stepping now."""
        return f"hybrid: {self.mode}" if self.integrator == "hybrid" else self.integrator

    @property
    def mode(self) -> str:
        """The integrator stepping now: explicit or implicit (a hybrid run switches between them)."""
        if self.integrator == "hybrid":
            return "implicit" if self.stepper.implicit else "explicit"
        return self.integrator

    def _active(self) -> bool:
        """Is something happening that the explicit step must resolve (the hybrid's test)? Pieces in
        contact, a fracture pass in the last HYBRID_HOLD seconds, an impactor within what it can travel in
        that time (plus its size) of a body's bounding box, or pieces spinning, or cohesive faces opening,
        so fast that an implicit step would split into more than HYBRID_SPLITS solves (ImplicitStepper.splits).
        Active faces that hold still do not count."""
        if self.time - self._last_event < HYBRID_HOLD:
            return True
        if self.contact.active and self.contact.stale:
            self.stepper._window(self.state, 1)      # the pair lists, before the first step
        if self.contact.active and self.contact.count:
            # Pieces touching are left to the explicit step. (Stepped implicitly, with contact friction in
            # the system, pillar_quake's brittle columns crack and lean much as explicitly; but a hybrid
            # run switching to explicit under load broke them into 65 fragments, against 23 explicitly
            # and 11 implicitly.)
            return True
        if self.stepper.splits(self.state, self._implicit_dt) > HYBRID_SPLITS:
            return True
        if not self.impactors.count:
            return False
        n = self.topology.vertex_count
        x = self.state.positions(n)
        low, high = x.min(axis=0), x.max(axis=0)
        imp = self.impactors.state()
        reach = np.linalg.norm(imp["size"], axis=1) + np.linalg.norm(imp["vel"], axis=1) * HYBRID_HOLD + 0.01
        gap = np.linalg.norm(np.maximum(np.maximum(low - imp["pos"], imp["pos"] - high), 0.0), axis=1)
        return bool((gap < reach).any())

    def _choose_mode(self) -> int:
        """Switch a hybrid run's step where the scene asks for it; returns how many substeps may run before
        the next look. Implicit steps start only on their own time grid (multiples of implicit_dt, so
        frames stay on steps): an explicit run that may go implicit runs up to the next grid point."""
        from .fem.explicit import SERIAL_CHUNK

        h = self._implicit_dt
        if not self.stepper.implicit and self.time < self._next_look:
            return max(1, round((self._next_look - self.time) / self._explicit_dt))
        active = self._active()
        self._next_look = self.time + HYBRID_LOOK
        if self.stepper.implicit:
            if active:
                self._switch(implicit=False)
                return SERIAL_CHUNK
            return 1
        if active:
            return SERIAL_CHUNK
        to_grid = math.ceil(self.time / h - 1e-9) * h - self.time
        if to_grid > 1e-9 * h:
            self._next_look = self.time + to_grid
            return max(1, round(to_grid / self._explicit_dt))
        self._switch(implicit=True)
        return 1

    def _switch(self, implicit: bool) -> None:
        """A hybrid run's step changes: the stepper, the substep (the clock rebases on it) and the contact
        lists' window, which counts substeps."""
        self.stepper.implicit = implicit
        self.state.dt = self._implicit_dt if implicit else self._explicit_dt
        self.contact.stale = True

    def add_impactor(self, impactor) -> int:
        """Add a dynamic `Impactor` at the current time (a shot); returns its row in the impactor table.
        Needs `spare_impactors`; once they are used up, the oldest added impactor is replaced."""
        k = self.impactors.spawn(impactor)
        self.contact.stale = True     # a new fast body: the contact lists' safe window changes
        return k

    def _step_particles(self, dt: float) -> None:
        m = self.model
        self.particles.step(dt, m.gravity, m.ground, m.air_drag, self.impactors, self.topology, self.state)

    def _step(self, substeps: int) -> int:
        """Up to `substeps` substeps; a fracture pass when the screen flag is up at a check."""
        done, flagged = self.stepper.step(self.state, substeps)
        self.steps += done
        if flagged and self.fracture.screen.active:
            self.fracture.process(self.time)   # its kernel lowers the flag
            self._last_event = self.time
        return done

    def settle(self, max_seconds: float = 5.0, tolerance: float = 1e-10, chunk: int = 10) -> float:
        """Static equilibrium by dynamic relaxation with kinetic damping (Cundall 1976).

        Steps without advancing `time`, zeroing every velocity each time the kinetic energy peaks,
        until it falls below `tolerance` x the elastic energy. Returns the pseudo-time spent [s]. The
        energy ledger starts over from the settled state.
        """
        start = self.state.step
        previous, spent = 0.0, 0.0
        while spent < max_seconds:
            spent += self._step(chunk) * self.dt
            kinetic = self._kinetic()
            if kinetic < previous:
                self.state.set_velocities(np.zeros((self.topology.vertex_count, 3)))
                elastic = float(self.stress_energy()[1].sum())
                if kinetic <= tolerance * max(elastic, 1e-300):
                    break
                kinetic = 0.0
            previous = kinetic
        self.state.rewind_clock(start)     # pseudo-time does not move kinematic impactors
        self.stepper.reset_ledger()        # the run's energy accounting starts from the settled state
        self.contact.stale = True
        self._check_stable()
        return spent

    def _kinetic(self) -> float:
        v = self.state.velocities(self.topology.vertex_count)
        return float(0.5 * np.sum(self.topology.mass * np.sum(v * v, axis=1)))

    def _check_stable(self) -> None:
        n = self.topology.vertex_count
        x, v = self.state.positions(n), self.state.velocities(n)
        speed = np.sqrt(np.sum(v * v, axis=1))
        bad = ~np.isfinite(speed) | ~np.all(np.isfinite(x), axis=1) | (speed > self._speed_limit)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            rest = self.topology.origin[i]
            body = next(b for b in self.model.bodies if b.vertex_start <= rest < b.vertex_stop)
            raise SimulationUnstable(
                f"unstable at t={self.time:.6g} s: vertex {i} of body {body.name!r} ({body.material.name}) "
                f"reached speed {speed[i]:.3g} m/s (limit {self._speed_limit:.3g}); dt={self.dt:.3g} s, "
                f"min tet quality {body.min_quality:.3f}. Try a smaller cfl or a coarser/better mesh.")

    # ---------------------------------------------------------------------------------- read-outs
    # Read-outs never change the state. One stress pass serves everything read at one state.
    def stress_energy(self) -> tuple[np.ndarray, np.ndarray]:
        """Cauchy stress (E, 3, 3) [Pa] and elastic energy (E,) [J] per tet (dead tets included), now."""
        return self.stepper.stress_energy(self.state)

    def corner_forces(self) -> np.ndarray:
        """Elastic + damping forces per tet corner [N], (E, 4, 3), now."""
        return self.stepper.corner_forces(self.state, self.fracture.screen_off)

    def _readout(self) -> tuple[np.ndarray, np.ndarray]:
        """`stress_energy()`, computed once per state (snapshot, metrics and debris share it)."""
        key = (self.state.step, self.state.version, self.topology.version)
        if key != self._cache_key:
            self._cache_key, self._cache = key, self.stress_energy()
        return self._cache

    # ------------------------------------------------------------------------------------- reading
    def snapshot(self, stress: bool = True) -> dict[str, np.ndarray]:
        """Numpy copies of the state (see DESIGN.md section 5). `stress=False` leaves the per-tet stress
        at zero and skips its kernel (the play window in the colour modes that do not show it)."""
        fr, ps, topo = self.fracture, self.particles, self.topology
        alive, n = topo.alive, topo.vertex_count
        tet_stress = self._readout()[0][alive] if stress else np.zeros((int(alive.sum()), 3, 3))
        return {
            "time": self.time,
            # Particles step every particle_every substeps: their state is of this time, up to 1 ms ago.
            "particle_time": self.state.time_at(self.state.step - self.state.step % self.particle_every),
            "vertex_pos": self.state.positions(n),
            "vertex_vel": self.state.velocities(n),
            "vertex_mass": topo.mass.copy(),
            "vertex_origin": topo.origin.copy(),
            "tets": topo.tets[alive].copy(),
            "tet_body": self.model.tet_body[alive].copy(),
            "tet_stress": tet_stress,
            "fragment_id": fr.labels.copy(),
            "particle_pos": ps.positions(),
            "particle_vel": ps.velocities(),
            "particle_radius": ps.host_radius.copy(),
            "particle_mass": ps.host_mass.copy(),
            "particle_color": ps.host_color.copy(),
            **self._impactor_snapshot(),
            **self._piece_snapshot(),
        }

    def pieces(self, body=0):
        """The render pieces of `body` (its index or name): a PieceSet with each piece's rest mesh
        (`.mesh(i)`), volume, centroid and the tet it is bound to; None if the body has no pieces."""
        names = [b.name for b in self.model.bodies]
        if isinstance(body, str):
            if body not in names:
                raise BadInput(f"body must be one of {', '.join(map(repr, names))}, got {body!r}")
            body = names.index(body)
        if not is_integer(body) or not 0 <= body < len(names):
            raise BadInput(f"body must be a name or an index in [0, {len(names) - 1}], got {body!r}")
        return self.model.body_pieces[body]

    def _piece_snapshot(self) -> dict:
        """piece_pos (P, 3) [m], piece_quat (P, 4) (w, x, y, z) and piece_body (P,) of every body's pieces
        in body order; piece_tet (P,): the row of `tets` each is bound to, -1 (and piece_alive False) once
        that tet has turned into debris."""
        from .pieces import pose, quaternion

        sets = [p for p in self.model.body_pieces if p is not None]
        if not sets:
            return {"piece_pos": np.zeros((0, 3)), "piece_quat": np.zeros((0, 4)), "piece_body": np.zeros(0, np.int32),
                    "piece_alive": np.zeros(0, bool), "piece_tet": np.zeros(0, np.int64)}
        x, topo = self.state.positions(self.topology.vertex_count), self.topology
        row = np.where(topo.alive, np.cumsum(topo.alive) - 1, -1)
        poses = [pose(p, x, topo.tets, self.model.tet_Dm_inv) for p in sets]
        tet = np.concatenate([row[p.tet] for p in sets])
        return {"piece_pos": np.concatenate([c for c, _ in poses]),
                "piece_quat": np.concatenate([quaternion(R) for _, R in poses]),
                "piece_body": np.concatenate([np.full(p.count, p.body, np.int32) for p in sets]),
                "piece_alive": tet >= 0, "piece_tet": tet}

    def _energy(self, x, v, m, px, pv, pm, elastic, impactor_kinetic, impactor_gravity) -> dict:
        """The energy ledger [J]: what the bodies, particles and impactors hold now, what fracture,
        crushing, damping, contacts, the ground and air drag have taken out, and the work kinematic
        impactors and moving supports did on the scene (`work`, summed in `work_in`). `balance` = held +
        dissipated - work_in is constant up to the integrator's error."""
        fr, g = self.fracture, self.model.gravity
        body, particles = self.stepper.spent(), self.particles.spent()
        stored = fr.cohesive.stored(x)
        gained, driven = self.impactors.contact_energy()
        held = {
            "kinetic": float(0.5 * np.sum(m * np.sum(v * v, axis=1)) + 0.5 * np.sum(pm * np.sum(pv * pv, axis=1))
                             + impactor_kinetic),
            # Tets and the cohesive faces' recoverable energy.
            "elastic": float(elastic.sum()) + stored,
            "gravity": float(-np.sum(m * (x @ g)) - np.sum(pm * (px @ g)) + impactor_gravity),
        }
        dissipated = {
            # What the cohesive forces took, less what the faces still hold.
            "fracture": body["cohesive"] - stored,
            "crushing": fr.crushing_energy,
            "damping": body["damping"],
            # Vertices' and particles' losses in contacts, less what the impactors gained from them.
            "contact": body["contact"] + particles["contact"] - gained,
            "ground": body["ground"] + particles["ground"],
            "drag": particles["drag"],
        }
        work = {"impactors": -driven, "supports": body["supports"]}
        work_in = sum(work.values())
        return {**held, "dissipated": dissipated, "work": work, "work_in": work_in,
                "balance": sum(held.values()) + sum(dissipated.values()) - work_in}

    def _supports(self) -> dict:
        """Per body with a support_motion: the prescribed displacement now [m], the work the support has
        done [J] and the impulse it has given [N s] since the start (explicit steps; the mean reaction
        over an interval is the impulse's change over its length, in vertex order, so reproducible)."""
        model = self.model
        if not model.support_motions:
            return {}
        work, impulse = self.stepper.support_loads(len(model.support_motions))
        out = {}
        for b in model.bodies:
            for k in np.unique(model.vertex_support[b.vertex_start:b.vertex_stop]):
                if k >= 0:
                    out[b.name] = {"displacement": [float(d) for d in model.support_motions[k](self.time)],
                                   "work": float(work[k]), "impulse": impulse[k].tolist()}
        return out

    def _impactor_snapshot(self) -> dict:
        im = self.impactors
        s = im.state() if im.count else {"pos": np.zeros((0, 3)), "vel": np.zeros((0, 3)),
                                         "quat": np.zeros((0, 4)), "omega": np.zeros((0, 3))}
        return {"impactor_pos": s["pos"], "impactor_vel": s["vel"], "impactor_quat": s["quat"],
                "impactor_omega": s["omega"], "impactor_radius": im.sphere_radius()}

    def metrics(self) -> dict:
        """Summary numbers of the current state: counts, energies [J], momenta, mass [kg]."""
        fr, ps, topo = self.fracture, self.particles, self.topology
        n = topo.vertex_count
        x, v, m = self.state.positions(n), self.state.velocities(n), topo.mass
        energy = self._readout()[1][topo.alive]
        fragment_masses = np.bincount(fr.labels, weights=self.model.tet_mass[topo.alive]) if len(fr.labels) \
            else np.zeros(0)
        g = self.model.gravity
        px, pv, pm = ps.positions(), ps.velocities(), ps.host_mass
        ik, ig, ip, il = self.impactors.energy_momentum(g)
        # Total mass: what the bodies still hold, the particles, and the dust.
        total_mass = float(m.sum() + pm.sum() + fr.dust_mass)
        expected = self.model.total_mass
        return {
            "scene": self.model.name,
            "elements": self.model.tet_count,
            "vertices": self.model.vertex_count,
            "seed": self.model.seed,
            "arch": self.runtime.actual,
            "time": self.time,
            "dt": self.dt,
            "steps": self.steps,
            "integrator": self.integrator,
            **({"implicit_steps": self.stepper.implicit_steps,
                "cg_iterations_per_step": self.stepper.iterations_total / max(self.stepper.implicit_steps, 1)}
               if self.integrator != "explicit" else {}),
            "fragments": len(fragment_masses),
            # Fragments a coarse mesh can also make: at least FRAGMENT_SIEVE of the mass (at 1024 elements,
            # about 5 tets); the resolution experiment compares these besides every piece.
            "large_fragments": int((fragment_masses >= FRAGMENT_SIEVE * self.model.total_mass).sum()),
            "largest_fragment_fraction": float(fragment_masses.max() / self.model.total_mass)
            if len(fragment_masses) else 0.0,
            "fragment_masses": sorted(fragment_masses.tolist(), reverse=True),
            "broken_faces": fr.broken_faces,
            "crack_area": fr.crack_area,
            "first_fracture_time": fr.first_fracture_time,
            "total_mass": total_mass,
            "mass_error": abs(total_mass - expected) / expected,
            "debris_particles": ps.count,
            "debris_sleeping": ps.sleeping(),
            "debris_mass": fr.debris_mass,
            "dust_mass": fr.dust_mass,
            "debris_dropped": ps.dropped,
            "converted_tets": fr.converted,
            # Render pieces (sandbox/pieces.py): how many there are, and how many are still drawn.
            "pieces": int(sum(p.count for p in self.model.body_pieces if p is not None)),
            "pieces_drawn": int(sum(topo.alive[p.tet].sum() for p in self.model.body_pieces if p is not None)),
            "energy": self._energy(x, v, m, px, pv, pm, energy, ik, ig),
            "supports": self._supports(),
            # Bodies, particles and dust (dust leaves the simulation with its momentum at conversion).
            "linear_momentum": ((m[:, None] * v).sum(axis=0) + (pm[:, None] * pv).sum(axis=0)
                                + fr.dust_momentum + ip).tolist(),
            "angular_momentum": (np.cross(x, m[:, None] * v).sum(axis=0)
                                 + np.cross(px, pm[:, None] * pv).sum(axis=0) + il).tolist(),
            "impactor_momentum": ip.tolist(),
            "min_tet_quality": float(min(b.min_quality for b in self.model.bodies)),
            "volume_error": {b.name: b.volume_error for b in self.model.bodies},
        }
