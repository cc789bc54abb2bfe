"""Reading meshes from files: closed surfaces (trimesh) and tetrahedral meshes (meshio)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .tetmesh import MeshError, TetMesh


def read_tet_file(path, *, scale: float = 1.0, center=None) -> TetMesh:
    """A tetrahedral mesh from gmsh .msh, .vtu, .vtk or any format meshio reads, scaled by `scale` and,
    when `center` is given, moved so that its bounding box is centred there. Quadratic tets (tetra10)
    give the linear tets of their first four (corner) nodes; the mid-edge nodes are dropped."""
    import meshio

    path = Path(path)
    try:
        data = meshio.read(path)
    except Exception as exc:  # meshio raises many types; say which file and why
        raise MeshError(f"{path}: meshio could not read it: {exc}") from None
    blocks = [c.data for c in data.cells if c.type == "tetra"]
    quadratic = [c.data[:, :4] for c in data.cells if c.type == "tetra10"]
    if quadratic:
        import warnings

        warnings.warn(f"{path}: {sum(len(q) for q in quadratic)} quadratic tets (tetra10) are used as linear tets "
                      "of their corner nodes (sandbox's elements are linear); the mid-edge nodes are dropped",
                      stacklevel=4)
        blocks += quadratic
    if not blocks:
        kinds = sorted({c.type for c in data.cells}) or ["none"]
        raise MeshError(f"{path}: no tetrahedra in the file (cell types: {', '.join(kinds)})")
    tets = np.concatenate(blocks).astype(np.int64)
    vertices = np.asarray(data.points, dtype=np.float64)[:, :3] * scale
    if not np.isfinite(vertices).all():
        raise MeshError(f"{path}: the file has non-finite coordinates (NaN or infinity)")
    bad = (tets < 0) | (tets >= len(vertices))
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise MeshError(f"{path}: tet {row} refers to vertex {int(tets[row][bad[row]][0])}, but the file has "
                        f"{len(vertices)} vertices (indices 0 to {len(vertices) - 1})")
    used = np.unique(tets)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    vertices = vertices[used]
    if center is not None:
        vertices = vertices + (np.asarray(center, dtype=np.float64)
                               - 0.5 * (vertices.min(axis=0) + vertices.max(axis=0)))
    try:
        return TetMesh(vertices, remap[tets], allow_pieces=True)
    except MeshError as exc:
        raise MeshError(f"{path}: {exc}") from None


def _refuse_disjoint_shells(mesh, source: str) -> None:
    """A surface of closed shells side by side (not one inside another) is several bodies: meshing kept
    the largest and dropped the rest without a word, so it is refused naming the shells' volumes."""
    shells = mesh.split(only_watertight=False)
    if len(shells) < 2:
        return
    boxes = np.array([s.bounds for s in shells])
    order = np.argsort([-abs(s.volume) for s in shells])
    lo, hi = boxes[order[0]]
    apart = [i for i in order[1:] if (boxes[i][0] > hi).any() or (boxes[i][1] < lo).any()]
    if apart:
        total = sum(abs(s.volume) for s in shells)
        shares = ", ".join(f"{100 * abs(shells[i].volume) / total:.0f}%" for i in order)
        raise MeshError(f"{source}: the surface has {len(shells)} separate closed shells (volumes {shares} of the "
                        f"total) side by side; a body is one connected piece: give each shell its own body "
                        f"(one file per shell)")


