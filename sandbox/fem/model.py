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
        motions, support = [], []
        for body, b, mask in zip(scene.bodies, bodies, pinned):
            index = -1
            if body.support_motion is not None:
                index = len(motions)
                motions.append(body.support_motion)
            support.append(np.where(mask, index, -1).astype(np.int32))
        return cls(
            rest_pos=rest_pos, tets=tets, tet_body=tet_body, tet_rest_volume=volume,
            tet_Dm_inv=np.linalg.inv(Dm), tet_lame=np.stack([lam, mu], axis=1), tet_density=rho,
            tet_beta=per_tet("damping"), tet_altitude=altitude, tet_wave_speed=wave_speed, vertex_mass=mass,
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
        )

    def stable_dt(self, cfl: float) -> float:
        """CFL limit of the P-wave speed over the smallest altitude, reduced for Rayleigh damping.

        Undamped: dt <= 2 / omega_max with omega_max = 2 c / h. A stiffness-damped mode with
        zeta = beta omega / 2 is stable for dt <= (2 / omega) (sqrt(1 + zeta^2) - zeta)
        (Belytschko, Liu & Moran, Nonlinear Finite Elements, 2000, eq. 6.2.30), written as
        (2 / omega) / (sqrt(1 + zeta^2) + zeta), which does not cancel for large zeta.
        """
        omega = 2.0 * self.tet_wave_speed / self.tet_altitude
        zeta = 0.5 * self.tet_beta * omega
        return float(cfl * np.min(2.0 / omega / (np.hypot(1.0, zeta) + zeta)))


class ModelArrays:
    """The per-tet static data on the device (E tets), read-only during a run:
        Dm_inv     (E,) mat3 [1/m]  inverse rest edge matrix
        lame       (E,) vec2 [Pa]   lambda, mu
        beta       (E,)      [s]    Rayleigh stiffness damping
        criterion  (E,) i32         Criterion value of the tet's body
    """

    def __init__(self, model: Model):
        from . import arrays as A

        self.tet_count = model.tet_count
        self.Dm_inv = A.from_numpy(A.mat3, model.tet_Dm_inv)
        self.lame = A.from_numpy(A.vec2, model.tet_lame)
        self.beta = A.from_numpy(None, model.tet_beta)
        self.criterion = A.from_numpy(A.ti.i32, model.tet_criterion)
