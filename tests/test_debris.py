"""Debris: Gaudin-Schuhmann sizes, exact conversion, the particle budget, particle dynamics."""
import math
import warnings

import numpy as np
import pytest

import sandbox as sb
from sandbox.debris.convert import debris_from_tet, particle_count
from sandbox.debris.sizes import (fit_gaudin_schuhmann, gaudin_schuhmann_radii, inverse_cdf, mass_passing,
                                  mean_particle_volume)

M_VALUES = [0.5, 0.8, 1.5, 2.5, 3.0]


@pytest.mark.parametrize("m", M_VALUES)
def test_radii_endpoints_and_mass_passing_follow_the_law(m):
    r_max, r_dust = 0.05, 0.005
    assert inverse_cdf(0.0, r_max=r_max, r_dust=r_dust, m=m) == pytest.approx(r_dust, rel=1e-12)
    assert inverse_cdf(1.0, r_max=r_max, r_dust=r_dust, m=m) == pytest.approx(r_max, rel=1e-12)
    r = gaudin_schuhmann_radii(20000, r_max=r_max, r_dust=r_dust, m=m)
    assert r.min() >= r_dust and r.max() <= r_max and np.all(np.diff(r) > 0)
    # Mass finer than x among the particles, with the dust below r_dust added: (x / r_max)^m.
    dust = mass_passing(r_dust, r_max=r_max, r_dust=r_dust, m=m)
    mass = r**3
    for x in np.geomspace(r_dust * 1.5, r_max * 0.9, 6):
        finer = dust + (1 - dust) * mass[r <= x].sum() / mass.sum()
        # 20000 stratified samples: the discrete curve is within 1% of the law.
        assert finer == pytest.approx(mass_passing(x, r_max=r_max, r_dust=r_dust, m=m), rel=0.01)


@pytest.mark.parametrize("m", [0.5, 0.8, 2.0])
def test_talks_formula_is_the_inverse_of_the_number_cdf(m):
    """N(x) = integral of D(x) = x^-(4-m) from r_dust; the formula must invert its normalised form."""
    r_max, r_dust = 1.0, 0.1
    x = np.geomspace(r_dust, r_max, 200001)
    density = x ** -(4 - m)
    cdf = np.concatenate([[0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(x))])
    cdf /= cdf[-1]
    u = np.linspace(0.05, 0.95, 10)
    numeric = np.interp(u, cdf, x)
    # Trapezoidal CDF on 2e5 log-spaced points: 1e-6 relative.
    assert np.allclose(inverse_cdf(u, r_max=r_max, r_dust=r_dust, m=m), numeric, rtol=1e-6)


def test_m_equal_3_is_the_log_uniform_limit():
    u = np.linspace(0, 1, 11)
    limit = inverse_cdf(u, r_max=1.0, r_dust=0.01, m=3.0)
    near = inverse_cdf(u, r_max=1.0, r_dust=0.01, m=3.0 - 1e-7)
    assert np.allclose(limit, 0.01 * 100.0**u) and np.allclose(limit, near, rtol=1e-5)


@pytest.mark.parametrize("kwargs, message", [
    ({"m": 0.0}, "m must be in"), ({"m": 3.5}, "m must be in"), ({"r_dust": 1.0}, "r_dust must be < r_max"),
])
def test_bad_law_parameters(kwargs, message):
    args = {"r_max": 1.0, "r_dust": 0.1, "m": 0.8} | kwargs
    with pytest.raises(ValueError, match=message):
        gaudin_schuhmann_radii(10, **args)


def test_jittered_strata_are_seeded_and_stay_in_range():
    a = gaudin_schuhmann_radii(100, r_max=1.0, r_dust=0.1, m=0.8, rng=np.random.default_rng(3))
    b = gaudin_schuhmann_radii(100, r_max=1.0, r_dust=0.1, m=0.8, rng=np.random.default_rng(3))
    assert np.array_equal(a, b) and a.min() >= 0.1 and a.max() <= 1.0


def test_fit_recovers_the_exponent():
    r = gaudin_schuhmann_radii(5000, r_max=0.2, r_dust=0.02, m=1.3)
    mass = r**3
    dust = mass.sum() * 0.1**1.3 / (1 - 0.1**1.3)
    m, r_e = fit_gaudin_schuhmann(r, mass, finer_mass=dust)
    assert m == pytest.approx(1.3, rel=1e-3) and r_e == pytest.approx(0.2, rel=1e-3)


TET = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]])