class SurfaceSolid:
    """A closed triangle surface as a solid: signed distance and projection for the lattice mesher."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, source: str = "surface"):
        import trimesh
        from scipy.spatial import cKDTree

        self.mesh = trimesh.Trimesh(vertices, faces, process=True)
        if not self.mesh.is_watertight:
            uses = np.unique(trimesh.grouping.hashable_rows(self.mesh.edges_sorted), return_counts=True)[1]
            open_edges, shared = int((uses == 1).sum()), int((uses > 2).sum())
            if open_edges:
                raise MeshError(f"{source}: the surface is not closed ({open_edges} edges belong to one face only)")
            raise MeshError(f"{source}: the surface is closed but not a 2-manifold (edges shared by more than two "
                            f"faces: {shared}; shells that touch along an edge, or duplicated faces)")
        _refuse_disjoint_shells(self.mesh, source)
        if self.mesh.volume < 0:
            self.mesh.invert()
        self.volume = float(self.mesh.volume)
        if not self.volume > 0:
            raise MeshError(f"{source}: the surface encloses no volume")
        self.triangles = self.mesh.triangles
        self._centroids = cKDTree(self.triangles.mean(axis=1))
        self._samples = cKDTree(self._dense_samples())

    @classmethod
    def load(cls, path, *, scale: float = 1.0, center=None) -> "SurfaceSolid":
        import trimesh

        path = Path(path)
        try:
            loaded = trimesh.load(path, force="mesh", process=False)
        except Exception as exc:
            raise MeshError(f"{path}: trimesh could not read it: {exc}") from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise MeshError(f"{path}: holds no triangle surface")
        vertices = np.asarray(loaded.vertices, dtype=np.float64) * scale
        if center is not None:
            lo, hi = vertices.min(axis=0), vertices.max(axis=0)
            vertices = vertices + (np.asarray(center) - 0.5 * (lo + hi))
        return cls(vertices, np.asarray(loaded.faces), source=str(path))

    def _dense_samples(self) -> np.ndarray:
        tri = self.triangles
        edge = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max()
        spacing = max(np.ptp(self.mesh.bounds, axis=0).max() / 200.0, 1e-12)
        k = int(min(8, max(1, np.ceil(edge / spacing))))
        a, b = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = a + b <= k
        w = np.stack([a[keep], b[keep]], axis=1) / k
        bary = np.column_stack([1 - w.sum(axis=1), w])
        return np.einsum("sk,fkd->fsd", bary, tri).reshape(-1, 3)

    def bounds(self):
        return self.mesh.bounds[0], self.mesh.bounds[1]

    def inside(self, p: np.ndarray) -> np.ndarray:
        """Point-in-solid by the parity of crossings of a vertical ray (z up) with the surface. Only the
        triangles whose xy bounding box overlaps the point's cell of an xy grid are tested (the grid has
        about 4 triangles per cell), so the cost is points x a few triangles, not points x triangles."""
        from .. import interrupt

        tri = self.triangles
        span = max(np.ptp(self.mesh.bounds, axis=0).max(), 1e-9)
        # A tiny irrational shift keeps rays off the edges and vertices of axis-aligned surfaces.
        q = p[:, :2] + np.array([1.3e-7, 0.7e-7]) * span
        a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
        det = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
        keep = np.abs(det) > 1e-300                        # triangles seen edge-on from above cross nothing
        tri, a, b, c, det = tri[keep], a[keep], b[keep], c[keep], det[keep]
        crossings = np.zeros(len(p), dtype=np.int64)
        if not len(tri) or not len(p):
            return crossings % 2 == 1
        lo, hi = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
        origin = lo.min(axis=0)
        n = int(np.clip(np.sqrt(len(tri) / 4.0), 1, 512))
        cell = np.maximum((hi.max(axis=0) - origin) / n, 1e-300)
        c0 = np.clip(((lo - origin) / cell).astype(np.int64), 0, n - 1)
        c1 = np.clip(((hi - origin) / cell).astype(np.int64), 0, n - 1)
        # (cell, triangle) pairs, grouped by cell (CSR).
        wx, wy = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
        per = wx * wy
        owner = np.repeat(np.arange(len(tri)), per)
        k = np.arange(len(owner)) - np.repeat(np.cumsum(per) - per, per)
        cells = (c0[owner, 0] + k % wx[owner]) * n + c0[owner, 1] + k // wx[owner]
        order = np.argsort(cells, kind="stable")
        cell_tri = owner[order]
        offset = np.searchsorted(cells[order], np.arange(n * n + 1))
        # A point off the grid takes the nearest edge cell: it can only hit triangles that reach its xy.
        pc = np.clip(np.floor((q - origin) / cell), 0, n - 1).astype(np.int64)
        pcell = pc[:, 0] * n + pc[:, 1]
        count = offset[pcell + 1] - offset[pcell]
        # (point, triangle) candidate pairs, in chunks of about 2e6.
        ends = np.cumsum(count)
        first = 0
        while first < len(p):
            interrupt.check()        # a chunk of 2e6 point-triangle pairs: Ctrl-C is honoured between them
            last = int(np.searchsorted(ends, ends[first] - count[first] + 2_000_000, side="right"))
            last = max(last, first + 1)
            cnt = count[first:last]
            point = np.repeat(np.arange(first, last), cnt)
            j = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            t = cell_tri[np.repeat(offset[pcell[first:last]], cnt) + j]
            dx = q[point, 0] - c[t, 0]
            dy = q[point, 1] - c[t, 1]
            l1 = ((b[t, 1] - c[t, 1]) * dx + (c[t, 0] - b[t, 0]) * dy) / det[t]
            l2 = ((c[t, 1] - a[t, 1]) * dx + (a[t, 0] - c[t, 0]) * dy) / det[t]
            l3 = 1.0 - l1 - l2
            hit = (l1 >= 0) & (l2 >= 0) & (l3 >= 0)
            z = l1 * tri[t, 0, 2] + l2 * tri[t, 1, 2] + l3 * tri[t, 2, 2]
            crossings += np.bincount(point[hit & (z > p[point, 2])], minlength=len(p))
            first = last
        return crossings % 2 == 1

    def signed_distance(self, p: np.ndarray, cap: float = np.inf) -> np.ndarray:
        """Distance to the surface (to its dense samples), negative inside; beyond `cap` [m] it is
        +-cap (the k-d tree prunes far points), which the lattice's carve cannot tell apart."""
        from .. import interrupt

        dist = np.empty(len(p))
        for s in range(0, len(p), 20_000):        # in chunks: Ctrl-C is honoured between them
            interrupt.check()
            dist[s:s + 20_000] = self._samples.query(p[s:s + 20_000], distance_upper_bound=cap)[0]
        dist = np.minimum(dist, cap)
        return np.where(self.inside(p), -dist, dist)

    def project(self, p: np.ndarray) -> np.ndarray:
        """Closest points on the surface, among the triangles nearest by centroid."""
        import trimesh

        k = min(16, len(self.triangles))
        _, cand = self._centroids.query(p, k=k)
        cand = cand.reshape(len(p), k)
        best = np.empty_like(p)
        best_d = np.full(len(p), np.inf)
        from .. import interrupt

        for j in range(k):
            interrupt.check()
            c = trimesh.triangles.closest_point(self.triangles[cand[:, j]], p)
            d = np.sum((c - p) ** 2, axis=1)
            better = d < best_d
            best[better], best_d[better] = c[better], d[better]
        return best
