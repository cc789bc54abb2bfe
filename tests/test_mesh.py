"""Meshing: element counts, curved boundaries, validation, and mesh files."""
import re

import numpy as np
import pytest

import sandbox as sb
from sandbox.mesh.generate import tetrahedralize
from sandbox.mesh.io import read_tet_file
from sandbox.mesh.tetmesh import MeshError, TetMesh

SHAPES = {
    "box": sb.shapes.Box(size=(2.0, 0.25, 1.5)),
    "sphere": sb.shapes.Sphere(radius=0.5, center=(1, 2, 3)),
    "cylinder": sb.shapes.Cylinder(radius=0.3, height=1.0, axis="x"),
    "tilted_cylinder": sb.shapes.Cylinder(radius=0.2, height=0.8, axis=(1, 1, 0)),
}


@pytest.mark.parametrize("elements", [64, 256, 1024, 4096, 16384])
@pytest.mark.parametrize("name", list(SHAPES))
def test_element_count_within_15_percent(name, elements):
    mesh = tetrahedralize(SHAPES[name], elements)
    assert abs(mesh.tet_count - elements) <= 0.15 * elements
    assert mesh.quality().min() > 0.05          # no sliver or inverted tet
    assert np.all(mesh.volumes() > 0)


@pytest.mark.parametrize("name", list(SHAPES))
def test_element_count_65536(name):
    mesh = tetrahedralize(SHAPES[name], 65536)
    assert abs(mesh.tet_count - 65536) <= 0.15 * 65536


@pytest.mark.parametrize("elements", [64, 256, 1024, 4096])
@pytest.mark.parametrize("name", ["sphere", "cylinder", "tilted_cylinder"])
def test_curved_bodies_keep_their_volume_with_the_boundary_just_outside_the_surface(name, elements):
    shape = SHAPES[name]
    mesh = tetrahedralize(shape, elements)
    # Facets between surface points would keep 65-96% of the volume; the boundary's outward move is
    # solved for the volume exactly (a cubic), so only rounding is left.
    assert mesh.volumes().sum() == pytest.approx(shape.volume, rel=1e-9)
    h = (6.0 * shape.volume / elements) ** (1.0 / 3.0)
    d = shape.signed_distance(mesh.vertices[mesh.boundary_vertices()])
    # Vertices move out from the surface by at most 0.4 spacings (measured up to 0.35 on the 64-tet
    # sphere, 0.25 at cylinder rims, whose bevelled facets have the largest gap; the cap is 0.5). A
    # vertex whose snap was backed off (it would have flattened a tet) may stay inside: 7% of the
    # 64-tet sphere's, up to 0.23 spacings in; none at finer counts.
    assert d.max() < 0.4 * h
    assert d.min() > -0.3 * h
    assert np.mean(d > -1e-9) > (0.9 if elements == 64 else 0.999)


def test_sphere_shape_converges_at_second_order():
    sphere = SHAPES["sphere"]
    gaps = []
    for n in (1024, 4096, 16384):
        mesh = tetrahedralize(sphere, n)
        centroids = mesh.vertices[mesh.boundary_faces()].mean(axis=1)
        gaps.append(np.abs(sphere.signed_distance(centroids)).mean())
    # A facet's gap to a smooth surface goes as h^2, and h as n^(-1/3): 4x the tets divide it by 4^(2/3)
    # = 2.52 (measured 2.07 / 0.83 / 0.35 mm, ratios 2.50 and 2.38); a first-order error would give 1.59.
    assert 2.1 < gaps[0] / gaps[1] < 3.0
    assert 2.1 < gaps[1] / gaps[2] < 3.0