def test_conversion_is_exact_in_mass_and_momentum():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 3))
    debris = sb.Debris(spread=0.5)
    volume = 0.1**3 / 6
    mass = 2400 * volume
    p = debris_from_tet(debris, tet_mass=mass, rest_volume=volume, x=TET, v=v, rng=rng, strain_energy=3.0)
    assert p.mass.sum() + p.dust_mass == pytest.approx(mass, rel=1e-14)
    assert p.dust_mass == pytest.approx(mass * 0.1**0.8, rel=1e-12)   # the law's mass below R_dust
    total = (p.mass[:, None] * p.vel).sum(axis=0) + p.dust_momentum
    assert np.allclose(total, mass * v.mean(axis=0), rtol=1e-12, atol=1e-15)
    # Inside the tet: all barycentric coordinates non-negative.
    bary = np.linalg.solve((TET[1:] - TET[0]).T, (p.pos - TET[0]).T).T
    assert np.all(bary >= -1e-12) and np.all(bary.sum(axis=1) <= 1 + 1e-12)
    assert len(p.radius) == particle_count(debris, tet_mass=mass, rest_volume=volume)


def test_spread_gives_the_released_energy_and_no_momentum():
    debris = sb.Debris(spread=0.4)
    volume = 0.1**3 / 6
    p = debris_from_tet(debris, tet_mass=1.0, rest_volume=volume, x=TET, v=np.zeros((4, 3)),
                        rng=np.random.default_rng(1), strain_energy=2.0)
    assert 0.5 * np.sum(p.mass * np.sum(p.vel**2, axis=1)) == pytest.approx(0.4 * 2.0, rel=1e-9)
    assert np.allclose((p.mass[:, None] * p.vel).sum(axis=0), 0.0, atol=1e-12)


def test_particle_count_follows_the_mean_particle_mass():
    volume = 1e-3
    debris = sb.Debris(m=0.8, dust_ratio=0.1, max_per_element=4096)
    r_max = (3 * volume / (4 * math.pi)) ** (1 / 3)
    expected = (1 - 0.1**0.8) * volume / mean_particle_volume(r_max=r_max, r_dust=0.1 * r_max, m=0.8)
    assert particle_count(debris, tet_mass=1.0, rest_volume=volume) == round(expected)
    assert particle_count(sb.Debris(max_per_element=8), tet_mass=1.0, rest_volume=volume) == 8


def crushing_scene(elements=256, budget=200_000, gravity=(0, 0, -9.81), ground=True,
                   model=sb.FractureModel.BRITTLE):
    """A concrete block landing at 4 m/s. BRITTLE by default: its debris is drawn from the law as it is
    (the cohesive model coarsens debris it cannot pay for: tested below)."""
    scene = sb.Scene(name="crush", duration=1.0, gravity=gravity, particle_budget=budget)
    if ground:
        scene.add_ground(friction=0.6)
    scene.add_body(sb.shapes.Box(size=(0.6, 0.3, 0.3), center=(0, 0, 0.4)), material=sb.materials.CONCRETE,
                   elements=elements, velocity=(0, 0, -4.0), debris=sb.Debris(m=0.8),
                   fracture=sb.Fracture(model=model))
    return scene


def test_crushing_impact_conserves_mass_and_fits_the_law(cpu):
    sim = sb.Simulation(crushing_scene())
    sim.advance(0.12)
    m = sim.metrics()
    snap = sim.snapshot()
    assert m["debris_particles"] > 100 and m["converted_tets"] > 5
    assert m["mass_error"] < 1e-12
    assert np.all(snap["particle_pos"][:, 2] - snap["particle_radius"] >= -1e-9)   # nothing below ground
    fit_m, _ = fit_gaudin_schuhmann(snap["particle_radius"], snap["particle_mass"], m["dust_mass"])
    # Each tet's particles follow the law with its own R_max (tets differ by ~2x in volume): the
    # mixture's exponent stays within 0.1 of the body's m (measured 0.80).
    assert abs(fit_m - 0.8) < 0.1
    # Drawn in the material's interior colour, with a seeded tint of at most 8%.
    from sandbox.render.surface import srgb_to_linear

    interior = srgb_to_linear(sb.materials.CONCRETE.interior_color)
    assert np.all(np.abs(snap["particle_color"] / interior - 1) <= 0.08 + 1e-9)


def test_conversion_conserves_momentum_in_zero_gravity(cpu):
    """A spinning weak body tears itself apart; bodies + particles + dust keep the momentum."""
    scene = sb.Scene(name="spin", duration=1.0, gravity=(0, 0, 0))
    weak = sb.Material(E=1e6, nu=0.3, density=1000.0, tensile_strength=2e3, damping=1e-4)
    scene.add_body(sb.shapes.Box(size=(0.6, 0.2, 0.2)), material=weak, elements=256,
                   velocity=(0.3, -0.2, 0.1), angular_velocity=(0, 0, 25.0), debris=sb.Debris(threshold=1.5))
    sim = sb.Simulation(scene)
    p0 = np.array(sim.metrics()["linear_momentum"])
    sim.advance(0.2)
    m = sim.metrics()
    assert m["debris_particles"] > 0
    # Conversion is exact; particle collisions exchange momentum pairwise: rounding only.
    assert np.allclose(m["linear_momentum"], p0, rtol=1e-9, atol=1e-9 * np.abs(p0).max())
    assert m["mass_error"] < 1e-12


