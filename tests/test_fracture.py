"""Fracture: principal stresses, criteria, node splitting, fragments, determinism, strength scaling."""
import math

import numpy as np
import pytest

import sandbox as sb
from conftest import box_scene
from sandbox.fracture import Criterion, Fracture, StrengthScaling
from sandbox.fracture.criteria import element_size, weibull_shape
from sandbox.fracture.split import NodeSplitter
from sandbox.mesh.tetmesh import boundary_faces

G = 9.81


def test_principal_stresses_match_numpy(cpu):
    import taichi as ti

    from sandbox.fracture import stress

    rng = np.random.default_rng(1)
    a = rng.normal(size=(500, 3, 3)) * 1e6
    sym = a + a.transpose(0, 2, 1)
    sigma = ti.ndarray(ti.math.mat3, 500)
    sigma.from_numpy(sym)
    values, direction = ti.ndarray(ti.math.vec3, 500), ti.ndarray(ti.math.vec3, 500)
    stress.principal_stresses(500, sigma, values, direction)
    w, n = values.to_numpy(), direction.to_numpy()
    expected, vectors = np.linalg.eigh(sym)
    # Relative to the tensor's scale (1e6 Pa): rounding of an iterative 3x3 solver, 1e-9.
    assert np.allclose(w, expected[:, ::-1], atol=1e-9 * 1e6 * 4)
    assert np.allclose(np.abs(np.einsum("ni,ni->n", n, vectors[:, :, 2])), 1.0, atol=1e-6)


def cube_sim(criterion, stretch):
    scene = box_scene(size=(1.0, 1.0, 1.0), elements=384, material=sb.Material(
        E=1e6, nu=0.25, density=1000.0, tensile_strength=1.0), fracture=Fracture(criterion=criterion))
    sim = sb.Simulation(scene)
    x = sim.model.rest_pos * stretch
    sim.state.set_positions(x)
    sim.fracture.detect()
    severity, _ = sim.fracture.severities()
    interior = np.all(np.abs(sim.model.rest_pos) < 0.49, axis=1)
    return severity[interior]   # strength 1 Pa: severity = equivalent stress [Pa]


def test_separation_tensor_is_tensile_only_when_pulled_apart(cpu):
    mat = sb.Material(E=1e6, nu=0.25, density=1000.0)
    sigma = (mat.lame_lambda * 3 + 2 * mat.mu) * 1e-3      # uniform stretch of 1e-3 in every direction
    compressed = cube_sim(Criterion.SEPARATION_TENSOR, 1.0 - 1e-3)
    pulled = cube_sim(Criterion.SEPARATION_TENSOR, 1.0 + 1e-3)
    # Balanced compression: m(sum f-) <= sum m(f-), and no tensile part: never positive (1e-9 of sigma).
    assert compressed.max() <= 1e-9 * sigma
    # Pulled apart: every interior node sees a separation of the order of the stress.
    assert pulled.min() > 0.1 * sigma and pulled.max() < 10 * sigma


@pytest.mark.parametrize("criterion, factor", [
    (Criterion.RANKINE, 1.0), (Criterion.TRESCA, 0.0), (Criterion.VON_MISES, 0.0)])
def test_criteria_on_uniform_dilatation(cpu, criterion, factor):
    """Pure dilatation: s1 = s2 = s3 = (3 lambda + 2 mu) eps, so Tresca and von Mises see nothing."""
    mat = sb.Material(E=1e6, nu=0.25, density=1000.0)
    s = (3 * mat.lame_lambda + 2 * mat.mu) * 1e-3
    eq = cube_sim(criterion, 1.0 + 1e-3)
    # Cauchy vs corotated stress differ by the strain, 1e-3 relative.
    assert np.allclose(eq, factor * s, rtol=2e-3, atol=2e-3 * s)


def two_tets(kind):
    """Two tets joined through a face, an edge only, or a vertex only."""
    base = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]
    if kind == "face":
        return np.array(base + [[1, 1, 1.0]]), np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    if kind == "edge":
        return np.array(base + [[1, 1, 0.5], [0.5, 1, 1]]), np.array([[0, 1, 2, 3], [2, 3, 4, 5]])
    return np.array(base + [[0, 0, 2.0], [1, 0, 2], [0, 1, 2]]), np.array([[0, 1, 2, 3], [3, 4, 5, 6]])


