"""Structured tet meshes for the fracture tests: boxes of hexahedra split into six tets around their main
diagonal (Kuhn), so planes of the grid are made of element faces, optionally with a sharp pre-crack
(a notch of zero width: the vertices of part of a grid plane duplicated)."""
from __future__ import annotations

import numpy as np

# Six tets of the unit cube around the diagonal 0-6 (corner k at bits x = k & 1, y = k >> 1 & 1,
# z = k >> 2 & 1, with 6 = (0, 1, 1)... written out below as lattice offsets).
_PATHS = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]


def box_tets(size, cells, center=(0.0, 0.0, 0.0), notch: tuple[float, float] | None = None):
    """Points (V, 3) and positively oriented tets (E, 4) of a box of `size` [m] split into `cells`
    (nx, ny, nz) hexahedra. `notch=(x, depth)`: a pre-crack in the grid plane nearest x, from the bottom
    (z min) up to `depth` [m], across the whole width."""
    size, cells, center = np.asarray(size, float), np.asarray(cells, int), np.asarray(center, float)
    axes = [np.linspace(-s / 2, s / 2, n + 1) + c for s, n, c in zip(size, cells, center)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    nx, ny, nz = cells + 1

    def index(i, j, k):
        return (i * ny + j) * nz + k

    tets = []
    for i in range(cells[0]):
        for j in range(cells[1]):
            for k in range(cells[2]):
                base = np.array([i, j, k])
                for path in _PATHS:
                    corner = base.copy()
                    chain = [index(*corner)]
                    for axis in path:
                        corner[axis] += 1
                        chain.append(index(*corner))
                    tets.append(chain)
    tets = np.array(tets, dtype=np.int64)
    points = grid
    if notch is not None:
        x, depth = notch
        plane = int(np.argmin(np.abs(axes[0] - x)))
        z0 = axes[2][0]
        on_plane = np.isclose(points[:, 0], axes[0][plane]) & (points[:, 2] < z0 + depth - 1e-9)
        copies = np.flatnonzero(on_plane)
        new_index = np.full(len(points), -1)
        new_index[copies] = len(points) + np.arange(len(copies))
        points = np.concatenate([points, points[copies]])
        # Tets on the +x side of the plane take the copies.
        right = points[tets].mean(axis=1)[:, 0] > axes[0][plane]
        sub = tets[right]
        moved = new_index[sub]
        tets[right] = np.where(moved >= 0, moved, sub)
    p = points[tets]
    volume = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    flip = volume < 0
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    return points, tets.astype(np.int64)


def write_box(path, size, cells, center=(0.0, 0.0, 0.0), notch=None):
    """The box of `box_tets` as a .vtu file for sandbox.shapes.TetFile; returns the path."""
    import meshio

    points, tets = box_tets(size, cells, center, notch)
    meshio.Mesh(points, [("tetra", tets)]).write(str(path))
    return path
