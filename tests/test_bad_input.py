"""A corpus of bad input, generated from tables (field x bad value): every bad API call raises BadInput
naming its field, and every bad command line exits 2 with one line naming the flag or the value;
nothing tracebacks, hangs or is silently accepted."""
import math
import re

import numpy as np
import pytest

import sandbox as sb
from sandbox.errors import BadInput

NOT_NUMBERS = [True, "1", None, [1.0], {"a": 1}]
NOT_FINITE = [math.nan, math.inf, -math.inf]
NOT_VECTORS = [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), "abc", (1.0, "b", 3.0), (1.0, math.nan, 0.0), 5.0, None,
               (True, 0.0, 0.0)]


def ok_material(**kw):
    return sb.Material(**({"E": 1e9, "nu": 0.3, "density": 1000.0} | kw))


def scene_with_body(**kw):
    scene = sb.Scene(name="t", duration=0.1)
    args = {"shape": sb.shapes.Box(size=(0.2, 0.2, 0.2)), "material": sb.materials.CONCRETE, "elements": 64} | kw
    scene.add_body(args.pop("shape"), **args)
    return scene


def scene_with_impactor(**kw):
    scene = sb.Scene(name="t", duration=0.1)
    args = {"shape": sb.shapes.Sphere(radius=0.1), "material": sb.materials.STEEL} | kw
    scene.add_impactor(args.pop("shape"), **args)
    return scene