@pytest.mark.parametrize("elements", [64, 256, 1024, 4096])
def test_closed_surface_files_keep_their_volume(tmp_path, elements):
    import trimesh
    from pathlib import Path

    cube = tmp_path / "cube.obj"
    trimesh.creation.box((1.0, 0.6, 0.4)).export(cube)
    vase = Path(__file__).resolve().parents[1] / "scenes" / "assets" / "vase.obj"
    for path in (cube, vase):
        true = trimesh.load(path, force="mesh").volume
        mesh = tetrahedralize(sb.shapes.MeshFile(path), elements)
        # Solved exactly, as for the primitives (the lattice alone kept 57-99%).
        assert mesh.volumes().sum() == pytest.approx(abs(true), rel=1e-9), path.name


def test_box_mesh_is_exact():
    box = sb.shapes.Box(size=(2.0, 0.25, 1.5), center=(0, 0, 0.75))
    mesh = tetrahedralize(box, 1024)
    assert mesh.volumes().sum() == pytest.approx(box.volume, rel=1e-12)
    assert np.allclose(mesh.vertices.min(axis=0), [-1.0, -0.125, 0.0])
    assert np.allclose(mesh.vertices.max(axis=0), [1.0, 0.125, 1.5])


def test_tetmesh_reorients_inverted_tets():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mesh = TetMesh(v, np.array([[0, 2, 1, 3]]))
    assert mesh.volumes()[0] == pytest.approx(1 / 6)
    assert mesh.reoriented == 1


@pytest.mark.parametrize("vertices, tets, message", [
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]), [[0, 1, 2, 3]], "degenerate"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), [[0, 1, 2, 4]], "indices"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), [[0, 1, 1, 3]], "repeat"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0], [5, 5, 5]]), [[0, 1, 2, 3]], "belong to no tet"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0], [5, 5, 5], [6, 5, 5], [5, 6, 5], [5, 5, 6]]),
     [[0, 1, 2, 3], [4, 5, 6, 7]], "separate pieces"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan]]), [[0, 1, 2, 3]], "non-finite"),
])
def test_tetmesh_rejects_bad_meshes(vertices, tets, message):
    with pytest.raises(MeshError, match=message):
        TetMesh(vertices, np.array(tets))


def test_boundary_faces_point_outward():
    mesh = tetrahedralize(SHAPES["sphere"], 1024)
    f = mesh.vertices[mesh.boundary_faces()]
    normal = np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0])
    outward = f.mean(axis=1) - np.array(SHAPES["sphere"].center)
    assert np.all(np.einsum("ij,ij->i", normal, outward) > 0)


def test_gmsh_tet_file_loads(tmp_path):
    import meshio

    box = tetrahedralize(sb.shapes.Box(size=(1, 1, 1)), 300)
    path = tmp_path / "block.msh"
    meshio.write(path, meshio.Mesh(box.vertices, [("tetra", box.tets)]), file_format="gmsh22", binary=False)
    mesh = tetrahedralize(sb.shapes.TetFile(path), None)
    assert mesh.tet_count == box.tet_count
    assert mesh.volumes().sum() == pytest.approx(1.0, rel=1e-9)


def test_vtu_tet_file_loads_and_scales(tmp_path):
    import meshio

    box = tetrahedralize(sb.shapes.Box(size=(1, 1, 1)), 64)
    path = tmp_path / "block.vtu"
    meshio.write(path, meshio.Mesh(box.vertices, [("tetra", box.tets)]))
    mesh = tetrahedralize(sb.shapes.TetFile(path, scale=0.5), None)
    assert mesh.volumes().sum() == pytest.approx(0.125, rel=1e-9)


def test_tet_file_without_tets_says_so(tmp_path):
    import meshio

    path = tmp_path / "tri.vtu"
    meshio.write(path, meshio.Mesh(np.eye(3), [("triangle", np.array([[0, 1, 2]]))]))
    with pytest.raises(MeshError, match="no tetrahedra"):
        tetrahedralize(sb.shapes.TetFile(path), None)


