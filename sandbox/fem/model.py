"""Model: the static data of a run, everything resolved from the Scene at build (rest shape, masses,
Lame constants, strengths, pinning, the world: gravity, ground, impactors), so nothing reads the Scene
afterwards. Numpy on the host; `ModelArrays` mirrors the per-tet part on the device, read-only.
Capacities are fixed here: fracture may add vertices (at most 4 per tet) but never tets.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..fracture.criteria import SPECTRAL, Fracture, FractureModel, resolved_model, tet_strengths
from ..mesh.generate import tetrahedralize
from ..mesh.tetmesh import TET_FACES, TetMesh
from ..errors import BadInput
from .frequency import assembled_omega, element_omega, kuhn_omega


LATTICE_ASSEMBLED = 0.8   # a lattice mesh's assembled top frequency / its tets' largest own (0.77 to 0.87)
# The most of its bound a cohesive body's step takes, whatever cfl: the step before the element bound
# (0.5 / (2 c / h_min), the bound being 1.2 to 1.36 x 2 c / h_min). Longer steps make the cap on the
# cohesive springs (fracture/cohesive.py) bind on heavier vertices: at 0.9 of the bound a slowly bent
# notched beam's faces were lowered after opening so often that their own account of the energy they
# spent fell 40% below the work their forces did (within the test's 10% at this share, as before;
# tests/test_cohesive.py).
COHESIVE_CFL = 0.67


def is_cohesive(body) -> bool:
    return resolved_model(body.fracture, body.material) is FractureModel.COHESIVE


VOLUME_TOLERANCE = 0.03   # a meshed volume further than this from the shape's is reported as a warning


def _volume_error(body, mesh) -> float | None:
    """Meshed volume / true volume - 1 of a body meshed from a shape, warned about past VOLUME_TOLERANCE:
    the mass is density x meshed volume, so a coarse lattice that loses volume loses mass."""
    import warnings

    from ..shapes import Box, Cylinder, MeshFile, Sphere

    if isinstance(body.shape, (Box, Sphere, Cylinder)):
        true = float(body.shape.volume)
    elif isinstance(body.shape, MeshFile):
        from ..mesh.io import SurfaceSolid

        true = SurfaceSolid.load(body.shape.path, scale=body.shape.scale, center=body.shape.center).volume
    else:
        return None
    error = float(mesh.volumes().sum()) / true - 1.0
    if abs(error) > VOLUME_TOLERANCE:
        warnings.warn(f"body {body.name!r}: its {mesh.tet_count} tets hold {100 * (1 + error):.1f}% of the shape's "
                      f"volume, so its mass is {100 * abs(error):.1f}% {'short' if error < 0 else 'over'} "
                      f"(density x meshed volume); more elements bring it closer", stacklevel=4)
    return error


OVERLAP_TOLERANCE = 1e-6    # penetration allowed at the start, as a fraction of the body's size (rounding)


def refuse_starting_overlaps(scene, bodies) -> None:
    """A body that starts below the ground or inside another body is pushed out in the first substep at
    the speed depth / dt (kilometres per second), so it is an error naming both, the depth and the fix."""
    names = [b.name for b in bodies]
    size = [float(np.ptp(b.mesh.vertices, axis=0).max()) for b in bodies]
    ground = getattr(scene, "ground", None)
    if ground is not None:
        for b, s in zip(bodies, size):
            v = b.mesh.vertices
            depth = float(ground.height - v[:, 2].min())
            if depth > OVERLAP_TOLERANCE * s:
                raise BadInput(f"body {b.name!r} starts {depth:.4g} m below the ground (z = {ground.height:g}; its "
                               f"lowest vertex is at z = {v[:, 2].min():.6g}): move it up by at least that much "
                               "(for a file, with center=...)")
    from scipy.spatial import cKDTree

    for i, a in enumerate(bodies):
        lo_a, hi_a = a.mesh.vertices.min(axis=0), a.mesh.vertices.max(axis=0)
        for j, b in enumerate(bodies):
            if i == j:
                continue
            vb, tb = b.mesh.vertices, b.mesh.tets
            lo, hi = np.maximum(lo_a, vb.min(axis=0)), np.minimum(hi_a, vb.max(axis=0))
            if (lo >= hi).any():
                continue
            p = a.mesh.vertices[((a.mesh.vertices > lo) & (a.mesh.vertices < hi)).all(axis=1)]
            if not len(p):
                continue
            corners = vb[tb]
            k = min(16, len(tb))
            tree = cKDTree(corners.mean(axis=1))
            deepest = np.empty(len(p))
            for s in range(0, len(p), 20_000):              # the 16 nearest tets of each vertex, in chunks
                q = p[s:s + 20_000]
                c = corners[tree.query(q, k=k)[1].reshape(len(q), k)]                   # (P, k, 4, 3)
                T = np.stack([c[..., 1, :] - c[..., 0, :], c[..., 2, :] - c[..., 0, :], c[..., 3, :] - c[..., 0, :]], -1)
                lam = np.linalg.solve(T, (q[:, None, :] - c[..., 0, :])[..., None])[..., 0]
                bary = np.concatenate([1.0 - lam.sum(axis=-1, keepdims=True), lam], axis=-1).min(axis=-1)
                deepest[s:s + 20_000] = bary.max(axis=1)
            if deepest.max() > 1e-3:
                at = p[int(np.argmax(deepest))]
                raise BadInput(f"body {names[i]!r} starts inside body {names[j]!r} (its vertex at "
                               f"({at[0]:.4g}, {at[1]:.4g}, {at[2]:.4g}) m lies in a tet of {names[j]!r}): bodies "
                               "must start apart or touching; move one of them")


def lumped_mass(tets: np.ndarray, tet_mass: np.ndarray, vertex_count: int) -> np.ndarray:
    """Each tet gives a quarter of its mass to each of its vertices [kg]."""
    return np.bincount(tets.ravel(), weights=np.repeat(tet_mass / 4.0, 4), minlength=vertex_count)


@dataclass
class BodyInfo:
    """Where one body lives in the global arrays."""

    name: str
    material: object
    vertex_start: int
    vertex_stop: int
    tet_start: int
    tet_stop: int
    min_quality: float
    pinned_count: int
    mesh: TetMesh = field(repr=False)
    volume_error: float | None = None   # meshed volume / the shape's true volume - 1 (None: a tet file, as given)


@dataclass
class Model:
    rest_pos: np.ndarray        # (V, 3) rest positions [m]
    tets: np.ndarray            # (E, 4) int32 vertex indices (initial topology)
    tet_body: np.ndarray        # (E,) body index
    tet_rest_volume: np.ndarray  # (E,) [m^3]
    tet_Dm_inv: np.ndarray      # (E, 3, 3) inverse rest edge matrix [1/m]
    tet_lame: np.ndarray        # (E, 2) lambda, mu [Pa]
    tet_density: np.ndarray     # (E,) [kg/m^3]
    tet_beta: np.ndarray        # (E,) Rayleigh stiffness damping [s]
    tet_altitude: np.ndarray    # (E,) smallest altitude [m]
    tet_wave_speed: np.ndarray  # (E,) P-wave speed [m/s]
    tet_element_omega: np.ndarray  # (E,) the tet's own top angular frequency, alone (fem/frequency.py) [rad/s]
    vertex_mass: np.ndarray     # (V,) lumped mass [kg]
    vertex_pinned: np.ndarray   # (V,) bool
    vertex_vel0: np.ndarray     # (V, 3) initial velocity [m/s]
    bodies: list[BodyInfo]
    vertex_capacity: int
    tet_strength: np.ndarray    # (E,) critical equivalent stress [Pa], inf: unbreakable
    vertex_criterion: np.ndarray  # (V,) Criterion value of the vertex's body
    check_every: int            # substeps between fracture checks (smallest over bodies)
    vertex_contact: np.ndarray  # (V, 2) restitution, friction of the vertex's material
    vertex_support: np.ndarray  # (V,) index into support_motions of a pinned vertex's body, -1: fixed
    support_motions: list       # callables t -> (dx, dy, dz) [m] of the bodies with support_motion
    vertex_omega: np.ndarray    # (V,) mean 2 c / h of the vertex's tets [rad/s]: its material's own frequency
    tet_criterion: np.ndarray   # (E,) Criterion value of the tet's body
    body_fracture: tuple        # per body: its Fracture settings, or None (unbreakable)
    body_model: tuple           # per body: the FractureModel it breaks by (resolved), or None
    body_debris: tuple          # per body: its Debris settings, or None
    name: str                   # the scene's name
    seed: int                   # the scene's seed
    gravity: np.ndarray         # (3,) [m/s^2]
    ground: object              # Ground or None
    impactors: tuple            # the scene's Impactor specs
    air_drag: bool              # quadratic drag on debris particles
    gravity_mode: str           # "all" or "detached"
    body_contact: bool          # contact between bodies and fragments
    particle_budget: int        # most debris particles alive at once
    camera: object              # the scene's Camera or None (for the renderer)
    body_pieces: tuple = ()     # per body: its PieceSet (render pieces, sandbox/pieces.py), or None
    body_omega_scale: tuple = ()  # per body: its assembled top frequency / its tets' largest own (1: can break)

    @property
    def tet_mass(self) -> np.ndarray:
        return self.tet_density * self.tet_rest_volume

    @property
    def tet_count(self) -> int:
        return len(self.tets)

    @property
    def vertex_count(self) -> int:
        return len(self.rest_pos)

    @property
    def total_mass(self) -> float:
        """Density times volume [kg], summed over tets."""
        return float(np.sum(self.tet_density * self.tet_rest_volume))

    @classmethod
    def build(cls, scene) -> "Model":
        from ..pieces import make_pieces

        positions, tets, bodies, pinned, vel, pieces = [], [], [], [], [], []
        v0 = e0 = 0
        from .. import interrupt

        for index, body in enumerate(scene.bodies):
            interrupt.check()
            mesh = tetrahedralize(body.shape, body.elements)
            pieces.append(None if body.pieces is None else make_pieces(
                body.shape, mesh, body.pieces, body=index, name=body.name or f"body{index}", tet_offset=e0))
            mask = body.pinned_mask(mesh.vertices)
            velocity = body.initial_velocity(mesh)
            velocity[mask] = 0.0
            positions.append(mesh.vertices)
            tets.append(mesh.tets + v0)
            pinned.append(mask)
            vel.append(velocity)
            bodies.append(BodyInfo(body.name or f"body{index}", body.material, v0, v0 + mesh.vertex_count,
                                   e0, e0 + mesh.tet_count, float(mesh.quality().min()), int(mask.sum()), mesh,
                                   _volume_error(body, mesh)))
            v0 += mesh.vertex_count
            e0 += mesh.tet_count
        if not bodies:
            raise BadInput(f"scene {scene.name!r} has no bodies: add one with scene.add_body(...)")
        refuse_starting_overlaps(scene, bodies)
        rest_pos = np.concatenate(positions)
        tets = np.concatenate(tets).astype(np.int32)
        tet_body = np.concatenate([np.full(b.tet_stop - b.tet_start, i, np.int32) for i, b in enumerate(bodies)])

        def per_tet(attr):
            return np.array([getattr(b.material, attr) for b in bodies], dtype=np.float64)[tet_body]

        lam, mu, rho = per_tet("lame_lambda"), per_tet("mu"), per_tet("density")
        p = rest_pos[tets]
        Dm = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
        volume = np.linalg.det(Dm) / 6.0
        face = p[:, TET_FACES]
        area = 0.5 * np.linalg.norm(np.cross(face[:, :, 1] - face[:, :, 0], face[:, :, 2] - face[:, :, 0]), axis=2)
        mass = lumped_mass(tets, rho * volume, len(rest_pos))
        # Cohesive bodies break on faces (fracture/cohesive.py): no node strength.
        strength = np.concatenate([
            tet_strengths(body.fracture, body.material, volume[b.tet_start:b.tet_stop],
                          np.random.default_rng([int(scene.seed), index]))
            if not is_cohesive(body) else np.full(b.tet_stop - b.tet_start, np.inf)
            for index, (body, b) in enumerate(zip(scene.bodies, bodies))])
        criterion = np.concatenate([
            np.full(b.vertex_stop - b.vertex_start, (body.fracture or Fracture()).criterion.value, np.int32)
            for body, b in zip(scene.bodies, bodies)])
        checks = [body.fracture.check_every for body in scene.bodies if body.fracture is not None]
        altitude = 3.0 * volume / area.max(axis=1)
        wave_speed = np.sqrt((lam + 2.0 * mu) / rho)
        omega = 2.0 * wave_speed / altitude
        count = np.bincount(tets.ravel(), minlength=len(rest_pos))
        vertex_omega = np.bincount(tets.ravel(), weights=np.repeat(omega, 4), minlength=len(rest_pos)) \
            / np.maximum(count, 1)
        Dm_inv = np.linalg.inv(Dm)
        element = element_omega(Dm_inv, lam, mu, rho)
        scale = []
        for body, b in zip(scene.bodies, bodies):
            # A body that can break changes its topology: its tets' own frequencies bound every state.
            t, v = slice(b.tet_start, b.tet_stop), slice(b.vertex_start, b.vertex_stop)
            if np.isfinite(strength[t]).any() or is_cohesive(body):
                scale.append(1.0)
                continue
            interrupt.check()
            top = assembled_omega(tets[t] - b.vertex_start, Dm_inv[t], volume[t], lam[t], mu[t], mass[v])
            scale.append(min(1.0, top / float(element[t].max())))
        motions, support = [], []
        for body, b, mask in zip(scene.bodies, bodies, pinned):
            index = -1
            if body.support_motion is not None:
                index = len(motions)
                motions.append(body.support_motion)
            support.append(np.where(mask, index, -1).astype(np.int32))
        return cls(
            rest_pos=rest_pos, tets=tets, tet_body=tet_body, tet_rest_volume=volume,
            tet_Dm_inv=Dm_inv, tet_lame=np.stack([lam, mu], axis=1), tet_density=rho,
            tet_beta=per_tet("damping"), tet_altitude=altitude, tet_wave_speed=wave_speed,
            tet_element_omega=element, vertex_mass=mass,
            vertex_pinned=np.concatenate(pinned), vertex_vel0=np.concatenate(vel), bodies=bodies,
            vertex_capacity=4 * len(tets), tet_strength=strength, vertex_criterion=criterion,
            check_every=min(checks, default=1),
            vertex_contact=np.concatenate([np.tile([b.material.restitution, b.material.friction],
                                                   (b.vertex_stop - b.vertex_start, 1)) for b in bodies]),
            vertex_support=np.concatenate(support), support_motions=motions,
            vertex_omega=vertex_omega, tet_criterion=np.where(
                np.array([is_cohesive(body) for body in scene.bodies])[tet_body], SPECTRAL,
                criterion[tets[:, 0]]).astype(np.int32),
            body_fracture=tuple(b.fracture for b in scene.bodies),
            body_model=tuple(resolved_model(b.fracture, b.material) for b in scene.bodies), body_debris=tuple(
                b.debris if b.fracture is not None else None for b in scene.bodies),
            name=scene.name, seed=int(scene.seed), gravity=np.array(scene.gravity, dtype=np.float64),
            ground=scene.ground, impactors=tuple(scene.impactors), air_drag=bool(scene.air_drag),
            gravity_mode=scene.gravity_mode, body_contact=bool(scene.body_contact),
            particle_budget=int(scene.particle_budget), camera=scene.camera, body_pieces=tuple(pieces),
            body_omega_scale=tuple(scale),
        )

    def tet_omega(self, regular: bool = False, assembled: bool = True) -> np.ndarray:
        """Each tet's bound of the top angular frequency of its body [rad/s] (fem/frequency.py): its own,
        alone on its share of the mass (the element eigenvalue inequality: no state fracture leaves
        exceeds it), scaled for a body that cannot break to the body's assembled top frequency
        (`assembled`; 0.78 to 0.87 of the tets' largest on the project's meshes, down to 0.24 where a few
        slivers set the tets' largest). `regular`: that of a Kuhn tet (the lattice's) of the body's mean
        tet volume instead, scaled by LATTICE_ASSEMBLED where the body cannot break."""
        scale = np.asarray(self.body_omega_scale or np.ones(len(self.bodies)))
        if regular:
            count = np.bincount(self.tet_body)
            mean = (np.bincount(self.tet_body, weights=self.tet_rest_volume) / np.maximum(count, 1))[self.tet_body]
            omega = kuhn_omega(mean, self.tet_lame[:, 0], self.tet_lame[:, 1], self.tet_density)
            scale = np.where(scale < 1.0, LATTICE_ASSEMBLED, 1.0)
        else:
            omega = self.tet_element_omega
        return omega * scale[self.tet_body] if assembled else omega

    def relaxation_times(self, regular: bool = False) -> np.ndarray:
        """Per tet, its damping stress's relaxation time [s] (see relaxation_times; `regular`: on the
        regular mesh of tet_omega, which has no slivers)."""
        if regular:
            return np.zeros(self.tet_count)
        return relaxation_times(self.tet_beta, self.tet_omega(assembled=False),
                                self.tet_omega(regular=True, assembled=False))

    def stable_dt(self, cfl: float, regular: bool = False) -> float:
        """The explicit step's stability limit times `cfl`, with the damping (`regular`: what a regular mesh
        of the same counts would allow, see tet_omega).

        Undamped: dt <= 2 / omega_max, omega_max bounded by tet_omega. Kelvin-Voigt damping,
        zeta = beta omega / 2: dt <= (2 / omega) / (sqrt(1 + zeta^2) + zeta) (Belytschko, Liu & Moran
        2000, eq. 6.2.30), which falls as 1 / (beta omega^2) on small elements. A relaxed tet
        (relaxation_times) is stable for dt <= 2 / (omega sqrt(1 + 1 / r)) whatever beta (r = DAMPING_RELAXATION; at high frequency the
        branch adds the stiffness beta / tau of the elastic one and its damping vanishes) and within the
        Kelvin-Voigt limit, so it takes the longer. (Checked by the amplification matrix of symplectic
        Euler with the branch over beta / dt in [1e-4, 1e3]: never above the true limit, which falls to
        2 / sqrt(1.5) = 1.6330 as beta / dt grows.)
        """
        return float(np.min(self.tet_stable_dt(cfl, regular)))

    def tet_stable_dt(self, cfl: float, regular: bool = False) -> np.ndarray:
        """Each tet's own limit of stable_dt [s]: the smallest sets the step. Tets of cohesive bodies take
        at most COHESIVE_CFL of their limit."""
        from ..materials import DAMPING_RELAXATION

        omega = self.tet_omega(regular)
        dt = kelvin_voigt_limit(omega, self.tet_beta)
        relaxed = self.relaxation_times(regular) > 0.0
        dt[relaxed] = np.maximum(dt[relaxed], 2.0 / (omega[relaxed] * np.sqrt(1.0 + 1.0 / DAMPING_RELAXATION)))
        cohesive = np.array([kind is FractureModel.COHESIVE for kind in self.body_model], dtype=bool)
        return np.where(cohesive[self.tet_body], min(cfl, COHESIVE_CFL), cfl) * dt


def kelvin_voigt_limit(omega: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Symplectic Euler's stable step [s] for a mode of angular frequency omega under Kelvin-Voigt
    damping beta: (2 / omega) / (sqrt(1 + zeta^2) + zeta), zeta = beta omega / 2 (Belytschko, Liu &
    Moran 2000, eq. 6.2.30)."""
    zeta = 0.5 * beta * omega
    return 2.0 / omega / (np.hypot(1.0, zeta) + zeta)