def test_particle_budget_overflows_to_dust(cpu):
    sim = sb.Simulation(crushing_scene(budget=300))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.advance(0.12)
    m = sim.metrics()
    assert m["debris_particles"] <= 300 and m["debris_dropped"] > 0
    assert any("budget" in str(w.message) for w in caught)
    assert m["mass_error"] < 1e-12


def particle_system(cpu, n, z, vz, seed=0):
    from sandbox.debris.system import ParticleSystem

    rng = np.random.default_rng(seed)
    ps = ParticleSystem(n, tet_count=0)
    radius = rng.uniform(0.005, 0.02, n)
    pos = np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), z + rng.uniform(0, 0.5, n)])
    vel = np.column_stack([rng.normal(0, 0.5, n), rng.normal(0, 0.5, n), np.full(n, vz)])
    ps.add(pos, vel, radius, 2500 * 4 / 3 * np.pi * radius**3, np.ones((n, 3)))
    return ps


def test_particles_come_to_rest_on_the_ground(cpu):
    ps = particle_system(cpu, 400, 0.2, 0.0)
    ground = sb.Ground(friction=0.8, restitution=0.2)
    ps.advance(2.0, (0, 0, -9.81), ground, drag=False)
    x, v, r = ps.positions(), ps.velocities(), ps.host_radius
    assert np.all(x[:, 2] - r >= -1e-9)
    # Piled up, not sunk, and nearly still (speed below 5 cm/s: projection contacts jitter a little).
    assert np.percentile(np.linalg.norm(v, axis=1), 95) < 0.05
    assert x[:, 2].max() < 0.3


def test_no_particle_tunnels_through_the_ground_at_50_m_per_s(cpu):
    ps = particle_system(cpu, 200, 0.05, -50.0)
    ps.advance(0.05, (0, 0, -9.81), sb.Ground(), drag=False)
    assert np.all(ps.positions()[:, 2] - ps.host_radius >= -1e-9)


def test_particles_collide_with_each_other(cpu):
    """Two particles flying at each other bounce back instead of passing through."""
    from sandbox.debris.system import ParticleSystem

    ps = ParticleSystem(2, tet_count=0)
    ps.add(np.array([[-0.1, 0, 1], [0.1, 0, 1]]), np.array([[1.0, 0, 0], [-1.0, 0, 0]]), np.array([0.02, 0.02]),
           np.array([1.0, 1.0]), np.ones((2, 3)))
    ps.advance(0.2, (0, 0, 0), None, drag=False)
    x, v = ps.positions(), ps.velocities()
    assert x[0, 0] < x[1, 0] and v[0, 0] < 0 < v[1, 0]
    assert np.allclose(v.sum(axis=0), 0.0, atol=1e-12)     # momentum conserved



def test_an_overlap_is_resolved_once_even_where_neighbour_cells_share_a_bucket(cpu):
    """Two overlapping particles at rest, in a system of two (a 16-bucket hash: the 27 cells around each
    share buckets). One step pushes them apart to exactly touching, in inverse proportion to their
    masses (the centre of mass stays): each pair counts once from each side, whichever buckets its
    cells fall in. 200 random placements; rounding only (1e-12 m)."""
    from sandbox.debris.system import ParticleSystem

    rng = np.random.default_rng(5)
    for _ in range(200):
        ps = ParticleSystem(2, tet_count=0)
        assert ps.table_size == 16
        r = rng.uniform(0.01, 0.02, size=2)
        m = rng.uniform(0.5, 2.0, size=2)
        a = rng.uniform(-1.0, 1.0, size=3)
        u = rng.normal(size=3)
        b = a + 0.7 * r.sum() * u / np.linalg.norm(u)
        ps.add(np.array([a, b]), np.zeros((2, 3)), r, m, np.ones((2, 3)))
        center = (m[0] * a + m[1] * b) / m.sum()
        ps.step(1e-6, (0, 0, 0), None, drag=False)
        x = ps.positions()
        assert np.linalg.norm(x[1] - x[0]) == pytest.approx(r.sum(), abs=1e-12)
        assert np.allclose((m[:, None] * x).sum(axis=0) / m.sum(), center, atol=1e-12)

