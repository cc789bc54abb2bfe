"""Whole-body physics against analytic solutions and conservation laws."""
import dataclasses
import math

import numpy as np
import pytest

import sandbox as sb
from sandbox.mesh.tetmesh import TetMesh
from conftest import box_scene

G = 9.81


def test_free_fall_matches_half_g_t_squared(cpu):
    scene = box_scene(size=(0.2, 0.2, 0.2), center=(0, 0, 5.0), elements=64, gravity=(0, 0, -G),
                      velocity=(1.0, 0.0, 2.0))
    sim = sb.Simulation(scene)
    start = sim.snapshot()["vertex_pos"].mean(axis=0)
    sim.advance(0.5)
    end = sim.snapshot()["vertex_pos"].mean(axis=0)
    # Substeps are dt long whatever is asked: the clock stops at the substep nearest to 0.5 s.
    n, dt, t = sim.steps, sim.dt, sim.time
    assert t == pytest.approx(0.5, abs=dt / 2 + 1e-12) and t == pytest.approx(n * dt, rel=1e-12)
    # Symplectic Euler gives x_n = v0 t - g dt^2 n (n + 1) / 2 exactly: z is off from g t^2 / 2 by
    # g t dt / 2; compare to the analytic law within that bound (plus rounding).
    assert end[0] - start[0] == pytest.approx(1.0 * t, rel=1e-12)
    expected = 2.0 * t - 0.5 * G * t**2
    assert abs((end[2] - start[2]) - expected) <= 0.5 * G * t * dt * (1 + 1e-9)
    assert (end[2] - start[2]) == pytest.approx(2.0 * t - 0.5 * G * dt**2 * n * (n + 1), rel=1e-12)


def test_hanging_bar_elongation(cpu):
    """A bar hanging from its top face stretches by rho g L^2 / (2 E) (nu = 0: exactly 1D)."""
    material = sb.Material(E=1e6, nu=0.0, density=1000.0, damping=1e-4)
    length = 1.0
    scene = box_scene(size=(0.1, 0.1, length), center=(0, 0, -length / 2), material=material,
                      elements=800, gravity=(0, 0, -G), pinned=lambda p: p[:, 2] > -1e-9)
    sim = sb.Simulation(scene)
    sim.settle(max_seconds=10.0)
    x, rest = sim.snapshot()["vertex_pos"], sim.model.rest_pos
    bottom = rest[:, 2] < -length + 1e-9
    elongation = -(x[bottom, 2] - rest[bottom, 2]).mean()
    # Linear tets represent the linear stress field of the bar exactly; what is left is the lumping of
    # gravity to vertices and the settle tolerance: 1% is generous (measured 3e-5).
    assert elongation == pytest.approx(material.density * G * length**2 / (2 * material.E), rel=1e-2)
    # Settling zeroes velocities without booking them: the energy ledger starts over from here.
    assert sim.metrics()["energy"]["dissipated"]["damping"] == 0.0


def cantilever_sag(elements):
    material = sb.Material(E=1e8, nu=0.0, density=1000.0, damping=1e-5)
    length, side = 1.0, 0.1
    scene = box_scene(size=(length, side, side), center=(length / 2, 0, 0), material=material,
                      elements=elements, gravity=(0, 0, -G), pinned=lambda p: p[:, 0] < 1e-9)
    sim = sb.Simulation(scene)
    sim.settle(max_seconds=20.0, tolerance=1e-12)
    x, rest = sim.snapshot()["vertex_pos"], sim.model.rest_pos
    tip = rest[:, 0] > length - 1e-9
    sag = -(x[tip, 2] - rest[tip, 2]).mean()
    q = material.density * G * side**2
    euler_bernoulli = q * length**4 / (8 * material.E * side**4 / 12)
    cells = round((sim.model.tet_count / 6 / 8) ** (1 / 3))  # cells across the thickness
    return sag / euler_bernoulli, cells


def test_cantilever_sag_approaches_euler_bernoulli(cpu):
    """Linear tets lock in bending: the sag is too small on coarse meshes and converges from below."""
    ratios, cells = zip(*(cantilever_sag(n) for n in (48, 384, 1296)))
    assert list(cells) == [1, 2, 3]
    assert ratios[0] < ratios[1] < ratios[2] < 1.02
    # Measured 0.21, 0.63, 0.80: the finest must be within 30% of the beam theory (shear and locking).
    assert ratios[2] > 0.7
    # Error decays at least linearly in the cell size (linear elements: about h^1 to h^2 here).
    order = np.polyfit(np.log(1.0 / np.array(cells)), np.log(1.0 - np.array(ratios)), 1)[0]
    assert order > 0.9