@pytest.mark.parametrize("kind, split, vertices, fragments", [
    ("face", None, 5, 1),        # nothing failed: unchanged
    ("face", 1, 8, 2),           # split across the shared face: the leftover edge join is separated too
    ("edge", None, 8, 2),        # an edge-only join is separated by the post-pass alone
    ("vertex", None, 8, 2),      # a vertex-only join too
])
def test_two_tet_splits(kind, split, vertices, fragments):
    from sandbox.fracture.islands import fragment_labels
    from sandbox.mesh.tetmesh import boundary_faces

    x, tets = two_tets(kind)
    topo = NodeSplitter(tets, len(x), 4 * len(tets))
    pos = np.zeros((topo.capacity, 3))
    pos[: len(x)] = x
    touched = set(range(len(x)))
    if split is not None:
        # Normal of the shared face (1, 2, 3): the plane x + y + z = 1.
        j = topo.split_node(split, np.array([1.0, 1.0, 1.0]) / math.sqrt(3), pos)
        assert j == len(x)
        pos[j] = pos[split]
    topo.separate_thin_joins(sorted(touched | set(range(len(x), topo.vertex_count))))
    assert topo.vertex_count == vertices
    labels = fragment_labels(topo.tets)
    assert labels.max() + 1 == fragments
    # Two separate tets have 8 boundary faces; two joined through a face, 6.
    assert len(boundary_faces(topo.tets)) == (6 if fragments == 1 else 8)


def test_a_stop_request_ends_the_split_pass_between_nodes():
    """With a stop asked for, the pass splits nothing more and the topology stays whole (the edge-only
    join keeps its shared vertices; the same call without the flag separates them)."""
    from sandbox import interrupt

    x, tets = two_tets("edge")
    topo = NodeSplitter(tets, len(x), 4 * len(tets))
    interrupt._requested = True
    try:
        assert topo.separate_thin_joins(range(len(x))) == []
    finally:
        interrupt.clear()
    assert topo.vertex_count == len(x) and len(set(topo.tets[0]) & set(topo.tets[1])) == 2
    assert len(topo.separate_thin_joins(range(len(x)))) == 2
    assert not set(topo.tets[0]) & set(topo.tets[1])


def _face_connected_at_every_vertex(tets: np.ndarray) -> bool:
    """Independent check: around every vertex, its tets are one group joined through faces that
    contain the vertex (two tets sharing three vertices, the vertex among them)."""
    for v in np.unique(tets):
        around = [set(row) for row in tets[np.any(tets == v, axis=1)].tolist()]
        seen, stack = {0}, [0]
        while stack:
            a = stack.pop()
            for b in range(len(around)):
                if b not in seen and len(around[a] & around[b]) == 3:
                    seen.add(b)
                    stack.append(b)
        if len(seen) != len(around):
            return False
    return True


def test_thin_joins_are_gone_at_every_vertex_after_random_splits():
    """A 512-tet block with 40 seeded random node splits: after the post-pass every vertex's tets are
    face-connected through it (checked independently, tet pair by tet pair), no face join was cut
    (the same count of shared faces), and a second pass finds nothing."""
    from sandbox.mesh.generate import tetrahedralize
    from sandbox.mesh.tetmesh import boundary_faces

    mesh = tetrahedralize(sb.shapes.Box(size=(0.4, 0.2, 0.2)), 512)
    topo = NodeSplitter(mesh.tets, mesh.vertex_count, 4 * mesh.tet_count)
    pos = np.zeros((topo.capacity, 3))
    pos[: mesh.vertex_count] = mesh.vertices
    rng = np.random.default_rng(7)
    for i in rng.choice(mesh.vertex_count, 40, replace=False):
        j = topo.split_node(int(i), rng.standard_normal(3), pos)
        if j is not None:
            pos[j] = pos[i]
    assert topo.vertex_count > mesh.vertex_count + 20
    assert not _face_connected_at_every_vertex(topo.tets)
    shared = len(topo.tets) * 4 - len(boundary_faces(topo.tets))
    topo.separate_thin_joins(range(topo.vertex_count))
    assert _face_connected_at_every_vertex(topo.tets)
    assert len(topo.tets) * 4 - len(boundary_faces(topo.tets)) == shared
    assert topo.separate_thin_joins(range(topo.vertex_count)) == []