# (what, field named in the message, call, bad values)
TABLE = [
    ("Material", "E", lambda v: ok_material(E=v), NOT_NUMBERS + NOT_FINITE + [0.0, -1.0, 1e300 * 1e10]),
    ("Material", "nu", lambda v: ok_material(nu=v), NOT_NUMBERS + NOT_FINITE + [0.5, -1.0, 0.7]),
    ("Material", "density", lambda v: ok_material(density=v), NOT_NUMBERS + NOT_FINITE + [0.0, -5.0]),
    ("Material", "tensile_strength", lambda v: ok_material(tensile_strength=v), NOT_NUMBERS + [math.nan, 0.0, -1.0]),
    ("Material", "compressive_strength", lambda v: ok_material(compressive_strength=v), [True, "x", math.nan, 0.0]),
    ("Material", "fracture_energy", lambda v: ok_material(fracture_energy=v), [True, "x", math.nan, 0.0, -1.0]),
    ("Material", "damping", lambda v: ok_material(damping=v), NOT_NUMBERS + [math.nan, -1e-3, 1.0]),
    ("Material", "restitution", lambda v: ok_material(restitution=v), [True, "x", math.nan, -0.1, 1.1]),
    ("Material", "friction", lambda v: ok_material(friction=v), [True, "x", math.nan, -0.1, 11.0]),
    ("Material", "color", lambda v: ok_material(color=v), [(1.0, 0.0), (2.0, 0.0, 0.0), "red", None, (0.1, "a", 0.2)]),
    ("Material", "name", lambda v: ok_material(name=v), ["", None, 3]),
    ("Box", "size", lambda v: sb.shapes.Box(size=v), NOT_VECTORS + [(0.0, 1.0, 1.0), (-1.0, 1.0, 1.0)]),
    ("Box", "center", lambda v: sb.shapes.Box(center=v), NOT_VECTORS),
    ("Sphere", "radius", lambda v: sb.shapes.Sphere(radius=v), NOT_NUMBERS + NOT_FINITE + [0.0, -1.0]),
    ("Sphere", "center", lambda v: sb.shapes.Sphere(center=v), NOT_VECTORS),
    ("Cylinder", "radius", lambda v: sb.shapes.Cylinder(radius=v), [True, "1", math.nan, 0.0]),
    ("Cylinder", "height", lambda v: sb.shapes.Cylinder(height=v), [True, "1", math.inf, -2.0]),
    ("Cylinder", "axis", lambda v: sb.shapes.Cylinder(axis=v), ["w", (0.0, 0.0, 0.0), (1.0, 0.0), None]),
    ("MeshFile", "path", lambda v: sb.shapes.MeshFile(v), ["/no/such/file.obj"]),
    ("MeshFile", "scale", lambda v: sb.shapes.MeshFile(__file__, scale=v), [True, 0.0, -1.0, math.nan, "2"]),
    ("MeshFile", "center", lambda v: sb.shapes.MeshFile(__file__, center=v), [v for v in NOT_VECTORS if v is not None]),
    ("TetFile", "scale", lambda v: sb.shapes.TetFile(__file__, scale=v), [True, 0.0, math.inf]),
    ("TetFile", "center", lambda v: sb.shapes.TetFile(__file__, center=v), [v for v in NOT_VECTORS if v is not None]),
    ("Scene", "name", lambda v: sb.Scene(name=v, duration=1.0), ["", None, 5]),
    ("Scene", "duration", lambda v: sb.Scene(name="t", duration=v), NOT_NUMBERS + NOT_FINITE + [0.0, -1.0, 4000.0]),
    ("Scene", "gravity", lambda v: sb.Scene(name="t", duration=1.0, gravity=v), NOT_VECTORS),
    ("Scene", "seed", lambda v: sb.Scene(name="t", duration=1.0, seed=v), [True, -1, 1.5, "0", None]),
    ("Scene", "gravity_mode", lambda v: sb.Scene(name="t", duration=1.0, gravity_mode=v), ["up", None, 1]),
    ("Scene", "particle_budget", lambda v: sb.Scene(name="t", duration=1.0, particle_budget=v), [True, -1, 1.5, 10**9]),
    ("Scene", "body_contact", lambda v: sb.Scene(name="t", duration=1.0, body_contact=v), ["no", 0, None]),
    ("Scene", "air_drag", lambda v: sb.Scene(name="t", duration=1.0, air_drag=v), ["yes", 1, None]),
    ("Ground", "height", lambda v: sb.Ground(height=v), [True, "0", math.nan, math.inf]),
    ("Ground", "friction", lambda v: sb.Ground(friction=v), [True, "0.5", math.nan, -1.0, 11.0]),
    ("Ground", "restitution", lambda v: sb.Ground(restitution=v), [True, math.nan, -0.5, 2.0]),
    ("Ground", "depth", lambda v: sb.Ground(depth=v), [True, 0.0, -1.0, math.inf]),
    ("Ground", "material", lambda v: sb.Ground(material=v), ["concrete", 3]),
    ("Camera", "fov", lambda v: sb.Camera(eye=(1, 1, 1), target=(0, 0, 0), fov=v), [True, "40", math.nan, 0.5, 171.0]),
    ("Camera", "eye", lambda v: sb.Camera(eye=v, target=(0, 0, 0)), NOT_VECTORS[:-2]),
    ("Camera", "target", lambda v: sb.Camera(eye=(1, 1, 1), target=v), [(1.0, 1.0, 1.0), "abc", (1.0, 2.0)]),
    ("Camera", "path", lambda v: sb.Camera(path=v), [3, lambda t: None, lambda t: ((0, 0, 0), (0, 0, 0))]),
    ("Fracture", "direction_jitter", lambda v: sb.Fracture(direction_jitter=v), [True, "5", math.nan, -1.0, 91.0]),
    ("Fracture", "strength_spread", lambda v: sb.Fracture(strength_spread=v), [True, math.nan, -0.1, 1.0]),
    ("Fracture", "check_every", lambda v: sb.Fracture(check_every=v), [True, 0, 2.5, 10**6]),
    ("Fracture", "model", lambda v: sb.Fracture(model=v), ["cohesive", 1]),
    ("Fracture", "criterion", lambda v: sb.Fracture(criterion=v), ["rankine", None]),
    ("Debris", "m", lambda v: sb.Debris(m=v), [True, "1", math.nan, 0.0, 3.5]),
    ("Debris", "dust_ratio", lambda v: sb.Debris(dust_ratio=v), [True, 0.0, 1.0, math.nan]),
    ("Debris", "threshold", lambda v: sb.Debris(threshold=v), [True, 0.5, math.nan]),
    ("Debris", "max_per_element", lambda v: sb.Debris(max_per_element=v), [True, 0, 2.5, 5000]),
    ("Debris", "min_fragment_tets", lambda v: sb.Debris(min_fragment_tets=v), [True, -1, 1.5]),
    ("Debris", "spread", lambda v: sb.Debris(spread=v), [True, -0.1, 1.5, math.nan]),
    ("Pieces", "count", lambda v: sb.Pieces(count=v), [True, 0, 2.5, "100", 10**6]),
    ("Pieces", "seed", lambda v: sb.Pieces(seed=v), [True, -1, 0.5]),
    ("Pieces", "method", lambda v: sb.Pieces(method=v), ["slices", None]),
    ("Pieces", "cache", lambda v: sb.Pieces(cache=v), ["yes", 1]),
    ("SceneParams", "elements", lambda v: sb.SceneParams(elements=v), [True, 0, 4, 2.5, "64", 10**8]),
    ("SceneParams", "seed", lambda v: sb.SceneParams(seed=v), [True, -1, 1.5]),
    ("SceneParams", "values", lambda v: sb.SceneParams(values=v), [["speed"], {"2x": 1}, {"a b": 1}]),
    ("add_body", "material", lambda v: scene_with_body(material=v), ["concrete", None]),
    ("add_body", "elements", lambda v: scene_with_body(elements=v), [True, 3, 1.5, None]),
    ("add_body", "velocity", lambda v: scene_with_body(velocity=v), NOT_VECTORS),
    ("add_body", "angular_velocity", lambda v: scene_with_body(angular_velocity=v), NOT_VECTORS[:4]),
    ("add_body", "pinned", lambda v: scene_with_body(pinned=v), [True, "bottom"]),
    ("add_body", "fracture", lambda v: scene_with_body(fracture=v), ["cohesive", 1]),
    ("add_body", "debris", lambda v: scene_with_body(debris=v), ["none", 1]),
    ("add_body", "pieces", lambda v: scene_with_body(pieces=v), [100, "voronoi"]),
    ("add_body", "support_motion", lambda v: scene_with_body(support_motion=v, pinned=lambda p: p[:, 2] < 0), [3, lambda t: "x"]),
    ("add_body", "shape", lambda v: scene_with_body(shape=v), ["box", None, 3]),
    ("add_impactor", "shape", lambda v: scene_with_impactor(shape=v), [sb.shapes.MeshFile(__file__), "ball"]),
    ("add_impactor", "material", lambda v: scene_with_impactor(material=v), ["steel", None]),
    ("add_impactor", "position", lambda v: scene_with_impactor(position=v), NOT_VECTORS[:-2]),
    ("add_impactor", "velocity", lambda v: scene_with_impactor(velocity=v), NOT_VECTORS[:-2]),
    ("add_impactor", "path", lambda v: scene_with_impactor(kinematic=True, path=v), [None, 3, lambda t: (0, 0)]),
    ("add_impactor", "pivot", lambda v: scene_with_impactor(pivot=v, position=(0, 0, 1)), [(0.0, 0.0, 1.0), "x"]),
]
CASES = [pytest.param(call, field, value, id=f"{what}.{field}={value!r}"[:80])
         for what, field, call, values in TABLE for value in values]