def test_obj_surface_loads_through_meshfile(tmp_path):
    import trimesh

    path = tmp_path / "ball.obj"
    trimesh.creation.icosphere(subdivisions=3, radius=1.0).export(path)
    shape = sb.shapes.MeshFile(path, scale=0.25, center=(0, 0, 1))
    mesh = tetrahedralize(shape, 2000)
    assert abs(mesh.tet_count - 2000) <= 0.15 * 2000
    assert mesh.quality().min() > 0.05
    # The icosphere's own volume (its facets sit inside the 0.25 m ball), to the OBJ's printed digits.
    icosphere = trimesh.creation.icosphere(subdivisions=3, radius=0.25).volume
    assert mesh.volumes().sum() == pytest.approx(icosphere, rel=1e-7)
    # Placed by scale and center: the boundary within a few mm of the 0.25 m sphere (spacing 47 mm).
    r = np.linalg.norm(mesh.vertices[mesh.boundary_vertices()] - [0, 0, 1], axis=1)
    assert r.max() < 0.26 and r.min() > 0.24


def test_the_inside_test_on_its_grid_agrees_with_every_triangle_and_carving_skips_far_distances():
    """The inside test counts a vertical ray's crossings only with the triangles whose xy box meets the
    point's grid cell; it must give exactly the parity of all triangles (brute force here) on a torus
    (4096 faces, a hole through it) and the vase, points in and around their boxes. The carve's
    distance is capped at h, beyond which the keep test cannot tell values apart: the meshes are those
    of the uncapped distance."""
    import trimesh

    from sandbox.mesh.generate import lattice_mesh
    from sandbox.mesh.io import SurfaceSolid

    rng = np.random.default_rng(4)
    from sandbox.scenes import scenes_dir

    vase = trimesh.load(scenes_dir() / "assets" / "vase.obj", force="mesh")
    for surface in (trimesh.creation.torus(1.0, 0.3, 64, 32), vase):
        solid = SurfaceSolid(np.asarray(surface.vertices), np.asarray(surface.faces))
        lo, hi = solid.bounds()
        p = lo + (hi - lo) * rng.uniform(-0.1, 1.1, size=(2000, 3))
        tri = solid.triangles
        q = p[:, :2] + np.array([1.3e-7, 0.7e-7]) * np.ptp(solid.mesh.bounds, axis=0).max()
        a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
        det = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
        ok = np.abs(det) > 1e-300
        dx, dy = q[:, None, 0] - c[None, ok, 0], q[:, None, 1] - c[None, ok, 1]
        l1 = ((b[ok, 1] - c[ok, 1]) * dx + (c[ok, 0] - b[ok, 0]) * dy) / det[ok]
        l2 = ((c[ok, 1] - a[ok, 1]) * dx + (a[ok, 0] - c[ok, 0]) * dy) / det[ok]
        l3 = 1.0 - l1 - l2
        z = l1 * tri[ok, 0, 2] + l2 * tri[ok, 1, 2] + l3 * tri[ok, 2, 2]
        brute = np.sum((l1 >= 0) & (l2 >= 0) & (l3 >= 0) & (z > p[:, None, 2]), axis=1) % 2 == 1
        assert 0.1 < brute.mean() < 0.6
        np.testing.assert_array_equal(solid.inside(p), brute)

    class Uncapped:
        def __init__(self, solid):
            self.solid = solid

        def bounds(self):
            return self.solid.bounds()

        def signed_distance(self, p, cap=np.inf):
            return self.solid.signed_distance(p)

        def project(self, p):
            return self.solid.project(p)

    solid = SurfaceSolid(np.asarray(vase.vertices), np.asarray(vase.faces))
    for elements in (300, 2000):
        capped, exact = lattice_mesh(solid, elements, volume=solid.volume), \
            lattice_mesh(Uncapped(solid), elements, volume=solid.volume)
        np.testing.assert_array_equal(capped.tets, exact.tets)
        np.testing.assert_array_equal(capped.vertices, exact.vertices)


