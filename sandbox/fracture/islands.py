"""Fragments and crack statistics of the current topology (host, numpy)."""
from __future__ import annotations

import numpy as np

from ..mesh.tetmesh import boundary_faces, face_components, face_keys


def fragment_labels(tets: np.ndarray, joined: np.ndarray | None = None, table=None) -> np.ndarray:
    """Fragment id per tet: connected components over shared faces (and the tet pairs `joined`, e.g.
    across cohesive faces that still hold), numbered by first tet. `table`: the tets' FaceTable."""
    labels = face_components(tets, joined, table)
    seen = np.maximum.accumulate(labels)
    if len(labels) and labels[0] == 0 and np.all(labels[1:] <= seen[:-1] + 1):
        return labels.astype(np.int32)      # already numbered by first tet (as scipy numbers them)
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(np.argsort(first))] = np.arange(len(first))
    return rank[labels].astype(np.int32)


class CrackCounter:
    """Broken faces: faces interior at rest that are now on the boundary (counted once per pair)."""

    def __init__(self, rest_tets: np.ndarray, rest_pos: np.ndarray | None = None):
        self.rest_boundary = np.sort(face_keys(boundary_faces(rest_tets)))
        self.rest_pos = rest_pos

    def crack_mask(self, faces: np.ndarray, origin: np.ndarray | None = None) -> np.ndarray:
        """Per boundary face (F, 3) of the current topology: is it a crack face? `origin` maps split
        vertices to the rest vertex they came from."""
        keys = face_keys(faces if origin is None else origin[faces])
        pos = np.minimum(np.searchsorted(self.rest_boundary, keys), len(self.rest_boundary) - 1)
        return self.rest_boundary[pos] != keys

    def stats(self, faces: np.ndarray, origin: np.ndarray, holding: np.ndarray | None = None) -> tuple[int, float]:
        """(broken faces, crack area [m^2] at rest) of the current boundary faces; `holding`: rest face
        keys of faces that are open in the topology but still hold (active cohesive faces)."""
        rest_faces = origin[faces[self.crack_mask(faces, origin)]]
        keys, first = np.unique(face_keys(rest_faces), return_index=True)
        if holding is not None and len(holding):
            keep = ~np.isin(keys, holding)
            keys, first = keys[keep], first[keep]
        f = self.rest_pos[rest_faces[first]]
        area = 0.5 * np.linalg.norm(np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0]), axis=1).sum()
        return len(keys), float(area)
