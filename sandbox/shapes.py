"""Shapes a body can have: primitives, a closed surface file, or a tetrahedral mesh file.

Shapes are pure descriptions (metres); `sandbox.mesh.generate.tetrahedralize` turns them into tets.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from .errors import BadInput, is_real

Vec3 = tuple[float, float, float]
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def _vec3(name: str, value) -> Vec3:
    try:
        if isinstance(value, (str, bytes)) or any(isinstance(c, (bool, str, bytes)) for c in value):
            raise TypeError
        v = tuple(float(c) for c in value)
    except (TypeError, ValueError):
        raise BadInput(f"{name} must be three numbers, got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(c) for c in v):
        raise BadInput(f"{name} must be three finite numbers, got {value!r}")
    return v


def _positive(name: str, value) -> float:
    if not (is_real(value) and math.isfinite(value) and value > 0):
        raise BadInput(f"{name} must be a finite number > 0 [m], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: full edge lengths `size` [m] and its `center` [m]."""

    size: Vec3 = (1.0, 1.0, 1.0)
    center: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self):
        size = _vec3("Box.size", self.size)
        for s in size:
            _positive("Box.size entries", s)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "center", _vec3("Box.center", self.center))

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))


@dataclass(frozen=True)
class Sphere:
    """A ball of `radius` [m] around `center` [m]."""

    radius: float = 0.5
    center: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self):
        _positive("Sphere.radius", self.radius)
        object.__setattr__(self, "center", _vec3("Sphere.center", self.center))

    @property
    def volume(self) -> float:
        return 4.0 / 3.0 * math.pi * self.radius**3

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.array(self.center)
        return c - self.radius, c + self.radius

    def signed_distance(self, p: np.ndarray, cap: float = math.inf) -> np.ndarray:
        """Exact signed distance [m], negative inside (`cap`: the meshers' hint that values beyond it
        may be clipped; exact here anyway)."""
        return np.linalg.norm(p - np.array(self.center), axis=1) - self.radius

    def project(self, p: np.ndarray) -> np.ndarray:
        """Closest points on the sphere's surface."""
        c = np.array(self.center)
        d = p - c
        n = np.linalg.norm(d, axis=1, keepdims=True)
        d = np.where(n > 1e-300, d / np.maximum(n, 1e-300), np.array([0.0, 0.0, 1.0]))
        return c + self.radius * d


@dataclass(frozen=True)
class Cylinder:
    """A solid circular cylinder: `radius`, `height` [m], `center` [m], `axis` "x"|"y"|"z" or a vector."""

    radius: float = 0.5
    height: float = 1.0
    center: Vec3 = (0.0, 0.0, 0.0)
    axis: object = "z"

    def __post_init__(self):
        _positive("Cylinder.radius", self.radius)
        _positive("Cylinder.height", self.height)
        object.__setattr__(self, "center", _vec3("Cylinder.center", self.center))
        if isinstance(self.axis, str):
            if self.axis not in _AXES:
                raise BadInput(f"Cylinder.axis must be 'x', 'y', 'z' or a 3-vector, got {self.axis!r}")
            axis = _AXES[self.axis]
        else:
            axis = _vec3("Cylinder.axis", self.axis)
            n = math.sqrt(sum(c * c for c in axis))
            if n == 0:
                raise BadInput("Cylinder.axis must be a non-zero vector, got (0, 0, 0)")
            axis = tuple(c / n for c in axis)
        object.__setattr__(self, "axis", axis)

    @property
    def volume(self) -> float:
        return math.pi * self.radius**2 * self.height

    def _frame(self, p):
        a = np.array(self.axis)
        d = p - np.array(self.center)
        t = d @ a
        radial = d - t[:, None] * a
        return a, t, radial

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.abs(np.array(self.axis))
        ext = 0.5 * self.height * a + self.radius * np.sqrt(np.clip(1.0 - a**2, 0.0, 1.0))
        c = np.array(self.center)
        return c - ext, c + ext

    def signed_distance(self, p: np.ndarray, cap: float = math.inf) -> np.ndarray:
        """Exact signed distance [m], negative inside (`cap` as for Sphere)."""
        _, t, radial = self._frame(p)
        dr = np.linalg.norm(radial, axis=1) - self.radius
        dt = np.abs(t) - 0.5 * self.height
        outside = np.linalg.norm(np.stack([np.maximum(dr, 0), np.maximum(dt, 0)], axis=1), axis=1)
        return outside + np.minimum(np.maximum(dr, dt), 0.0)

    def project(self, p: np.ndarray) -> np.ndarray:
        """Closest points on the cylinder's surface (side or caps, rims included)."""
        a, t, radial = self._frame(p)
        r = np.linalg.norm(radial, axis=1)
        u = np.where(r[:, None] > 1e-300, radial / np.maximum(r, 1e-300)[:, None], _perpendicular(a))
        half = 0.5 * self.height
        c = np.array(self.center)
        r_side, t_side = np.full_like(r, self.radius), np.clip(t, -half, half)
        r_cap, t_cap = np.minimum(r, self.radius), np.where(t >= 0, half, -half)
        inside = (r <= self.radius) & (np.abs(t) <= half)
        # Inside: the nearer of side and cap. Outside: clamp onto the solid (exact for a cylinder).
        use_side = np.where(inside, self.radius - r < half - np.abs(t), r > self.radius)
        rr = np.where(use_side, r_side, r_cap)
        tt = np.where(use_side, t_side, t_cap)
        outside_corner = (~inside) & (r > self.radius) & (np.abs(t) > half)
        rr = np.where(outside_corner, self.radius, rr)
        tt = np.where(outside_corner, t_cap, tt)
        return c + tt[:, None] * a + rr[:, None] * u


def _perpendicular(a: np.ndarray) -> np.ndarray:
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(a, helper)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class MeshFile:
    """A triangle surface read by trimesh (OBJ, STL, PLY, GLB, OFF), filled with tets.

    `scale` multiplies the file's coordinates (to metres); `center`, when given, moves the centre of
    the surface's bounding box there. A closed 2-manifold is used as it is; an open, non-manifold or
    self-overlapping surface is decided by generalized winding numbers (with one warning saying so), and
    shells apart from each other become separate pieces of the body.
    """

    path: object
    scale: float = 1.0
    center: Vec3 | None = None

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))
        _positive("MeshFile.scale", self.scale)
        if self.center is not None:
            object.__setattr__(self, "center", _vec3("MeshFile.center", self.center))
        if not self.path.is_file():
            raise BadInput(f"MeshFile.path: no such file: {self.path}")


@dataclass(frozen=True)
class TetFile:
    """A tetrahedral mesh read by meshio (gmsh .msh, .vtu, .vtk), used with its own elements.

    `scale` multiplies the file's coordinates (to metres); `center`, when given, moves the centre of
    the mesh's bounding box there. Quadratic tets (tetra10) are taken as the linear tets of their
    corner nodes, with a warning.
    """

    path: object
    scale: float = 1.0
    center: Vec3 | None = None

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))
        _positive("TetFile.scale", self.scale)
        if self.center is not None:
            object.__setattr__(self, "center", _vec3("TetFile.center", self.center))
        if not self.path.is_file():
            raise BadInput(f"TetFile.path: no such file: {self.path}")


Shape = Box | Sphere | Cylinder | MeshFile | TetFile