def test_a_plate_s_count_search_settles_instead_of_running_off(tmp_path):
    """A 1 x 1 x 0.05 m plate surface asked for 8192 elements: the count jumps as lattice layers fit in
    the plate or not, and the search used to run off to a 1.8-million-tet lattice, then scan 351 lattices
    around that spacing (47 s) and return 4544 tets holding 38% of the plate. With bounded steps and the
    scan centred on the best spacing so far it gets the count within 15% and the volume within 5%
    (measured 8496 tets, 99.5%)."""
    import trimesh

    path = tmp_path / "plate.obj"
    trimesh.creation.box((1.0, 1.0, 0.05)).export(path)
    mesh = tetrahedralize(sb.shapes.MeshFile(path), 8192)
    assert abs(mesh.tet_count - 8192) <= 0.15 * 8192
    assert mesh.volumes().sum() == pytest.approx(0.05, rel=0.05)


def test_smoothing_lifts_the_slivers_snapping_leaves():
    """A torus' lattice snapped to its surface at 4096 tets' spacing has a worst tet of quality 0.195;
    smoothing (interior vertices to their neighbours' mean, boundary vertices along the surface) lifts
    it to 0.298 (asked: 0.28, the target being 0.3) without ever lowering the worst, keeps the boundary
    on the surface (to rounding) and does not worsen the 1% quantile."""
    import trimesh

    from sandbox.mesh import generate
    from sandbox.mesh.io import SurfaceSolid
    from sandbox.mesh.tetmesh import boundary_faces, tet_quality

    t = trimesh.creation.torus(major_radius=0.4, minor_radius=0.15, major_sections=64, minor_sections=32)
    solid = SurfaceSolid(t.vertices, t.faces)
    h = (6 * solid.volume / 4096) ** (1 / 3)
    vertices, tets, near = generate._carve(solid, h, 0.0)
    snapped = generate._snap_to_surface(solid, vertices, tets, near)
    smoothed = generate.improve_quality(solid, snapped, tets)
    before, after = tet_quality(snapped, tets), tet_quality(smoothed, tets)
    assert before.min() < 0.2 and after.min() > 0.28
    assert np.quantile(after, 0.01) >= np.quantile(before, 0.01)
    b = np.unique(boundary_faces(tets))
    assert np.abs(np.linalg.norm(solid.project(smoothed[b]) - smoothed[b], axis=1)).max() < 1e-9


@pytest.mark.parametrize("elements", [256, 1024, 4096, 16384])
def test_curved_bodies_mesh_at_quality_0_2_or_better(tmp_path, elements):
    """The issue's goal for smooth parts: minimum mean-ratio quality 0.2 (measured 0.25 to 0.6 for the
    primitives, the vase and a torus; before smoothing the torus had 0.04 at 256 and the vase 0.18)."""
    import trimesh
    from pathlib import Path

    torus = tmp_path / "torus.obj"
    trimesh.creation.torus(major_radius=0.4, minor_radius=0.15, major_sections=64, minor_sections=32).export(torus)
    vase = Path(__file__).resolve().parents[1] / "scenes" / "assets" / "vase.obj"
    shapes = [SHAPES["sphere"], SHAPES["cylinder"], SHAPES["tilted_cylinder"], sb.shapes.MeshFile(vase),
              sb.shapes.MeshFile(torus)]
    for shape in shapes:
        assert tetrahedralize(shape, elements).quality().min() >= 0.2, shape


def _ball(subdivisions=4, radius=0.5, center=(0.0, 0.0, 0.0)):
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    ball.apply_translation(center)
    return ball


def test_winding_numbers_match_the_exact_sum_and_the_inside_of_a_closed_surface():
    from sandbox.mesh.io import WindingNumber, solid_angles

    ball = _ball(subdivisions=4, radius=1.0)
    open_ball = ball.triangles[ball.triangles_center[:, 2] > -0.9]       # a hole of 5% of the area
    p = np.random.default_rng(0).uniform(-1.5, 1.5, size=(4000, 3))
    for triangles in (ball.triangles, open_ball):
        w = WindingNumber(triangles).number(p)
        exact = np.array([solid_angles(triangles, np.repeat(q[None], len(triangles), 0)).sum()
                          for q in p[:300]]) / (4 * np.pi)
        # Far nodes count as dipoles from 2.5 of their radii: the first-order error there is a few
        # per cent of one node's share (measured at most 2.1% of w).
        assert np.abs(w[:300] - exact).max() < 0.03
    w = WindingNumber(ball.triangles).number(p)
    r = np.linalg.norm(p, axis=1)
    # Closed and outward: 1 inside, 0 outside (away from the facets, which sit within 1.2% of r = 1).
    assert np.abs(w[r < 0.95] - 1).max() < 0.03 and np.abs(w[r > 1.05]).max() < 0.03


