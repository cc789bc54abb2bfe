"""From simulation state to a renderer Frame: surface extraction, colour modes, camera."""
from __future__ import annotations

import numpy as np

from .camera import View, default_camera
from .renderer import Frame
from ..errors import BadInput
from ..materials import srgb_to_linear
from .impactor_mesh import impactor_triangles
from .surface import Surface, heat, palette, von_mises

COLOR_MODES = ("material", "stress", "fragments")


class SceneDrawer:
    """Keeps the boundary surface of a Simulation up to date and turns snapshots into Frames."""

    def __init__(self, sim, color: str = "material"):
        if color not in COLOR_MODES:
            raise BadInput(f"color must be one of {', '.join(COLOR_MODES)}, got {color!r}")
        self.sim = sim
        self.color = color
        self.surface = Surface(sim.model.tets)
        self._topology = sim.model.tets
        bodies = sim.model.bodies
        self.body_color = srgb_to_linear(np.array([b.material.color for b in bodies]))
        self.body_interior = srgb_to_linear(np.array([b.material.interior_color for b in bodies]))
        self.stress_range = (0.0, 1.0)

    def frame(self, snap: dict) -> Frame:
        tets = snap["tets"]
        if tets.shape != self._topology.shape or not np.array_equal(tets, self._topology):
            self.surface.update(tets, snap.get("vertex_origin"))
            self._topology = tets.copy()
        s = self.surface
        corners = s.corners(snap["vertex_pos"])
        body = snap["tet_body"][s.face_tet]
        if self.color == "stress":
            vm = von_mises(snap["tet_stress"])
            hi = max(float(np.percentile(vm, 99.5)) if len(vm) else 1.0, 1e-9)
            self.stress_range = (0.0, hi)
            face_color = heat(vm[s.face_tet], 0.0, hi)
        elif self.color == "fragments":
            ids = body.astype(np.int64) * 7919 + snap["fragment_id"][s.face_tet]
            face_color = palette(ids)
        else:
            face_color = np.where(s.crack[:, None], self.body_interior[body], self.body_color[body])
        n = len(snap["particle_pos"])
        imp_radius = snap.get("impactor_radius", np.zeros(0))
        balls = imp_radius > 0
        sphere_center = np.concatenate([snap["particle_pos"], snap["impactor_pos"][balls]])
        sphere_radius = np.concatenate([snap["particle_radius"], imp_radius[balls]])
        particle_color = snap.get("particle_color", np.tile(srgb_to_linear([0.6, 0.58, 0.55]), (n, 1)))
        if self.color == "stress":
            particle_color = np.tile(heat(np.zeros(1), 0.0, 1.0), (n, 1))
        elif self.color == "fragments":
            particle_color = np.tile(srgb_to_linear([0.55, 0.55, 0.55]), (n, 1))
        im = self.sim.impactors
        ball_color = [srgb_to_linear(spec.material.color) for spec, b in zip(im.specs, balls) if b]
        sphere_color = np.concatenate([particle_color.reshape(-1, 3), np.array(ball_color).reshape(-1, 3)])
        normals = s.corner_normals(corners)
        imp_corners, imp_normals, imp_colors = impactor_triangles(im)
        if len(imp_corners):
            corners = np.concatenate([corners, imp_corners])
            normals = np.concatenate([normals, imp_normals])
            face_color = np.concatenate([face_color, imp_colors])
        ground = self.sim.model.ground
        return Frame(corners=corners, corner_normals=normals, face_color=face_color,
                     sphere_center=sphere_center.reshape(-1, 3), sphere_radius=sphere_radius,
                     sphere_color=sphere_color.reshape(-1, 3),
                     ground_height=None if ground is None else ground.height, grid=self._grid())

    def _grid(self) -> float:
        extent = float(np.ptp(self.sim.model.rest_pos, axis=0).max())
        return 0.25 if extent < 1.5 else (1.0 if extent < 15 else 10.0)

    def view(self, width: int, height: int) -> View:
        cam = self.sim.model.camera
        if cam is None:
            rest = self.sim.model.rest_pos
            cam = default_camera(rest.min(axis=0), rest.max(axis=0))
        return View.look_at(cam.eye, cam.target, cam.up, cam.fov, aspect=width / height)
