"""Reading meshes from files: closed surfaces (trimesh) and tetrahedral meshes (meshio)."""
from __future__ import annotations

import itertools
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


def _parts(shells) -> int:
    """Groups of shells whose bounding boxes overlap, joined transitively: the separate pieces a body of
    this surface has (a cavity's shell is inside its body's box, so it joins it)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(shells) < 2:
        return len(shells)
    lo, hi = (np.array([s.bounds[k] for s in shells]) for k in (0, 1))
    touch = ((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :])).all(axis=2)
    i, j = np.nonzero(touch)
    return int(connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(len(shells),) * 2))[0])


def _containment(shells) -> tuple[np.ndarray, np.ndarray]:
    """(some, every): [i, j] true when some / every vertex of shell i is inside closed shell j by ray
    parity (shells whose boxes do not overlap are skipped: neither)."""
    k = len(shells)
    some, every = np.zeros((k, k), dtype=bool), np.zeros((k, k), dtype=bool)
    boxes = np.array([sh.bounds for sh in shells]) if k else np.zeros((0, 2, 3))
    for i, j in itertools.permutations(range(k), 2):
        if not shells[j].is_watertight or (boxes[i][0] > boxes[j][1]).any() or (boxes[i][1] < boxes[j][0]).any():
            continue
        inside = parity_inside(shells[j].triangles, np.asarray(shells[i].vertices))
        some[i, j], every[i, j] = inside.any(), inside.all()
    return some, every


def _overlapping_shells(some: np.ndarray, every: np.ndarray) -> int:
    """How many closed shells cut into another (some of their vertices inside it, some outside): ray parity
    would make their overlap a hole, so such a surface is decided by winding numbers. A shell wholly inside
    another is a cavity, wholly outside a separate piece."""
    return int((some & ~every).any(axis=1).sum())


def nesting_depths(every: np.ndarray) -> np.ndarray:
    """For each shell, how many closed shells hold it wholly (`every` of _containment): odd for a
    cavity's shell, even for a solid's."""
    return every.sum(axis=1)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def wound_outward(mesh):
    """`mesh` with every face wound like its neighbours and each connected shell outward, and how many
    faces were turned. Winding is propagated breadth-first over shared edges (two faces agree when they
    run their shared edge in opposite directions); a shell then turns whole if its signed volume about
    its own centroid is negative (exact for a closed shell, the hole-spanning cone for an open one)."""
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    faces = np.asarray(mesh.faces).copy()
    n = len(faces)
    pairs, edges = np.asarray(mesh.face_adjacency), np.asarray(mesh.face_adjacency_edges)

    def forward(f, u, v):            # does face f run u -> v?
        ring = faces[f]
        return ((ring[:, 0] == u) & (ring[:, 1] == v)) | ((ring[:, 1] == u) & (ring[:, 2] == v)) | \
            ((ring[:, 2] == u) & (ring[:, 0] == v))

    turn = np.zeros(n, dtype=bool)
    if len(pairs):
        disagree = forward(pairs[:, 0], edges[:, 0], edges[:, 1]) == forward(pairs[:, 1], edges[:, 0], edges[:, 1])
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
        key = np.concatenate([pairs[:, 0] * n + pairs[:, 1], pairs[:, 1] * n + pairs[:, 0]])
        order = np.argsort(key)
        key, disagree = key[order], np.concatenate([disagree, disagree])[order]
        _, label = connected_components(graph, directed=False)
        for root in np.unique(label, return_index=True)[1]:
            reached, parent = breadth_first_order(graph, root, directed=False, return_predecessors=True)
            child = reached[1:]
            flips = disagree[np.searchsorted(key, parent[child] * n + child)]
            for f, p, flip in zip(child.tolist(), parent[child].tolist(), flips.tolist()):
                turn[f] = turn[p] ^ flip
    faces[turn] = faces[turn][:, ::-1]
    fixed = trimesh.Trimesh(mesh.vertices, faces, process=False)
    out = fixed.split(only_watertight=False, repair=False)
    for shell, depth in zip(out, nesting_depths(_containment(out)[1])):
        t = shell.triangles - shell.vertices.mean(axis=0)
        # Outward, or inward for a cavity (a shell inside an odd number of closed shells).
        if (np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() < 0) == (depth % 2 == 0):
            shell.invert()
    result = trimesh.util.concatenate(out) if len(out) > 1 else out[0]
    turned = int(np.minimum(turn.sum(), n - turn.sum())) if n else 0
    return result, turned


def parity_inside(triangles: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Point-in-solid by the parity of crossings of a vertical ray (z up) with closed `triangles` (T, 3, 3).
    Only the triangles whose xy bounding box overlaps the point's cell of an xy grid are tested (the grid
    has about 4 triangles per cell), so the cost is points x a few triangles, not points x triangles."""
    from .. import interrupt

    tri = triangles
    span = max(np.ptp(tri.reshape(-1, 3), axis=0).max(), 1e-9)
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