def test_an_open_surface_meshes_as_the_solid_it_bounds(tmp_path):
    """A ball missing its cap below z = -0.45 (a bunny's open base): the winding number spans the hole,
    and the mesh holds the ball less the cap (analytic 0.5198 m^3) within 1% (the 32^3 sampled
    volume's error, measured 0.2%), with one line naming the holes."""
    import warnings

    import trimesh

    ball = _ball(subdivisions=5)
    keep = ball.triangles_center[:, 2] > -0.45
    trimesh.Trimesh(ball.vertices, ball.faces[keep]).export(tmp_path / "open.obj")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = tetrahedralize(sb.shapes.MeshFile(tmp_path / "open.obj"), 2048)
    said = [str(w.message) for w in caught if "winding numbers" in str(w.message)]
    assert len(said) == 1 and "edges on one face only (holes)" in said[0]
    cap = np.pi * 0.05**2 * (3 * 0.5 - 0.05) / 3
    assert mesh.volumes().sum() == pytest.approx(4 / 3 * np.pi * 0.5**3 - cap, rel=0.01)
    assert abs(mesh.tet_count - 2048) <= 0.15 * 2048
    assert mesh.vertices[:, 2].min() > -0.5        # the spanned hole is the base, not the ball's bottom


def test_overlapping_shells_mesh_as_their_union(tmp_path):
    """Two closed balls of r = 0.5, 0.5 m apart, in one file: ray parity makes their lens a hole; the
    winding number (2 there) keeps it. Union volume 2 V - lens = 0.8836 m^3, within 1% (sampled)."""
    import trimesh

    a, b = _ball(), _ball(center=(0.5, 0.0, 0.0))
    trimesh.util.concatenate([a, b]).export(tmp_path / "overlap.obj")
    mesh = tetrahedralize(sb.shapes.MeshFile(tmp_path / "overlap.obj"), 1024)
    lens = np.pi * (4 * 0.5 + 0.5) * (2 * 0.5 - 0.5) ** 2 / 12
    assert mesh.volumes().sum() == pytest.approx(2 * a.volume - lens * a.volume / (4 / 3 * np.pi * 0.125), rel=0.01)
    lens_centre = mesh.vertices[mesh.tets].mean(axis=1)
    assert (np.linalg.norm(lens_centre - [0.25, 0.0, 0.0], axis=1) < 0.15).any()     # the lens is meshed


def test_concave_surface_mesh(tmp_path):
    """An L-shaped prism: the ray-parity inside test must carve the notch away."""
    import trimesh

    outline = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    vertices = [(x, y, 0.0) for x, y in outline] + [(x, y, 1.0) for x, y in outline]
    bottom = [(0, 2, 1), (0, 3, 2), (0, 5, 3), (5, 4, 3)]
    faces = bottom + [(a + 6, c + 6, b + 6) for a, b, c in bottom]
    for i in range(6):
        j = (i + 1) % 6
        faces += [(i, j, j + 6), (i, j + 6, i + 6)]
    surface = trimesh.Trimesh(vertices, faces)
    assert surface.is_watertight and surface.volume == pytest.approx(3.0)
    path = tmp_path / "ell.ply"
    surface.export(path)
    mesh = tetrahedralize(sb.shapes.MeshFile(path), 3000)
    # Sharp edges are not detected as features, so each is chamfered by about a lattice spacing:
    # 7% of the volume at this resolution (measured 5.3%).
    assert mesh.volumes().sum() == pytest.approx(3.0, rel=0.07)
    centroids = mesh.vertices[mesh.tets].mean(axis=1)
    assert not np.any((centroids[:, 0] > 1.05) & (centroids[:, 1] > 1.05))   # nothing in the notch


