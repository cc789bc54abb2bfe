"""Node splitting on the host (Parker & O'Brien 2009; AMD FEMFX): cracks run along element faces.

BRITTLE: a failing node is duplicated; its incident tets go to the original or to the copy by the side
of the crack plane their centroid is on. A post-pass separates tets that would still hang together at
a vertex only through that vertex or an edge. COHESIVE: the same post-pass, with the activated faces
no longer joining their tets, splits the vertices along them. Tets are never added; vertices are appended up to the
capacity fixed at build.
"""
from __future__ import annotations

import numpy as np

from ..mesh.tetmesh import row_keys, sort_rows3, stable_order, vertex_corner_csr

OTHER = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])    # the corners of a tet but the k-th


class NodeSplitter:
    """Tet -> vertex indices, with vertex -> incident tets kept up to date as nodes split."""

    def __init__(self, tets: np.ndarray, vertex_count: int, capacity: int, cut=None):
        self.tets = np.array(tets, dtype=np.int32)
        self.cut = cut              # (tets a, tets b) arrays -> True where their shared face no longer joins them
        self.removed = np.zeros(len(self.tets), dtype=bool)     # tets taken out (remove_tet)
        self.vertex_count = int(vertex_count)
        self.capacity = int(capacity)
        self.parent: dict[int, int] = {}              # new vertex -> the vertex it was copied from
        self.full = False
        bounds, slot = vertex_corner_csr(self.tets, self.vertex_count)
        tet_of = (slot // 4).tolist()       # Python ints: slicing a list is 10x faster than numpy slices
        self.incident = [tet_of[a:b] for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist())]

    def _new_vertex(self, source: int) -> int | None:
        if self.vertex_count >= self.capacity:
            self.full = True
            return None
        j = self.vertex_count
        self.vertex_count += 1
        self.incident.append([])
        self.parent[j] = source
        return j

    def _move(self, tets: list[int], old: int, new: int) -> None:
        rows = self.tets[tets]
        rows[rows == old] = new
        self.tets[tets] = rows
        moved = set(tets)
        self.incident[old] = [t for t in self.incident[old] if t not in moved]
        self.incident[new].extend(tets)

    def split_node(self, i: int, normal: np.ndarray, positions: np.ndarray) -> int | None:
        """Split vertex i along the plane through it with `normal` (positions: (>= vertex_count, 3));
        returns the copy, or None when all incident tets lie on one side (or capacity is used up)."""
        tets = self.incident[i]
        if len(tets) < 2:
            return None
        # Each tet's centroid against the plane: sum of its corners - 4 x_i (a mean costs more).
        side = (positions[self.tets[tets]].sum(axis=1) - 4.0 * positions[i]) @ np.asarray(normal) > 0.0
        if side.all() or not side.any():
            return None
        j = self._new_vertex(i)
        if j is None:
            return None
        self._move([t for t, s in zip(tets, side) if s], i, j)
        return j

    def separate_thin_joins(self, vertices) -> list[int]:
        """For each vertex, group its tets by the faces through it that join them (not `cut`); every
        group but the largest (ties: the one holding the lowest tet) moves to a new copy of the vertex.
        All the vertices at once: one pass is enough, since two tets that share a face are joined
        through it at each of its three vertices, so a copy made at one vertex never ends a face join
        that another vertex relies on. Returns the new vertices, in order. Does nothing once Ctrl-C or
        SIGTERM asked (sandbox.interrupt), leaving a whole topology."""
        from .. import interrupt

        created: list[int] = []
        todo = np.unique(np.fromiter((int(v) for v in vertices), dtype=np.int64))
        if len(todo) and not interrupt.requested():
            self._separate(todo, created)
        return created

    def _separate(self, todo: np.ndarray, created: list[int]) -> None:
        """separate_thin_joins over the vertices `todo` (sorted), appending the new vertices to `created`."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        mark = np.zeros(self.vertex_count, dtype=bool)
        mark[todo] = True
        tet, k = np.nonzero(mark[self.tets] & ~self.removed[:, None])     # the corners at todo
        if not len(tet):
            return
        vertex = self.tets[tet, k].astype(np.int64)
        others = sort_rows3(self.tets[tet[:, None], OTHER[k]])    # (C, 3)
        # Two corners at the same vertex join when their tets share an edge opposite it (so a face).
        o0, o1, o2 = others[:, 0], others[:, 1], others[:, 2]
        corner = np.tile(np.arange(len(tet)), 3)
        key, limit = row_keys(np.tile(vertex, 3), np.concatenate([o0, o0, o1]), np.concatenate([o1, o2, o2]))
        order = stable_order(key, limit)        # by (vertex, edge)
        ordered = key[order]
        same = ordered[1:] == ordered[:-1]
        a, b = corner[order][:-1][same], corner[order][1:][same]
        if self.cut is not None and len(a):
            keep = ~self.cut(tet[a], tet[b])
            a, b = a[keep], b[keep]
        graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(tet), len(tet)))
        _, group = connected_components(graph, directed=False)
        # Per vertex, its groups by size (largest first), then by their lowest tet: all but the first move.
        size = np.bincount(group)
        low = np.full(len(size), np.iinfo(np.int64).max)
        np.minimum.at(low, group, tet)
        g_vertex = np.empty(len(size), dtype=np.int64)
        g_vertex[group] = vertex                                 # a group's corners share their vertex
        rank = np.lexsort((low, -size, g_vertex))                # groups by vertex, then largest, then lowest tet
        ordered = g_vertex[rank]
        moves = rank[np.concatenate([[False], ordered[1:] == ordered[:-1]])]   # not the first of its vertex
        by_group = stable_order(group, len(size))
        bounds = np.concatenate([[0], np.cumsum(size)])
        for g in moves.tolist():        # in vertex order: new vertices are numbered deterministically
            j = self._new_vertex(int(g_vertex[g]))
            if j is None:
                break
            self._move(tet[by_group[bounds[g]:bounds[g + 1]]].tolist(), int(g_vertex[g]), j)
            created.append(j)

    def remove_tet(self, t: int) -> None:
        """Take tet t out of the mesh (it became debris): it no longer joins or splits anything."""
        self.removed[t] = True
        for v in self.tets[t].tolist():
            self.incident[v] = [u for u in self.incident[v] if u != t]

    def neighbourhood(self, vertices) -> set[int]:
        """All vertices of the tets incident to `vertices`."""
        out: set[int] = set()
        for v in vertices:
            for t in self.incident[v]:
                out.update(self.tets[t].tolist())
        return out