@pytest.mark.slow
def test_cantilever_sag_fine(cpu):
    ratio, cells = cantilever_sag(3072)
    assert cells == 4 and 0.85 < ratio < 1.02  # measured 0.876


@pytest.mark.parametrize("damping, tolerance", [(0.0, 1e-9), (1e-4, 1e-5)])
def test_spinning_body_keeps_momentum_and_volumes(cpu, damping, tolerance):
    omega = np.array([0.0, 3.0, 8.0])
    material = dataclasses.replace(sb.materials.RUBBER, damping=damping)
    scene = box_scene(size=(0.4, 0.2, 0.1), elements=256, material=material,
                      angular_velocity=tuple(omega), velocity=(0.5, 0, 0))
    sim = sb.Simulation(scene)
    m0 = sim.metrics()
    sim.advance(0.5)
    m1 = sim.metrics()
    L0, L1 = np.array(m0["angular_momentum"]), np.array(m1["angular_momentum"])
    p0, p1 = np.array(m0["linear_momentum"]), np.array(m1["linear_momentum"])
    # Elastic forces are rotation invariant, hence torque-free, and symplectic Euler then conserves L
    # to the rotation-extraction tolerance (measured 3e-11). The stiffness damping, computed in the
    # element's rotated frame, has a torque of order strain x damping (measured 2e-6 here).
    assert np.linalg.norm(L1 - L0) < tolerance * np.linalg.norm(L0)
    assert np.linalg.norm(p1 - p0) < 1e-12 * np.linalg.norm(p0)
    snap = sim.snapshot()
    from sandbox.mesh.tetmesh import tet_signed_volumes

    ratio = tet_signed_volumes(snap["vertex_pos"], snap["tets"]) / sim.model.tet_rest_volume
    # Centrifugal stretch rho omega^2 r^2 / E is ~1e-3 for rubber here: volumes within 1%.
    assert np.all(np.abs(ratio - 1.0) < 1e-2)


def _polar_rotations(sim):
    from sandbox.pieces import polar_rotation

    x = sim.state.positions(sim.topology.vertex_count)
    t = sim.topology.tets
    return polar_rotation(np.stack([x[t[:, j]] - x[t[:, 0]] for j in (1, 2, 3)], axis=2) @ sim.model.tet_Dm_inv)


@pytest.mark.parametrize("turn", [3e-7, 3e-5, 3e-4])
def test_a_slowly_turning_ringing_body_keeps_its_angular_momentum_and_its_tets_polar_rotations(cpu, turn):
    """The step takes a rotation correction to first order where that leaves under 1e-8 rad
    (kernels.STEP_FIRST_ORDER): an undamped concrete block turning by `turn` rad per substep while it rings,
    on that path for the first two, by Newton's step for the third. Angular momentum holds to 1e-9 (the
    elastic forces are torque-free to the rotation's residual: measured 3e-11 on the first-order path,
    1e-15 by Newton; keeping the warm start instead of the first-order step loses 1.6e-6), and each tet's
    stored rotation equals the polar rotation of the positions it was computed from within 1e-9 rad
    (measured 1e-12 to 3e-11; the first-order step's bound is 1e-8)."""
    material = dataclasses.replace(sb.materials.CONCRETE, damping=0.0)
    size = dict(size=(0.4, 0.2, 0.1), elements=256, material=material)
    omega = turn / sb.Simulation(box_scene(**size)).dt

    def velocity(p):   # the turn about z plus an expansion that rings
        return np.cross([0.0, 0.0, omega], p) + 0.1 * (p - p.mean(axis=0))

    sim = sb.Simulation(box_scene(**size, velocity=velocity))
    L0 = np.array(sim.metrics()["angular_momentum"])
    sim.advance(0.01)
    before = _polar_rotations(sim)
    sim.advance(sim.dt)
    L1 = np.array(sim.metrics()["angular_momentum"])
    assert np.linalg.norm(L1 - L0) < 1e-9 * np.linalg.norm(L0)
    from sandbox.impactors import quaternion_matrix

    stored = quaternion_matrix(sim.state.rotation.to_numpy())
    between = np.transpose(stored, (0, 2, 1)) @ before
    skew = between - np.transpose(between, (0, 2, 1))         # 2 sin(angle) [axis]x: exact near 0, unlike acos
    angle = 0.5 * np.linalg.norm(np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], -1), axis=1)
    assert angle.max() < 1e-9


