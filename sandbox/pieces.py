"""Pre-split render pieces (SEED.md section 5; Parker & O'Brien 2009, "Real-time deformation and
fracture in a game environment"): the body's closed surface split once, at build, into Voronoi cells
of seeded points, and each piece drawn every frame with the rotation of the tet that holds its
centroid and with that centroid carried by the tet's affine deformation. The FEM decides where and
when the body breaks; the pieces give the look of a much finer fracture. Pure numpy/scipy on the host,
with manifold3d for the booleans on surfaces that are not boxes.

A box is split exactly: the seeds mirrored across its six faces make every cell's Voronoi region
end on the box's faces (the bisector of a point and its mirror image is the face's plane). Any other
closed surface (spheres and cylinders tessellated, a MeshFile's own surface, a tet file's boundary)
is intersected cell by cell with manifold3d. Either way the cells tile space, so the pieces tile the
body: their volumes sum to the surface's.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import BadInput, is_integer

METHODS = ("voronoi",)
COUNTS = (1, 100_000)
SPHERE_SUBDIVISIONS = 4    # icosphere of 5120 triangles: 0.2% below the ball's volume
CYLINDER_SECTIONS = 64     # 0.16% below the cylinder's volume
CACHE_VERSION = 2
CANDIDATES_PER_SEED = 8    # points sampled per seed when a density weights them


@dataclass(frozen=True, kw_only=True)
class Pieces:
    """How to pre-split a body into render pieces (`add_body(..., pieces=sb.Pieces(...))`).

    `count`: about how many pieces (seeds that fall outside the body's surface give none); `seed`: the
    seed of the points; `density`: a callable of rest positions (N, 3) [m] -> weights (N,) >= 0 that
    clusters the points (where the scene expects the impact); `interior_color`: sRGB of the faces cut
    inside the body (default: the material's interior colour); `cache`: keep the split on disk
    (``$SANDBOX_CACHE``, else ``~/.cache/sandbox``) so the next build of the same body reads it.
    """

    count: int = 2000
    seed: int = 0
    method: str = "voronoi"
    interior_color: tuple[float, float, float] | None = None
    density: Callable[[np.ndarray], np.ndarray] | None = None
    cache: bool = True

    def __post_init__(self):
        lo, hi = COUNTS
        if not is_integer(self.count) or not lo <= self.count <= hi:
            raise BadInput(f"Pieces.count must be an integer in [{lo}, {hi}], got {self.count!r}")
        if not is_integer(self.seed) or self.seed < 0:
            raise BadInput(f"Pieces.seed must be an integer >= 0, got {self.seed!r}")
        if self.method not in METHODS:
            raise BadInput(f"Pieces.method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.interior_color is not None:
            from .materials import _check_color

            _check_color("Pieces.interior_color", self.interior_color)
            object.__setattr__(self, "interior_color", tuple(float(c) for c in self.interior_color))
        if self.density is not None and not callable(self.density):
            raise BadInput(f"Pieces.density must be a function of rest positions (N, 3) -> weights (N,), "
                           f"got {self.density!r}")
        if not isinstance(self.cache, bool):
            raise BadInput(f"Pieces.cache must be True or False, got {self.cache!r}")


@dataclass
class PieceSet:
    """One body's pieces in the rest configuration, and the tet each one is bound to.

    Every piece has its own vertices (pieces share none), so a piece is drawn by one rigid transform.
        vertices       (N, 3) [m]  rest positions          vertex_piece  (N,)  piece of each vertex
        faces          (T, 3)      outward-wound triangles  face_piece    (T,)  piece of each triangle
        face_neighbour (T,)        the piece across a face cut inside the body, -1 on the body's surface
        centroid       (P, 3) [m]  volume centroid          volume        (P,) [m^3]
        tet            (P,)        the (global) tet holding the centroid
        bary           (P, 4)      the centroid's barycentric coordinates in that rest tet
        corner_normal  (T, 3, 3)   rest shading normals (smooth on the body's surface, flat on cut faces)
    """

    body: int
    name: str
    vertices: np.ndarray
    vertex_piece: np.ndarray
    faces: np.ndarray
    face_piece: np.ndarray
    face_neighbour: np.ndarray
    centroid: np.ndarray
    volume: np.ndarray
    tet: np.ndarray
    bary: np.ndarray
    corner_normal: np.ndarray
    interior_color: tuple | None = None

    @property
    def count(self) -> int:
        return len(self.volume)

    @property
    def face_interior(self) -> np.ndarray:
        """(T,) bool: the face was cut inside the body (drawn in the interior colour)."""
        return self.face_neighbour >= 0

    def mesh(self, piece: int) -> tuple[np.ndarray, np.ndarray]:
        """Rest vertices (n, 3) [m] and triangles (t, 3) of one piece, indexed from 0."""
        if not (is_integer(piece) and 0 <= piece < self.count):
            raise BadInput(f"piece must be an integer in [0, {self.count - 1}], got {piece!r}")
        v0, v1, f0, f1 = self.span(piece)
        return self.vertices[v0:v1], self.faces[f0:f1] - v0

    def span(self, piece: int) -> tuple[int, int, int, int]:
        """(first vertex, end vertex, first face, end face) of a piece: each piece's vertices and faces are
        stored contiguously, in piece order."""
        if not hasattr(self, "_starts"):
            ids = np.arange(self.count + 1)
            self._starts = (np.searchsorted(self.vertex_piece, ids), np.searchsorted(self.face_piece, ids))
        v, f = self._starts
        return int(v[piece]), int(v[piece + 1]), int(f[piece]), int(f[piece + 1])


# ------------------------------------------------------------------------------------------- surface
def body_surface(shape, mesh) -> tuple[np.ndarray, np.ndarray, tuple | None]:
    """The body's closed surface as (vertices, faces, box): `box` is (lo, hi) for a Box (split exactly),
    else None. Primitives are tessellated finely; a MeshFile gives its own surface (if it is a closed
    2-manifold); a TetFile or TetMesh, or a MeshFile decided by winding numbers, the mesh's boundary."""
    import trimesh

    from .mesh.tetmesh import boundary_faces
    from .shapes import Box, Cylinder, MeshFile, Sphere

    if isinstance(shape, Box):
        c, s = np.array(shape.center), np.array(shape.size)
        t = trimesh.creation.box(extents=s)
        return np.asarray(t.vertices) + c, np.asarray(t.faces), (c - s / 2, c + s / 2)
    if isinstance(shape, Sphere):
        t = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=shape.radius)
        return np.asarray(t.vertices) + np.array(shape.center), np.asarray(t.faces), None
    if isinstance(shape, Cylinder):
        t = trimesh.creation.cylinder(radius=shape.radius, height=shape.height, sections=CYLINDER_SECTIONS)
        t.apply_transform(trimesh.geometry.align_vectors([0.0, 0.0, 1.0], shape.axis))
        return np.asarray(t.vertices) + np.array(shape.center), np.asarray(t.faces), None
    if isinstance(shape, MeshFile):
        from .mesh.io import SurfaceSolid

        solid = SurfaceSolid.load(shape.path, scale=shape.scale, center=shape.center)
        if solid.winding is None:
            return np.asarray(solid.mesh.vertices), np.asarray(solid.mesh.faces), None
        # An open or overlapping surface is no solid to cut: the mesh's closed boundary is.
    return mesh.vertices.copy(), boundary_faces(mesh.tets).astype(np.int64), None


# ------------------------------------------------------------------------------------------- seeds
def sample_seeds(mesh, count: int, rng: np.random.Generator, density=None) -> np.ndarray:
    """`count` points uniform in the volume of the tet mesh (a tet by volume, then a uniform point in
    it: normalised exponentials are uniform on the simplex); with `density`, `count` of
    CANDIDATES_PER_SEED x count such points drawn without replacement in proportion to its weights."""
    n = count if density is None else CANDIDATES_PER_SEED * count
    vol = mesh.volumes()
    tet = rng.choice(len(vol), size=n, p=vol / vol.sum())
    w = rng.exponential(size=(n, 4))
    w /= w.sum(axis=1, keepdims=True)
    points = np.einsum("ik,ikj->ij", w, mesh.vertices[mesh.tets[tet]])
    if density is None:
        return points
    try:
        weight = np.asarray(density(points.copy()), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BadInput(f"Pieces.density must map rest positions (N, 3) [m] to weights (N,) "
                       f"({type(exc).__name__}: {exc})") from None
    if weight.shape != (n,) or not np.isfinite(weight).all() or (weight < 0).any() or not (weight > 0).any():
        raise BadInput(f"Pieces.density must return finite weights >= 0 of shape ({n},), not all zero; "
                       f"got shape {weight.shape}")
    positive = int((weight > 0).sum())
    pick = rng.choice(n, size=min(count, positive), replace=False, p=weight / weight.sum())
    return points[np.sort(pick)]


# ------------------------------------------------------------------------------------------- split
def _oriented_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of `points` as (vertices, outward-wound triangles), degenerate triangles dropped."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    tri = hull.simplices.copy()
    p = points[tri]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.einsum("ij,ij->i", n, hull.equations[:, :3]) < 0
    tri[flip] = tri[flip][:, ::-1]
    area = 0.5 * np.linalg.norm(n, axis=1)
    tri = tri[area > 1e-14 * max(float(area.max()), 1e-300)]
    used, local = np.unique(tri, return_inverse=True)
    return points[used], local.reshape(-1, 3)


def volume_centroid(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume [m^3] and volume centroid [m] of a closed outward-wound triangle mesh (the signed tets
    from a reference point to every triangle)."""
    ref = vertices.mean(axis=0)
    p = vertices[faces] - ref
    v6 = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2]))
    vol = v6.sum() / 6.0
    if abs(vol) < 1e-300:
        return 0.0, ref
    return float(vol), ref + (v6[:, None] * p.sum(axis=1)).sum(axis=0) / (24.0 * vol)


def _cut_faces(vertices, faces, planes: np.ndarray, size: float) -> np.ndarray:
    """For each triangle, the index of the plane of `planes` ((k, 4): unit normal, offset) it lies on
    facing along it, or -1."""
    if not len(planes) or not len(faces):
        return np.full(len(faces), -1, dtype=np.int64)
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    c = p.mean(axis=1)
    on = (np.abs(c @ planes[:, :3].T - planes[:, 3]) < 1e-7 * size) & (n @ planes[:, :3].T > 1.0 - 1e-6)
    return np.where(on.any(axis=1), on.argmax(axis=1), -1)


def split(vertices: np.ndarray, faces: np.ndarray, seeds: np.ndarray, box=None, *, label: str = "pieces") -> dict:
    """The Voronoi cells of `seeds` clipped to the closed surface (vertices, faces): a dict of the
    PieceSet's rest arrays (cells that miss the body give no piece). `box` = (lo, hi): the surface is
    that box, split exactly by mirroring the seeds across its faces."""
    from scipy.spatial import Voronoi
    from tqdm import tqdm

    from . import interrupt

    lo, hi = (np.asarray(box[0], float), np.asarray(box[1], float)) if box is not None else \
        (vertices.min(axis=0), vertices.max(axis=0))
    size = float(np.linalg.norm(hi - lo))
    if box is None:   # the mirror box only has to hold the body: cells end outside it
        pad = 0.05 * (hi - lo) + 1e-6 * size
        lo, hi = lo - pad, hi + pad
    n = len(seeds)
    mirrors = [seeds]
    for axis in range(3):
        for bound in (lo[axis], hi[axis]):
            m = seeds.copy()
            m[:, axis] = 2.0 * bound - m[:, axis]
            mirrors.append(m)
    vor = Voronoi(np.concatenate(mirrors))
    neighbours = [[] for _ in range(n)]
    for a, b in vor.ridge_points:
        if a < n and b < n:
            neighbours[a].append(b)
            neighbours[b].append(a)
    solid = mf = None
    if box is None:
        import manifold3d as mf

        solid = mf.Manifold(mf.Mesh64(vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
                                      tri_verts=np.ascontiguousarray(faces, dtype=np.uint64)))
        if solid.status() != mf.Error.NoError:
            raise BadInput(f"{label}: the surface is not a closed 2-manifold, so it cannot be split into "
                           f"pieces (manifold3d: {solid.status().name})")
    out_v, out_vp, out_f, out_fp, out_fn, vols, cents, kept = [], [], [], [], [], [], [], []
    offset = 0
    for i in tqdm(range(n), desc=f"{label}: splitting", unit="cell", delay=1.0, leave=False, disable=None):
        if i % 64 == 0:
            interrupt.check()
        region = vor.regions[vor.point_region[i]]
        cell = vor.vertices[region]
        if solid is None:
            v, f = _oriented_hull(cell)
        else:
            piece = mf.Manifold.hull_points(cell) ^ solid
            if piece.is_empty():
                continue
            m = piece.to_mesh64()
            v, f = np.asarray(m.vert_properties)[:, :3].astype(np.float64), np.asarray(m.tri_verts).astype(np.int64)
        vol, cen = volume_centroid(v, f)
        if not vol > 1e-12 * size**3:
            continue
        j = np.array(neighbours[i], dtype=np.int64)
        normal = seeds[j] - seeds[i]
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        planes = np.column_stack([normal, np.einsum("ij,ij->i", normal, 0.5 * (seeds[j] + seeds[i]))])
        piece_index = len(vols)
        out_v.append(v)
        out_vp.append(np.full(len(v), piece_index, np.int32))
        out_f.append(f + offset)
        out_fp.append(np.full(len(f), piece_index, np.int32))
        plane = _cut_faces(v, f, planes, size)
        out_fn.append(np.where(plane >= 0, j[np.maximum(plane, 0)] if len(j) else -1, -1))
        vols.append(vol)
        cents.append(cen)
        kept.append(i)
        offset += len(v)
    if not vols:
        raise BadInput(f"{label}: no piece fell inside the body")
    piece_of_seed = np.full(n, -1, np.int64)
    piece_of_seed[kept] = np.arange(len(kept))
    seed = np.concatenate(out_fn)
    # A face on the bisector towards a seed whose cell misses the body borders the outside.
    neighbour = np.where(seed >= 0, piece_of_seed[np.maximum(seed, 0)], -1).astype(np.int32)
    return {"vertices": np.concatenate(out_v), "vertex_piece": np.concatenate(out_vp),
            "faces": np.concatenate(out_f).astype(np.int32), "face_piece": np.concatenate(out_fp),
            "face_neighbour": neighbour, "volume": np.array(vols), "centroid": np.array(cents)}


# -------------------------------------------------------------------------------------------- bind
def bind(points: np.ndarray, mesh) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the tet of `mesh` that holds it (local index) and its barycentric coordinates
    there. A point outside every tet (the mesh is coarser than the surface) takes the nearby tet it is
    least outside of, whose affine map then extrapolates."""
    from scipy.spatial import cKDTree

    p = mesh.vertices[mesh.tets]
    tree = cKDTree(p.mean(axis=1))
    k = min(16, len(mesh.tets))
    _, cand = tree.query(points, k=k)
    cand = cand.reshape(len(points), k)
    x0 = p[cand, 0]
    Dm = np.stack([p[cand, 1] - x0, p[cand, 2] - x0, p[cand, 3] - x0], axis=-1)
    b123 = np.linalg.solve(Dm, (points[:, None, :] - x0)[..., None])[..., 0]
    bary = np.concatenate([1.0 - b123.sum(axis=-1, keepdims=True), b123], axis=-1)
    best = bary.min(axis=-1).argmax(axis=1)
    rows = np.arange(len(points))
    return cand[rows, best].astype(np.int64), bary[rows, best]


# ------------------------------------------------------------------------------------------- cache
def cache_dir() -> Path:
    root = os.environ.get("SANDBOX_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "sandbox")
    return Path(root) / "pieces"


def _cache_key(vertices, faces, box, seeds) -> str:
    h = hashlib.sha256(f"v{CACHE_VERSION}".encode())
    for a in (vertices, faces, seeds):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr(None if box is None else [list(map(float, b)) for b in box]).encode())
    return h.hexdigest()[:32]


def make_pieces(shape, mesh, pieces: Pieces, *, body: int, name: str, tet_offset: int) -> PieceSet:
    """The PieceSet of one body: split (or read from the cache) and bound to its tets."""
    vertices, faces, box = body_surface(shape, mesh)
    seeds = sample_seeds(mesh, int(pieces.count), np.random.default_rng(int(pieces.seed)), pieces.density)
    arrays = None
    path = cache_dir() / f"{_cache_key(vertices, faces, box, seeds)}.npz" if pieces.cache else None
    if path is not None and path.is_file():
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError):
            arrays = None
    if arrays is None:
        arrays = split(vertices, faces, seeds, box, label=f"body {name!r} pieces")
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez(tmp, **arrays)
                os.replace(tmp, path)
            except OSError:
                pass    # a read-only cache costs the next build the split, nothing else
    tet, bary = bind(arrays["centroid"], mesh)
    normals = rest_normals(arrays["vertices"], arrays["faces"], arrays["face_neighbour"] >= 0, vertices, faces)
    return PieceSet(body=body, name=name, tet=tet + tet_offset, bary=bary, interior_color=pieces.interior_color,
                    corner_normal=normals, **arrays)


def rest_normals(vertices, faces, interior, surface_vertices, surface_faces) -> np.ndarray:
    """(T, 3, 3) rest corner normals of the pieces' triangles: flat on the cut faces; on the outer faces,
    the body surface's own smooth normal (its corner normals within the crease angle, interpolated
    barycentrically over the surface triangle the face lies in), so a curved body shades smooth across
    the pieces' seams and the clipped corners inside a surface triangle."""
    from scipy.spatial import cKDTree

    from .render.surface import _corner_face_pairs, smooth_normals

    p = vertices[faces]
    flat = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flat /= np.maximum(np.linalg.norm(flat, axis=1, keepdims=True), 1e-300)
    out = np.repeat(flat[:, None, :], 3, axis=1)
    outer = np.flatnonzero(~interior)
    if not len(outer):
        return out
    tri = surface_vertices[surface_faces]
    source = smooth_normals(tri, _corner_face_pairs(surface_faces), np.zeros(len(tri), dtype=bool))
    k = min(16, len(tri))
    _, cand = cKDTree(tri.mean(axis=1)).query(p[outer].mean(axis=1), k=k)
    cand = cand.reshape(len(outer), k)

    def weights(points, t):
        """Barycentric coordinates of points (..., 3) in the plane of triangles t (..., 3, 3)."""
        e0, e1, d = t[..., 1, :] - t[..., 0, :], t[..., 2, :] - t[..., 0, :], points - t[..., 0, :]
        d00, d01, d11 = (e0 * e0).sum(-1), (e0 * e1).sum(-1), (e1 * e1).sum(-1)
        d20, d21 = (d * e0).sum(-1), (d * e1).sum(-1)
        den = np.where(np.abs(d00 * d11 - d01 * d01) > 1e-300, d00 * d11 - d01 * d01, 1e-300)
        v, w = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
        return np.stack([1.0 - v - w, v, w], axis=-1)

    centre = p[outer].mean(axis=1)
    plane = np.cross(tri[cand, 1] - tri[cand, 0], tri[cand, 2] - tri[cand, 0])
    plane /= np.maximum(np.linalg.norm(plane, axis=-1, keepdims=True), 1e-300)
    size = float(np.ptp(surface_vertices, axis=0).max())
    off_plane = np.abs(((centre[:, None] - tri[cand, 0]) * plane).sum(-1))
    outside = np.maximum(-weights(centre[:, None], tri[cand]).min(-1), 0.0)
    best = cand[np.arange(len(outer)), (off_plane / size + outside).argmin(axis=1)]
    b = np.clip(weights(p[outer], tri[best][:, None]), 0.0, None)
    b /= np.maximum(b.sum(-1, keepdims=True), 1e-300)
    n = np.einsum("fkj,fji->fki", b, source[best])
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
    # A face the search placed badly (off every nearby surface triangle) keeps its flat normal.
    good = (np.einsum("fki,fi->fk", n, flat[outer]) > 0.5).all(axis=1)
    out[outer[good]] = n[good]
    return out


# -------------------------------------------------------------------------------------------- pose
def polar_rotation(F: np.ndarray) -> np.ndarray:
    """The rotation R of F = R S, (n, 3, 3), inversion-safe: from the SVD F = U S V^T, R = U D V^T with
    D = diag(1, 1, det(U V^T)) (Irving, Teran & Fedkiw 2004), so R is proper even for an inverted F."""
    U, _, Vt = np.linalg.svd(F)
    d = np.sign(np.linalg.det(U @ Vt))
    U[:, :, 2] *= np.where(d == 0, 1.0, d)[:, None]
    return U @ Vt


def pose(ps: PieceSet, positions: np.ndarray, tets: np.ndarray, Dm_inv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each piece's centroid position (P, 3) [m] (its rest barycentric point of the bound tet, carried by
    the tet's affine map) and rotation (P, 3, 3) (the polar rotation of the tet's deformation gradient)."""
    x = positions[tets[ps.tet]]
    centre = np.einsum("pk,pkj->pj", ps.bary, x)
    Ds = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=2)
    return centre, polar_rotation(Ds @ Dm_inv[ps.tet])


def world_vertices(ps: PieceSet, centre: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The pieces' vertices (N, 3) [m] placed by a pose: x = c + R (X - X_c)."""
    vp = ps.vertex_piece
    return centre[vp] + np.einsum("nij,nj->ni", rotation[vp], ps.vertices - ps.centroid[vp])


def quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices (n, 3, 3), w >= 0 (Shepperd's method: the
    largest of the four diagonal combinations is the pivot, so no branch divides by a small number)."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    t = np.stack([1 + R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2], 1 + R[:, 0, 0] - R[:, 1, 1] - R[:, 2, 2],
                  1 - R[:, 0, 0] + R[:, 1, 1] - R[:, 2, 2], 1 - R[:, 0, 0] - R[:, 1, 1] + R[:, 2, 2]], axis=1)
    k = t.argmax(axis=1)
    s = 2.0 * np.sqrt(np.maximum(t[np.arange(len(R)), k], 1e-300))
    a = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    b = np.stack([R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]], axis=1)
    q = np.empty((len(R), 4))
    for pivot, (w, x, y, z) in enumerate([
            (s / 4, a[:, 0] / s, a[:, 1] / s, a[:, 2] / s), (a[:, 0] / s, s / 4, b[:, 0] / s, b[:, 1] / s),
            (a[:, 1] / s, b[:, 0] / s, s / 4, b[:, 2] / s), (a[:, 2] / s, b[:, 1] / s, b[:, 2] / s, s / 4)]):
        sel = k == pivot
        q[sel] = np.stack([w, x, y, z], axis=1)[sel]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions (w, x, y, z)."""
    w, x, y, z = np.asarray(q, dtype=np.float64).reshape(-1, 4).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)], axis=1)