def test_air_drag_slows_small_particles_more(cpu):
    from sandbox.debris.system import ParticleSystem

    ps = ParticleSystem(2, tet_count=0)
    r = np.array([0.001, 0.02])
    ps.add(np.array([[0, 0, 100.0], [1.0, 0, 100.0]]), np.array([[20.0, 0, 0], [20.0, 0, 0]]), r,
           2500 * 4 / 3 * np.pi * r**3, np.ones((2, 3)))
    ps.advance(0.5, (0, 0, 0), None, drag=True)
    v = ps.velocities()[:, 0]
    assert v[0] < v[1] < 20.0


def test_invalid_debris_settings():
    for kwargs, message in [({"m": 0}, "m must be"), ({"dust_ratio": 1.0}, "dust_ratio"),
                            ({"threshold": 0.5}, "threshold"), ({"max_per_element": 0}, "max_per_element")]:
        with pytest.raises(ValueError, match=message):
            sb.Debris(**kwargs)


def test_debris_piles_on_a_body_instead_of_passing_through(cpu):
    """Particles dropped on a pinned block land on its top face instead of passing through it."""
    scene = sb.Scene(name="pile", duration=1.0)
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(0.6, 0.6, 0.3), center=(0, 0, 0.15)), material=sb.materials.CONCRETE,
                   elements=256, pinned=lambda p: p[:, 2] < 1e-9, fracture=None)
    sim = sb.Simulation(scene)
    rng = np.random.default_rng(2)
    n = 300
    r = rng.uniform(0.005, 0.012, n)
    pos = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0.4, 0.6, n)])
    sim.particles.add(pos, np.zeros((n, 3)), r, 2400 * 4 / 3 * np.pi * r**3, np.ones((n, 3)))
    sim.advance(0.6)
    snap = sim.snapshot()
    p, r = snap["particle_pos"], snap["particle_radius"]
    over_block = np.all(np.abs(p[:, :2]) < 0.3 - r[:, None], axis=1)
    # Over the block they rest on its top face (z = 0.3, concrete barely deforms), never inside it;
    # some roll off the edges of the pile and fall beside the block (that is allowed).
    assert over_block.sum() > n / 2
    assert np.all(p[over_block, 2] - r[over_block] > 0.3 - 2e-3)
    inside = over_block & (p[:, 2] < 0.3 - 2e-3)
    assert not inside.any()


def _host_hash(c, table_size):
    """cell_hash of particles.py on the host, with int32 wrap-around as in the kernel."""
    h = np.int32(0)
    with np.errstate(over="ignore"):
        h = (np.int32(c[0]) * np.int32(73856093)) ^ (np.int32(c[1]) * np.int32(19349663)) \
            ^ (np.int32(c[2]) * np.int32(83492791))
    return int((int(h) % table_size + table_size) % table_size)


def test_the_surface_hash_lists_a_large_triangle_in_every_cell_it_reaches(cpu):
    """A triangle 12 cells wide: every cell its box plus the margin overlaps lists it, once the entry
    buffer has grown to what the first build reported it needs. One over 16 cells (blown up) is left out."""
    import taichi as ti

    from sandbox.debris import particles as k

    tri = np.array([[0.0, 0.0, 0.0], [1.2, 0.0, 0.0], [0.0, 1.0, 0.3]])
    cell, margin, table = 0.1, 0.05, 1 << 16
    x = ti.ndarray(ti.math.vec3, 3)
    x.from_numpy(tri)
    face = ti.ndarray(ti.types.vector(3, ti.i32), 1)
    face.from_numpy(np.array([[0, 1, 2]], dtype=np.int32))
    count, start, fill = (ti.ndarray(ti.i32, table) for _ in range(3))
    small = ti.ndarray(ti.i32, 8)
    plane = ti.ndarray(ti.math.vec4, 1)
    lo, hi = np.floor((tri.min(0) - margin) / cell).astype(int), np.floor((tri.max(0) + margin) / cell).astype(int)
    cells = [(i, j, l) for i in range(lo[0], hi[0] + 1) for j in range(lo[1], hi[1] + 1) for l in range(lo[2], hi[2] + 1)]
    needed = k.build_face_hash(1, table, cell, margin, x, face, count, start, fill, small, plane)
    assert needed == len(cells) > 8                 # what it would need, though only 8 fitted
    entries = ti.ndarray(ti.i32, needed)
    assert k.build_face_hash(1, table, cell, margin, x, face, count, start, fill, entries, plane) == needed
    c = count.to_numpy()
    assert all(c[_host_hash(cc, table)] >= 1 for cc in cells)
    assert (entries.to_numpy() == 0).all()
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    n /= np.linalg.norm(n)
    assert np.allclose(plane.to_numpy()[0], [*n, n @ tri[0]], rtol=0, atol=1e-14)   # the triangle's plane
    lifted = tri + [0.3, -0.2, 0.25]                                                # one off the origin
    x.from_numpy(lifted)
    k.build_face_hash(1, table, cell, margin, x, face, count, start, fill, entries, plane)
    assert np.allclose(plane.to_numpy()[0], [*n, n @ lifted[0]], rtol=0, atol=1e-14)
    x.from_numpy(tri * [2.0, 1.0, 1.0])
    assert k.build_face_hash(1, table, cell, margin, x, face, count, start, fill, entries, plane) == 0