def test_cube_dropped_on_ground_comes_to_rest(cpu):
    scene = box_scene(size=(0.2, 0.2, 0.2), center=(0, 0, 0.5), elements=64, gravity=(0, 0, -G),
                      ground={"friction": 0.5, "restitution": 0.0}, velocity=(0.3, 0, 0))
    sim = sb.Simulation(scene)
    sim.advance(2.0)
    m = sim.metrics()
    x = sim.snapshot()["vertex_pos"]
    assert x[:, 2].min() > -1e-6                           # nothing below the ground
    assert m["energy"]["kinetic"] < 1e-6 * m["total_mass"]  # at rest: speed ~ 1 mm/s or less
    assert x[:, 2].mean() == pytest.approx(0.1, abs=0.005)  # resting on its face (rubber sags a little)


def test_pinned_vertices_stay_exactly_fixed(cpu):
    scene = box_scene(size=(1.0, 0.1, 0.1), center=(0.5, 0, 0), elements=96, gravity=(0, 0, -G),
                      pinned=lambda p: p[:, 0] < 1e-9)
    sim = sb.Simulation(scene)
    sim.advance(0.2)
    x = sim.snapshot()["vertex_pos"]
    pinned = sim.model.vertex_pinned
    assert pinned.sum() > 0
    assert np.array_equal(x[pinned], sim.model.rest_pos[pinned])


def test_stiff_concrete_wall_is_stable(cpu):
    """Real stiffness: a 16k-tet concrete wall, pinned at its base, stays bounded."""
    scene = sb.Scene(name="wall", duration=1.0)
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(2.0, 0.25, 1.5), center=(0, 0, 0.75)), material=sb.materials.CONCRETE,
                   elements=16384, pinned=lambda p: p[:, 2] < 1e-6, velocity=(0, 1.0, 0), fracture=None)
    sim = sb.Simulation(scene)
    sim.advance(400 * sim.dt)   # a few wave transits through the thickness
    m = sim.metrics()
    e0 = 0.5 * m["total_mass"] * 1.0**2
    # No energy source but the initial kick (gravity's work on a pinned wall is tiny): bounded by it.
    assert m["energy"]["kinetic"] + m["energy"]["elastic"] < 1.2 * e0
    assert sim.model.tet_count == pytest.approx(16384, rel=0.15)


def test_simulations_of_different_sizes_share_compiled_kernels(cpu):
    """State lives in ndarrays: a resolution sweep compiles each kernel once, whatever the size (the step
    once per number of worker threads it runs on: one below THREADS_FROM tets)."""
    from sandbox.fem import kernels

    workers = set()
    for n in (64, 300, 1000, 3000):
        sim = sb.Simulation(box_scene(elements=n))
        sim.advance(2 * sim.dt)
        sim.metrics()
        workers.add(sim.stepper.workers)
        del sim
    assert len(kernels.step_threads._primal.compiled_kernels) == len(workers)
    assert len(kernels.compute_stress_energy._primal.compiled_kernels) == 1


def test_unstable_run_stops_with_a_diagnosis(cpu):
    scene = box_scene(size=(0.2, 0.2, 0.2), elements=64, material=sb.materials.STEEL, velocity=(0, 0, 1.0))
    sim = sb.Simulation(scene)
    sim.dt *= 30.0          # far past the CFL limit
    with pytest.raises(sb.SimulationUnstable, match="unstable at t=.*body 'body0'.*smaller cfl"):
        sim.advance(2000 * sim.dt)


def test_support_motion_moves_the_pinned_vertices_exactly(cpu):
    amplitude, frequency = 0.01, 5.0
    motion = lambda t: (amplitude * math.sin(2 * math.pi * frequency * t), 0.0, 0.0)  # noqa: E731
    scene = sb.Scene(name="shake", duration=1.0)
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 1.0), center=(0, 0, 0.5)), material=sb.materials.RUBBER,
                   elements=256, pinned=lambda p: p[:, 2] < 1e-6, support_motion=motion, fracture=None)
    sim = sb.Simulation(scene)
    x0 = sim.snapshot()["vertex_pos"]
    base = x0[:, 2] < 1e-6
    for _ in range(4):
        sim.advance(0.037)
        x = sim.snapshot()["vertex_pos"]
        # Prescribed at every substep: exact to rounding.
        assert np.allclose(x[base] - x0[base], motion(sim.time), atol=1e-12)
    assert np.abs(x[~base, 0] - x0[~base, 0]).max() > 1e-3     # the column is dragged along