def test_the_api_corpus_is_large():
    assert len(CASES) >= 150


@pytest.mark.parametrize("call, field, value", CASES)
def test_a_bad_api_value_is_bad_input_naming_its_field(call, field, value):
    with pytest.raises(BadInput) as info:
        call(value)
    message = str(info.value)
    assert field.split(".")[-1].split("_")[0] in message or field in message, message
    assert "\n" not in message.strip()


def test_numpy_scalars_are_numbers():
    m = sb.Material(E=np.float32(1e9), nu=np.float64(0.25), density=np.int64(2000))
    assert (m.E, m.density) == (1e9, 2000) and type(m.E) is float and type(m.density) is int
    assert sb.shapes.Sphere(radius=np.float32(0.5)).radius == 0.5
    assert sb.Debris(max_per_element=np.int32(8)).max_per_element == 8
    assert sb.SceneParams(elements=np.int64(64)).elements == 64


# (flag and value, text the error line must contain); each is one command line
CLI = []
for command in ("render", "compare", "play"):
    CLI += [([command, "--elements", v], "--elements") for v in ("0", "-5", "abc", "1.5", "")]
    CLI += [([command, "--size", v], "--size") for v in ("100", "0x0", "axb", "10x10", "99999x10", "1280x")]
    CLI += [([command, "--seed", v], "--seed") for v in ("-1", "x", "1.5")]
    CLI += [([command, "--arch", v], "--arch") for v in ("gpu", "tpu", "")]
    CLI += [([command, "--fps", v], "--fps") for v in ("0", "-3", "ten", "2.5")]
    CLI += [([command, "no_such_scene"], "unknown scene"), ([command, "/etc/passwd"], "not a Python file"),
            ([command, "/no/such/dir/s.py"], "scene file not found")]