def test_a_crushed_tet_pays_for_its_new_surface_or_comes_out_coarser():
    """Rittinger: G_f x half the new surface (dust as spheres of R_dust) is at most the strain plus
    relative kinetic energy; the conversion takes out at least that much; mass and momentum exact.
    With little energy the debris is coarser (fewer particles); with none it cannot crush."""
    from sandbox.debris.convert import crushed_tet, kinetic

    volume = abs(np.linalg.det(TET[1:] - TET[0])) / 6.0
    mass = 2400.0 * volume
    v = np.array([[0.0, 0.0, -1.0], [0.5, 0.0, -1.0], [0.0, 0.5, -1.0], [0.0, 0.0, 0.0]])
    debris = sb.Debris(m=0.8)
    relative = kinetic(np.full(4, mass / 4), v - v.mean(axis=0))
    counts = []
    for strain in (10.0, 3.0, 1.2):
        pieces, spent, cost = crushed_tet(debris, tet_mass=mass, rest_volume=volume, x=TET, v=v,
                                          rng=np.random.default_rng(1), strain_energy=strain, fracture_energy=140.0)
        # The surface of particles plus dust is at least that of one sphere of the tet's volume.
        assert cost >= 0.5 * 140.0 * 4 * np.pi * (3 * volume / (4 * np.pi)) ** (2 / 3) * (1 - 1e-9)
        assert cost <= strain + relative * (1 + 1e-9)
        assert spent >= cost * (1 - 1e-9)
        assert pieces.mass.sum() + pieces.dust_mass == pytest.approx(mass, rel=1e-12)
        momentum = (pieces.mass[:, None] * pieces.vel).sum(axis=0) + pieces.dust_momentum
        np.testing.assert_allclose(momentum, mass * v.mean(axis=0), atol=1e-12 * mass)
        counts.append(len(pieces.radius))
    assert counts[0] > counts[1] > counts[2] == 1
    assert crushed_tet(debris, tet_mass=mass, rest_volume=volume, x=TET, v=np.zeros((4, 3)),
                       rng=np.random.default_rng(1), strain_energy=1e-6, fracture_energy=140.0) is None


def test_a_free_chip_becomes_debris_without_paying_again_for_its_surface():
    """A tet whose four faces are already free (a chip cut loose by broken cohesive faces, their G_f
    spent) and at rest has no energy to give, yet turning it into one particle of its own volume makes no
    new surface (a sphere has less area than the tet), so it converts at no cost; with none of its
    surface free it cannot. Credit for part of the surface lowers the cost by G_f / 2 per m^2 of it."""
    from sandbox.debris.convert import crushed_tet

    volume = abs(np.linalg.det(TET[1:] - TET[0])) / 6.0
    faces = TET[[[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]]
    area = float(0.5 * np.linalg.norm(np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0]), axis=1).sum())
    sphere = 4 * np.pi * (3 * volume / (4 * np.pi)) ** (2 / 3)
    assert area > sphere
    rest = dict(tet_mass=2400.0 * volume, rest_volume=volume, x=TET, v=np.zeros((4, 3)), strain_energy=0.0,
                fracture_energy=140.0, debris=sb.Debris(m=0.8))
    assert crushed_tet(rng=np.random.default_rng(1), **rest) is None
    pieces, spent, cost = crushed_tet(rng=np.random.default_rng(1), free_surface=area, **rest)
    assert len(pieces.radius) == 1 and cost == 0.0 and spent == pytest.approx(0.0, abs=1e-12)
    moving = rest | {"v": np.array([[0.0, 0.0, -1.0], [0.5, 0.0, -1.0], [0.0, 0.5, -1.0], [0.0, 0.0, 0.0]]),
                     "strain_energy": 3.0}
    _, _, full = crushed_tet(rng=np.random.default_rng(1), **moving)
    _, _, part = crushed_tet(rng=np.random.default_rng(1), free_surface=0.25 * sphere, **moving)
    assert part == pytest.approx(full - 0.5 * 140.0 * 0.25 * sphere, rel=1e-9)