def test_a_press_reads_hookes_load_and_does_the_strain_energy_s_work(cpu):
    """A concrete bar (1 x 0.1 x 0.1 m, nu = 0, undamped) on a frictionless rigid ground, its top face
    pinned and pressed down 0.1 mm by support_motion over 20 ms (18 periods of its axial mode, a half
    cosine): the support's mean reaction over 24..28 ms, from its impulse, is E A d / L within 1% (a
    uniform strain, which linear tets represent exactly; measured 0.13%, the ringing left), its work
    1/2 k d^2 within 1% (measured 0.05%), and the ledger's balance (held + dissipated - work_in, the
    support's work now booked) stays within 0.5% of that work (measured 0.05%)."""
    mat = dataclasses.replace(sb.materials.CONCRETE, nu=0.0, damping=0.0)
    length, side, d, ramp = 1.0, 0.1, 1e-4, 0.02

    def press(t):
        return (0.0, 0.0, -d * 0.5 * (1.0 - math.cos(math.pi * min(t / ramp, 1.0))))

    scene = sb.Scene(name="press", duration=1.0, gravity=(0, 0, 0))
    scene.add_ground(friction=0.0)
    scene.add_body(sb.shapes.Box(size=(side, side, length), center=(0, 0, length / 2)), material=mat,
                   elements=160, fracture=None, debris=None, name="bar",
                   pinned=lambda p: p[:, 2] >= length - 1e-9, support_motion=press)
    sim = sb.Simulation(scene)
    start = sim.metrics()["energy"]["balance"]
    sim.advance_to(0.024)
    before = sim.metrics()["supports"]["bar"]
    sim.advance_to(0.028)
    m = sim.metrics()
    after, e = m["supports"]["bar"], m["energy"]
    k = mat.E * side * side / length
    load = -(after["impulse"][2] - before["impulse"][2]) / 0.004
    assert after["displacement"] == pytest.approx([0.0, 0.0, -d])
    assert load == pytest.approx(k * d, rel=0.01)
    assert after["work"] == pytest.approx(0.5 * k * d * d, rel=0.01)
    assert e["work"]["supports"] == after["work"]
    assert abs(e["balance"] - start) < 0.005 * after["work"]


def test_support_motion_errors_name_the_problem():
    box = sb.shapes.Box(size=(0.2, 0.2, 0.2))
    with pytest.raises(ValueError, match="pinned"):
        sb.Scene(name="s", duration=1.0).add_body(box, material=sb.materials.RUBBER, elements=64,
                                                  support_motion=lambda t: (0, 0, 0))
    with pytest.raises(ValueError, match="support_motion"):
        sb.Scene(name="s", duration=1.0).add_body(box, material=sb.materials.RUBBER, elements=64,
                                                  pinned=lambda p: p[:, 2] < 0, support_motion=lambda t: (0, 0))


def test_velocity_field_expands_a_free_bar_with_zero_momentum(cpu):
    """add_body(velocity=callable): an expanding field v = rate x (x - c) has zero total momentum and
    the kinetic energy of the continuum, rho A rate^2 L^3 / 24 (uniaxial), to the lumping's accuracy."""
    rate, length = 2.0, 1.0
    scene = box_scene(size=(length, 0.1, 0.1), material=sb.Material(E=1e6, nu=0.0, density=1000.0),
                      elements=256, velocity=lambda p: np.column_stack([rate * p[:, 0], 0 * p[:, 0], 0 * p[:, 0]]))
    sim = sb.Simulation(scene)
    m = sim.metrics()
    v = sim.snapshot()["vertex_vel"]
    assert np.allclose(v[:, 0], rate * sim.model.rest_pos[:, 0], rtol=0, atol=1e-12)
    assert np.abs(m["linear_momentum"]).max() < 1e-12                # symmetric field, symmetric mesh
    # Lumped masses integrate v^2 by the vertex rule: exact to O(h^2), 2% at 256 tets.
    exact = 1000.0 * 0.01 * rate**2 * length**3 / 24
    assert m["energy"]["kinetic"] == pytest.approx(exact, rel=2e-2)


