"""Scene description: bodies, ground, camera, duration. Pure Python; no Taichi here."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .debris import Debris
from .fracture import Fracture
from .materials import Material
from .pieces import Pieces
from .mesh.generate import check_element_count
from .mesh.tetmesh import TetMesh
from .shapes import Box, Cylinder, MeshFile, Sphere, TetFile, _vec3
from .errors import BadInput, is_integer, is_real, plain

SHAPES = (Box, Sphere, Cylinder, MeshFile, TetFile, TetMesh)
LADDER = (64, 256, 1024, 4096, 16384)


@dataclass(frozen=True, kw_only=True)
class SceneParams:
    """What a scene script's `build` is called with: the element count asked for, the seed, and free
    parameters set from outside (`values`, from `--param NAME=VALUE`), read with `params.get(name,
    default)`. A value given as text is converted to the type of the default (number, integer, bool,
    a material preset's name, comma-separated numbers for a vector). `used` records every parameter the
    build read, with the value in effect; `unused()` lists the names given that it never read."""

    elements: int = 4096
    seed: int = 0
    values: dict = field(default_factory=dict)
    used: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        check_element_count(self.elements)
        if not is_integer(self.seed) or self.seed < 0:
            raise BadInput(f"seed must be an integer >= 0, got {self.seed!r}")
        if not isinstance(self.values, dict) or not all(isinstance(k, str) and k.isidentifier() for k in self.values):
            raise BadInput(f"values must map parameter names (identifiers) to values, got {self.values!r}")
        object.__setattr__(self, "values", dict(self.values))

    def get(self, name: str, default):
        """The free parameter `name`: the value set from outside, converted to the type of `default`,
        else `default`."""
        value = convert_param(name, self.values[name], default) if name in self.values else default
        self.used[name] = value
        return value

    def unused(self) -> list[str]:
        return [k for k in self.values if k not in self.used]


def convert_param(name: str, value, default):
    """`value` (text from the command line, or a typed value) as the type of `default`, or BadInput."""
    if not isinstance(value, str):
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if type(value) is not type(default) and not (isinstance(default, tuple) and isinstance(value, (list, tuple))):
            raise BadInput(f"parameter {name}: expected a {type(default).__name__} like the default "
                           f"{_shown(default)}, got {value!r}")
        return tuple(value) if isinstance(default, tuple) else value
    text = value.strip()
    try:
        if isinstance(default, bool):
            words = {"true": True, "yes": True, "on": True, "1": True, "false": False, "no": False, "off": False, "0": False}
            return words[text.lower()]
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            out = float(text)
            if not math.isfinite(out):
                raise ValueError(text)
            return out
        if isinstance(default, str):
            return text
        if isinstance(default, Material):
            from .materials import PRESETS

            return PRESETS[text.lower()]
        if isinstance(default, tuple):
            out = tuple(float(v) for v in text.split(","))
            if len(out) != len(default) or not all(map(math.isfinite, out)):
                raise ValueError(text)
            return out
    except (KeyError, ValueError):
        pass
    else:
        raise BadInput(f"parameter {name} cannot be set from text (its default is {_shown(default)})")
    if isinstance(default, Material):
        from .materials import PRESETS

        kind = f"a material preset ({', '.join(sorted(PRESETS))})"
    elif isinstance(default, tuple):
        kind = f"{len(default)} comma-separated numbers"
    else:
        kind = {bool: "true or false", int: "an integer", float: "a finite number"}[type(default)]
    raise BadInput(f"parameter {name}: expected {kind} (the default is {_shown(default)}), got {value!r}")


def _shown(value) -> str:
    """A parameter value as a user would type it."""
    if isinstance(value, Material):
        return value.name
    if isinstance(value, tuple):
        return ",".join(f"{v:g}" for v in value)
    return str(value).lower() if isinstance(value, bool) else f"{value}"


@dataclass(frozen=True, kw_only=True)
class Body:
    """A deformable body: a shape meshed into about `elements` tets of one material.

    `shape` may also be a ready TetMesh (or a TetFile), used as it is; `elements` is then ignored.
    """

    shape: object
    material: Material
    elements: int | None
    pinned: Callable[[np.ndarray], np.ndarray] | None = None
    # [m/s]: a vector, or a callable of the rest positions (N, 3) [m] -> velocities (N, 3) [m/s]
    velocity: tuple[float, float, float] | Callable[[np.ndarray], np.ndarray] = (0.0, 0.0, 0.0)
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [rad/s] about the centre of mass
    name: str | None = None
    fracture: Fracture | None = field(default_factory=Fracture)        # None: unbreakable
    debris: Debris | None = field(default_factory=Debris)              # None: no debris particles
    support_motion: Callable[[float], tuple] | None = None   # t [s] -> (dx, dy, dz) [m] of the pinned vertices
    pieces: Pieces | None = None      # pre-split render pieces drawn in place of the tets' surface

    def __post_init__(self):
        if not isinstance(self.shape, SHAPES):
            raise BadInput(f"shape must be one of {', '.join(s.__name__ for s in SHAPES)}, got {self.shape!r}")
        if not isinstance(self.material, Material):
            raise BadInput(f"material must be a sandbox Material, got {self.material!r}")
        if self.elements is None and not isinstance(self.shape, (TetFile, TetMesh)):
            raise BadInput(f"elements is required for a {type(self.shape).__name__}")
        if self.elements is not None:
            check_element_count(self.elements)
        if self.fracture is not None and not isinstance(self.fracture, Fracture):
            raise BadInput(f"fracture must be a sandbox.Fracture or None, got {self.fracture!r}")
        if self.debris is not None and not isinstance(self.debris, Debris):
            raise BadInput(f"debris must be a sandbox.Debris or None, got {self.debris!r}")
        if self.pieces is not None and not isinstance(self.pieces, Pieces):
            raise BadInput(f"pieces must be a sandbox.Pieces or None, got {self.pieces!r}")
        if self.pinned is not None and not callable(self.pinned):
            raise BadInput(f"pinned must be a function of rest positions (N, 3) -> bool (N,), got {self.pinned!r}")
        if not callable(self.velocity):
            object.__setattr__(self, "velocity", _vec3("velocity", self.velocity))
        object.__setattr__(self, "angular_velocity", _vec3("angular_velocity", self.angular_velocity))
        if self.support_motion is not None:
            if not callable(self.support_motion):
                raise BadInput(f"support_motion must be a function t -> (dx, dy, dz), got {self.support_motion!r}")
            if self.pinned is None:
                raise BadInput("support_motion moves the pinned vertices: give the body a pinned predicate too")
            try:
                _vec3("support_motion(0)", self.support_motion(0.0))
            except Exception as exc:
                raise BadInput(f"support_motion(0.0) must return three finite numbers [m]: {exc}") from None

    def pinned_mask(self, rest_pos: np.ndarray) -> np.ndarray:
        """Evaluate the `pinned` predicate on the rest positions: a boolean (N,) mask."""
        if self.pinned is None:
            return np.zeros(len(rest_pos), dtype=bool)
        mask = np.asarray(self.pinned(rest_pos.copy()))
        if mask.shape != (len(rest_pos),) or mask.dtype != bool:
            raise BadInput(f"pinned of body {self.name or '?'} must return a boolean array of shape "
                             f"({len(rest_pos)},), got {mask.dtype} {mask.shape}")
        return mask

    def initial_velocity(self, mesh) -> np.ndarray:
        """v = v0 + omega x (x - c), c the centre of mass of the rest mesh; v0 per vertex when `velocity`
        is a field (a callable of the rest positions)."""
        vol = mesh.volumes()
        centroid = mesh.vertices[mesh.tets].mean(axis=1)
        com = (vol[:, None] * centroid).sum(axis=0) / vol.sum()
        v0 = np.array(self.velocity) if not callable(self.velocity) else self._velocity_field(mesh.vertices)
        return v0 + np.cross(np.array(self.angular_velocity), mesh.vertices - com)

    def _velocity_field(self, rest: np.ndarray) -> np.ndarray:
        try:
            v = np.asarray(self.velocity(rest.copy()), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise BadInput(f"velocity of body {self.name!r}: the field must map rest positions (N, 3) [m] to "
                           f"velocities (N, 3) [m/s] ({type(exc).__name__}: {exc})") from None
        if v.shape != rest.shape or not np.isfinite(v).all():
            raise BadInput(f"velocity of body {self.name!r}: the field must return finite velocities of shape "
                           f"{rest.shape}, got shape {v.shape}")
        return v


def with_pieces(scene: "Scene", count: int, seed: int = 0) -> "Scene":
    """A copy of `scene` whose breakable bodies draw `count` render pieces (keeping a body's own Pieces
    settings but its count), or none with count 0."""
    from dataclasses import replace

    if count == 0:
        return replace(scene, bodies=[replace(b, pieces=None) for b in scene.bodies])
    return replace(scene, bodies=[
        replace(b, pieces=replace(b.pieces, count=count) if b.pieces is not None else Pieces(count=count, seed=seed))
        if b.fracture is not None else b for b in scene.bodies])


@dataclass(frozen=True, kw_only=True)
class Impactor:
    """A rigid projectile: a Sphere, Box or Cylinder of a material.

    Dynamic by default (mass and inertia from the shape and density, under gravity, exchanging
    momentum through contact). `kinematic=True` moves it on `path(t) -> (x, y, z)` [m] whatever it hits.
    `pivot` hangs a dynamic impactor on a rigid rod from that point (a wrecking ball).
    """

    shape: object
    material: Material
    position: tuple[float, float, float] | None = None      # [m]; default: the shape's center
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [m/s]
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [rad/s]
    kinematic: bool = False
    path: Callable | None = None
    pivot: tuple[float, float, float] | None = None
    name: str | None = None

    def __post_init__(self):
        if not isinstance(self.shape, (Sphere, Box, Cylinder)):
            raise BadInput(f"impactor shape must be a Sphere, Box or Cylinder, got {self.shape!r}")
        if not isinstance(self.material, Material):
            raise BadInput(f"impactor material must be a sandbox Material, got {self.material!r}")
        if self.position is not None:
            object.__setattr__(self, "position", _vec3("position", self.position))
        if not callable(self.velocity):
            object.__setattr__(self, "velocity", _vec3("velocity", self.velocity))
        object.__setattr__(self, "angular_velocity", _vec3("angular_velocity", self.angular_velocity))
        if self.kinematic and not callable(self.path):
            raise BadInput("a kinematic impactor needs path=lambda t: (x, y, z)")
        if self.kinematic:
            try:
                _vec3("path(0)", self.path(0.0))
            except BadInput:
                raise
            except Exception as exc:
                raise BadInput(f"path of kinematic impactor {self.name!r} failed at t=0: {type(exc).__name__}: {exc}") from None
        if self.path is not None and not self.kinematic:
            raise BadInput("path is only for kinematic=True impactors")
        if self.pivot is not None:
            if self.kinematic:
                raise BadInput("pivot is only for dynamic impactors")
            object.__setattr__(self, "pivot", _vec3("pivot", self.pivot))
            if np.allclose(self.pivot, self.start):
                raise BadInput("pivot must differ from the impactor's position (the rod needs a length)")

    @property
    def start(self) -> tuple[float, float, float]:
        if self.kinematic:
            return _vec3("path(0)", self.path(0.0))
        return self.position if self.position is not None else self.shape.center


@dataclass(frozen=True, kw_only=True)
class Ground:
    """The plane z = height: Coulomb friction coefficient and coefficient of restitution in [0, 1].

    Rigid by default. With a `material` it is an impedance boundary (Lysmer & Kuhlemeyer 1969): under a
    body vertex that touches it, a dashpot of impedance Z = rho c_p per unit area (the material's P-wave
    impedance, what a half-space of it radiates) and, so that bodies can rest on it, a spring of the
    material's P-wave modulus over `depth` [m]; a landing then makes the stress v Z1 Z2 / (Z1 + Z2) of
    two elastic half-spaces instead of the rigid wall's v Z1. Debris particles and impactors still see
    it as rigid.
    """

    height: float = 0.0
    friction: float = 0.5
    restitution: float = 0.0
    material: Material | None = None
    depth: float = 10.0

    @property
    def impedance(self) -> float:
        """Z = rho c_p [Pa s/m] of the ground material (0: rigid)."""
        return 0.0 if self.material is None else self.material.density * self.material.p_wave_speed

    @property
    def stiffness(self) -> float:
        """The spring per unit area, M / depth [Pa/m] (M = lambda + 2 mu, the P-wave modulus; 0: rigid)."""
        m = self.material
        return 0.0 if m is None else (m.lame_lambda + 2.0 * m.mu) / self.depth

    def __post_init__(self):
        if self.material is not None and not isinstance(self.material, Material):
            raise BadInput(f"ground material must be a sandbox Material or None, got {self.material!r}")
        if not (is_real(self.depth) and math.isfinite(self.depth) and self.depth > 0):
            raise BadInput(f"ground depth must be a finite number > 0 [m], got {self.depth!r}")
        if not (is_real(self.height) and math.isfinite(self.height)):
            raise BadInput(f"ground height must be a finite number [m], got {self.height!r}")
        if not (is_real(self.friction) and 0.0 <= self.friction <= 10.0):
            raise BadInput(f"ground friction must be in [0, 10], got {self.friction!r}")
        if not (is_real(self.restitution) and 0.0 <= self.restitution <= 1.0):
            raise BadInput(f"ground restitution must be in [0, 1], got {self.restitution!r}")
        plain(self, "height", "friction", "restitution", "depth")


@dataclass(frozen=True, kw_only=True)
class Camera:
    """A look-at camera: eye and target [m], vertical field of view [degrees], up vector. With `path`,
    a function of time t [s] -> (eye, target), it moves (orbits, tracking shots); eye and target are
    then path(0)."""

    eye: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None
    fov: float = 40.0
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    path: Callable[[float], tuple] | None = None

    def __post_init__(self):
        if self.path is not None:
            if not callable(self.path):
                raise BadInput(f"camera path must be a function t -> (eye, target), got {self.path!r}")
            eye, target = self.at(0.0)
            object.__setattr__(self, "eye", eye)
            object.__setattr__(self, "target", target)
        if self.eye is None or self.target is None:
            raise BadInput("a camera needs eye and target [m], or a path t -> (eye, target)")
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        if not (is_real(self.fov) and 1.0 <= self.fov <= 170.0):
            raise BadInput(f"fov must be in [1, 170] degrees, got {self.fov!r}")
        if np.allclose(self.eye, self.target):
            raise BadInput("camera eye and target must differ")

    def at(self, t: float) -> tuple[tuple, tuple]:
        """(eye, target) [m] at time t [s]."""
        if self.path is None:
            return self.eye, self.target
        try:
            eye, target = self.path(float(t))
            eye, target = _vec3("camera path eye", eye), _vec3("camera path target", target)
        except BadInput:
            raise
        except Exception as exc:
            raise BadInput(f"camera path({t:g}) must return (eye, target), two points [m]: "
                           f"{type(exc).__name__}: {exc}") from None
        if np.allclose(eye, target):
            raise BadInput(f"camera path({t:g}): eye and target must differ")
        return eye, target


@dataclass
class Scene:
    """What to simulate: bodies, a ground, a camera and a duration [s].

    >>> import sandbox as sb
    >>> scene = sb.Scene(name="drop", duration=1.0)
    >>> scene.add_ground(friction=0.6)
    Ground(height=0.0, friction=0.6, restitution=0.0, material=None, depth=10.0)
    >>> cube = scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(0, 0, 0.5)),
    ...                       material=sb.materials.RUBBER, elements=256)
    """

    name: str
    duration: float
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    seed: int = 0
    bodies: list[Body] = field(default_factory=list)
    impactors: list[Impactor] = field(default_factory=list)
    ground: Ground | None = None
    camera: Camera | None = None
    description: str = ""
    gravity_mode: str = "all"     # "all", or "detached": only fragments free of every pinned vertex fall
    particle_budget: int = 200_000  # most debris particles alive at once; past it debris becomes dust
    air_drag: bool = False          # quadratic air drag on debris particles
    body_contact: bool = True       # contact between bodies and between fragments (off: they pass through)
    params: dict = field(default_factory=dict)   # the free parameters its build read (SceneParams.used)
    source: str = ""                              # the scene script it was built from (for provenance)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise BadInput(f"name must be a non-empty string, got {self.name!r}")
        if not (is_real(self.duration) and 0 < self.duration <= 3600):
            raise BadInput(f"duration must be in (0, 3600] s, got {self.duration!r}")
        self.gravity = _vec3("gravity", self.gravity)
        if not is_integer(self.seed) or self.seed < 0:
            raise BadInput(f"seed must be an integer >= 0, got {self.seed!r}")
        if not (is_integer(self.particle_budget) and 0 <= self.particle_budget <= 50_000_000):
            raise BadInput(f"particle_budget must be an integer in [0, 50000000], got {self.particle_budget!r}")
        if self.gravity_mode not in ("all", "detached"):
            raise BadInput(f"gravity_mode must be 'all' or 'detached', got {self.gravity_mode!r}")
        for name in ("air_drag", "body_contact"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise BadInput(f"{name} must be True or False, got {getattr(self, name)!r}")
            setattr(self, name, bool(getattr(self, name)))
        self.duration, self.seed, self.particle_budget = float(self.duration), int(self.seed), int(self.particle_budget)

    def add_body(self, shape, *, material: Material, elements: int | None, pinned=None,
                 velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0), name: str | None = None,
                 fracture: Fracture | None = Fracture(), debris: Debris | None = Debris(),
                 support_motion=None, pieces: Pieces | None = None) -> Body:
        """Add a deformable body; returns its (frozen) description. `fracture=None`: unbreakable;
        `debris=None`: no element turns into particles; `support_motion=lambda t: (dx, dy, dz)` moves the
        pinned vertices by that displacement [m] from rest (a shaking ground, a press plate);
        `pieces=sb.Pieces(count=...)` draws the body as that many pre-split pieces carried by its tets."""
        body = Body(shape=shape, material=material, elements=elements, pinned=pinned, velocity=velocity,
                    angular_velocity=angular_velocity, name=name or f"body{len(self.bodies)}",
                    fracture=fracture, debris=debris, support_motion=support_motion, pieces=pieces)
        self.bodies.append(body)
        return body

    def add_impactor(self, shape, *, material: Material, position=None, velocity=(0.0, 0.0, 0.0),
                     angular_velocity=(0.0, 0.0, 0.0), kinematic: bool = False, path=None, pivot=None,
                     name: str | None = None) -> Impactor:
        """Add a rigid impactor (see `Impactor`); returns its description."""
        impactor = Impactor(shape=shape, material=material, position=position, velocity=velocity,
                            angular_velocity=angular_velocity, kinematic=kinematic, path=path, pivot=pivot,
                            name=name or f"impactor{len(self.impactors)}")
        self.impactors.append(impactor)
        return impactor

    def add_ground(self, height: float = 0.0, friction: float = 0.5, restitution: float = 0.0,
                   material: Material | None = None, depth: float = 10.0) -> Ground:
        """Add the ground plane z = height: rigid, or an impedance boundary of `material` (see Ground)."""
        self.ground = Ground(height=height, friction=friction, restitution=restitution, material=material,
                             depth=depth)
        return self.ground

    def add_camera(self, eye=None, target=None, fov: float = 40.0, up=(0.0, 0.0, 1.0), path=None) -> Camera:
        """Set the camera the renderer uses: fixed at eye, looking at target, or moving on
        `path=lambda t: (eye, target)`."""
        self.camera = Camera(eye=eye, target=target, fov=fov, up=up, path=path)
        return self.camera
