"""Results that leave sandbox, at the video's frame times: a USD stage (usd-core) for Blender, Houdini and
Omniverse, and a ParaView time series (one VTU per frame through meshio, indexed by a PVD).

Both read one snapshot per frame. USD: one time-sampled UsdGeomMesh per body (its points and faces
change when nodes split), with per-face primvars; one mesh per render piece with a time-sampled
transform; UsdGeomPoints for the debris; the impactors as time-sampled transforms of their shapes; the
ground; a camera matching the video. Metres per unit 1, z up, time codes per second = fps, so time code
k is frame k at t = k / fps. ParaView: the tets with their stress, von Mises, fragment and body as
cell data and the velocity as point data, the debris as a second VTU of vertices. (meshio's XDMF time
series needs one fixed mesh, which node splitting breaks; a PVD of VTUs does not.)
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .errors import BadInput

USD_SUFFIXES = (".usd", ".usda", ".usdc")
SUFFIXES = USD_SUFFIXES + (".pvd",)


def check_export(path) -> Path:
    """The export path as a Path, or BadInput naming what it must end in."""
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise BadInput(f"export must end in {', '.join(SUFFIXES)}, got {str(p)!r}")
    return p


def open_export(path, sim, *, fps: int, size, view):
    """The exporter for `path` by its suffix: UsdExport or PvdExport."""
    p = check_export(path)
    if p.suffix.lower() == ".pvd":
        return PvdExport(p, sim, fps=fps)
    return UsdExport(p, sim, fps=fps, size=size, view=view)


# ------------------------------------------------------------------------------------------ ParaView
class PvdExport:
    """`NAME.pvd` beside a folder `NAME/` of `body_KKKKK.vtu` and `debris_KKKKK.vtu`, one pair per frame."""

    def __init__(self, path: Path, sim, *, fps: int):
        self.path, self.sim, self.fps = path, sim, fps
        self.folder = path.with_suffix("")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.entries: list[tuple[float, int, str]] = []

    def write(self, snap: dict, k: int, view=None) -> None:
        import meshio

        from .render.surface import von_mises

        t = k / self.fps
        x, tets = snap["vertex_pos"], snap["tets"]
        stress = snap["tet_stress"]
        body = meshio.Mesh(
            points=x, cells=[("tetra", tets.astype(np.int64))],
            point_data={"velocity": snap["vertex_vel"]},
            cell_data={"stress": [stress.reshape(-1, 9)], "von_mises": [von_mises(stress)],
                       "fragment": [snap["fragment_id"].astype(np.int32)], "body": [snap["tet_body"].astype(np.int32)]})
        name = f"body_{k:05d}.vtu"
        meshio.write(self.folder / name, body, binary=True)
        self.entries.append((t, 0, name))
        n = len(snap["particle_pos"])
        debris = meshio.Mesh(
            points=snap["particle_pos"].reshape(-1, 3), cells=[("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
            point_data={"radius": snap["particle_radius"], "mass": snap["particle_mass"],
                        "velocity": snap["particle_vel"].reshape(-1, 3)})
        name = f"debris_{k:05d}.vtu"
        meshio.write(self.folder / name, debris, binary=True)
        self.entries.append((t, 1, name))

    def close(self) -> None:
        rows = "\n".join(f'    <DataSet timestep="{t:.9g}" group="" part="{part}" file={quoteattr(self.folder.name + "/" + f)}/>'
                         for t, part, f in self.entries)
        self.path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                             f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n")


# ------------------------------------------------------------------------------------------------ USD
def _name(text: str) -> str:
    """A valid USD prim name from a body or impactor name."""
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in text) or "unnamed"
    return out if not out[0].isdigit() else "_" + out


class UsdExport:
    """One USD stage per run (see the module's docstring); `close()` saves it."""

    def __init__(self, path: Path, sim, *, fps: int, size, view):
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt

        self.Gf, self.Sdf, self.UsdGeom, self.Vt = Gf, Sdf, UsdGeom, Vt
        self.path, self.sim, self.fps = path, sim, fps
        path.parent.mkdir(parents=True, exist_ok=True)
        self.stage = stage = Usd.Stage.CreateNew(str(path))
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        stage.SetStartTimeCode(0)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        from .render.surface import Surface

        self.surface = Surface(sim.model.tets)      # boundary triangles and crack flags, per snapshot
        model = sim.model
        self.bodies = []
        from .materials import srgb_to_linear

        def linear(rgb):         # displayColor is linear, the materials' colours sRGB
            return Gf.Vec3f(*map(float, srgb_to_linear(np.asarray(rgb, dtype=np.float64))))

        for i, b in enumerate(model.bodies):
            mesh = UsdGeom.Mesh.Define(stage, f"/World/Bodies/{_name(b.name)}")
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateDisplayColorAttr([linear(b.material.color)])
            if model.body_pieces and model.body_pieces[i] is not None:
                mesh.CreateVisibilityAttr(UsdGeom.Tokens.invisible)     # drawn by its pieces, as in the video
            api = UsdGeom.PrimvarsAPI(mesh)
            prim = {"fragment_id": api.CreatePrimvar("fragment_id", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.uniform),
                    "crack": api.CreatePrimvar("crack", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.uniform),
                    "von_mises": api.CreatePrimvar("von_mises", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform),
                    "vertex_id": api.CreatePrimvar("vertex_id", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.vertex)}
            self.bodies.append((i, mesh, prim))
        self.pieces = []
        for ps in model.body_pieces:
            if ps is None:
                continue
            root = f"/World/Pieces/{_name(ps.name)}"
            UsdGeom.Xform.Define(stage, root)
            prims = []
            for p in range(ps.count):
                v, f = ps.mesh(p)
                mesh = UsdGeom.Mesh.Define(stage, f"{root}/piece_{p:05d}")
                mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
                mesh.CreateDisplayColorAttr([linear(model.bodies[ps.body].material.color)])
                mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((v - ps.centroid[p]).astype(np.float32)))
                mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(f), 3, np.int32)))
                mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.astype(np.int32).ravel()))
                f0, f1 = ps.span(p)[2:]
                interior = ps.face_interior[f0:f1].astype(np.int32)
                UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("interior", Sdf.ValueTypeNames.IntArray,
                                                        UsdGeom.Tokens.uniform).Set(Vt.IntArray.FromNumpy(interior))
                xf = UsdGeom.Xformable(mesh)
                prims.append((mesh, xf.AddTranslateOp(precision=UsdGeom.XformOp.PrecisionDouble),
                              xf.AddOrientOp(precision=UsdGeom.XformOp.PrecisionFloat)))
            self.pieces.append((ps, prims))
        self.debris = UsdGeom.Points.Define(stage, "/World/Debris")
        self.debris_mass = UsdGeom.PrimvarsAPI(self.debris).CreatePrimvar("mass", Sdf.ValueTypeNames.FloatArray,
                                                                          UsdGeom.Tokens.vertex)
        self.debris_color = UsdGeom.PrimvarsAPI(self.debris).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                                                           UsdGeom.Tokens.vertex)
        self.impactors = []
        from .shapes import Box, Sphere

        for k, spec in enumerate(sim.impactors.specs):
            where = f"/World/Impactors/{_name(spec.name or f'impactor{k}')}"
            if isinstance(spec.shape, Sphere):
                geom = UsdGeom.Sphere.Define(stage, where)
                geom.CreateRadiusAttr(float(spec.shape.radius))
            elif isinstance(spec.shape, Box):
                geom = UsdGeom.Cube.Define(stage, where)
                geom.CreateSizeAttr(2.0)             # [-1, 1]^3, scaled by the half extents
            else:
                geom = UsdGeom.Cylinder.Define(stage, where)
                geom.CreateAxisAttr(UsdGeom.Tokens.z)
                geom.CreateRadiusAttr(1.0)
                geom.CreateHeightAttr(2.0)           # radius 1, z in [-1, 1], scaled (r, r, h / 2)
            geom.CreateDisplayColorAttr([linear(spec.material.color)])
            xf = UsdGeom.Xformable(geom)
            self.impactors.append((spec, xf.AddTranslateOp(precision=UsdGeom.XformOp.PrecisionDouble),
                                   xf.AddOrientOp(precision=UsdGeom.XformOp.PrecisionFloat), xf.AddScaleOp()))
        if model.ground is not None:
            h, e = float(model.ground.height), 100.0
            ground = UsdGeom.Mesh.Define(stage, "/World/Ground")
            ground.CreatePointsAttr([Gf.Vec3f(-e, -e, h), Gf.Vec3f(e, -e, h), Gf.Vec3f(e, e, h), Gf.Vec3f(-e, e, h)])
            ground.CreateFaceVertexCountsAttr([4])
            ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
            ground.CreateDisplayColorAttr([Gf.Vec3f(0.3, 0.3, 0.3)])
        self._camera(view, size)
        self.moving = sim.model.camera is not None and sim.model.camera.path is not None
        self.last = 0

    def _camera(self, view, size) -> None:
        """A camera at the video's eye looking along its forward axis, with the same vertical field of
        view: USD cameras look down their local -z with +y up."""
        Gf, UsdGeom = self.Gf, self.UsdGeom
        cam = UsdGeom.Camera.Define(self.stage, "/World/Camera")
        focal = 50.0                                     # [mm]; the apertures carry the field of view
        vertical = 2.0 * focal * view.tan_half_fov
        cam.CreateFocalLengthAttr(focal)
        cam.CreateVerticalApertureAttr(vertical)
        cam.CreateHorizontalApertureAttr(vertical * size[0] / size[1])
        cam.CreateClippingRangeAttr(Gf.Vec2f(float(view.near), 1e4))
        self.camera_op = UsdGeom.Xformable(cam).AddTransformOp()
        self.camera_op.Set(self._matrix(view))

    def _matrix(self, view):
        """The camera's local-to-world matrix: Gf matrices act on row vectors, so the rows are the local
        axes (right, up, -forward) in world and then the eye."""
        m = np.eye(4)
        m[:3, :3] = np.stack([view.right, view.up, -view.forward])
        m[3, :3] = view.eye
        return self.Gf.Matrix4d(m.tolist())

    def write(self, snap: dict, k: int, view=None) -> None:
        Gf, Vt = self.Gf, self.Vt
        if self.moving and view is not None:
            self.camera_op.Set(self._matrix(view), k)
        from .render.surface import von_mises

        surface = self.surface.sync(snap)
        x = snap["vertex_pos"]
        face_body = snap["tet_body"][surface.face_tet]
        vm = von_mises(snap["tet_stress"])
        for i, mesh, prim in self.bodies:
            sel = face_body == i
            faces = surface.faces[sel]
            used, local = np.unique(faces, return_inverse=True)
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(x[used].astype(np.float32)), k)
            mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)), k)
            mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(local.astype(np.int32).ravel()), k)
            if len(used):
                lo, hi = x[used].min(axis=0), x[used].max(axis=0)
                mesh.GetExtentAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*lo), Gf.Vec3f(*hi)]), k)
            owner = surface.face_tet[sel]
            prim["fragment_id"].Set(Vt.IntArray.FromNumpy(snap["fragment_id"][owner].astype(np.int32)), k)
            prim["crack"].Set(Vt.IntArray.FromNumpy(surface.crack[sel].astype(np.int32)), k)
            prim["von_mises"].Set(Vt.FloatArray.FromNumpy(vm[owner].astype(np.float32)), k)
            prim["vertex_id"].Set(Vt.IntArray.FromNumpy(used.astype(np.int32)), k)
        offset = 0
        for ps, prims in self.pieces:
            pos = snap["piece_pos"][offset:offset + ps.count]
            quat = snap["piece_quat"][offset:offset + ps.count]
            alive = snap["piece_alive"][offset:offset + ps.count]
            for (mesh, translate, orient), c, q, a in zip(prims, pos, quat, alive):
                translate.Set(Gf.Vec3d(*map(float, c)), k)
                orient.Set(Gf.Quatf(float(q[0]), Gf.Vec3f(*map(float, q[1:]))), k)
                mesh.GetVisibilityAttr().Set("inherited" if a else "invisible", k)
            offset += ps.count
        p = snap["particle_pos"].reshape(-1, 3)
        self.debris.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)), k)
        self.debris.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy((2.0 * snap["particle_radius"]).astype(np.float32)), k)
        self.debris.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(np.arange(len(p), dtype=np.int64)), k)
        self.debris.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(snap["particle_vel"].reshape(-1, 3).astype(np.float32)), k)
        self.debris_mass.Set(Vt.FloatArray.FromNumpy(snap["particle_mass"].astype(np.float32)), k)
        self.debris_color.Set(Vt.Vec3fArray.FromNumpy(snap["particle_color"].reshape(-1, 3).astype(np.float32)), k)
        if self.impactors:
            state = self.sim.impactors.state()
            from .shapes import Box, Sphere

            for j, (spec, translate, orient, scale) in enumerate(self.impactors):
                q, size = state["quat"][j], state["size"][j]
                translate.Set(Gf.Vec3d(*map(float, state["pos"][j])), k)
                orient.Set(Gf.Quatf(float(q[0]), Gf.Vec3f(*map(float, q[1:]))), k)
                s = (1.0, 1.0, 1.0) if isinstance(spec.shape, Sphere) else tuple(map(float, size)) \
                    if isinstance(spec.shape, Box) else (float(size[0]), float(size[0]), float(size[1]))
                scale.Set(Gf.Vec3f(*s), k)
        self.last = k

    def close(self) -> None:
        self.stage.SetEndTimeCode(self.last)
        self.stage.GetRootLayer().Save()


