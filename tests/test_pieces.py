"""Pre-split render pieces: they tile the body, are bound to live tets, follow rigid motion exactly,
go with their side when the body splits, vanish with their tet into debris, are cached, and draw."""
import math

import numpy as np
import pytest

import sandbox as sb
from sandbox import pieces as P
from sandbox.mesh.generate import tetrahedralize

from conftest import rng

BOX = sb.shapes.Box(size=(0.6, 0.2, 0.4), center=(0.1, -0.2, 0.5))


def piece_set(shape, elements=128, count=200, **kw):
    mesh = tetrahedralize(shape, elements)
    return mesh, P.make_pieces(shape, mesh, sb.Pieces(count=count, **kw), body=0, name="b", tet_offset=0)


def test_box_pieces_tile_the_box_exactly():
    """A box is split exactly (seeds mirrored across its faces): the volumes sum to the box's to
    rounding (1e-12 relative), and every point of the box lies in exactly one piece (each piece is a
    convex cell: inside all of its face planes, to 1e-12 m)."""
    from scipy.spatial import ConvexHull

    mesh, ps = piece_set(BOX)
    assert ps.count == 200
    assert abs(ps.volume.sum() / BOX.volume - 1.0) < 1e-12
    for i in range(ps.count):       # each piece is a closed outward-wound surface of its own volume
        v, f = ps.mesh(i)
        assert math.isclose(P.volume_centroid(v, f)[0], ps.volume[i], rel_tol=1e-12)
    lo, hi = np.array(BOX.center) - np.array(BOX.size) / 2, np.array(BOX.center) + np.array(BOX.size) / 2
    points = rng(1).uniform(lo, hi, size=(3000, 3))
    hits = np.zeros(len(points), dtype=int)
    for i in range(ps.count):
        eq = ConvexHull(ps.mesh(i)[0]).equations
        hits += ((points @ eq[:, :3].T + eq[:, 3]) <= 1e-12).all(axis=1)
    assert (hits == 1).all(), np.bincount(hits)
    # Faces on the box's surface are outer faces; the rest are cut faces with a neighbour.
    c = ps.vertices[ps.faces].mean(axis=1)
    on_surface = (np.isclose(c, lo, atol=1e-12) | np.isclose(c, hi, atol=1e-12)).any(axis=1)
    assert np.array_equal(on_surface, ~ps.face_interior)


@pytest.mark.parametrize("shape, expected", [
    (sb.shapes.Sphere(radius=0.25, center=(0, 0, 1)), None),
    (sb.shapes.Cylinder(radius=0.1, height=0.5, axis=(1, 1, 0)), None),
    ("vase", None),
])
def test_curved_and_file_surfaces_are_tiled_by_their_pieces(shape, expected):
    """Spheres, cylinders (tessellated finely) and a MeshFile (its own surface) are cut cell by cell
    with manifold3d: the pieces' volumes sum to the surface's volume (1e-9: the booleans' rounding) and
    to the true solid's within 1% (the tessellation: 0.2% for these)."""
    import trimesh

    if shape == "vase":
        from pathlib import Path

        shape = sb.shapes.MeshFile(Path(__file__).parents[1] / "scenes" / "assets" / "vase.obj")
        true_volume = None
    else:
        true_volume = shape.volume
    mesh, ps = piece_set(shape, elements=256, count=150)
    vertices, faces, _ = P.body_surface(shape, mesh)
    surface_volume = trimesh.Trimesh(vertices, faces).volume
    assert ps.count > 100
    assert abs(ps.volume.sum() / surface_volume - 1.0) < 1e-9
    if true_volume is not None:
        assert abs(ps.volume.sum() / true_volume - 1.0) < 0.01
    assert ps.face_interior.any() and not ps.face_interior.all()