for command in ("render", "compare"):
    CLI += [([command, "--seconds", v], "--seconds") for v in ("0", "-1", "x", "nan", "inf")]
    CLI += [([command, "--param", v], "--param") for v in ("speed", "=3", "2x=1", "speed=")]
    CLI += [([command, "--param", "sped=3"], "no parameter 'sped'"), ([command, "--param", "speed=fast"], "speed")]
    CLI += [([command, "--pieces", v], "--pieces") for v in ("-1", "x", "2.5")]
CLI += [(["render", "--still", v], "--still") for v in ("-1", "x", "nan", "5000")]
CLI += [(["render", "--color", v], "--color") for v in ("red", "")]
CLI += [(["render", "--still", "0", "--frames", "frames"], "--frames and --still")]
CLI += [(["render", "--out", v], "--out") for v in ("x.avi", "/proc/x.mp4", "recordings")]
CLI += [(["render", "--export", v], "export") for v in ("x.obj", "x", "/proc/x.usdc")]
CLI += [(["render", "--frames", "/proc/x"], "frames")]
CLI += [(["compare", "--scaling", v], "scaling") for v in ("sideways", "")]
CLI += [(["compare", "--fracture", v], "fracture") for v in ("plastic", "")]
CLI += [(["compare", "--seeds", v], "--seeds") for v in ("-1", "a", "")]
CLI += [(["compare", "--jobs", v], "--jobs") for v in ("0", "-2", "x")]
CLI += [(["compare", "--elements", v], "--elements") for v in ("64,x", "64,,3", "4")]
CLI += [(["bench", "--elements", v], "--elements") for v in ("0", "x", "3")]
CLI += [(["bench", "--seconds", v], "--seconds") for v in ("0", "-1", "x", "inf", "nan")]
CLI += [(["bench", "--json", v], "--json") for v in ("/proc/x.json", "recordings")]
CLI += [(["play", "--frames", v], "--frames") for v in ("0", "x", "-1")]
CLI += [(["render", "--pieces", "200000"], "--pieces"), (["compare", "--pieces", "200000"], "pieces"),
        (["render", "--export", ""], "export must end"), (["render", "--out", ""], "--out"),
        (["compare", "--out", "/proc/x"], "--out"), (["compare", "--out", ""], "--out"), (["compare", "--size", "1x1"], "--size"),
        (["render", "--seed", ""], "--seed"), (["play", "--param", "x"], "--param"),
        (["bench", "--json", ""], "--json"), (["render", "--still", "0", "--out", "/proc/y.png"], "--out"),
        (["render", "--param", "speed=1", "--param", "speed=2"], "given twice")]
CLI += [(["nonsense"], "invalid choice"), ([], "required"), (["render", "--bogus"], "unrecognized"),
        (["scenes", "extra"], "unrecognized")]


def test_the_command_line_corpus_is_large():
    assert len(CLI) >= 150


@pytest.mark.parametrize("argv, expected", [pytest.param(a, e, id=" ".join(a)[:70] or "(none)") for a, e in CLI])
def test_a_bad_command_line_exits_2_with_one_line(argv, expected, capsys, tmp_path, monkeypatch):
    from sandbox.cli import main

    import time

    monkeypatch.chdir(tmp_path)
    (tmp_path / "recordings").mkdir()
    start = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - start < 30.0, "a bad command line must be refused before any work"
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("sandbox: error:") and expected in err, err