def test_unreadable_mesh_file(tmp_path):
    path = tmp_path / "junk.obj"
    path.write_text("this is not a mesh\n")
    with pytest.raises(MeshError):
        tetrahedralize(sb.shapes.MeshFile(path), 500)


def test_a_tet_file_with_an_index_out_of_range_says_so(tmp_path):
    import meshio

    path = tmp_path / "bad.vtu"
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    meshio.write(path, meshio.Mesh(points, [("tetra", np.array([[0, 1, 2, 7]]))]))
    with pytest.raises(sb.MeshError, match=r"bad\.vtu: tet 0 refers to vertex 7.*4 vertices"):
        read_tet_file(path)


def test_a_tet_file_placed_by_center_rests_on_the_ground(tmp_path, cpu):
    """A ball meshed in its own frame (centred on the origin, so straddling the ground as it is) placed with
    `center` one radius up sits on the ground: no vertex below it, and after 50 ms it has not bounced or
    flown apart (bounds: 1 mm below the ground is what contact leaves at the settle speed; 0.5 m/s is far
    below the km/s of a body pushed out of the ground in one substep)."""
    import meshio

    ball = tetrahedralize(sb.shapes.Sphere(radius=0.1), 300)
    path = tmp_path / "ball.vtu"
    meshio.write(path, meshio.Mesh(ball.vertices, [("tetra", ball.tets)]))
    as_is = sb.Scene(name="t", duration=0.05)
    as_is.add_ground()
    as_is.add_body(sb.shapes.TetFile(path), material=sb.materials.RUBBER, elements=None, name="ball")
    with pytest.raises(sb.BadInput, match=r"body 'ball' starts 0.10\d* m below the ground"):
        sb.Simulation(as_is)
    scene = sb.Scene(name="t", duration=0.05)
    scene.add_ground()
    half = 0.5 * np.ptp(ball.vertices[:, 2])       # the ball's boundary sits just outside r = 0.1 m
    scene.add_body(sb.shapes.TetFile(path, center=(0.0, 0.0, half)), material=sb.materials.RUBBER,
                   elements=None, name="ball")
    sim = sb.Simulation(scene)
    x0 = sim.snapshot(stress=False)["vertex_pos"]
    assert x0[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert x0.mean(axis=0)[:2] == pytest.approx([0.0, 0.0], abs=1e-3)
    sim.advance(0.05)
    snap = sim.snapshot(stress=False)
    assert snap["vertex_pos"][:, 2].min() > -1e-3
    assert np.abs(snap["vertex_vel"]).max() < 0.5


def test_quadratic_tets_give_their_corner_tets_with_a_warning(tmp_path):
    """tetra10 cells: the first four nodes are the corners (meshio / VTK order); the mid-edge nodes go."""
    import meshio

    box = tetrahedralize(sb.shapes.Box(size=(1, 1, 1)), 64)
    edges = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
    mids = box.vertices[box.tets[:, [a for a, _ in edges]]] + box.vertices[box.tets[:, [b for _, b in edges]]]
    points = np.concatenate([box.vertices, 0.5 * mids.reshape(-1, 3)])
    cells = np.column_stack([box.tets, len(box.vertices) + np.arange(6 * box.tet_count).reshape(-1, 6)])
    path = tmp_path / "quadratic.vtu"
    meshio.write(path, meshio.Mesh(points, [("tetra10", cells)]))
    with pytest.warns(UserWarning, match=rf"{box.tet_count} quadratic tets \(tetra10\) are used as linear tets"):
        mesh = read_tet_file(path)
    assert mesh.tet_count == box.tet_count and mesh.vertex_count == box.vertex_count
    assert mesh.volumes().sum() == pytest.approx(1.0, rel=1e-12)


def test_a_body_starting_inside_another_is_an_error_naming_both(cpu):
    """Two blocks stacked face to face are fine; a ball sunk into the upper one is refused by name."""
    scene = sb.Scene(name="t", duration=0.1)
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(1, 1, 1), center=(0, 0, 0.5)), material=sb.materials.CONCRETE, elements=200,
                   name="lower")
    scene.add_body(sb.shapes.Box(size=(1, 1, 1), center=(0.2, 0, 1.5)), material=sb.materials.CONCRETE,
                   elements=200, name="upper")
    sb.Simulation(scene)
    scene.add_body(sb.shapes.Sphere(radius=0.3, center=(0, 0, 2.1)), material=sb.materials.CONCRETE, elements=200,
                   name="ball")
    with pytest.raises(sb.BadInput, match=r"body 'upper' starts inside body 'ball'|body 'ball' starts inside body "
                                          r"'upper'"):
        sb.Simulation(scene)


