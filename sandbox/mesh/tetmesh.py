"""TetMesh: vertices (V, 3) float64 [m] and tets (E, 4) int32, validated on construction."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshError  # noqa: F401  (raised here; part of the mesh API)

# Faces of a positively oriented tet (a, b, c, d), each wound so that its normal points outward.
TET_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int64)


def sort_rows3(rows: np.ndarray) -> np.ndarray:
    """np.sort(rows, axis=1) for (N, 3) integer rows, as int64 (min, middle, max: a tenth of the time)."""
    a, b, c = rows[:, 0], rows[:, 1], rows[:, 2]
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    out = np.empty((len(rows), 3), dtype=np.int64)
    out[:, 0], out[:, 1], out[:, 2] = lo, a + b + c - lo - hi, hi
    return out


def triangle_size(corners: np.ndarray) -> float:
    """The median over triangles (F, 3, 3) of each one's largest coordinate extent [m]."""
    hi = np.maximum(np.maximum(corners[:, 0], corners[:, 1]), corners[:, 2])
    lo = np.minimum(np.minimum(corners[:, 0], corners[:, 1]), corners[:, 2])
    d = hi - lo
    return float(np.median(np.maximum(np.maximum(d[:, 0], d[:, 1]), d[:, 2])))


def stable_order(keys: np.ndarray, limit: int) -> np.ndarray:
    """np.argsort(keys, kind="stable") for integer keys in [0, limit): each key packed with its index
    into one int64 and sorted, when they fit in 63 bits (numpy's sort of int64 is up to 10x faster
    than its stable argsort, a merge sort: on random keys; on keys partly in order, a little)."""
    n = len(keys)
    shift = max(n - 1, 1).bit_length()
    if limit > 1 << (63 - shift):
        return np.argsort(keys, kind="stable")
    packed = (keys.astype(np.int64) << shift) | np.arange(n, dtype=np.int64)
    packed.sort()
    return packed & ((1 << shift) - 1)


def tet_signed_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes det[b-a, c-a, d-a] / 6 [m^3], positive for the canonical orientation."""
    p = vertices[tets]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def tet_quality(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Mean-ratio quality 12 (3 V)^(2/3) / sum(edge^2): 1 for a regular tet, 0 for a flat one."""
    p = vertices[tets]
    vol = tet_signed_volumes(vertices, tets)
    edges = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    l2 = sum(np.sum((p[:, i] - p[:, j]) ** 2, axis=1) for i, j in edges)
    # A tet collapsed to a point (every edge 0, as a trial snap can make it) has quality 0.
    return 12.0 * np.cbrt(3.0 * vol) ** 2 / np.where(l2 > 0, l2, np.inf) * np.sign(vol)


def row_keys(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, int]:
    """One int64 per row (a, b, c) of non-negative integer columns, in the rows' lexicographic order,
    and a bound on them: the digits in base max + 1 where they fit, else the rank among distinct rows."""
    a, b, c = (np.asarray(col, dtype=np.int64) for col in (a, b, c))
    base = max(int(a.max()), int(b.max()), int(c.max())) + 1 if len(a) else 1
    if base ** 3 < 1 << 62:
        return (a * base + b) * base + c, base ** 3
    return np.unique(np.column_stack([a, b, c]), axis=0, return_inverse=True)[1].ravel(), len(a)


def vertex_corner_csr(tets: np.ndarray, vertex_capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR adjacency vertex -> flat corner slots (4 e + k) of the tets that use it, in slot order
    (the per-vertex force gather sums in this fixed order: deterministic). For triangles, slots 3 f + k."""
    flat = tets.ravel().astype(np.int64)
    order = stable_order(flat, vertex_capacity).astype(np.int32)
    counts = np.bincount(flat, minlength=vertex_capacity)
    offset = np.zeros(vertex_capacity + 1, dtype=np.int32)
    np.cumsum(counts, out=offset[1:])
    return offset, order


class FaceTable:
    """The four faces of every tet (slot 4 e + k) sorted by an order-independent key once, for both the
    boundary (faces no other tet shares) and the face-connected components."""

    def __init__(self, tets: np.ndarray):
        self.faces = tets[:, TET_FACES].reshape(-1, 3)
        # One int64 per face (sorting them is ~10x faster than rows).
        f = sort_rows3(self.faces)
        keys, limit = row_keys(f[:, 0], f[:, 1], f[:, 2])
        self.order = stable_order(keys, limit)
        self.keys = keys[self.order]
        self.same = self.keys[1:] == self.keys[:-1]      # sorted neighbours that are one face of two tets

    def take(self, keep: np.ndarray) -> "FaceTable":
        """The table of the tets where `keep` (per tet, bool) holds, renumbered in order: the same as
        FaceTable(tets[keep]) without a sort (a subsequence of a stable order keeps its order)."""
        slot_keep = np.repeat(keep, 4)
        new_slot = np.cumsum(slot_keep) - 1
        table = FaceTable.__new__(FaceTable)
        table.faces = self.faces[slot_keep]
        kept = slot_keep[self.order]
        table.order = new_slot[self.order[kept]]
        table.keys = self.keys[kept]
        table.same = table.keys[1:] == table.keys[:-1]
        return table

    def boundary(self) -> tuple[np.ndarray, np.ndarray]:
        """Faces shared by no other tet, wound outward, (F, 3) int32 in slot order, and their tets."""
        shared = np.zeros(len(self.order), dtype=bool)
        shared[:-1] |= self.same
        shared[1:] |= self.same
        single = np.empty(len(self.order), dtype=bool)
        single[self.order] = ~shared
        return self.faces[single].astype(np.int32), (np.flatnonzero(single) // 4).astype(np.int32)


def face_components(tets: np.ndarray, joined: np.ndarray | None = None, table: FaceTable | None = None) -> np.ndarray:
    """Connected component label per tet, tets being connected through shared faces (and the extra
    tet pairs `joined`, (P, 2), if given). `table`: the tets' FaceTable, if already made."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = len(tets)
    if e == 0:
        return np.zeros(0, dtype=np.int64)
    table = table if table is not None else FaceTable(tets)
    owner = table.order // 4
    a, b = owner[:-1][table.same], owner[1:][table.same]
    if joined is not None and len(joined):
        a, b = np.concatenate([a, joined[:, 0]]), np.concatenate([b, joined[:, 1]])
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(e, e))
    return connected_components(graph, directed=False)[1]