def _settled_pile(n=2000, sleep=True):
    from sandbox.debris.system import ParticleSystem
    from sandbox.scene import Ground

    rng = np.random.default_rng(0)
    ps = ParticleSystem(n, 1)
    ps.sleep = sleep
    ps.add(rng.random((n, 3)) * [0.3, 0.3, 0.6] + [0, 0, 0.02], np.zeros((n, 3)), np.full(n, 0.01),
           np.full(n, 1e-3), np.ones((n, 3)))
    ground = Ground()
    ps.advance(2.0, (0, 0, -9.81), ground, False)
    return ps, ground


def test_a_resting_debris_pile_sleeps(cpu):
    """2000 particles dropped into a pile: after 2 s about half sleep (measured 51%: the projected
    collisions keep the rest jittering at a few cm/s), the sleepers do not move at all, and the pile's
    creep over the next second falls tenfold (mean displacement 0.22 mm; 2.4 mm without sleeping)."""
    from sandbox.debris.particles import SLEEP_STEPS

    ps, ground = _settled_pile()
    before, asleep_before = ps.positions(), ps.rest.to_numpy()[:ps.count] >= SLEEP_STEPS
    assert asleep_before.mean() > 0.4
    ps.advance(1.0, (0, 0, -9.81), ground, False)
    after, asleep_after = ps.positions(), ps.rest.to_numpy()[:ps.count] >= SLEEP_STEPS
    moved = np.linalg.norm(after - before, axis=1)
    slept = asleep_before & asleep_after
    assert slept.mean() > 0.35 and np.median(moved[slept]) == 0.0
    assert moved.mean() < 5e-4
    assert ps.sleeping() == int(asleep_after.sum())
    # Off (the default outside `sandbox play`), nothing sleeps and the pile creeps on.
    awake, ground = _settled_pile(sleep=False)
    before = awake.positions()
    awake.advance(1.0, (0, 0, -9.81), ground, False)
    assert awake.sleeping() == 0 and np.linalg.norm(awake.positions() - before, axis=1).mean() > 1e-3


def test_a_sleeper_whose_support_goes_falls(cpu):
    """The pile, its ground taken away: every WAKE_EVERY steps the sleepers take a real step, find
    themselves falling and wake, so the whole pile falls (0.1 s: g t^2 / 2 = 49 mm, less the first
    wake-up's wait of at most 10 ms)."""
    ps, _ = _settled_pile()
    before = ps.positions()
    ps.advance(0.1, (0, 0, -9.81), None, False)
    drop = before[:, 2] - ps.positions()[:, 2]
    assert drop.min() > 0.5 * 9.81 * 0.09 ** 2 * 0.9 and ps.sleeping() == 0


def test_a_body_creeping_into_a_sleeping_particle_wakes_it_and_pushes_it_along(cpu):
    """A sleeper that a body's surface pushes wakes up, however slowly the body comes (1 cm/s here, below
    SLEEP_SPEED): else it would go back to where it slept every step, inside the body. The whole body is
    pinned and moved by its support at 1 cm/s for 1.5 s; the particle ahead of it, asleep on the ground
    5 mm from its face, must be pushed at least 5 mm of the 10 mm the face travels past it."""
    from sandbox.debris.particles import SLEEP_STEPS

    scene = sb.Scene(name="creep", duration=2.0)
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(0, 0, 0.1)), material=sb.materials.CONCRETE,
                   elements=64, pinned=lambda p: np.ones(len(p), dtype=bool), fracture=None,
                   support_motion=lambda t: (0.01 * t, 0.0, 0.0))
    sim = sb.Simulation(scene)
    sim.particles.sleep = True
    r = 0.01
    sim.particles.add(np.array([[0.115, 0.0, r]]), np.zeros((1, 3)), np.array([r]),
                      np.array([2400 * 4 / 3 * np.pi * r**3]), np.ones((1, 3)))
    sim.advance(0.2)
    assert sim.particles.rest.to_numpy()[0] >= SLEEP_STEPS          # asleep before the face arrives
    sim.advance(1.3)
    x = sim.snapshot()["particle_pos"][0, 0]
    face = 0.1 + 0.01 * 1.5
    assert x > 0.115 + 0.005 and x - r >= face - 1e-3               # pushed ahead of the face, not inside it