def test_every_piece_is_bound_to_a_live_tet_that_holds_its_centroid(cpu):
    """At build every piece is bound to a tet of its own body that contains its centroid (the box's
    tets fill the box exactly: barycentric coordinates >= -1e-9), so piece_pos is the centroid."""
    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.3, 0.3, 0.3), center=(-1, 0, 0)), material=sb.materials.RUBBER,
                   elements=64, name="plain")
    scene.add_body(BOX, material=sb.materials.CONCRETE, elements=128, pieces=sb.Pieces(count=300), name="cut")
    sim = sb.Simulation(scene)
    ps = sim.pieces("cut")
    assert sim.pieces("plain") is None and sim.pieces(1) is ps
    body = sim.model.bodies[1]
    assert ((ps.tet >= body.tet_start) & (ps.tet < body.tet_stop)).all()
    assert ps.bary.min() >= -1e-9
    snap = sim.snapshot()
    assert snap["piece_pos"].shape == (300, 3) and snap["piece_quat"].shape == (300, 4)
    assert (snap["piece_body"] == 1).all() and snap["piece_alive"].all()
    assert np.array_equal(snap["tets"][snap["piece_tet"]], sim.topology.tets[ps.tet])
    assert np.abs(snap["piece_pos"] - ps.centroid).max() < 1e-12
    assert np.allclose(snap["piece_quat"], [1, 0, 0, 0], atol=1e-12)
    with pytest.raises(sb.BadInput, match="body must be one of"):
        sim.pieces("nope")


def test_a_rigidly_moved_body_draws_its_pieces_where_the_rigid_motion_puts_them(cpu):
    """Positions Q X + t give every tet F = Q, so each piece's rotation is Q and its vertices land at
    Q X + t: to 1e-9 of the body's size (rounding only)."""
    from sandbox.render.draw import SceneDrawer

    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(BOX, material=sb.materials.CONCRETE, elements=128, pieces=sb.Pieces(count=200))
    sim = sb.Simulation(scene)
    ps = sim.pieces(0)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    angle = 2.4     # past 90 degrees, so the quaternion's pivot is not w
    K = np.cross(np.eye(3), axis)
    Q = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    t = np.array([1.5, -0.7, 2.0])
    sim.state.set_positions(sim.model.rest_pos @ Q.T + t)
    snap = sim.snapshot()
    size = float(np.linalg.norm(BOX.size))
    assert np.abs(P.rotation_matrix(snap["piece_quat"]) - Q).max() < 1e-9
    placed = P.world_vertices(ps, snap["piece_pos"], P.rotation_matrix(snap["piece_quat"]))
    assert np.abs(placed - (ps.vertices @ Q.T + t)).max() < 1e-9 * size
    # And the drawer draws exactly those triangles (the outer ones: the cut faces are shut).
    frame = SceneDrawer(sim).frame(snap)
    outer = (ps.vertices @ Q.T + t)[ps.faces[~ps.face_interior]]
    assert len(frame.corners) == len(outer)
    assert np.abs(np.sort(frame.corners.reshape(-1), axis=0) - np.sort(outer.reshape(-1))).max() < 1e-9 * size


def test_quaternions_round_trip_for_every_pivot():
    """quaternion(R) and rotation_matrix(q) are inverse to 1e-12, at angles near 0, 90 and 180
    degrees about random axes (each branch of Shepperd's pivot), with w >= 0."""
    r = rng(3)
    axes = r.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([r.uniform(0, 1e-6, 100), r.uniform(0, np.pi, 200), np.pi - r.uniform(0, 1e-6, 100)])
    q = np.column_stack([np.cos(angles / 2), axes * np.sin(angles / 2)[:, None]])
    R = P.rotation_matrix(q)
    assert np.abs(np.einsum("nij,nkj->nik", R, R) - np.eye(3)).max() < 1e-12
    back = P.quaternion(R)
    assert (back[:, 0] >= 0).all()
    assert np.abs(P.rotation_matrix(back) - R).max() < 1e-12