def test_a_mesh_far_slower_than_a_regular_one_warns_naming_its_worst_element(cpu):
    """One vertex of a 384-tet block pushed 97% of a cell into the block: its tets' altitude and so the
    stable step fall 33-fold: a warning naming the body, the factor and the tet. The unspoilt block
    warns nothing."""
    import warnings

    box = tetrahedralize(sb.shapes.Box(size=(0.4, 0.4, 0.4), center=(0, 0, 0.2)), 384)

    def simulate(vertices):
        scene = sb.Scene(name="t", duration=0.1)
        scene.add_ground()
        scene.add_body(TetMesh(vertices, box.tets), material=sb.materials.CONCRETE, elements=None, name="slab")
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            sb.Simulation(scene)
        return [str(w.message) for w in seen if "stable step" in str(w.message)]

    assert simulate(box.vertices) == []
    spoilt = box.vertices.copy()
    top = np.flatnonzero(np.isclose(spoilt[:, 2], 0.4) & (np.abs(spoilt[:, :2]) < 1e-9).all(axis=1))
    spoilt[top, 2] -= 0.97 * 0.1
    (message,) = simulate(spoilt)
    assert re.match(r"body 'slab': the stable step is .* s, \d+x shorter than a regular mesh of the same count would "
                    r"give .* the worst element is tet \d+ at .* \(altitude 0.00212 m", message), message


def test_sharp_edges_lose_their_flat_caps_and_smooth_parts_reach_0_2(tmp_path, monkeypatch):
    """The meshing benchmark's cone (a sharp rim) and capsule at 8192 tets. Flat tets with all four
    vertices on the rim cannot be opened by moving a vertex: cut off (their volume given back by the
    boundary's move), the cone's worst quality goes from 0.12 to 0.18, where the issue asks 0.15 for parts
    with sharp features. The capsule's worst was 0.13 with only the neighbour-mean moves; the random
    moves of a vertex pinned by one flat tet bring it to 0.21 (asked: 0.2)."""
    from sandbox import bench
    from sandbox.mesh import generate, io

    surfaces = bench.meshing_surfaces()
    for name in ("cone", "capsule"):
        surfaces[name].export(tmp_path / f"{name}.obj")
    cone, capsule = (sb.shapes.MeshFile(tmp_path / f"{name}.obj") for name in ("cone", "capsule"))
    volume = io.SurfaceSolid.load(cone.path).volume
    mesh = tetrahedralize(cone, 8192)
    assert mesh.quality().min() >= 0.15
    assert mesh.volumes().sum() == pytest.approx(volume, rel=1e-9)
    assert tetrahedralize(capsule, 8192).quality().min() >= 0.2
    monkeypatch.setattr(generate, "CAP_QUALITY", 0.0)
    assert tetrahedralize(cone, 8192).quality().min() < 0.15