def test_tets_converted_together_are_each_exact_in_mass_momentum_place_and_spread():
    """One batch of tets of different sizes, motions and strain energies: each tet's particles lie in
    it, carry its mass and momentum with its dust exactly, number as the law says, and (moving rigidly)
    get spread x its own strain energy as motion relative to it."""
    from sandbox.debris.convert import debris_from_tets, particle_counts

    rng = np.random.default_rng(4)
    scale = np.array([1.0, 0.5, 2.0, 0.8, 1.3])
    x = TET[None] * scale[:, None, None] + rng.normal(size=(5, 1, 3))
    volume = scale**3 * 0.1**3 / 6
    mass = 2400.0 * volume
    drift = rng.normal(size=(5, 3))
    strain = np.array([3.0, 0.0, 12.0, 0.5, 2.0])
    debris = sb.Debris(spread=0.3)
    for rigid in (True, False):
        v = drift[:, None, :] + (np.zeros((5, 4, 3)) if rigid else rng.normal(size=(5, 4, 3)))
        b = debris_from_tets(debris, tet_mass=mass, rest_volume=volume, x=x, v=v, rng=rng, strain_energy=strain)
        np.testing.assert_array_equal(b.counts(), particle_counts(debris, tet_mass=mass, rest_volume=volume))
        for i in range(5):
            p = b.piece(i)
            assert p.mass.sum() + p.dust_mass == pytest.approx(mass[i], rel=1e-13)
            momentum = (p.mass[:, None] * p.vel).sum(axis=0) + p.dust_momentum
            np.testing.assert_allclose(momentum, mass[i] * v[i].mean(axis=0), rtol=1e-12, atol=1e-15 * mass[i])
            bary = np.linalg.solve((x[i, 1:] - x[i, 0]).T, (p.pos - x[i, 0]).T).T
            assert np.all(bary >= -1e-12) and np.all(bary.sum(axis=1) <= 1 + 1e-12)
            if rigid:
                relative = 0.5 * np.sum(p.mass * np.sum((p.vel - drift[i]) ** 2, axis=1))
                assert relative == pytest.approx(0.3 * strain[i], rel=1e-9, abs=1e-12)


def test_crushed_tets_in_one_batch_each_pay_for_their_own_surface():
    """The single-tet ladder (above) for four tets at once: each pays out of its own energy, coarser
    as it has less, and the one with almost none stays."""
    from sandbox.debris.convert import corner_kinetic, crushed_tets

    volume = abs(np.linalg.det(TET[1:] - TET[0])) / 6.0
    mass = np.full(4, 2400.0 * volume)
    v = np.array([[0.0, 0.0, -1.0], [0.5, 0.0, -1.0], [0.0, 0.5, -1.0], [0.0, 0.0, 0.0]])
    vs = np.stack([v, v, v, np.zeros((4, 3))])
    strain = np.array([10.0, 3.0, 1.2, 1e-6])
    pieces, paid, spent, cost = crushed_tets(sb.Debris(m=0.8), tet_mass=mass, rest_volume=np.full(4, volume),
                                             x=np.stack([TET] * 4), v=vs, rng=np.random.default_rng(1),
                                             strain_energy=strain, fracture_energy=140.0)
    assert paid.tolist() == [True, True, True, False]
    budget = strain[:3] + corner_kinetic(mass[:3], vs[:3] - vs[:3].mean(axis=1, keepdims=True))
    assert np.all(cost <= budget * (1 + 1e-9)) and np.all(spent >= cost * (1 - 1e-9))
    counts = pieces.counts()
    assert counts[0] > counts[1] > counts[2] == 1
    for i in range(3):
        p = pieces.piece(i)
        assert p.mass.sum() + p.dust_mass == pytest.approx(mass[i], rel=1e-12)
        np.testing.assert_allclose((p.mass[:, None] * p.vel).sum(axis=0) + p.dust_momentum, mass[i] * v.mean(axis=0),
                                   atol=1e-12 * mass[i])


def test_a_crushed_tet_is_credited_only_for_faces_against_tets_that_went_before_it(cpu):
    """At rest a cohesive tet can pay only for surface it does not make: it converts (to one particle)
    where its free faces outweigh a sphere of its volume. B, short of that by less than the face it
    shares with A, converts after A has, and not when A could not pay or comes after it."""
    scene = sb.Scene(name="credit", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.4, 0.2, 0.2)), material=sb.materials.CONCRETE, elements=256,
                   debris=sb.Debris(m=0.8))
    sim = sb.Simulation(scene)
    fr = sim.fracture
    co, alive = fr.cohesive, sim.topology.alive
    sphere = 4 * np.pi * (3 * sim.model.tet_rest_volume / (4 * np.pi)) ** (2 / 3)
    neighbour, area = co.slot_neighbour.reshape(-1, 4), co.slot_area.reshape(-1, 4)
    free = (area * (neighbour < 0)).sum(axis=1)
    pair = None
    for b in np.flatnonzero(free < sphere):
        for k in range(4):
            a = neighbour[b, k]
            others = [o for o in neighbour[a] if o >= 0 and o != b]
            # A short alone, paying once its other neighbours are gone (none of them B's).
            if a >= 0 and free[b] + area[b, k] >= sphere[b] and free[a] < sphere[a] \
                    and area[a].sum() - area[b, k] >= sphere[a] and not set(others) & set(neighbour[b]):
                pair = int(a), int(b), others
                break
        if pair:
            break
    assert pair, "the mesh has no such pair"
    a, b, others = pair
    n = sim.topology.vertex_count
    x, vel = np.zeros((sim.model.vertex_capacity, 3)), np.zeros((sim.model.vertex_capacity, 3))
    x[:n] = sim.state.positions(n)
    fr.splitter = fr._new_splitter()
    assert fr._convert(np.array([a, b]), x, vel) == 0 and alive[a] and alive[b]    # A cannot pay
    alive[others] = False                  # now A can, with no credit from B
    assert fr._convert(np.array([b, a]), x, vel) == 1 and alive[b] and not alive[a]
    alive[a] = True
    fr.splitter = fr._new_splitter()
    assert fr._convert(np.array([a, b]), x, vel) == 2 and not alive[a] and not alive[b]


