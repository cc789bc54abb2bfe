"""Fragments and crack statistics of the current topology (host, numpy)."""
from __future__ import annotations

import numpy as np

from ..mesh.tetmesh import TET_FACES, boundary_faces, face_components, face_keys


def fragment_labels(tets: np.ndarray) -> np.ndarray:
    """Fragment id per tet: connected components over shared faces, numbered by first tet."""
    labels = face_components(tets)
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(np.argsort(first))] = np.arange(len(first))
    return rank[labels].astype(np.int32)


class CrackCounter:
    """Broken faces: faces interior at rest that are now on the boundary (counted once per pair)."""

    def __init__(self, rest_tets: np.ndarray, rest_pos: np.ndarray):
        faces = rest_tets[:, TET_FACES].reshape(-1, 3)
        keys, counts = np.unique(face_keys(faces), return_counts=True)
        self.rest_boundary = keys[counts == 1]
        self.rest_pos = rest_pos

    def crack_faces(self, tets: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Boolean per current boundary face (as from `boundary_faces`): is it a crack face?"""
        faces = boundary_faces(tets)
        keys = face_keys(origin[faces])
        return ~np.isin(keys, self.rest_boundary), faces

    def stats(self, tets: np.ndarray, origin: np.ndarray) -> tuple[int, float]:
        """(broken faces, crack area [m^2] at rest) of the current topology."""
        crack, faces = self.crack_faces(tets, origin)
        rest_faces = origin[faces[crack]]
        keys, first = np.unique(face_keys(rest_faces), return_index=True)
        f = self.rest_pos[rest_faces[first]]
        area = 0.5 * np.linalg.norm(np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0]), axis=1).sum()
        return len(keys), float(area)
