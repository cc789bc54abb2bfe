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
        bodies = sim.model.bodies
        self.body_color = srgb_to_linear(np.array([b.material.color for b in bodies]))
        self.body_interior = srgb_to_linear(np.array([b.material.interior_color for b in bodies]))
        self.stress_range = (0.0, 1.0)
        self.pieces = PieceDrawer(sim.model.body_pieces, self.body_color, self.body_interior)

    def frame(self, snap: dict) -> Frame:
        s = self.surface.sync(snap)
        drawn = ~self.pieces.has[snap["tet_body"][s.face_tet]]    # bodies with pieces draw those instead
        face_tet, crack = s.face_tet[drawn], s.crack[drawn]
        if drawn.any():
            corners = s.corners(snap["vertex_pos"])
            normals = s.corner_normals(corners)[drawn]     # smoothing needs the whole surface
            corners = corners[drawn]
        else:
            corners = normals = np.zeros((0, 3, 3))
        body = snap["tet_body"][face_tet]
        vm = von_mises(snap["tet_stress"]) if self.color == "stress" else None
        if self.color == "stress":
            hi = max(float(np.percentile(vm, 99.5)) if len(vm) else 1.0, 1e-9)
            self.stress_range = (0.0, hi)
            face_color = heat(vm[face_tet], 0.0, hi)
        elif self.color == "fragments":
            ids = body.astype(np.int64) * 7919 + snap["fragment_id"][face_tet]
            face_color = palette(ids)
        else:
            face_color = np.where(crack[:, None], self.body_interior[body], self.body_color[body])
        if self.pieces.sets:
            p_corners, p_normals, p_color = self.pieces.triangles(snap, self.color, vm, self.stress_range)
            corners = np.concatenate([corners, p_corners])
            normals = np.concatenate([normals, p_normals])
            face_color = np.concatenate([face_color, p_color])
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

    @property
    def moving(self) -> bool:
        """The scene's camera follows a path (the view changes every frame)."""
        cam = self.sim.model.camera
        return cam is not None and cam.path is not None

    def view(self, width: int, height: int, t: float = 0.0) -> View:
        """The camera's view at time t [s] (the scene's camera, else one framing the bodies)."""
        cam = self.sim.model.camera
        if cam is None:
            rest = self.sim.model.rest_pos
            cam = default_camera(rest.min(axis=0), rest.max(axis=0))
        eye, target = cam.at(t)
        return View.look_at(eye, target, cam.up, cam.fov, aspect=width / height)


CLOSED_GAP = 0.01   # a cut face whose two sides are within this fraction of a piece's size is not drawn


class PieceDrawer:
    """Triangles of the bodies' render pieces (sandbox/pieces.py), placed by the snapshot's piece poses:
    x = c + R (X - X_c), flat normals R n; the cut faces in the interior colour. A cut face is drawn only
    where its two pieces belong to different tets and have moved apart (by CLOSED_GAP of a piece's size
    at the face), or where its neighbour is gone: in an intact body nearly all of them are hidden, and
    so not rasterized."""

    def __init__(self, body_pieces, body_color: np.ndarray, body_interior: np.ndarray):
        self.has = np.array([p is not None for p in body_pieces] or [False], dtype=bool)
        self.sets, offset = [], 0
        for ps in body_pieces:
            if ps is None:
                continue
            rel = ps.vertices - ps.centroid[ps.vertex_piece]
            p = ps.vertices[ps.faces]
            n = ps.corner_normal      # rest shading normals; each frame rotates them with the piece
            inside = srgb_to_linear(np.array(ps.interior_color)) if ps.interior_color is not None \
                else body_interior[ps.body]
            color = np.where(ps.face_interior[:, None], inside, body_color[ps.body])
            # Each pair of neighbouring pieces once, with a point on the face between them.
            cut = np.flatnonzero(ps.face_interior)
            a, b = ps.face_piece[cut].astype(np.int64), ps.face_neighbour[cut].astype(np.int64)
            key = np.minimum(a, b) * ps.count + np.maximum(a, b)
            keys, pair = np.unique(key, return_inverse=True)
            centre = p[cut].mean(axis=1)
            point = np.stack([np.bincount(pair, centre[:, k]) for k in range(3)], axis=1) \
                / np.bincount(pair)[:, None]
            face_pair = np.full(len(ps.faces), -1, np.int64)
            face_pair[cut] = pair
            gap = CLOSED_GAP * float(np.cbrt(ps.volume.mean()))
            self.sets.append((ps, offset, rel, n, color, (keys // ps.count, keys % ps.count, point, face_pair, gap)))
            offset += ps.count

    def triangles(self, snap: dict, mode: str, vm, stress_range) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from ..pieces import rotation_matrix

        R_all = rotation_matrix(snap["piece_quat"])
        out = ([], [], [])
        for ps, offset, rel, n, color, (pa, pb, point, face_pair, gap) in self.sets:
            sl = slice(offset, offset + ps.count)
            R, c, tet = R_all[sl], snap["piece_pos"][sl], snap["piece_tet"][sl]
            # Where each side of a cut face puts the point on it: apart, or a side gone, shows the face.
            xa = c[pa] + (R[pa] @ (point - ps.centroid[pa])[..., None])[..., 0]
            xb = c[pb] + (R[pb] @ (point - ps.centroid[pb])[..., None])[..., 0]
            # Two pieces of one tet never part: the FEM has not broken between them.
            shut = ((ps.tet[pa] == ps.tet[pb]) | (np.linalg.norm(xa - xb, axis=1) < gap)) & (tet[pa] >= 0) & (tet[pb] >= 0)
            live = (tet[ps.face_piece] >= 0) & ~((face_pair >= 0) & shut[np.maximum(face_pair, 0)])
            if not live.any():
                continue
            fp = ps.face_piece[live]
            world = c[ps.vertex_piece] + (R[ps.vertex_piece] @ rel[..., None])[..., 0]
            out[0].append(world[ps.faces[live]])
            out[1].append(np.einsum("fij,fkj->fki", R[fp], n[live]))
            if mode == "stress":
                out[2].append(heat(vm[tet[fp]], *stress_range))
            elif mode == "fragments":
                out[2].append(palette(ps.body * 7919 + snap["fragment_id"][tet[fp]]))
            else:
                out[2].append(color[live])
        if not out[0]:
            return np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
        return tuple(np.concatenate(a) for a in out)