@dataclass(frozen=True, eq=False)
class TetMesh:
    """A validated tetrahedral mesh.

    vertices: (V, 3) float64 rest positions [m]. tets: (E, 4) int32 vertex indices, every tet with
    positive volume (inverted ones are reoriented on construction). Raises `MeshError` for indices out
    of range, repeated or degenerate tets, unused vertices, and (unless `allow_pieces`) more than one
    connected piece.
    """

    vertices: np.ndarray
    tets: np.ndarray
    allow_pieces: bool = False

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float64)
        t = np.asarray(self.tets)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
            raise MeshError(f"vertices must be an (N>=4, 3) array, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise MeshError(f"vertices contain {int(np.sum(~np.isfinite(v)))} non-finite coordinates")
        if t.ndim != 2 or t.shape[1] != 4 or len(t) < 1:
            raise MeshError(f"tets must be an (E>=1, 4) integer array, got shape {t.shape}")
        if not np.issubdtype(t.dtype, np.integer):
            raise MeshError(f"tets must hold integers, got dtype {t.dtype}")
        t = t.astype(np.int32)
        if t.min() < 0 or t.max() >= len(v):
            raise MeshError(f"tet vertex indices must be in [0, {len(v) - 1}], got [{t.min()}, {t.max()}]")
        s = np.sort(t, axis=1)
        repeated = np.flatnonzero(np.any(s[:, 1:] == s[:, :-1], axis=1))
        if len(repeated):
            raise MeshError(f"{len(repeated)} tets repeat a vertex (first: tet {repeated[0]}: {t[repeated[0]]})")
        vol = tet_signed_volumes(v, t)
        extent = float(np.max(np.ptp(v, axis=0)))
        tiny = 1e-12 * max(extent, 1e-300) ** 3
        degenerate = np.flatnonzero(np.abs(vol) <= tiny)
        if len(degenerate):
            raise MeshError(f"{len(degenerate)} degenerate (zero-volume) tets, first: tet {degenerate[0]}")
        inverted = vol < 0
        if np.any(inverted):
            t[inverted] = t[inverted][:, [0, 2, 1, 3]]
        _, counts = np.unique(s, axis=0, return_counts=True)
        if np.any(counts > 1):
            raise MeshError(f"{int(np.sum(counts > 1))} tets appear more than once")
        used = np.zeros(len(v), dtype=bool)
        used[t.ravel()] = True
        if not used.all():
            raise MeshError(f"{int(np.sum(~used))} vertices belong to no tet (first: vertex {np.argmin(used)})")
        if not self.allow_pieces:
            pieces = int(face_components(t).max()) + 1
            if pieces > 1:
                raise MeshError(f"the mesh has {pieces} separate pieces; a body must be one connected piece")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "tets", t)
        object.__setattr__(self, "reoriented", int(np.sum(inverted)))

    @property
    def vertex_count(self) -> int:
        return len(self.vertices)

    @property
    def tet_count(self) -> int:
        return len(self.tets)

    def volumes(self) -> np.ndarray:
        """Per-tet rest volume [m^3], (E,)."""
        return tet_signed_volumes(self.vertices, self.tets)

    def quality(self) -> np.ndarray:
        """Per-tet mean-ratio quality in (0, 1], (E,)."""
        return tet_quality(self.vertices, self.tets)

    def boundary_faces(self) -> np.ndarray:
        """Faces that belong to one tet only, wound outward, (F, 3) int32."""
        return boundary_faces(self.tets)

    def boundary_vertices(self) -> np.ndarray:
        """Indices of the vertices on the boundary surface."""
        return np.unique(self.boundary_faces())


def face_keys(faces: np.ndarray) -> np.ndarray:
    """An order-independent int64 key per triangle (vertex indices below 2^21)."""
    f = sort_rows3(faces)
    return (f[:, 0] << 42) | (f[:, 1] << 21) | f[:, 2]


def boundary_with_owner(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Faces of `tets` shared by no other tet, wound outward, (F, 3) int32, and the tet owning each."""
    return FaceTable(tets).boundary()


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """Faces of `tets` shared by no other tet, wound outward, (F, 3) int32."""
    return boundary_with_owner(tets)[0]


def keep_largest_piece(vertices: np.ndarray, tets: np.ndarray, share: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The largest face-connected piece (and any of at least `share` of its tets), with unused vertices
    dropped and indices compacted."""
    labels = face_components(tets)
    sizes = np.bincount(labels)
    keep = labels == np.argmax(sizes) if share >= 1.0 else sizes[labels] >= share * sizes.max()
    tets = tets[keep]
    used = np.unique(tets)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return vertices[used], remap[tets].astype(np.int32)