def test_a_plate_keeps_its_holes_and_a_thin_bracket_its_volume(tmp_path):
    """The meshing issue's two shapes, from the meshing benchmark. A 1 x 0.6 x 0.1 m plate with four
    holes of r = 8 cm at 2048 tets: volume within 3% (measured to rounding), and no tet inside a hole
    (centroids at least 1 cm off its axis' 8 cm; a filled hole would put centroids on the axis). A 4 cm
    thick L bracket asked for 512 tets: a warning that it is thinner than the spacing, more tets than
    asked, and its volume within 3%."""
    import warnings

    from sandbox import bench

    surfaces = bench.meshing_surfaces()
    surfaces["plate with holes"].export(tmp_path / "plate.obj")
    surfaces["thin bracket"].export(tmp_path / "bracket.obj")
    plate = tetrahedralize(sb.shapes.MeshFile(tmp_path / "plate.obj"), 2048)
    assert plate.volumes().sum() == pytest.approx(surfaces["plate with holes"].volume, rel=0.03)
    centroids = plate.vertices[plate.tets].mean(axis=1)
    for x in (-0.3, 0.3):
        for y in (-0.15, 0.15):
            assert np.hypot(centroids[:, 0] - x, centroids[:, 1] - y).min() > 0.07
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bracket = tetrahedralize(sb.shapes.MeshFile(tmp_path / "bracket.obj"), 512)
    assert any("thinner than the spacing" in str(w.message) for w in caught)
    assert bracket.tet_count > 1.15 * 512
    assert bracket.volumes().sum() == pytest.approx(surfaces["thin bracket"].volume, rel=0.03)


def test_the_fast_sorts_give_numpy_s_stable_orders_and_row_keys_keep_the_rows_order():
    """The fracture pass's sorts (packed int64 keys) against numpy's stable argsort, lexsort and row
    sort, on random data with many ties, and the fallback where a key and its index cannot share 63 bits.
    Exact equality: a different order would renumber vertices and change a run."""
    from sandbox.mesh.tetmesh import row_keys, sort_rows3, stable_order, triangle_size

    rng = np.random.default_rng(3)
    for n, limit in [(1, 1), (1000, 7), (50_000, 4096), (3000, 1 << 61)]:
        keys = rng.integers(0, limit, n)
        assert np.array_equal(stable_order(keys, limit), np.argsort(keys, kind="stable"))
    rows = rng.integers(0, 40, (20_000, 3)).astype(np.int32)
    assert np.array_equal(sort_rows3(rows), np.sort(rows, axis=1))
    for big in (False, True):
        cols = [rows[:, j].astype(np.int64) + (1 << 40 if big else 0) for j in range(3)]    # big: the rank path
        keys, limit = row_keys(*cols)
        assert keys.min() >= 0 and keys.max() < limit
        assert np.array_equal(stable_order(keys, limit), np.lexsort((cols[2], cols[1], cols[0])))
        same = keys[:, None] == keys[None, :200]
        assert np.array_equal(same, np.all(rows[:, None, :] == rows[None, :200, :], axis=2))
    tri = rng.normal(size=(501, 3, 3))
    assert triangle_size(tri) == pytest.approx(np.median(np.ptp(tri, axis=1).max(axis=1)), rel=1e-15)


def test_a_face_table_taken_to_some_tets_equals_the_table_made_for_them():
    """FaceTable.take (the fracture pass, after small fragments went to debris) against a fresh sort:
    the same faces, order, pairs and boundary."""
    from sandbox.mesh.tetmesh import FaceTable

    mesh = tetrahedralize(sb.shapes.Box(size=(0.4, 0.2, 0.2)), 512)
    rng = np.random.default_rng(2)
    table = FaceTable(mesh.tets)
    for share in (0.9, 0.5, 0.1):
        keep = rng.random(len(mesh.tets)) < share
        taken, fresh = table.take(keep), FaceTable(mesh.tets[keep])
        np.testing.assert_array_equal(taken.faces, fresh.faces)
        np.testing.assert_array_equal(taken.order, fresh.order)
        np.testing.assert_array_equal(taken.same, fresh.same)
        for a, b in zip(taken.boundary(), fresh.boundary()):
            np.testing.assert_array_equal(a, b)