WINDING_LEAF = 12       # triangles per leaf of the winding-number tree (about)
WINDING_FAR = 2.5       # a node counts as far from a point beyond this many of its radii
WINDING_VOLUME_SAMPLES = 32   # per axis: the grid that estimates the volume a winding-number solid holds


def solid_angles(triangles: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Signed solid angle [sr] of each triangle (T, 3, 3) seen from its point p (T, 3), positive when
    the point is behind the triangle's counter-clockwise side (Van Oosterom & Strackee 1983:
    tan(omega / 2) = a . (b x c) / (|a||b||c| + (a.b)|c| + (b.c)|a| + (c.a)|b|))."""
    a, b, c = (triangles[:, k] - p for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la \
        + np.einsum("ij,ij->i", c, a) * lb
    return 2.0 * np.arctan2(det, den)


def _halve_long(t: np.ndarray, longest: float) -> np.ndarray:
    """Triangles (T, 3, 3), each whose longest edge is longer than `longest` cut in two at that edge's
    midpoint (one pass: repeat for triangles still too long)."""
    edge = np.linalg.norm(t - np.roll(t, -1, axis=1), axis=2)     # edge k runs from corner k to k + 1
    k = np.argmax(edge, axis=1)
    cut = edge[np.arange(len(t)), k] > longest
    if not cut.any():
        return t
    a = t[cut, k[cut]]
    b = t[cut, (k[cut] + 1) % 3]
    c = t[cut, (k[cut] + 2) % 3]
    m = 0.5 * (a + b)
    return np.concatenate([t[~cut], np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])


class WindingNumber:
    """The generalized winding number w(p) = sum of the triangles' solid angles / 4 pi (Jacobson, Kavan &
    Sorkine-Hornung 2013): 1 inside a closed outward surface, 0 outside, and a smooth, robust inside
    measure (thresholded at 1/2) for open, self-intersecting and overlapping surfaces.

    Fast as in Barill et al. 2018: an octree of the triangles (leaves of at most WINDING_LEAF, but at
    its finest level), and the triangles themselves below it. A node farther than WINDING_FAR of its radii from a point counts as
    its dipole, the sum of its area vectors N at their area centroid c: w ~ N . (c - p) / (4 pi |c - p|^3);
    a near node opens into its children, a near leaf adds its triangles' solid angles exactly. The
    traversal runs for all points at once, one tree level per pass."""

    def __init__(self, triangles: np.ndarray):
        t = np.asarray(triangles, dtype=np.float64)
        area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) / 2
        # Long triangles (CAD surfaces' slivers) would make every node near every point; halving them
        # leaves w unchanged (solid angles add over a subdivision), so none is longer than a mean leaf's side.
        side = np.sqrt(max(area.sum(), 1e-300) * WINDING_LEAF / len(t))
        for _ in range(12):
            t = _halve_long(t, side)
        self.triangles = t
        area_vector = 0.5 * np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        area = np.linalg.norm(area_vector, axis=1)
        centroid = t.mean(axis=1)
        self.tri_center, self.tri_normal = centroid, area_vector
        self.tri_radius = np.linalg.norm(t - centroid[:, None, :], axis=2).max(axis=1)
        # An octree by count, built top-down: a cell of more than WINDING_LEAF triangles (by centroid) is
        # split into its 8 halves, down to cells 2^-depth of the extent.
        origin = centroid.min(axis=0)
        extent = max(np.ptp(centroid, axis=0).max(), 1e-12)
        depth = 12
        fine = np.minimum(np.floor((centroid - origin) / extent * (1 << depth)).astype(np.int64), (1 << depth) - 1)
        node = np.zeros(len(t), dtype=np.int64)           # each triangle's deepest node so far
        member_tri, member_node = [np.arange(len(t))], [node.copy()]
        parent, count = [-1], [len(t)]
        for level in range(depth - 1, -1, -1):
            split = np.asarray(count)[node] > WINDING_LEAF
            if not split.any():
                break
            tri = np.flatnonzero(split)
            key = fine[tri] >> level
            cell = node[tri] * 8 + (key[:, 0] & 1) * 4 + (key[:, 1] & 1) * 2 + (key[:, 2] & 1)
            cells, inverse, sizes = np.unique(cell, return_inverse=True, return_counts=True)
            new = len(count) + np.arange(len(cells))
            parent.extend((cells // 8).tolist())
            count.extend(sizes.tolist())
            node[tri] = new[inverse.ravel()]
            member_tri.append(tri)
            member_node.append(node[tri])
        parent = np.asarray(parent)
        n_nodes = len(parent)
        mt, mn = np.concatenate(member_tri), np.concatenate(member_node)
        self.normal = np.stack([np.bincount(mn, weights=area_vector[mt, d], minlength=n_nodes) for d in range(3)], 1)
        weight = np.bincount(mn, weights=area[mt], minlength=n_nodes)
        self.center = np.stack([np.bincount(mn, weights=area[mt] * centroid[mt, d], minlength=n_nodes)
                                for d in range(3)], 1) / np.maximum(weight, 1e-300)[:, None]
        reach = np.linalg.norm(t[mt] - self.center[mn][:, None, :], axis=2).max(axis=1)
        self.radius = np.zeros(n_nodes)
        np.maximum.at(self.radius, mn, reach)
        # Children per node (CSR), and each leaf's triangles (CSR over node ids).
        kids = np.arange(1, n_nodes)
        order = np.argsort(parent[1:], kind="stable")
        self.child = kids[order]
        self.child_offset = np.searchsorted(parent[1:][order], np.arange(n_nodes + 1))
        self.is_leaf = self.child_offset[1:] == self.child_offset[:-1]
        self.leaf_order = np.argsort(node, kind="stable")
        self.leaf_offset = np.searchsorted(node[self.leaf_order], np.arange(n_nodes + 1))
        self.roots = np.array([0])

    def number(self, p: np.ndarray) -> np.ndarray:
        """w at each point of p (N, 3)."""
        from .. import interrupt

        p = np.asarray(p, dtype=np.float64)
        w = np.zeros(len(p))
        for s in range(0, len(p), 20_000):
            q = p[s:s + 20_000]
            pt = np.repeat(np.arange(len(q)), len(self.roots))
            node = np.tile(self.roots, len(q))
            acc = np.zeros(len(q))
            while len(pt):
                interrupt.check()      # one tree level of a chunk of points: Ctrl-C is honoured between them
                d = self.center[node] - q[pt]
                r2 = np.einsum("ij,ij->i", d, d)
                far = r2 > (WINDING_FAR * self.radius[node]) ** 2
                dipole = np.einsum("ij,ij->i", d[far], self.normal[node[far]]) / r2[far] ** 1.5
                acc += np.bincount(pt[far], weights=dipole, minlength=len(q)) / (4.0 * np.pi)
                near, pt_near = node[~far], pt[~far]
                leaf = self.is_leaf[near]
                self._exact(q, pt_near[leaf], near[leaf], acc)
                inner, pt_inner = near[~leaf], pt_near[~leaf]
                count = self.child_offset[inner + 1] - self.child_offset[inner]
                j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
                node = self.child[np.repeat(self.child_offset[inner], count) + j]
                pt = np.repeat(pt_inner, count)
            w[s:s + 20_000] = acc
        return w

    def _exact(self, q: np.ndarray, pt: np.ndarray, leaf: np.ndarray, acc: np.ndarray) -> None:
        """Add the exact solid angles of the triangles of `leaf` seen from points `pt` to acc."""
        count = self.leaf_offset[leaf + 1] - self.leaf_offset[leaf]
        for a in range(0, len(pt), 200_000):
            c, lf, pp = count[a:a + 200_000], leaf[a:a + 200_000], pt[a:a + 200_000]
            j = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
            tri = self.leaf_order[np.repeat(self.leaf_offset[lf], c) + j]
            point = np.repeat(pp, c)
            # A triangle is a node of its own: far from the point, its dipole; near, its solid angle.
            d = self.tri_center[tri] - q[point]
            r2 = np.einsum("ij,ij->i", d, d)
            far = r2 > (WINDING_FAR * self.tri_radius[tri]) ** 2
            omega = np.empty(len(tri))
            omega[far] = np.einsum("ij,ij->i", d[far], self.tri_normal[tri[far]]) / r2[far] ** 1.5
            omega[~far] = solid_angles(self.triangles[tri[~far]], q[point[~far]])
            acc += np.bincount(point, weights=omega, minlength=len(acc)) / (4.0 * np.pi)


_LOADED: dict = {}     # SurfaceSolid.load's last solids


class SurfaceSolid:
    """A triangle surface as a solid: inside test, signed distance and projection for the lattice mesher.

    A closed 2-manifold surface is used as it is (inside by ray parity; shells one inside another are
    cavities). Anything else a user is likely to have, an open surface (the Stanford bunny's base, a
    teapot's lid), edges shared by three or more faces, or shells that overlap, is decided by generalized
    winding numbers: each connected shell is wound consistently and outward, and inside is w > 1/2, so
    holes are spanned and overlaps are their union. `repairs` says, a line each, what was done.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, source: str = "surface"):
        import trimesh
        from scipy.spatial import cKDTree

        self.source = source
        self.mesh = trimesh.Trimesh(vertices, faces, process=True)
        self.mesh.update_faces(self.mesh.unique_faces() & self.mesh.nondegenerate_faces())
        self.mesh.remove_unreferenced_vertices()
        if len(self.mesh.faces) == 0:
            raise MeshError(f"{source}: every triangle is degenerate (zero area) or repeated")
        if np.ptp(self.mesh.vertices, axis=0).min() <= 1e-9 * np.ptp(self.mesh.vertices, axis=0).max():
            raise MeshError(f"{source}: the surface is flat (all its vertices lie in one plane): it encloses no volume")
        self.repairs: list[str] = []
        self.winding = None
        uses = np.unique(trimesh.grouping.hashable_rows(self.mesh.edges_sorted), return_counts=True)[1]
        open_edges, shared = int((uses == 1).sum()), int((uses > 2).sum())
        wound = not self.mesh.is_winding_consistent
        if wound:
            self.mesh, turned = wound_outward(self.mesh)
            self.repairs.append(f"{source}: {_count(turned, 'face')} wound against the neighbours: turned to match")
        shells = self.mesh.split(only_watertight=False, repair=False)
        self.parts = _parts(shells)
        if open_edges or shared:
            defects = [f"{_count(open_edges, 'edge')} on one face only (holes)"] * bool(open_edges) + \
                      [f"{_count(shared, 'edge')} shared by three or more faces"] * bool(shared)
            self._use_winding(wound, f"the surface is not a closed 2-manifold ({'; '.join(defects)})")
        else:
            some, every = _containment(shells)
            overlapping = _overlapping_shells(some, every)
            if overlapping:
                self._use_winding(wound, f"{overlapping} of its {len(shells)} closed shells cut into another")
            else:
                # Each shell's volume counts out from the solid if it is a cavity (odd nesting depth),
                # whatever way it is wound; parity ignores the winding.
                if self.mesh.volume < 0:
                    self.mesh.invert()       # wound inward throughout: outward for render pieces' cuts
                depth = nesting_depths(every)
                self.volume = float(sum(abs(sh.volume) * (-1.0) ** d for sh, d in zip(shells, depth)))
        if not self.volume > 0:
            raise MeshError(f"{source}: the surface encloses no volume")
        self.triangles = self.mesh.triangles
        self._centroids = cKDTree(self.triangles.mean(axis=1))
        self._samples = cKDTree(self._dense_samples())

    def _use_winding(self, wound: bool, defect: str) -> None:
        """Decide inside by the winding number of the shells wound outward (unless `wound` already); the
        volume is estimated."""
        if not wound:
            self.mesh = wound_outward(self.mesh)[0]
        self.winding = WindingNumber(self.mesh.triangles)
        self.volume = self._estimated_volume()
        self.repairs.append(f"{self.source}: {defect}; inside is decided by generalized winding numbers (holes "
                            f"spanned, overlaps joined): about {self.volume:.4g} m^3")

    def _estimated_volume(self, n: int = WINDING_VOLUME_SAMPLES) -> float:
        """Volume of {w > 1/2}: one seeded point jittered in each cell of an n^3 grid over the bounds
        (stratified sampling: the error is that of the cells the surface cuts, about 0.3% for a ball)."""
        lo, hi = self.mesh.bounds
        lo, hi = lo - 1e-6 * (hi - lo), hi + 1e-6 * (hi - lo)
        cell = (hi - lo) / n
        g = np.stack(np.meshgrid(*(np.arange(n),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)
        points = lo + (g + np.random.default_rng(0).random(g.shape)) * cell
        return float((self.winding.number(points) > 0.5).mean() * np.prod(hi - lo))

    @classmethod
    def load(cls, path, *, scale: float = 1.0, center=None) -> "SurfaceSolid":
        """The solid of a surface file; the last few are kept (a run reads its file to mesh, to check the
        volume and to cut render pieces), keyed by the file's path, size and modification time."""
        path = Path(path)
        try:
            stat = path.stat()
            key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns, float(scale),
                   None if center is None else tuple(float(c) for c in center))
        except OSError:
            return cls._load(path, scale, center)
        if key not in _LOADED:
            while len(_LOADED) >= 4:
                _LOADED.pop(next(iter(_LOADED)))
            _LOADED[key] = cls._load(path, scale, center)
        return _LOADED[key]

    @classmethod
    def _load(cls, path: Path, scale: float, center) -> "SurfaceSolid":
        import trimesh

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
        """Point-in-solid: the parity of a vertical ray's crossings for a closed 2-manifold surface (exact,
        and the fastest); the generalized winding number above 1/2 for anything else (open, self-intersecting
        or overlapping shells), as fTetWild decides it."""
        if self.winding is not None:
            return self.winding.number(p) > 0.5
        return parity_inside(self.triangles, p)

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
