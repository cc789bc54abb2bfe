"""Triangle meshes of the box and cylinder impactors, posed from the impactor table, for drawing."""
from __future__ import annotations

import numpy as np

from ..impactors import quaternion_matrix
from ..materials import srgb_to_linear
from ..shapes import Box, Sphere


def impactor_triangles(im) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World triangles (F, 3, 3), corner normals and colours of the non-sphere impactors."""
    corners, normals, colors = [], [], []
    s = im.state() if im.count else None
    for k, spec in enumerate(im.specs):
        if isinstance(spec.shape, Sphere):
            continue
        local, local_n = _box_mesh() if isinstance(spec.shape, Box) else _cylinder_mesh()
        size = s["size"][k]
        scale = size if isinstance(spec.shape, Box) else np.array([size[0], size[0], size[1]])
        R = quaternion_matrix(s["quat"][k])
        pts = (local * scale) @ R.T + s["pos"][k]
        nrm = local_n / scale
        nrm = nrm @ R.T
        nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
        corners.append(pts)
        normals.append(nrm)
        colors.append(np.tile(srgb_to_linear(spec.material.color), (len(pts), 1)))
    if not corners:
        return np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    return np.concatenate(corners), np.concatenate(normals), np.concatenate(colors)


def _box_mesh():
    """Unit box [-1, 1]^3: 12 triangles with flat normals."""
    tris, normals = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = [a for a in range(3) if a != axis]
            quad = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[v] = sign, a, b
                quad.append(p)
            n = np.zeros(3)
            n[axis] = sign
            for tri in ((0, 1, 2), (0, 2, 3)):
                tris.append([quad[i] for i in tri])
                normals.append([n, n, n])
    return np.array(tris), np.array(normals)


def _cylinder_mesh(segments: int = 32):
    """Unit cylinder (radius 1, z in [-1, 1]): sides with smooth normals, flat caps."""
    t = np.linspace(0, 2 * np.pi, segments + 1)
    ring = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=1)
    tris, normals = [], []
    for i in range(segments):
        a, b = ring[i], ring[i + 1]
        lo_a, lo_b, hi_a, hi_b = a - [0, 0, 1], b - [0, 0, 1], a + [0, 0, 1], b + [0, 0, 1]
        tris += [[lo_a, lo_b, hi_b], [lo_a, hi_b, hi_a]]
        normals += [[a, b, b], [a, b, a]]
        for z in (-1.0, 1.0):
            c = np.array([0, 0, z])
            tri = [c, a + c, b + c] if z > 0 else [c, b + c, a + c]
            tris.append(tri)
            normals.append([[0, 0, z]] * 3)
    return np.array(tris, dtype=float), np.array(normals, dtype=float)