def test_after_small_fragments_go_to_debris_the_pieces_and_surface_are_as_made_afresh(cpu, monkeypatch):
    """A pass that turns whole small fragments into debris keeps the other fragments' labels and its
    face table (FaceTable.take) instead of sorting again: after every pass, they equal the labels and
    boundary made afresh from the tets left."""
    from sandbox.fracture.islands import fragment_labels
    from sandbox.fracture.process import Fracturing
    from sandbox.mesh.tetmesh import FaceTable

    taken = []
    take, process = FaceTable.take, Fracturing.process
    monkeypatch.setattr(FaceTable, "take", lambda self, keep: taken.append(1) or take(self, keep))

    def checked(self, time):
        made = process(self, time)
        topo = self.topology
        np.testing.assert_array_equal(self.labels, fragment_labels(topo.alive_tets))
        faces, owner = FaceTable(topo.alive_tets).boundary()
        np.testing.assert_array_equal(topo.faces, faces)
        np.testing.assert_array_equal(topo.face_owner, owner)
        return made

    monkeypatch.setattr(Fracturing, "process", checked)
    sim = sb.Simulation(crushing_scene())
    sim.advance(0.06)
    assert len(taken) >= 3 and sim.metrics()["fragments"] > 5


def _one_particle(sim, at, r=0.005, v=(0.0, 0.0, 0.0)):
    sim.particles.add(np.array([at], float), np.array([v], float), np.array([r]),
                      np.array([2400 * 4 / 3 * np.pi * r**3]), np.ones((1, 3)))


def test_a_particle_lodged_behind_a_surface_is_not_thrown_out_through_it(cpu):
    """A particle whose centre starts a step behind a body's face (inside it, as in a crack or under a
    piece) is left there: thrown out through the face it rose by up to the contact thickness each
    time, gaining that height for nothing (a particle in a crevice never came to rest). Inside a pinned
    block, 4 mm under its top face, it falls instead and never rises."""
    scene = sb.Scene(name="lodged", duration=1.0)
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(0.3, 0.3, 0.3), center=(0, 0, 0.15)), material=sb.materials.CONCRETE,
                   elements=64, pinned=lambda p: np.ones(len(p), dtype=bool), fracture=None)
    sim = sb.Simulation(scene)
    assert sim.particles.face_thickness > 0.004 + 0.005     # within reach of the face's contact
    _one_particle(sim, (0.02, 0.01, 0.296))
    highest = -np.inf
    for _ in range(20):
        sim.advance(0.005)
        highest = max(highest, sim.snapshot()["particle_pos"][0, 2])
    assert highest < 0.296


def test_a_fast_face_still_sweeps_a_resting_particle_ahead_of_it(cpu):
    """A face that comes 20 mm per particle step at a particle of 5 mm radius can find it 10 mm behind:
    the particle was in front of where the face was at the step's start, so it is pushed out ahead,
    not passed through. A free block at 20 m/s, no gravity."""
    scene = sb.Scene(name="sweep", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(-0.2, 0, 0)), material=sb.materials.CONCRETE,
                   elements=64, velocity=(20.0, 0, 0), fracture=None)
    sim = sb.Simulation(scene)
    step = sim.particle_every * sim.dt                     # particle steps at k step
    assert step * 20.0 > 0.015                             # one covers 3 radii and more
    # The face (x = -0.1 + 20 t) 10 mm short of the particle's centre at one particle step, 10 mm past
    # it at the next.
    _one_particle(sim, (-0.1 + 20.0 * 3 * step - 0.01, 0.0, 0.0))
    sim.advance(0.02)
    snap = sim.snapshot()
    front = snap["vertex_pos"][:, 0].max()
    assert snap["particle_pos"][0, 0] - 0.005 >= front - 1e-3 and snap["particle_vel"][0, 0] > 20.0
