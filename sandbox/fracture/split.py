"""Node splitting on the host (Parker & O'Brien 2009; AMD FEMFX): cracks run along element faces.

BRITTLE: a failing node is duplicated; its incident tets go to the original or to the copy by the side
of the crack plane their centroid is on. A post-pass separates tets that would still hang together at
a vertex only through that vertex or an edge. COHESIVE: the same post-pass, with the activated faces
no longer joining their tets, splits the vertices along them. Tets are never added; vertices are appended up to the
capacity fixed at build.
"""
from __future__ import annotations

import numpy as np


class NodeSplitter:
    """Tet -> vertex indices, with vertex -> incident tets kept up to date as nodes split."""

    def __init__(self, tets: np.ndarray, vertex_count: int, capacity: int, cut=None):
        self.tets = np.array(tets, dtype=np.int32)
        self.cut = cut              # (tet a, tet b) -> True when their shared face no longer joins them
        self.vertex_count = int(vertex_count)
        self.capacity = int(capacity)
        self.parent: dict[int, int] = {}              # new vertex -> the vertex it was copied from
        self.full = False
        order = np.argsort(self.tets.ravel(), kind="stable")
        counts = np.bincount(self.tets.ravel(), minlength=self.vertex_count)
        bounds = np.concatenate([[0], np.cumsum(counts)])
        tet_of = order // 4
        self.incident = [list(tet_of[bounds[v]:bounds[v + 1]]) for v in range(self.vertex_count)]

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
        for t in tets:
            row = self.tets[t]
            row[row == old] = new
        moved = set(tets)
        self.incident[old] = [t for t in self.incident[old] if t not in moved]
        self.incident[new].extend(tets)

    def split_node(self, i: int, normal: np.ndarray, positions: np.ndarray) -> int | None:
        """Split vertex i along the plane through it with `normal` (positions: (>= vertex_count, 3));
        returns the copy, or None when all incident tets lie on one side (or capacity is used up)."""
        tets = self.incident[i]
        if len(tets) < 2:
            return None
        centroid = positions[self.tets[tets]].mean(axis=1)
        side = (centroid - positions[i]) @ np.asarray(normal) > 0.0
        if side.all() or not side.any():
            return None
        j = self._new_vertex(i)
        if j is None:
            return None
        self._move([t for t, s in zip(tets, side) if s], i, j)
        return j

    def separate_thin_joins(self, vertices) -> list[int]:
        """For each vertex, group its tets by shared faces (through the vertex); every group but the
        largest moves to a new copy of the vertex. Returns the new vertices. Stops between vertices once
        Ctrl-C or SIGTERM asked (sandbox.interrupt), leaving a whole topology."""
        from .. import interrupt

        created = []
        for v in vertices:
            if interrupt.requested():
                # Between nodes the topology is whole: a stopped run ends here, the rest unsplit.
                return created
            tets = self.incident[v]
            if len(tets) < 2:
                continue
            groups = self._face_groups(v, tets)
            if len(groups) < 2:
                continue
            groups.sort(key=len, reverse=True)
            for group in groups[1:]:
                j = self._new_vertex(v)
                if j is None:
                    return created
                self._move(group, v, j)
                created.append(j)
        return created

    def _face_groups(self, v: int, tets: list[int]) -> list[list[int]]:
        """Connected groups of `tets` (all containing v), joined when two share a face (3 vertices) that
        is not `cut`. Two tets around v share a face through v when they share an edge opposite v in it:
        each tet's three such edges, as keys, pair the tets (at most two per face)."""
        parent = list(range(len(tets)))

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        first: dict[tuple[int, int], int] = {}
        for a, (t, row) in enumerate(zip(tets, self.tets[tets].tolist())):
            p, q, r = (u for u in row if u != v)
            for edge in ((p, q) if p < q else (q, p), (p, r) if p < r else (r, p), (q, r) if q < r else (r, q)):
                b = first.setdefault(edge, a)
                if b != a and not (self.cut is not None and self.cut(tets[b], t)):
                    parent[find(a)] = find(b)
        groups: dict[int, list[int]] = {}
        for a, t in enumerate(tets):
            groups.setdefault(find(a), []).append(t)
        return list(groups.values())

    def remove_tet(self, t: int) -> None:
        """Take tet t out of the mesh (it became debris): it no longer joins or splits anything."""
        for v in self.tets[t].tolist():
            self.incident[v] = [u for u in self.incident[v] if u != t]

    def neighbourhood(self, vertices) -> set[int]:
        """All vertices of the tets incident to `vertices`."""
        out: set[int] = set()
        for v in vertices:
            for t in self.incident[v]:
                out.update(self.tets[t].tolist())
        return out