def relaxation_times(beta: np.ndarray, omega: np.ndarray, omega_regular: np.ndarray) -> np.ndarray:
    """Per tet, the relaxation time tau of its damping stress [s]: DAMPING_RELAXATION x beta on slivers,
    tets whose top frequency omega is over SMALL_ELEMENT x that of a regular tet of their body's mean
    volume (omega_regular) and which Kelvin-Voigt damping would overdamp (beta omega / 2 >
    KELVIN_VOIGT_ZETA); else 0 (Kelvin-Voigt: Rayleigh's damping exactly). Regular meshes keep
    Kelvin-Voigt everywhere: relaxing their damping changes what they break (README, Damping)."""
    from ..materials import DAMPING_RELAXATION, KELVIN_VOIGT_ZETA, SMALL_ELEMENT

    sliver = (omega > SMALL_ELEMENT * omega_regular) & (0.5 * beta * omega > KELVIN_VOIGT_ZETA)
    return np.where(sliver, DAMPING_RELAXATION * beta, 0.0)


class ModelArrays:
    """The per-tet static data on the device (E tets), read-only during a run:
        Dm_inv     (E,) mat3 [1/m]  inverse rest edge matrix
        lame       (E,) vec2 [Pa]   lambda, mu
        damping    (E,) vec2 [s]    stiffness damping beta and its relaxation time tau (0: none)
        criterion  (E,) i32         Criterion value of the tet's body
    """

    def __init__(self, model: Model):
        from . import arrays as A

        self.tet_count = model.tet_count
        self.Dm_inv = A.from_numpy(A.mat3, model.tet_Dm_inv)
        self.lame = A.from_numpy(A.vec2, model.tet_lame)
        self.damping = A.from_numpy(A.vec2, np.column_stack([model.tet_beta, model.relaxation_times()]))
        self.criterion = A.from_numpy(A.ti.i32, model.tet_criterion)
