"""The boundary surface of the tet mesh, for drawing: faces, crack flags, corner normals, colours.

Pure numpy on the host. `Surface` is rebuilt only when the topology changes; per frame it gives
positions of the triangle corners and normals that are smooth across gentle edges and sharp across
creases (the corner normal averages the incident faces within CREASE_DEGREES of the face).
"""
from __future__ import annotations

import math

import numpy as np

from ..materials import srgb_to_linear
from ..mesh.tetmesh import boundary_with_owner

CREASE_DEGREES = 40.0


class Surface:
    """Boundary triangles of the current topology; faces absent from the rest boundary are cracks."""

    def __init__(self, rest_tets: np.ndarray):
        from ..fracture.islands import CrackCounter

        self._cracks = CrackCounter(rest_tets)
        self.update(rest_tets)
        self._tets = rest_tets

    def sync(self, snap: dict) -> "Surface":
        """Follow a snapshot's topology: re-extract only when its tets differ from the last ones seen."""
        tets = snap["tets"]
        if tets.shape != self._tets.shape or not np.array_equal(tets, self._tets):
            self.update(tets, snap.get("vertex_origin"))
            self._tets = tets.copy()
        return self

    def update(self, tets: np.ndarray, origin: np.ndarray | None = None) -> None:
        """Re-extract from `tets`; `origin` maps split vertices to the rest vertex they came from."""
        self.faces, self.face_tet = boundary_with_owner(tets)
        self.crack = self._cracks.crack_mask(self.faces, origin)
        self._pairs = _corner_face_pairs(self.faces)

    @property
    def face_count(self) -> int:
        return len(self.faces)

    def corners(self, vertex_pos: np.ndarray) -> np.ndarray:
        """(F, 3, 3) corner positions [m]."""
        return vertex_pos[self.faces]

    def corner_normals(self, corners: np.ndarray) -> np.ndarray:
        """(F, 3, 3) unit normals: smooth within the crease angle, flat on crack faces."""
        return smooth_normals(corners, self._pairs, self.crack)


def smooth_normals(corners: np.ndarray, pairs, flat: np.ndarray) -> np.ndarray:
    """(F, 3, 3) unit corner normals of triangles `corners`: each corner averages the area-weighted
    normals of the faces around its vertex (`pairs`, from `_corner_face_pairs`) within CREASE_DEGREES
    of its own face; the faces marked `flat` keep their own normal and do not smooth their neighbours."""
    fn = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])  # area-weighted
    unit = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
    corner, other = pairs
    face = corner // 3
    keep = np.einsum("ij,ij->i", unit[face], unit[other]) > math.cos(math.radians(CREASE_DEGREES))
    keep &= ~flat[other]
    acc = np.zeros((3 * len(fn), 3))
    for k in range(3):
        acc[:, k] = np.bincount(corner[keep], weights=fn[other[keep], k], minlength=3 * len(fn))
    acc = acc.reshape(-1, 3, 3)
    acc[flat] = unit[flat][:, None, :]
    norm = np.linalg.norm(acc, axis=2, keepdims=True)
    flat_normal = np.broadcast_to(unit[:, None, :], acc.shape)
    return np.where(norm > 1e-30, acc / np.maximum(norm, 1e-30), flat_normal)


def _corner_face_pairs(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All (corner slot 3 f + k, face g) with g incident to the corner's vertex (g = f included)."""
    vertex = faces.ravel().astype(np.int64)
    order = np.argsort(vertex, kind="stable")
    sorted_v = vertex[order]
    starts = np.flatnonzero(np.r_[True, sorted_v[1:] != sorted_v[:-1]])
    lengths = np.diff(np.r_[starts, len(sorted_v)])
    group_of = np.repeat(np.arange(len(starts)), lengths)
    # For every corner, pair it with every member of its vertex group.
    reps = lengths[group_of]
    corner = np.repeat(order, reps)
    offsets = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
    member = order[np.repeat(starts[group_of], reps) + offsets]
    return corner, member // 3


def von_mises(stress: np.ndarray) -> np.ndarray:
    """sqrt(((s1-s2)^2 + (s2-s3)^2 + (s3-s1)^2) / 2) from the Cauchy tensor, (E,) [Pa]."""
    s = stress
    return np.sqrt(0.5 * ((s[:, 0, 0] - s[:, 1, 1]) ** 2 + (s[:, 1, 1] - s[:, 2, 2]) ** 2
                          + (s[:, 2, 2] - s[:, 0, 0]) ** 2)
                   + 3.0 * (s[:, 0, 1] ** 2 + s[:, 1, 2] ** 2 + s[:, 2, 0] ** 2))


def heat(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map values to the inferno-like ramp of matplotlib's 'inferno' colormap, linear RGB (N, 3)."""
    from matplotlib import colormaps

    u = np.clip((values - lo) / max(hi - lo, 1e-30), 0.0, 1.0)
    srgb = colormaps["inferno"](0.08 + 0.9 * u)[:, :3]
    return srgb_to_linear(srgb)


def palette(ids: np.ndarray) -> np.ndarray:
    """A distinct, stable colour per integer id (golden-angle hues), linear RGB (N, 3)."""
    from matplotlib.colors import hsv_to_rgb

    hue = (np.asarray(ids) * 0.618033988749895 + 0.11) % 1.0
    hsv = np.stack([hue, np.full_like(hue, 0.55), np.full_like(hue, 0.9)], axis=1)
    return srgb_to_linear(hsv_to_rgb(hsv))