def test_a_stable_step_below_the_floor_names_the_body_and_its_worst_tet(cpu):
    """A 1 um steel cube has a stable step of 4e-16 s: refused before any step, naming the body and the
    tet that sets the step, instead of running for days."""
    scene = sb.Scene(name="t", duration=1.0)
    scene.add_body(sb.shapes.Box(size=(1e-6, 1e-6, 1e-6)), material=sb.materials.STEEL, elements=64, name="speck")
    with pytest.raises(BadInput, match=r"body 'speck': its stable time step is .* below the floor of 1e-09 s \(tet \d+"):
        sb.Simulation(scene)


def test_a_long_run_says_what_it_will_cost(cpu):
    """Before a run that would take over a minute, one line with substeps x elements and the time at the
    benchmark's rate; nothing for a short one."""
    from sandbox.run import cost_note

    sim = sb.Simulation(sb.load_scene("wall_impact").build(sb.SceneParams(elements=64)))
    assert cost_note(sim, 0.01) == ""
    note = cost_note(sim, 3000.0)
    substeps = math.ceil(3000.0 / sim.dt)
    assert f"{substeps:,} substeps x {sim.model.tet_count:,} tets" in note and "about" in note


def test_a_surface_of_shells_side_by_side_meshes_as_pieces_of_one_body(tmp_path):
    """Two closed spheres side by side used to mesh as the larger one alone (half the mass gone, no
    word); now each shell is a piece of the body, said in one line, and both keep their volume. A hollow
    ball (a shell inside another) is one piece with its cavity."""
    import warnings

    import trimesh

    from sandbox.mesh.generate import tetrahedralize
    from sandbox.mesh.tetmesh import face_components

    a = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    b = a.copy()
    b.apply_translation([0.6, 0.0, 0.0])
    trimesh.util.concatenate([a, b]).export(tmp_path / "two.obj")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        two = tetrahedralize(sb.shapes.MeshFile(tmp_path / "two.obj"), 256)
    said = [str(w.message) for w in caught]
    assert sum("2 separate parts, meshed as 2 pieces of one body" in line for line in said) == 1
    assert int(face_components(two.tets).max()) + 1 == 2
    left = two.vertices[two.tets].mean(axis=1)[:, 0] < 0.3
    # Each piece holds its sphere's share (the restored volume is split between them to the lattice's
    # asymmetry: 5%), and together the two tessellated spheres' volume, to rounding.
    assert two.volumes()[left].sum() == pytest.approx(a.volume, rel=0.05)
    assert two.volumes()[~left].sum() == pytest.approx(a.volume, rel=0.05)
    assert two.volumes().sum() == pytest.approx(2 * a.volume, rel=1e-7)
    inner = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    inner.invert()
    outer = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    trimesh.util.concatenate([outer, inner]).export(tmp_path / "hollow.obj")
    hollow = tetrahedralize(sb.shapes.MeshFile(tmp_path / "hollow.obj"), 256)
    assert int(face_components(hollow.tets).max()) + 1 == 1
    assert hollow.volumes().sum() == pytest.approx(outer.volume + inner.volume, rel=1e-7)   # inner < 0
    # The cavity's shell wound outward like the solid's (a common slip): still a cavity, by nesting.
    inner.invert()
    trimesh.util.concatenate([outer, inner]).export(tmp_path / "hollow_out.obj")
    hollow = tetrahedralize(sb.shapes.MeshFile(tmp_path / "hollow_out.obj"), 256)
    assert hollow.volumes().sum() == pytest.approx(outer.volume - inner.volume, rel=1e-7)