def test_split_with_all_tets_on_one_side_does_nothing():
    x, tets = two_tets("face")
    topo = NodeSplitter(tets, len(x), 8)
    pos = np.vstack([x, np.zeros((3, 3))])
    assert topo.split_node(0, np.array([-1.0, -1.0, -1.0]), pos) is None   # only tet 0 touches vertex 0
    assert topo.split_node(1, np.array([1.0, 0.0, 0.0]), pos) is None      # both centroids on one side
    assert topo.vertex_count == 5


def cantilever(criterion=Criterion.RANKINE, strength=1e5, elements=384, seconds=0.08, **fracture):
    material = sb.Material(E=1e8, nu=0.25, density=1000.0, damping=1e-5, tensile_strength=strength,
                           compressive_strength=10 * strength)
    scene = box_scene(size=(1.0, 0.1, 0.1), center=(0.5, 0, 1.0), material=material, elements=elements,
                      gravity=(0, 0, -G), pinned=lambda p: p[:, 0] < 1e-9,
                      fracture=Fracture(criterion=criterion, **fracture))
    sim = sb.Simulation(scene)
    mass0 = sim.snapshot()["vertex_mass"].sum()
    sim.advance(seconds)
    return sim, mass0


@pytest.mark.parametrize("criterion", list(Criterion))
def test_weak_cantilever_breaks_near_its_support(cpu, criterion):
    # Root bending stress q L^2 c / (2 I) = 2.9e5 Pa (3x more while the load is applied suddenly);
    # strength 1e5 Pa breaks it. The separation tensor over the node area reads lower: weaker still.
    strength = 5e4 if criterion is Criterion.SEPARATION_TENSOR else 1e5
    sim, mass0 = cantilever(criterion, strength=strength)
    m = sim.metrics()
    assert m["broken_faces"] > 0 and m["crack_area"] > 0
    snap = sim.snapshot()
    faces = boundary_faces(snap["tets"])
    crack = sim.fracture.cracks.crack_mask(faces, snap["vertex_origin"])
    x_crack = sim.model.rest_pos[snap["vertex_origin"][faces[crack]]].mean(axis=1)[:, 0]
    # The first crack opens at the root, where the bending moment is largest.
    assert np.median(x_crack) < 0.35
    assert m["first_fracture_time"] is not None and 0 < m["first_fracture_time"] < 0.08
    # Mass is re-lumped, never created or lost (rounding only); lone tets went to debris and dust.
    held = snap["vertex_mass"].sum() + snap["particle_mass"].sum() + m["dust_mass"]
    assert held == pytest.approx(mass0, rel=1e-12)
    assert m["mass_error"] < 1e-12
    # Fragments do not share vertices.
    labels = snap["fragment_id"]
    owner = np.full(len(snap["vertex_pos"]), -1)
    for t, lab in zip(snap["tets"], labels):
        assert np.all((owner[t] == -1) | (owner[t] == lab))
        owner[t] = lab
    assert m["fragments"] == labels.max() + 1
    # Those holding at least 0.5% of the mass, from the labels and the tets' masses.
    share = np.bincount(labels, weights=sim.model.tet_mass[sim.topology.alive]) / sim.model.total_mass
    assert m["large_fragments"] == int((share >= 0.005).sum()) and 1 <= m["large_fragments"] <= m["fragments"]


def test_strong_cantilever_never_breaks(cpu):
    sim, _ = cantilever(strength=1e7)
    m = sim.metrics()
    assert m["broken_faces"] == 0 and m["fragments"] == 1 and m["first_fracture_time"] is None
    assert sim.fracture.vertex_count == sim.model.vertex_count


def test_unbreakable_body_never_breaks(cpu):
    material = sb.Material(E=1e8, nu=0.25, density=1000.0, tensile_strength=1e3)
    scene = box_scene(size=(1.0, 0.1, 0.1), center=(0.5, 0, 1.0), material=material, elements=96,
                      gravity=(0, 0, -G), pinned=lambda p: p[:, 0] < 1e-9, fracture=None)
    sim = sb.Simulation(scene)
    sim.advance(0.05)
    assert sim.metrics()["broken_faces"] == 0


def test_same_seed_same_cracks(cpu):
    runs = [cantilever(strength_spread=0.3, direction_jitter=15.0)[0] for _ in range(2)]
    a, b = (r.snapshot() for r in runs)
    assert np.array_equal(a["tets"], b["tets"])
    assert runs[0].metrics()["broken_faces"] == runs[1].metrics()["broken_faces"] > 0