def test_a_bad_velocity_field_is_named():
    box = sb.shapes.Box(size=(0.2, 0.2, 0.2))
    scene = sb.Scene(name="s", duration=1.0)
    scene.add_body(box, material=sb.materials.RUBBER, elements=64, velocity=lambda p: p[:, :2], name="bar")
    with pytest.raises(ValueError, match="velocity of body 'bar'.*shape"):
        sb.Simulation(scene)


def test_a_sliver_does_not_let_damping_set_the_step_and_the_first_bending_mode_keeps_its_damping(cpu):
    """A stubby cantilever (0.4 x 0.1 x 0.1 m, 384 tets, beta = 1.1e-4 s) with one top vertex pushed 90%
    of a cell into it: Kelvin-Voigt damping would overdamp the six slivers and cut the step to 1/10 of the
    undamped one (of the body's assembled top frequency, which the slivers raise 3x; 1/44 under their own
    bound); their damping stress relaxes instead, so the step is within 20% of the undamped one
    (measured 0.81), set by the slivers alone. The first bending mode
    still gets Rayleigh's damping ratio beta omega / 2 within 5% (measured 1.002; the slivers hold
    almost none of its strain energy)."""
    from sandbox.mesh.generate import tetrahedralize
    from sandbox.simulation import CFL

    box = tetrahedralize(sb.shapes.Box(size=(0.4, 0.1, 0.1), center=(0.2, 0, 0)), 384)    # cells 5 x 5 x 2.5 cm
    v = box.vertices.copy()
    v[np.isclose(v[:, 2], 0.05) & np.isclose(v[:, 0], 0.2) & np.isclose(v[:, 1], 0.0), 2] -= 0.9 * 0.025
    beta = 1.1e-4
    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(TetMesh(v, box.tets), material=sb.Material(E=1e8, nu=0.0, density=1000.0, damping=beta),
                   elements=None, pinned=lambda p: p[:, 0] < 1e-9,
                   velocity=lambda p: np.column_stack([0 * p[:, 0], 0 * p[:, 0], 0.05 * (p[:, 0] / 0.4) ** 2]))
    sim = sb.Simulation(scene)
    top = sim.model.tet_omega()
    undamped = CFL * np.min(2.0 / top)
    zeta_top = 0.5 * beta * top
    kelvin_voigt = CFL * np.min(2.0 / top / (np.hypot(1.0, zeta_top) + zeta_top))
    assert (sim.model.relaxation_times() > 0).sum() == 6
    assert kelvin_voigt < 0.15 * undamped
    assert sim.dt >= 0.8 * undamped
    tip = sim.model.rest_pos[:, 0] > 0.4 - 1e-9
    z, t = [], []
    for k in range(300):
        sim.advance_to((k + 1) * 0.001)
        z.append(sim.snapshot(stress=False)["vertex_pos"][tip, 2].mean())
        t.append(sim.time)
    z, t = np.array(z), np.array(t)
    peak = [i for i in range(1, len(z) - 1) if z[i] > max(z[i - 1], 0.0) and z[i] >= z[i + 1]]
    omega = 2 * math.pi / np.diff(t[peak]).mean()
    zeta = -np.polyfit(t[peak], np.log(z[peak]), 1)[0] / omega
    assert zeta / (0.5 * beta * omega) == pytest.approx(1.0, abs=0.05)


def _undamped_scene(mesh, fracture=None):
    """A free stiff block (undamped, no gravity) kicked by a seeded random velocity field, so that
    every mode, the top one included, starts with some energy. No body contact: shattered tets start
    face to face, and contact would push them apart."""
    rng = np.random.default_rng(3)
    scene = sb.Scene(name="t", duration=1.0, gravity=(0, 0, 0), body_contact=False)
    strength = math.inf if fracture is None else 1e8
    scene.add_body(mesh, material=sb.Material(E=1e10, nu=0.3, density=1000.0, damping=0.0, tensile_strength=strength),
                   elements=None, fracture=fracture, velocity=lambda p: 0.01 * rng.standard_normal(p.shape))
    return scene


def _shattered(mesh):
    """The tets of `mesh`, each on its own four vertices: the state after every face has split."""
    return TetMesh(mesh.vertices[mesh.tets.ravel()], np.arange(4 * mesh.tet_count).reshape(-1, 4), allow_pieces=True)


