"""Renderer: a frame description (triangles, spheres, camera) -> an RGB image, in Taichi kernels.

Stages per frame: shadow map from the key light, one visibility pass (triangles then spheres, depth
and id packed per sample), shading at 2x2 supersampling, downsampling. Arrays grow as needed and are reused between frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import View
from ..errors import BadInput, is_integer

LIGHT_DIR = np.array([-0.45, -0.35, 1.0]) / np.linalg.norm([-0.45, -0.35, 1.0])   # towards the light


@dataclass
class Frame:
    """What to draw. Colours are linear RGB in [0, 1]."""

    corners: np.ndarray                 # (F, 3, 3) triangle corner positions [m]
    corner_normals: np.ndarray          # (F, 3, 3) unit normals
    face_color: np.ndarray              # (F, 3)
    sphere_center: np.ndarray           # (S, 3) [m]
    sphere_radius: np.ndarray           # (S,) [m]
    sphere_color: np.ndarray            # (S, 3)
    ground_height: float | None = 0.0   # None: no ground
    grid: float = 1.0                   # ground grid spacing [m]


class Renderer:
    def __init__(self, width: int, height: int, *, supersample: int = 2, shadow_resolution: int = 2048):
        import taichi as ti

        if not (all(is_integer(n) for n in (width, height))
                and 16 <= width <= 7680 and 16 <= height <= 4320):
            raise BadInput(f"size must be two integers within 16x16 and 7680x4320, got {(width, height)!r}")
        if supersample not in (1, 2, 3, 4):
            raise BadInput(f"supersample must be 1, 2, 3 or 4, got {supersample!r}")
        self.width, self.height, self.ss = width, height, supersample
        hs, ws = height * supersample, width * supersample
        self.samples = ti.ndarray(ti.i64, (hs, ws))     # raster.pack: depth key << 32 | primitive id
        self.image = ti.ndarray(ti.math.vec3, hs * ws if supersample > 1 else 1)   # 1 sample: encoded directly
        self.out = np.zeros((height, width, 3), dtype=np.uint8)   # written by the kernel in place (CPU: no copy)
        self.shadow = ti.ndarray(ti.i32, (shadow_resolution, shadow_resolution))
        from .shading import SRGB_LUT, srgb_table

        self.srgb = ti.ndarray(ti.u8, SRGB_LUT)
        self.srgb.from_numpy(srgb_table())
        self._capacity = {}
        self._arrays = {}
        self.timing = {}

    def _upload(self, name: str, data: np.ndarray, dtype):
        """Copy `data` into a reusable ndarray of at least its length (grown by doubling)."""
        from ..fem import arrays as A

        n = max(len(data), 1)
        if self._capacity.get(name, 0) < n:
            cap = max(n, 2 * self._capacity.get(name, 0))
            self._capacity[name] = cap
            self._arrays[name] = A.new(dtype, cap)
        A.upload(self._arrays[name], data)
        return self._arrays[name]

    def render(self, frame: Frame, view: View) -> np.ndarray:
        """The image as (height, width, 3) uint8 RGB."""
        import time

        import taichi as ti

        from . import raster, shading

        vec3 = ti.math.vec3
        t0 = time.perf_counter()
        F, S = len(frame.corners), len(frame.sphere_center)
        corners = self._upload("corners", frame.corners.reshape(-1, 3), vec3)
        normals = self._upload("normals", frame.corner_normals.reshape(-1, 3), vec3)
        colors = self._upload("face_color", frame.face_color, vec3)
        centers = self._upload("sphere_center", frame.sphere_center, vec3)
        radii = self._upload("sphere_radius", frame.sphere_radius, None)
        scolors = self._upload("sphere_color", frame.sphere_color, vec3)
        cam = (vec3(*view.eye), vec3(*view.right), vec3(*view.up), vec3(*view.forward),
               view.tan_half_fov, view.aspect)
        light = self._light_frame(frame)

        raster.clear_shadow(self.shadow)
        raster.rasterize_shadow(F, corners, S, centers, radii, *light, self.shadow)
        raster.clear_samples(self.samples)
        raster.rasterize_triangles(F, corners, *cam, view.near, self.samples)
        raster.rasterize_spheres(S, F, centers, radii, *cam, view.near, self.samples)
        ti.sync()
        t1 = time.perf_counter()
        has_ground = frame.ground_height is not None
        shading.shade(self.samples, F, corners, normals, colors, centers, radii, scolors, *cam,
                      int(has_ground), float(frame.ground_height or 0.0), float(frame.grid), *light, self.shadow,
                      self.image, self.ss == 1, self.srgb, self.out)
        if self.ss > 1:
            shading.downsample(self.ss, self.width * self.ss, self.image, self.srgb, self.out)
        image = self.out.copy()
        t2 = time.perf_counter()
        self.timing = {"rasterize_ms": 1e3 * (t1 - t0), "shade_ms": 1e3 * (t2 - t1)}
        return image

    def _light_frame(self, frame: Frame):
        """Orthographic light basis and bounds that cover every primitive."""
        import taichi as ti

        L = LIGHT_DIR
        right = np.cross(L, [0.0, 0.0, 1.0])
        if np.linalg.norm(right) < 1e-6:
            right = np.cross(L, [1.0, 0.0, 0.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, L)
        pts = [frame.corners.reshape(-1, 3)]
        if len(frame.sphere_center):
            r = frame.sphere_radius[:, None]
            pts += [frame.sphere_center - r, frame.sphere_center + r]
        pts = np.concatenate(pts) if sum(len(p) for p in pts) else np.zeros((1, 3))
        u, v, h = pts @ right, pts @ up, pts @ L
        extent = max(u.max() - u.min(), v.max() - v.min(), 1e-3) * 1.04
        pad = 0.02 * extent
        origin = (u.min() - pad) * right + (v.min() - pad) * up
        lo = float(h.min()) - pad
        span = float(h.max() - h.min()) + 2 * pad
        vec3 = ti.math.vec3
        return vec3(*L), vec3(*right), vec3(*up), vec3(*origin), float(extent + 2 * pad), lo, span