def test_a_body_that_splits_moves_each_piece_with_its_side(cpu):
    """A weak block pulled apart (v = +-0.5 m/s in x, no gravity) breaks; each piece then moves with the
    fragment of its tet: its displacement is within 10% of the gap between the end fragments of its own
    fragment's mean displacement."""
    weak = sb.Material(name="weak", E=1e7, nu=0.25, density=1000.0, tensile_strength=2e4, fracture_energy=0.5)
    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.4, 0.1, 0.1)), material=weak, elements=96,
                   velocity=lambda p: np.column_stack([np.sign(p[:, 0]) * 0.5, 0 * p[:, 0], 0 * p[:, 0]]),
                   pieces=sb.Pieces(count=150), debris=None)
    sim = sb.Simulation(scene)
    sim.advance(0.06)
    snap = sim.snapshot()
    frag = snap["fragment_id"]
    assert frag.max() >= 1, "the block should have broken"
    ps = sim.pieces(0)
    x, rest = snap["vertex_pos"], sim.model.rest_pos[snap["vertex_origin"]]
    disp = np.array([(x - rest)[np.unique(snap["tets"][frag == k])].mean(axis=0) for k in range(frag.max() + 1)])
    # the fragments at the two ends (it may break at one cross-section or at several)
    cx = sim.model.rest_pos[sim.model.tets].mean(axis=1)[:, 0]
    big = frag[[np.argmin(cx), np.argmax(cx)]]
    gap = np.linalg.norm(disp[big[0]] - disp[big[1]])
    assert gap > 0.03    # they have separated (0.06 s at 1 m/s apart, less the time to break)
    own = frag[snap["piece_tet"]]
    moved = snap["piece_pos"] - ps.centroid
    for k in big:
        sel = own == k
        assert sel.sum() > 10
        assert np.linalg.norm(moved[sel] - disp[k], axis=1).max() < 0.1 * gap


def test_pieces_of_a_tet_turned_into_debris_disappear(cpu):
    """A piece whose tet is converted to debris is no longer alive, and none of its triangles is drawn."""
    from sandbox.render.draw import SceneDrawer

    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(BOX, material=sb.materials.CONCRETE, elements=128, pieces=sb.Pieces(count=200))
    sim = sb.Simulation(scene)
    drawer = SceneDrawer(sim)
    ps = sim.pieces(0)
    piece = ps.face_piece[np.flatnonzero(~ps.face_interior)[0]]     # a piece on the body's surface
    gone = ps.tet[piece]
    sim.topology.alive[gone] = False      # as the debris conversion leaves it
    snap = sim.snapshot()
    assert not snap["piece_alive"][ps.tet == gone].any() and snap["piece_alive"][ps.tet != gone].all()
    frame = drawer.frame(snap)
    # None of the outer faces of its pieces is drawn (their cut faces coincide with the neighbours').
    dead_faces = np.isin(ps.face_piece, np.flatnonzero(ps.tet == gone)) & ~ps.face_interior
    dead = P.world_vertices(ps, snap["piece_pos"], P.rotation_matrix(snap["piece_quat"]))[
        ps.faces[dead_faces]].mean(axis=1)
    drawn = frame.corners.mean(axis=1)
    assert np.min(np.linalg.norm(drawn[:, None] - dead[None], axis=2), axis=0).min() > 1e-9
    # The neighbours' cut faces towards them now show, in the interior colour.
    interior = sb.materials.srgb_to_linear(sb.materials.CONCRETE.interior_color)
    towards = np.isin(ps.face_neighbour, np.flatnonzero(ps.tet == gone)) & (ps.tet[ps.face_piece] != gone)
    assert towards.any()
    assert np.isclose(frame.face_color, interior).all(axis=1).sum() >= towards.sum()


def test_an_intact_body_with_pieces_looks_like_the_body_without(cpu):
    """At rest the pieces' outer faces cover the body's surface and the cut faces are hidden: the image
    differs from the tets' own surface by less than 2 levels on average (edges rasterize differently)."""
    from sandbox.render.draw import SceneDrawer
    from sandbox.render.renderer import Renderer

    images = []
    for pieces in (None, sb.Pieces(count=300)):
        scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
        scene.add_ground()
        scene.add_body(sb.shapes.Box(size=(0.6, 0.2, 0.4), center=(0, 0, 0.2)), material=sb.materials.CONCRETE,
                       elements=128, pieces=pieces)
        scene.add_camera(eye=(1.2, -1.5, 0.8), target=(0, 0, 0.2), fov=40)
        sim = sb.Simulation(scene)
        drawer = SceneDrawer(sim)
        images.append(Renderer(320, 180).render(drawer.frame(sim.snapshot()), drawer.view(320, 180)).astype(float))
    diff = np.abs(images[0] - images[1])
    assert diff.mean() < 2.0, diff.mean()