def usd_frame(path, time: float, aspect: float = 16 / 9):
    """The geometry of a USD stage at a time code read back as a renderer Frame and View: every mesh
    (flat shaded, its display colour; render pieces' cut faces lighter), the points as spheres, sphere,
    cube and cylinder prims, and the stage's camera. For looking at what an export holds without a USD
    viewer (`usdview` needs OpenGL)."""
    from pxr import Usd, UsdGeom

    from .render.camera import View
    from .render.impactor_mesh import _box_mesh, _cylinder_mesh
    from .render.renderer import Frame

    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise BadInput(f"{path}: not a USD stage")
    tris, colors, centers, radii, sphere_colors = [], [], [], [], []
    ground = None
    for prim in stage.Traverse():
        if UsdGeom.Imageable(prim).ComputeVisibility(time) == UsdGeom.Tokens.invisible:
            continue
        world = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time)) if prim.IsA(UsdGeom.Xformable) else np.eye(4)
        color = np.array((UsdGeom.Gprim(prim).GetDisplayColorAttr().Get(time) or [(0.7, 0.7, 0.7)])[0]) \
            if prim.IsA(UsdGeom.Gprim) else np.full(3, 0.7)
        if prim.GetPath().pathString == "/World/Ground":
            ground = float(np.array(UsdGeom.Mesh(prim).GetPointsAttr().Get(time))[0, 2])
            continue
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            pts = np.array(mesh.GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
            idx = np.array(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64).reshape(-1, 3)
            if not len(idx):
                continue
            pts = pts @ world[:3, :3] + world[3, :3]
            tris.append(pts[idx])
            face_color = np.tile(color, (len(idx), 1))
            interior = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("interior")
            flags = interior.Get(time) if interior and interior.HasValue() else None
            if flags is not None and len(flags) == len(idx):
                face_color[np.array(flags, dtype=bool)] = 0.3 + 0.7 * color
            colors.append(face_color)
        elif prim.IsA(UsdGeom.Points):
            p = np.array(UsdGeom.Points(prim).GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
            w = np.array(UsdGeom.Points(prim).GetWidthsAttr().Get(time) or [], dtype=np.float64)
            c = np.array(UsdGeom.Points(prim).GetDisplayColorAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
            centers.append(p)
            radii.append(w / 2 if len(w) == len(p) else np.full(len(p), 0.01))
            sphere_colors.append(c if len(c) == len(p) else np.tile(color, (len(p), 1)))
        elif prim.IsA(UsdGeom.Sphere):
            r = UsdGeom.Sphere(prim).GetRadiusAttr().Get(time) * np.linalg.norm(world[0, :3])
            centers.append(world[3, :3][None])
            radii.append(np.array([r]))
            sphere_colors.append(color[None])
        elif prim.IsA(UsdGeom.Cube) or prim.IsA(UsdGeom.Cylinder):
            local = (_box_mesh() if prim.IsA(UsdGeom.Cube) else _cylinder_mesh())[0]
            tris.append(local @ world[:3, :3] + world[3, :3])
            colors.append(np.tile(color, (len(local), 1)))
    corners = np.concatenate(tris) if tris else np.zeros((0, 3, 3))
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    frame = Frame(corners=corners, corner_normals=np.repeat(n[:, None], 3, axis=1),
                  face_color=np.concatenate(colors) if colors else np.zeros((0, 3)),
                  sphere_center=np.concatenate(centers) if centers else np.zeros((0, 3)),
                  sphere_radius=np.concatenate(radii) if radii else np.zeros(0),
                  sphere_color=np.concatenate(sphere_colors) if sphere_colors else np.zeros((0, 3)),
                  ground_height=ground)
    cam = stage.GetPrimAtPath("/World/Camera")
    m = np.array(UsdGeom.Xformable(cam).ComputeLocalToWorldTransform(time))
    camera = UsdGeom.Camera(cam)
    fov = 2 * np.degrees(np.arctan(camera.GetVerticalApertureAttr().Get() / (2 * camera.GetFocalLengthAttr().Get())))
    eye = m[3, :3]
    view = View.look_at(eye, eye - m[2, :3], m[1, :3], float(fov), aspect=aspect)
    return frame, view