def test_a_mesh_that_loses_volume_says_so_and_the_metrics_carry_it(cpu, tmp_path, monkeypatch):
    """`volume_error` is the meshed volume over the shape's, minus 1. A 64-tet lattice sphere used to hold
    73% of the ball; its boundary now moves out to hold all of it, and a box meshes exactly: neither warns.
    A 2 cm plate asked for 64 elements cannot be filled by whole cells (the boundary may move out by half
    a spacing at most); with the thin-part refinement turned off it keeps a small share, and a warning
    says how much."""
    import warnings

    import trimesh

    monkeypatch.setattr("sandbox.mesh.generate.THIN_MAX_FACTOR", 0)

    trimesh.creation.box((1.0, 1.0, 0.02)).export(tmp_path / "plate.obj")
    plate = sb.shapes.MeshFile(tmp_path / "plate.obj")
    cases = ((sb.shapes.Sphere(radius=0.3), 4 / 3 * np.pi * 0.027, False), (sb.shapes.Box(size=(1, 1, 1)), 1.0, False),
             (plate, 0.02, True))
    for shape, true, expect_warning in cases:
        scene = sb.Scene(name="t", duration=0.1)
        scene.add_body(shape, material=sb.materials.RUBBER, elements=64, name="b")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sim = sb.Simulation(scene)
        error = sim.metrics()["volume_error"]["b"]
        assert error == pytest.approx(sim.model.tet_rest_volume.sum() / true - 1, abs=1e-9)
        said = [str(w.message) for w in caught if "of the shape's volume" in str(w.message)]
        if expect_warning:
            assert error < -0.2 and len(said) == 1 and f"{100 * (1 + error):.1f}%" in said[0]
        else:
            assert abs(error) < 1e-9 and not said


def test_surface_defects_are_named_and_repaired_in_one_line(tmp_path):
    """A surface that is not a closed 2-manifold is meshed by winding numbers, with one line naming the
    defect: two cubes touching along an edge (an edge on four faces), a cube with a triangle missing
    (3 open edges), a cube with every other face wound backwards. What cannot be a solid is refused
    with the reason: a single flat square, a file of degenerate triangles."""
    import warnings

    import trimesh

    from sandbox.mesh.io import SurfaceSolid

    a = trimesh.creation.box(extents=(1, 1, 1))
    b = a.copy()
    b.apply_translation([1.0, 1.0, 0.0])
    touching = trimesh.util.concatenate([a, b])
    touching.merge_vertices()
    flipped = a.faces.copy()
    flipped[::2] = flipped[::2, ::-1]
    cases = ((touching, r"not a closed 2-manifold \(1 edge shared by three or more faces\)", 2.0),
             (trimesh.Trimesh(a.vertices, a.faces[:-1]), r"not a closed 2-manifold \(3 edges on one face only \(holes\)\)", 1.0),
             (trimesh.Trimesh(a.vertices, flipped, process=False), r"6 faces wound against the neighbours", 1.0))
    for surface, message, volume in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # building the solid warns of nothing: it lists repairs
            solid = SurfaceSolid(surface.vertices, surface.faces)
        assert len(solid.repairs) == 1 and re.search(message, solid.repairs[0]), solid.repairs
        # The union of the cubes / the cube: exact for closed ones, sampled (32^3 jittered grid) otherwise.
        assert solid.volume == pytest.approx(volume, rel=0.01 if solid.winding is not None else 1e-12)
    square = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(sb.MeshError, match=r"flat \(all its vertices lie in one plane\)"):
        SurfaceSolid(square.vertices, square.faces)
    with pytest.raises(sb.MeshError, match=r"every triangle is degenerate"):
        SurfaceSolid(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), np.array([[0, 1, 2]]))


def test_a_part_too_thin_for_the_count_asked_gets_the_tets_it_needs_and_says_why():
    """A 5 cm plate asked for 512 lattice tets cannot have them: at that count's spacing (7.5 cm) whole
    cells do not fit its thickness and it would hold half its volume. The mesher refines until the plate
    holds its volume and a warning says how many tets it took and why (measured 16836 at 2.5 cm)."""
    import warnings

    import trimesh

    from sandbox.mesh.generate import lattice_mesh
    from sandbox.mesh.io import SurfaceSolid

    plate = trimesh.creation.box(extents=(1.0, 1.0, 0.05))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = lattice_mesh(SurfaceSolid(plate.vertices, plate.faces), 512, volume=0.05)
    said = [str(w.message) for w in caught if "thinner than the spacing" in str(w.message)]
    assert mesh.tet_count > 4 * 512
    assert mesh.volumes().sum() == pytest.approx(0.05, rel=0.03)
    assert len(said) == 1 and f"meshed {mesh.tet_count} tets for the 512 asked" in said[0]
    assert "holding 100%" in said[0]