def test_the_split_is_cached_and_keyed_by_what_makes_it(monkeypatch, tmp_path):
    """The second build of the same body, count and seed reads the split from the cache (splitting is
    not called again); another seed is split anew; cache=False never writes."""
    monkeypatch.setenv("SANDBOX_CACHE", str(tmp_path))
    first = piece_set(BOX, count=50)[1]
    assert len(list((tmp_path / "pieces").glob("*.npz"))) == 1
    real = P.split
    monkeypatch.setattr(P, "split", lambda *a, **k: (_ for _ in ()).throw(AssertionError("split again")))
    again = piece_set(BOX, count=50)[1]
    assert np.array_equal(first.vertices, again.vertices) and np.array_equal(first.face_neighbour, again.face_neighbour)
    with pytest.raises(AssertionError, match="split again"):
        piece_set(BOX, count=50, seed=1)
    monkeypatch.setattr(P, "split", real)
    piece_set(BOX, count=50, seed=2, cache=False)
    assert len(list((tmp_path / "pieces").glob("*.npz"))) == 1


def test_density_clusters_the_pieces():
    """A density weighting one end tenfold puts most of the pieces' count there: smaller pieces."""
    _, ps = piece_set(BOX, count=200, density=lambda p: np.where(p[:, 0] > 0.1, 10.0, 1.0))
    right = ps.centroid[:, 0] > 0.1
    assert right.sum() > 0.75 * ps.count
    assert ps.volume[right].mean() < 0.5 * ps.volume[~right].mean()


@pytest.mark.parametrize("kw, match", [
    ({"count": 0}, "Pieces.count must be an integer in"), ({"count": 2.5}, "Pieces.count"),
    ({"seed": -1}, "Pieces.seed"), ({"method": "slices"}, "Pieces.method must be one of voronoi"),
    ({"interior_color": (2, 0, 0)}, "interior_color"), ({"density": 3}, "Pieces.density must be a function"),
])
def test_bad_pieces_settings_are_named(kw, match):
    with pytest.raises(sb.BadInput, match=match):
        sb.Pieces(**kw)


def test_a_bad_density_is_named():
    with pytest.raises(sb.BadInput, match="Pieces.density must return finite weights"):
        piece_set(BOX, count=20, density=lambda p: np.ones(3))
    with pytest.raises(sb.BadInput, match="Pieces.density must map rest positions"):
        piece_set(BOX, count=20, density=lambda p: "x")


def test_render_draws_pieces_from_the_command_line(tmp_path, capsys):
    """`sandbox render --pieces N` draws every breakable body as N pieces and the JSON counts them; a
    bad count is a one-line error (exit 2)."""
    import json

    from sandbox.cli import main

    out = tmp_path / "w.png"
    assert main(["render", "wall_impact", "--elements", "64", "--pieces", "120", "--still", "0", "--size", "64x48",
                 "--out", str(out)]) == 0
    metrics = json.loads(out.with_suffix(".json").read_text())
    assert out.stat().st_size > 500 and 100 <= metrics["pieces"] <= 120 and metrics["pieces_drawn"] == metrics["pieces"]
    assert main(["render", "wall_impact", "--pieces", "-3", "--still", "0"]) == 2
    assert "--pieces" in capsys.readouterr().err


def test_outer_faces_of_a_curved_body_are_shaded_smooth_across_pieces(cpu):
    """On a sphere drawn as pieces the outer corner normals are the sphere's radial direction to 0.5
    degrees (averaged over the faces around each surface vertex, across piece seams); flat facet normals
    of the 5120-triangle tessellation would be off by up to about 2 degrees at the corners."""
    from sandbox.render.draw import SceneDrawer

    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
    centre = np.array([0.0, 0.0, 1.0])
    scene.add_body(sb.shapes.Sphere(radius=0.25, center=tuple(centre)), material=sb.materials.CONCRETE,
                   elements=256, pieces=sb.Pieces(count=150))
    sim = sb.Simulation(scene)
    frame = SceneDrawer(sim).frame(sim.snapshot())
    radial = frame.corners - centre
    radial /= np.linalg.norm(radial, axis=2, keepdims=True)
    outer = np.linalg.norm(frame.corners - centre, axis=2).min(axis=1) > 0.25 * (1 - 1e-3)   # on the surface
    assert outer.sum() > 1000
    cos = np.einsum("fki,fki->fk", frame.corner_normals[outer], radial[outer])
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.5
    p = frame.corners[outer]
    flat = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flat /= np.linalg.norm(flat, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(np.einsum("fi,fki->fk", flat, radial[outer]), -1, 1))).max() > 1.0
