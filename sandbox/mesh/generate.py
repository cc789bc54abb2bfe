"""Shapes -> TetMesh at about a requested element count.

Boxes use a structured grid of cubes cut into 5 or 6 tets (exact faces and edges). Curved shapes and
surface files use a Freudenthal (Kuhn) lattice: six tets per cube, the tets whose centroid lies inside
are kept, and the boundary vertices are projected onto the true surface, backing off wherever a
projection would flatten or invert a tet. The lattice spacing is tuned until the count is within a few
per cent of the target. Facets between surface points cut inside a convex surface (a 64-tet sphere keeps
73% of the ball), so the boundary then moves out along its normals, by the gap between each vertex's
facets and the surface, scaled to give back the shape's volume (hence its mass at a given density).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from ..shapes import Box, Cylinder, MeshFile, Sphere, TetFile
from .tetmesh import (MeshError, TetMesh, boundary_faces, boundary_with_owner, face_components, keep_largest_piece,
                      tet_quality, tet_signed_volumes, vertex_corner_csr)
from ..errors import BadInput, is_integer

# Kuhn (Freudenthal) split of the unit cube: one tet per axis order, each a path 000 -> 111.
_KUHN = []
for _perm in itertools.permutations(range(3)):
    _corner = [0, 0, 0]
    _path = [0]
    for _axis in _perm:
        _corner[_axis] = 1
        _path.append(_corner[0] + 2 * _corner[1] + 4 * _corner[2])
    _KUHN.append(_path)
_KUHN = np.array(_KUHN)
# Five-tet split: four corner tets and a central one; mirrored on odd cells so faces match.
_FIVE_EVEN = np.array([[0, 1, 2, 4], [3, 1, 2, 7], [5, 1, 4, 7], [6, 2, 4, 7], [1, 2, 4, 7]])
_FIVE_ODD = np.array([[1, 0, 3, 5], [2, 0, 3, 6], [4, 0, 5, 6], [7, 3, 5, 6], [0, 3, 5, 6]])

MIN_QUALITY = 0.02   # projections that leave a tet below this mean-ratio quality are backed off


ELEMENT_COUNTS = (5, 2_000_000)     # the element counts a body may ask for


def check_element_count(elements) -> None:
    """Raise BadInput unless `elements` is an integer in ELEMENT_COUNTS."""
    lo, hi = ELEMENT_COUNTS
    if not is_integer(elements) or not lo <= elements <= hi:
        raise BadInput(f"elements must be an integer in [{lo}, {hi}], got {elements!r}")


def tetrahedralize(shape, elements: int | None) -> TetMesh:
    """Mesh `shape` into about `elements` tets (ignored for TetFile, which is used as it is)."""
    if isinstance(shape, TetMesh):
        return shape
    if isinstance(shape, TetFile):
        from .io import read_tet_file

        return read_tet_file(shape.path, scale=shape.scale, center=shape.center)
    if elements is None:
        raise BadInput(f"elements is required for {type(shape).__name__}")
    check_element_count(elements)
    if isinstance(shape, Box):
        return box_mesh(shape, int(elements))
    if isinstance(shape, (Sphere, Cylinder)):
        return lattice_mesh(shape, int(elements), volume=shape.volume)
    if isinstance(shape, MeshFile):
        from .io import SurfaceSolid

        solid = SurfaceSolid.load(shape.path, scale=shape.scale, center=shape.center)
        import warnings

        for line in solid.repairs:
            warnings.warn(line, stacklevel=3)
        return lattice_mesh(solid, int(elements), volume=solid.volume)
    raise TypeError(f"unknown shape {shape!r}")


# ----------------------------------------------------------------------------------------------- box
def box_cells(size, elements: int) -> tuple[tuple[int, int, int], int]:
    """Cells per axis and tets per cell (5 or 6) that best hit `elements` with near-cubic cells."""
    size = np.asarray(size, dtype=float)
    best, best_score = None, math.inf
    for per_cell in (6, 5):
        h = (np.prod(size) * per_cell / elements) ** (1.0 / 3.0)
        guess = np.maximum(1, np.round(size / h)).astype(int)
        ranges = [range(max(1, g - 2), g + 3) for g in guess]
        for n in itertools.product(*ranges):
            count = per_cell * n[0] * n[1] * n[2]
            cell = size / np.array(n)
            aspect = cell.max() / cell.min()
            score = abs(count - elements) / elements + 0.05 * (aspect - 1.0) + (0.01 if per_cell == 5 else 0)
            if score < best_score:
                best, best_score = (tuple(int(c) for c in n), per_cell), score
    return best


def box_mesh(box: Box, elements: int) -> TetMesh:
    (nx, ny, nz), per_cell = box_cells(box.size, elements)
    lo = np.array(box.center) - 0.5 * np.array(box.size)
    axes = [np.linspace(lo[k], lo[k] + box.size[k], n + 1) for k, n in enumerate((nx, ny, nz))]
    return TetMesh(*_grid_tets(axes, per_cell))


def _grid_tets(axes, per_cell: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and tets of a structured grid over the coordinate `axes`."""
    nx, ny, nz = (len(a) - 1 for a in axes)
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    vertices = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"))

    def vid(di, dj, dk):
        return ((i + di) * (ny + 1) + (j + dj)) * (nz + 1) + (k + dk)

    corners = np.stack([vid(c & 1, (c >> 1) & 1, (c >> 2) & 1) for c in range(8)], axis=1)
    if per_cell == 6:
        tets = corners[:, _KUHN].reshape(-1, 4)
    else:
        odd = ((i + j + k) % 2).astype(bool)
        tets = np.where(odd[:, None, None], corners[:, _FIVE_ODD], corners[:, _FIVE_EVEN]).reshape(-1, 4)
    negative = tet_signed_volumes(vertices, tets) < 0
    tets[negative] = tets[negative][:, [0, 2, 1, 3]]
    return vertices, tets