def test_the_top_frequency_is_bounded_by_the_tets_own_and_2c_over_h_is_not_a_bound():
    """fem/frequency.py: the assembled top frequency (Lanczos) of a lattice mesh lies below its tets'
    largest own frequency (the element eigenvalue inequality; measured 0.8 of it here), equals it once
    every tet stands alone (to Lanczos' tolerance, 1e-6 here), and lies above 2 c / h_min, the estimate
    the step used before (measured 1.03x): that was not a bound."""
    from sandbox.fem.frequency import assembled_omega, element_omega
    from sandbox.mesh.generate import tetrahedralize

    lam, mu, rho = 0.577e6, 0.385e6, 1000.0
    for mesh in (tetrahedralize(sb.shapes.Box(size=(0.4, 0.2, 0.1)), 512), _shattered(
            tetrahedralize(sb.shapes.Box(size=(0.2, 0.2, 0.2)), 64))):
        E = len(mesh.tets)
        p = mesh.vertices[mesh.tets]
        Dm = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
        volume = np.linalg.det(Dm) / 6.0
        mass = np.bincount(mesh.tets.ravel(), weights=np.repeat(rho * volume / 4.0, 4))
        own = element_omega(np.linalg.inv(Dm), np.full(E, lam), np.full(E, mu), np.full(E, rho))
        top = assembled_omega(mesh.tets, np.linalg.inv(Dm), volume, np.full(E, lam), np.full(E, mu), mass)
        altitude = 3.0 * volume / np.array([np.linalg.norm(np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a]), axis=1)
                                            / 2.0 for a, b, c in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))]).max(0)
        estimate = (2.0 * np.sqrt((lam + 2.0 * mu) / rho) / altitude).max()
        if mesh.vertex_count == 4 * E:
            assert top == pytest.approx(own.max(), rel=1e-6)
        else:
            assert top < 0.9 * own.max() and top > 1.01 * estimate


@pytest.mark.parametrize("shatter", [False, True])
def test_the_step_is_stable_at_the_default_share_of_its_bound_and_not_at_1_1(cpu, shatter):
    """An undamped block kicked in every mode runs 3000 substeps at the default cfl (0.9 of the bound:
    its assembled top frequency, unbreakable) with its energy bounded and not growing, and blows up at
    1.1 of the limit (the top mode grows 2.4x a substep there). Symplectic Euler conserves a modified
    energy, y^2 + v^2 - (omega dt) y v per mode (y = omega x), so the plain energy of a mode at
    omega dt = 1.8 swings within (1 -+ 0.9) of it: at most 19x where it started, never more. The same with its tets
    shattered apart, where the bound is each tet's own frequency, the one breakable bodies run at."""
    from sandbox.mesh.generate import tetrahedralize
    from sandbox.simulation import CFL

    mesh = tetrahedralize(sb.shapes.Box(size=(0.2, 0.2, 0.2)), 64 if shatter else 256)
    if shatter:
        mesh = _shattered(mesh)
    sim = sb.Simulation(_undamped_scene(mesh))
    limit = 2.0 / sim.model.tet_omega().max()
    assert sim.dt <= CFL * limit and sim.dt > 0.98 * CFL * limit       # substep(): divides 1/1200 s
    e0 = sim.metrics()["energy"]["kinetic"]
    held = []
    for _ in range(30):
        sim.advance(100 * sim.dt)
        e = sim.metrics()["energy"]
        held.append(e["kinetic"] + e["elastic"])
    assert max(held) < 19.0 * e0
    assert max(held[20:]) < 2.0 * max(held[:10])     # the swings beat; an unstable mode grows 2.4x a substep
    sim = sb.Simulation(_undamped_scene(mesh))
    sim.dt = 1.1 * limit
    with pytest.raises(sb.SimulationUnstable):
        sim.advance(3000 * sim.dt)


def test_a_breakable_body_steps_at_its_tets_own_bound_and_an_unbreakable_one_at_its_assembled(cpu):
    """Splitting vertices can only raise the top frequency up to the tets' own bound, so a breakable
    body takes that; an unbreakable one keeps its topology and takes its assembled top frequency (about
    1.25x longer substeps here)."""
    from sandbox.mesh.generate import tetrahedralize

    mesh = tetrahedralize(sb.shapes.Box(size=(0.2, 0.2, 0.2)), 256)
    broken = sb.Simulation(_undamped_scene(mesh, fracture=sb.Fracture()))
    whole = sb.Simulation(_undamped_scene(mesh))
    assert broken.model.body_omega_scale == (1.0,)
    assert np.array_equal(broken.model.tet_omega(), broken.model.tet_element_omega)
    assert whole.model.body_omega_scale[0] < 0.9
    assert whole.dt > 1.15 * broken.dt
