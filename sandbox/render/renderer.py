"""Renderer: a frame description (triangles, spheres, camera) -> an RGB image, in Taichi kernels.

Stages per frame: shadow map from the key light, one visibility pass (triangles then spheres, depth
and id packed per sample; the spheres binned to tiles), shading once per primitive a pixel's samples
see (multisampling), encoding. Arrays grow as needed and are reused between frames.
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

        from .. import runtime
        from .raster import SUBTILES, TILE
        from .shading import SRGB_LUT, srgb_table

        if not (all(is_integer(n) for n in (width, height))
                and 16 <= width <= 7680 and 16 <= height <= 4320):
            raise BadInput(f"size must be two integers within 16x16 and 7680x4320, got {(width, height)!r}")
        if supersample not in (1, 2, 3, 4):
            raise BadInput(f"supersample must be 1, 2, 3 or 4, got {supersample!r}")
        self.width, self.height, self.ss = width, height, supersample
        rt = runtime.current() or runtime.ensure()     # a Simulation made later on another arch restarts it
        self.workers = 0 if rt.is_gpu else rt.threads     # the tile loops' (raster.rasterize_spheres)
        hs, ws = height * supersample, width * supersample
        self.samples = ti.ndarray(ti.i64, (hs, ws))     # raster.pack: depth key << 32 | primitive id
        self.out = np.zeros((height, width, 3), dtype=np.uint8)   # written by the kernel in place (CPU: no copy)
        self.shadow = ti.ndarray(ti.i32, (shadow_resolution, shadow_resolution))
        self.srgb = ti.ndarray(ti.u8, SRGB_LUT)
        self.srgb.from_numpy(srgb_table())
        self._capacity = {}
        self._arrays = {}
        self._claim = ti.ndarray(ti.i32, 1)
        self._bins = {}      # per pass: tiles across, tile counts, tile starts, subtile floors
        for name, (h, w) in (("camera", (hs, ws)), ("shadow", (shadow_resolution, shadow_resolution))):
            tx, ty = -(-w // TILE), -(-h // TILE)
            self._bins[name] = (tx, ti.ndarray(ti.i32, tx * ty), ti.ndarray(ti.i32, tx * ty),
                                ti.ndarray(ti.i64, tx * ty * SUBTILES))
        self.timing = {}

    def _upload(self, name: str, data: np.ndarray, dtype):
        """Copy `data` into the first rows of a reusable ndarray of at least its length (_scratch; the
        kernels read only those rows, so the rest is not copied)."""
        from ..fem import arrays as A

        arr = self._scratch(name, len(data), dtype)
        A.upload_rows(arr, data)
        return arr

    def _scratch(self, name: str, n: int, dtype):
        """A reusable device array of at least n rows (grown by doubling), contents undefined."""
        from ..fem import arrays as A

        n = max(n, 1)        # Taichi has no empty arrays
        if self._capacity.get(name, 0) < n:
            self._capacity[name] = max(n, 2 * self._capacity.get(name, 0))
            self._arrays[name] = A.new(dtype, self._capacity[name])
        return self._arrays[name]

    def _bin(self, name: str, count: int, box, bound):
        """Bin `count` sample boxes to the tiles of pass `name` (raster.TILE): the arguments of its tile
        loop (workers, the tiles across, each tile's first slot and item count, the claim counter, the
        items, each `bound << 32 | box index`, in tile order, and the subtiles' floors, scratch)."""
        import taichi as ti

        from . import raster

        tiles_x, tile_count, tile_start, floors = self._bins[name]
        raster.count_bins(count, box, tiles_x, tile_count)
        total = raster.scan_bins(tile_count, tile_start, self._claim)
        items = self._scratch("bin_items", total, ti.i64)
        raster.fill_bins(count, box, bound, tiles_x, tile_start, tile_count, items)
        return self.workers, tiles_x, tile_start, tile_count, self._claim, items, floors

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
        raster.rasterize_shadow(F, corners, *light, self.shadow)
        if S:
            box = self._scratch("sphere_box", S, ti.types.vector(4, ti.i32))
            bound = self._scratch("sphere_bound", S, ti.i32)
            raster.shadow_sphere_boxes(S, centers, radii, *light, self.shadow.shape[0], box, bound)
            bins = self._bin("shadow", S, box, bound)
            raster.rasterize_shadow_spheres(*bins, box, centers, radii, *light, self.shadow)
        ti.sync()
        t1 = time.perf_counter()
        raster.clear_samples(self.samples)
        raster.rasterize_triangles(F, corners, *cam, view.near, self.samples)
        if S:
            raster.camera_sphere_boxes(S, centers, radii, *cam, view.near, self.width * self.ss,
                                       self.height * self.ss, box, bound)
            bins = self._bin("camera", S, box, bound)
            raster.rasterize_spheres(*bins, box, F, centers, radii, *cam, view.near, self.samples)
        ti.sync()
        t2 = time.perf_counter()
        has_ground = frame.ground_height is not None
        shading.shade(self.workers, self.ss, self._claim, self.samples, F, corners, normals, colors, centers,
                      radii, scolors, *cam, int(has_ground), float(frame.ground_height or 0.0), float(frame.grid),
                      *light, self.shadow, self.srgb, self.out)
        image = self.out.copy()
        t3 = time.perf_counter()
        # rasterize: the uploads, the shadow map and the camera's visibility pass.
        self.timing = {"rasterize_ms": 1e3 * (t2 - t0), "shadow_ms": 1e3 * (t1 - t0),
                       "visibility_ms": 1e3 * (t2 - t1), "shade_ms": 1e3 * (t3 - t2)}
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
        # Each axis's range over the corners and the spheres (a sphere spans its centre -/+ its radius
        # along any unit axis).
        axes = np.stack([right, up, L], axis=1)
        lows, highs = [], []
        if len(frame.corners):
            c = frame.corners.reshape(-1, 3) @ axes
            lows.append(c.min(axis=0))
            highs.append(c.max(axis=0))
        if len(frame.sphere_center):
            c = frame.sphere_center @ axes
            lows.append((c - frame.sphere_radius[:, None]).min(axis=0))
            highs.append((c + frame.sphere_radius[:, None]).max(axis=0))
        low, high = (np.min(lows, axis=0), np.max(highs, axis=0)) if lows else (np.zeros(3), np.zeros(3))
        extent = max(high[0] - low[0], high[1] - low[1], 1e-3) * 1.04
        pad = 0.02 * extent
        origin = (low[0] - pad) * right + (low[1] - pad) * up
        lo = float(low[2]) - pad
        span = float(high[2] - low[2]) + 2 * pad
        vec3 = ti.math.vec3
        return vec3(*L), vec3(*right), vec3(*up), vec3(*origin), float(extent + 2 * pad), lo, span