# ------------------------------------------------------------------------------------------- lattice
SNAP_BAND = 0.75     # lattice vertices closer than this many spacings to the surface snap onto it
THIN_SHARE = 0.85    # a mesh holding less of the shape's volume than this is a thin part: refined ...
THIN_VOLUME = 0.03   # ... until it holds the volume within this ...
THIN_MAX_FACTOR = 64  # ... or has passed this many times the tets asked
THIN_MAX_TETS = 200_000   # ... or this many
PIECE_SHARE = 0.05   # a surface of separate parts keeps each lattice piece of at least this share of the largest


def lattice_mesh(solid, elements: int, *, volume: float) -> TetMesh:
    """Carve a Kuhn lattice to `solid` (bounds, signed_distance, project) and snap it to the surface."""
    h = (6.0 * volume / elements) ** (1.0 / 3.0)
    best, best_h = None, h

    def consider(candidate, spacing):
        nonlocal best, best_h
        if best is None or abs(len(candidate[1]) - elements) < abs(len(best[1]) - elements):
            best, best_h = candidate, spacing

    for _ in range(8):
        candidate = _carve(solid, h, 0.0)
        consider(candidate, h)
        count = len(candidate[1])
        if abs(count - elements) <= 0.03 * elements or count == 0:
            break
        # A thin part's count jumps as lattice layers fit in it or not: a bounded step keeps the search
        # from running off to spacings a fraction of the part (1.8 million tets for a plate asked 8192).
        h *= min(max((count / elements) ** (1.0 / 3.0), 0.75), 1.33)

    def close() -> bool:
        return abs(len(best[1]) - elements) <= 0.05 * elements

    if not close():
        # Lattices jump in count (most on coarse ones): scan spacings and lattice offsets around the best
        # so far for the nearest (13 x 8 pairs at most; 13 x 27 took 17 s on a part no lattice fits).
        spread = 0.3 if elements < 2000 else 0.08
        scales = sorted(np.linspace(1 - spread, 1 + spread, 13), key=lambda c: abs(c - 1))
        offsets = list(itertools.product((0.0, 0.5), repeat=3))
        centre = best_h
        for scale, offset in itertools.product(scales, offsets):
            consider(_carve(solid, centre * scale, np.array(offset)), centre * scale)
            if close():
                break
    h = best_h
    vertices, tets, near = best
    import warnings

    def finish(vertices, tets, near, h):
        """Snapped, smoothed, capped of slivers and volume-restored: positions, tets and the share of the
        volume they hold."""
        if not len(tets):
            return vertices, tets, 0.0
        smoothed = improve_quality(solid, _snap_to_surface(solid, vertices, tets, near), tets)
        smoothed, tets = drop_sliver_caps(smoothed, tets)
        placed = restore_volume(solid, smoothed, tets, volume, h)
        return placed, tets, _share(placed, tets, volume)

    placed, tets, kept = finish(vertices, tets, near, h)
    if kept < THIN_SHARE:
        # Whole cells do not fit a part thinner than the spacing (a 2 cm plate at 6 cm keeps 1%) and
        # moving the boundary out cannot make that up: refine until the mesh holds the volume within
        # THIN_VOLUME, or has passed THIN_MAX_FACTOR x the count asked, and say so. A lattice's count
        # jumps as layers fit: the last step may pass that far (the 2 cm plate asked 512: 144k tets, at
        # 0.8 cm). A mesh holding more than THIN_SHARE keeps the count asked: its volume error is warned
        # of with the body's name (a CAD part whose features are finer than the spacing).
        asked_h, asked_count, asked_share = h, len(tets), kept
        while abs(kept - 1.0) > THIN_VOLUME and len(tets) <= min(THIN_MAX_FACTOR * elements, THIN_MAX_TETS):
            h *= 0.8
            vertices, tets, near = _carve(solid, h, 0.0)
            placed, tets, kept = finish(vertices, tets, near, h)
        if len(tets):
            warnings.warn(f"meshed {len(tets)} tets for the {elements} asked: the shape has parts thinner than the "
                          f"spacing {asked_h:.3g} m of {elements} tets ({asked_count} tets holding "
                          f"{100 * asked_share:.0f}% of the volume), so it is meshed at {h:.3g} m, holding "
                          f"{100 * kept:.0f}%", stacklevel=3)
    elif abs(len(tets) - elements) > 0.15 * elements:
        warnings.warn(f"meshed {len(tets)} tets for the {elements} asked (more than 15% off): the shape has parts "
                      f"thinner than the lattice spacing {h:.3g} m, which whole cells cannot fill", stacklevel=3)
    if len(tets) < 1:
        raise MeshError(f"the shape is too small or thin for {elements} elements (no lattice cell fits it even at "
                        f"{THIN_MAX_FACTOR} x that count)")
    pieces = int(face_components(tets).max()) + 1
    if pieces > 1:
        warnings.warn(f"{getattr(solid, 'source', 'the surface')}: {getattr(solid, 'parts', pieces)} separate parts, "
                      f"meshed as {pieces} pieces of one body", stacklevel=3)
    return TetMesh(placed, tets, allow_pieces=pieces > 1)