def test_weibull_strength_has_the_requested_spread(cpu):
    material = sb.Material(E=1e8, nu=0.25, density=1000.0, tensile_strength=1e5)
    scene = box_scene(size=(1, 1, 1), elements=16384, material=material, fracture=Fracture(strength_spread=0.2))
    s = sb.Simulation(scene).model.tet_strength
    # 16k samples: the mean and CoV are within 1% and 3% (sampling error ~0.2% and ~0.6%).
    assert s.mean() == pytest.approx(1e5, rel=0.01)
    assert s.std() / s.mean() == pytest.approx(0.2, rel=0.03)
    assert weibull_shape(0.2) == pytest.approx(5.8, rel=0.02)   # the usual modulus for CoV 0.2


def test_crack_band_lowers_strength_only_on_elements_coarser_than_twice_l_ch(cpu):
    """sigma_c = min(f_t, sqrt(2 E G_f / h)). Concrete's l_ch = E G_f / f_t^2 is 0.55 m: every element of a
    1 m cube is finer than 2 l_ch and keeps f_t. A material of l_ch = 1 mm is lowered at both sizes,
    and by sqrt(2) less when h halves."""
    concrete = sb.materials.CONCRETE
    assert concrete.E * concrete.fracture_energy / concrete.tensile_strength**2 == pytest.approx(0.55, rel=0.01)
    brittle = sb.Material(E=1e9, nu=0.25, density=2000.0, tensile_strength=1e6, fracture_energy=1.0)  # l_ch 1 mm
    strengths = {}
    for n in (384, 3072):
        for material in (concrete, brittle):
            scene = box_scene(size=(1, 1, 1), elements=n, material=material,
                              fracture=Fracture(scaling=StrengthScaling.CRACK_BAND))
            sim = sb.Simulation(scene)
            h = element_size(sim.model.tet_rest_volume)
            expected = np.minimum(material.tensile_strength, np.sqrt(2 * material.E * material.fracture_energy / h))
            assert np.allclose(sim.model.tet_strength, expected, rtol=1e-12)
            strengths[n, material.name] = sim.model.tet_strength.mean()
        assert strengths[n, "concrete"] == concrete.tensile_strength
        assert strengths[n, brittle.name] < 0.2 * brittle.tensile_strength
    # Eight times the tets: h halves, sigma_c grows by sqrt(2).
    assert strengths[3072, brittle.name] / strengths[384, brittle.name] == pytest.approx(math.sqrt(2), rel=0.05)


def test_crack_band_needs_fracture_energy(cpu):
    material = sb.Material(E=1e8, nu=0.25, density=1000.0, tensile_strength=1e5)
    scene = box_scene(elements=64, material=material, fracture=Fracture(scaling=StrengthScaling.CRACK_BAND))
    with pytest.raises(ValueError, match="fracture_energy"):
        sb.Simulation(scene)


@pytest.mark.parametrize("kwargs, message", [
    ({"direction_jitter": 120}, "direction_jitter"), ({"strength_spread": -0.1}, "strength_spread"),
    ({"check_every": 0}, "check_every"), ({"criterion": "rankine"}, "criterion"),
])
def test_invalid_fracture_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Fracture(**kwargs)


def test_detached_gravity_spares_pinned_pieces(cpu):
    """gravity_mode="detached": a body held by a pin feels no gravity; a free one falls as usual."""
    scene = sb.Scene(name="detached", duration=1.0, gravity_mode="detached")
    material = sb.Material(E=1e6, nu=0.25, density=1000.0)
    scene.add_body(sb.shapes.Box(size=(1.0, 0.1, 0.1), center=(0.5, 0, 1.0)), material=material, elements=96,
                   pinned=lambda p: p[:, 0] < 1e-9)
    scene.add_body(sb.shapes.Box(size=(0.1, 0.1, 0.1), center=(3.0, 0, 1.0)), material=material, elements=64)
    sim = sb.Simulation(scene)
    sim.advance(0.2)
    x = sim.snapshot()["vertex_pos"]
    held, free = sim.model.bodies
    assert np.abs(x[held.vertex_start:held.vertex_stop] - sim.model.rest_pos[held.vertex_start:held.vertex_stop]).max() < 1e-9
    drop = sim.model.rest_pos[free.vertex_start:free.vertex_stop, 2].mean() - x[free.vertex_start:free.vertex_stop, 2].mean()
    assert drop == pytest.approx(0.5 * G * 0.2**2, rel=0.02)
    with pytest.raises(ValueError, match="gravity_mode"):
        sb.Scene(name="x", duration=1.0, gravity_mode="sometimes")
