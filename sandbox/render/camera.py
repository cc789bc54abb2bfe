"""Look-at pinhole camera: world -> view basis, and a default that frames the scene's bodies."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class View:
    """A camera ready for the rasterizer: eye [m], orthonormal right/up/forward, tan(fov_y / 2)."""

    eye: np.ndarray
    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    tan_half_fov: float
    aspect: float        # width / height
    near: float = 0.02   # [m]

    @classmethod
    def look_at(cls, eye, target, up=(0.0, 0.0, 1.0), fov: float = 40.0, aspect: float = 16 / 9) -> "View":
        eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
        forward = target - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:          # looking along up: pick any perpendicular
            right = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        true_up = np.cross(right, forward)
        return cls(eye, right, true_up, forward, math.tan(math.radians(fov) / 2), aspect)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (x right, y down) in [0, 1]^2 and view depth [m], (N, 3)."""
        d = np.asarray(points, dtype=np.float64) - self.eye
        z = d @ self.forward
        sx = (d @ self.right) / (z * self.tan_half_fov * self.aspect)
        sy = (d @ self.up) / (z * self.tan_half_fov)
        return np.stack([0.5 + 0.5 * sx, 0.5 - 0.5 * sy, z], axis=1)


def default_camera(lo: np.ndarray, hi: np.ndarray, fov: float = 40.0):
    """A camera looking at the box [lo, hi] from the front-right and above, far enough to frame it."""
    from ..scene import Camera

    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
    distance = 1.25 * radius / math.sin(math.radians(fov) / 2)
    direction = np.array([0.55, -0.8, 0.35])
    direction /= np.linalg.norm(direction)
    return Camera(eye=tuple(center + distance * direction), target=tuple(center), fov=fov)