def _share(vertices: np.ndarray, tets: np.ndarray, volume: float) -> float:
    return float(tet_signed_volumes(vertices, tets).sum()) / volume if len(tets) else 0.0


def _carve(solid, h: float, offset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lattice of spacing h; vertices near the surface snap onto it; tets with the centroid inside stay."""
    from .. import interrupt

    interrupt.check()       # each carve is a safe point: meshing stops within one carve of Ctrl-C
    lo, hi = (np.asarray(b, dtype=float) for b in solid.bounds())
    n = np.maximum(1, np.ceil((hi - lo) / h).astype(int) + 2)
    start = 0.5 * (lo + hi) - 0.5 * n * h + offset * h
    axes = [start[k] + h * np.arange(n[k] + 1) for k in range(3)]
    vertices, tets = _grid_tets(axes, 6)
    # Beyond h the distance is capped: a tet (longest edge sqrt(3) h) with a vertex that far has no vertex
    # on the other side beyond the snap band (h + 0.75 h > sqrt(3) h), so its keep test is unchanged.
    phi = solid.signed_distance(vertices, cap=h)
    near = np.abs(phi) < SNAP_BAND * h     # these will snap onto the surface: count them as on it
    phi[near] = 0.0
    on_surface = near[tets].all(axis=1)   # four vertices on a curved surface: a sliver
    keep = (phi[tets].mean(axis=1) < 0.0) & ~on_surface
    if not keep.any():
        return vertices[:0], tets[:0], near[:0]
    index = np.arange(len(vertices))
    # One part gives one piece (a lattice island at a thin neck is dropped); a surface of separate parts
    # keeps each piece of at least PIECE_SHARE of the largest.
    share = PIECE_SHARE if getattr(solid, "parts", 1) > 1 else 1.0
    kept, tets = keep_largest_piece(np.column_stack([vertices, index]), tets[keep], share=share)
    return kept[:, :3], tets, near[kept[:, 3].astype(np.int64)]


def _snap_to_surface(solid, vertices: np.ndarray, tets: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Move near-surface and boundary vertices onto the surface; halve any move that leaves a poor tet,
    and give up on it after ten halvings."""
    boundary = np.union1d(np.unique(boundary_faces(tets)), np.flatnonzero(near))
    start = vertices[boundary].copy()
    target = solid.project(start)
    weight = np.ones(len(boundary))
    slot = np.full(len(vertices), -1)
    slot[boundary] = np.arange(len(boundary))
    touching = np.flatnonzero((slot[tets] >= 0).any(axis=1))
    out = vertices.copy()
    for attempt in range(12):
        out[boundary] = start + weight[:, None] * (target - start)
        q = tet_quality(out, tets[touching])
        bad = touching[q < MIN_QUALITY]
        if len(bad) == 0:
            break
        moved = slot[tets[bad]].ravel()
        moved = np.unique(moved[moved >= 0])
        weight[moved] = 0.0 if attempt >= 10 else weight[moved] * 0.5
    return out


SMOOTH_TARGET = 0.3     # tets below this mean-ratio quality have their vertices smoothed ...
SMOOTH_PASSES = 30      # ... for at most this many passes


def improve_quality(solid, vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Vertices of tets below SMOOTH_TARGET moved to raise the worst quality around them.

    Each pass takes the vertices of the poor tets, keeps an independent set of them (no two in one tet:
    seeded random priorities, a vertex kept if it beats every other candidate in its tets), and proposes
    for each the mean of its edge neighbours: for a boundary vertex, the mean of its boundary neighbours
    projected back onto the surface (smoothing along it). A move is kept only if it raises the lowest
    quality of the vertex's tets; else half and a quarter of it are tried, then six random moves of a
    fifth of its mean edge. The worst quality never falls. Snapping leaves slivers along the surface (a
    2048-tet Suzanne: 0.029, which set a stable step 139x short); this lifts most meshes to 0.25-0.3."""
    v = vertices.copy()
    n = len(v)
    offset, slot = vertex_corner_csr(tets, n)
    vertex_tets = slot // 4
    pairs = np.sort(tets[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2).astype(np.int64), axis=1)
    edges = np.unique(pairs[:, 0] * n + pairs[:, 1])          # one int64 per edge: a 1-D unique is fast
    a, b = np.concatenate([edges // n, edges % n]), np.concatenate([edges % n, edges // n])
    by_vertex = np.argsort(a, kind="stable")                   # each vertex's neighbours (CSR)
    neighbour, neighbour_offset = b[by_vertex], np.searchsorted(a[by_vertex], np.arange(n + 1))
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[boundary_faces(tets).ravel()] = True
    surface_degree = np.bincount(a[on_boundary[a] & on_boundary[b]], minlength=n)
    rng = np.random.default_rng(0)

    def ring(vs, off, items):
        """The CSR lists of vs (the tets of each, or its neighbours), with the index into vs of each."""
        count = off[vs + 1] - off[vs]
        at = np.repeat(off[vs], count) + np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        return items[at], np.repeat(np.arange(len(vs)), count)

    def star(vs):
        return ring(vs, offset, vertex_tets)

    from .. import interrupt

    q = tet_quality(v, tets)
    for _ in range(SMOOTH_PASSES):
        interrupt.check()           # a pass is a safe point: meshing stops within one of Ctrl-C
        poor = np.flatnonzero(q < SMOOTH_TARGET)
        if not len(poor):
            break
        candidates = np.unique(tets[poor].ravel())
        candidates = candidates[~on_boundary[candidates] | (surface_degree[candidates] > 0)]
        priority = np.full(n, -1.0)
        priority[candidates] = rng.random(len(candidates))
        st, sv = star(candidates)
        beaten = np.zeros(len(candidates), dtype=bool)
        beaten[sv[priority[candidates][sv] < priority[tets[st]].max(axis=1)]] = True
        chosen = candidates[~beaten]
        start = v[chosen].copy()
        # The chosen vertices' neighbours only (summing over every edge each pass was most of a pass).
        nb, nv = ring(chosen, neighbour_offset, neighbour)
        count = np.bincount(nv, minlength=len(chosen))[:, None]
        target = np.stack([np.bincount(nv, weights=v[nb, d], minlength=len(chosen)) for d in range(3)], 1) / count
        spread = (np.bincount(nv, weights=np.linalg.norm(v[nb] - start[nv], axis=1), minlength=len(chosen))
                  / count[:, 0])[:, None]
        edge = on_boundary[chosen]
        if edge.any():
            on = edge[nv] & on_boundary[nb]
            along = np.stack([np.bincount(nv[on], weights=v[nb[on], d], minlength=len(chosen)) for d in range(3)], 1)
            target[edge] = solid.project(along[edge] / surface_degree[chosen[edge]][:, None])
        st, sv = star(chosen)
        before = np.full(len(chosen), np.inf)
        np.minimum.at(before, sv, q[st])
        # The neighbours' mean, half and a quarter of it; then, where none raised the worst, random
        # moves of a fifth of the mean edge to the neighbours (a vertex pinned by one flat tet, whose
        # mean lies on that tet's side).
        tries = [target - start, 0.5 * (target - start), 0.25 * (target - start)]
        tries += [0.2 * spread * _unit(rng.normal(size=start.shape)) for _ in range(6)]
        pending = np.ones(len(chosen), dtype=bool)
        for k, move in enumerate(tries):
            trial = start[pending] + move[pending]
            along = on_boundary[chosen[pending]] & (k > 0)
            if along.any():          # a move along the surface, other than to its own projection, taken back onto it
                trial[along] = solid.project(trial[along])
            v[chosen[pending]] = trial
            after = np.full(len(chosen), np.inf)
            np.minimum.at(after, sv, tet_quality(v, tets[st]))
            failed = pending & ~(after > before)
            v[chosen[failed]] = start[failed]
            pending = failed
            if not pending.any():
                break
        q[st] = tet_quality(v, tets[st])
    return v


CAP_QUALITY = 0.15   # a tet below this quality with two or more faces on the boundary is cut off


def drop_sliver_caps(vertices: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Without the flat tets lying on the boundary (quality below CAP_QUALITY, two or three faces on it):
    along a sharp edge or a corner all four of their vertices are on the surface, so no move of a vertex
    can open them (a cone's rim, a plate's edges). Cutting one off exposes its inner faces; the volume it
    held (a sliver's, nearly none) is given back by the boundary's move. Unused vertices are dropped."""
    from .. import interrupt

    for _ in range(3):
        interrupt.check()
        _, owner = boundary_with_owner(tets)
        faces_out = np.bincount(owner, minlength=len(tets))
        cap = (faces_out >= 2) & (tet_quality(vertices, tets) < CAP_QUALITY)
        if not cap.any() or cap.all():
            break
        tets = tets[~cap]
    used = np.unique(tets)
    if len(used) == len(vertices):
        return vertices, tets
    index = np.full(len(vertices), -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    return vertices[used], index[tets].astype(tets.dtype)


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300)


RESTORE_MAX_MOVE = 0.5     # a boundary vertex moves out by at most this many lattice spacings
RESTORE_MAX_SCALE = 2.0    # ... and by at most this many times its facets' gap to the surface
RESTORE_QUALITY = 0.25     # a move may not take a tet below this quality (or below its own, if lower)


def restore_volume(solid, vertices: np.ndarray, tets: np.ndarray, volume: float, h: float) -> np.ndarray:
    """Boundary vertices moved along their normals so that the mesh's volume is `volume`.

    Each boundary facet's gap is its centroid's distance to the surface (positive where the facet cuts
    inside, as chords of a convex surface do; negative where it bridges a concave one). A vertex's
    direction u is its area-weighted facet normal times the area-weighted mean gap of its facets, so
    facets lying on a flat face do not move and chords move out by about their sag. The mesh volume is a
    cubic in the common scale a of the moves (each tet's volume is a determinant of positions linear in
    a), solved exactly; moves that would take a tet below RESTORE_QUALITY are halved and a solved again.
    A part thinner than the spacing cannot be made up this way: its volume stays short (and warned of).
    """
    faces = boundary_faces(tets)
    p = vertices[faces]
    centroid = p.mean(axis=1)
    normal = 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])      # area-weighted, outward
    area = np.linalg.norm(normal, axis=1)
    inside = solid.signed_distance(centroid, cap=h) < 0.0
    gap = np.linalg.norm(solid.project(centroid) - centroid, axis=1) * np.where(inside, 1.0, -1.0)
    n = len(vertices)
    summed_normal = np.zeros((n, 3))
    weighted_gap, weight = np.zeros(n), np.zeros(n)
    for k in range(3):
        np.add.at(summed_normal, faces[:, k], normal)
        np.add.at(weighted_gap, faces[:, k], area * gap)
        np.add.at(weight, faces[:, k], area)
    b = np.unique(faces)
    length = np.linalg.norm(summed_normal[b], axis=1)
    ok = (length > 0) & (weight[b] > 0)
    b, length = b[ok], length[ok]
    move = np.zeros((len(b), 3))
    move[:] = (weighted_gap[b] / weight[b] / length)[:, None] * summed_normal[b]
    size = np.linalg.norm(move, axis=1)
    limit = RESTORE_MAX_MOVE * h / RESTORE_MAX_SCALE
    move *= np.minimum(1.0, limit / np.maximum(size, 1e-300))[:, None]
    slot = np.full(n, -1)
    slot[b] = np.arange(len(b))
    touching = np.flatnonzero((slot[tets] >= 0).any(axis=1))
    floor = np.minimum(tet_quality(vertices, tets[touching]), RESTORE_QUALITY)
    wanted = volume - float(tet_signed_volumes(vertices, tets).sum())
    from .. import interrupt

    for attempt in range(12):
        interrupt.check()
        u = np.zeros_like(vertices)
        u[b] = move
        out = vertices + _volume_scale(vertices, tets[touching], u, wanted) * u
        bad = touching[tet_quality(out, tets[touching]) < floor]
        if len(bad) == 0:
            return out
        moved = slot[tets[bad]].ravel()
        move[np.unique(moved[moved >= 0])] *= 0.5 if attempt < 8 else 0.0
    return vertices


def _volume_scale(vertices: np.ndarray, tets: np.ndarray, u: np.ndarray, wanted: float) -> float:
    """The scale a in [0, RESTORE_MAX_SCALE] for which moving by a u changes the volume of `tets` by
    `wanted` (the nearest a if none does). The change is a cubic in a, fitted exactly through 4 samples."""
    samples = np.array([0.0, 1.0, 2.0, 3.0])
    volumes = np.array([tet_signed_volumes(vertices + s * u, tets).sum() for s in samples])
    cubic = np.polyfit(samples, volumes - volumes[0], 3)
    cubic[-1] -= wanted
    roots = np.roots(cubic)
    roots = np.sort(roots[np.abs(roots.imag) < 1e-9].real)
    roots = roots[(roots >= 0.0) & (roots <= RESTORE_MAX_SCALE)]
    if len(roots):
        return float(roots[0])
    grid = np.linspace(0.0, RESTORE_MAX_SCALE, 41)
    return float(grid[np.argmin(np.abs(np.polyval(cubic, grid)))])
