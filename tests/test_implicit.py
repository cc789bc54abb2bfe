"""The implicit integrator (backward Euler, warped stiffness, PCG) against analytic solutions, the explicit
integrator, stability at frame-sized steps, and its energy behaviour."""
import dataclasses

import numpy as np
import pytest

import sandbox as sb
from conftest import box_scene
from structured import write_box
from test_fem_physics import cantilever_sag

G = 9.81


RUBBER = dataclasses.replace(sb.materials.RUBBER, tensile_strength=float("inf"))   # unbreakable
CONCRETE = sb.materials.CONCRETE


def energy(sim) -> float:
    e = sim.metrics()["energy"]
    return e["kinetic"] + e["elastic"]


def test_free_fall_is_exact(cpu):
    """Gravity is linear: backward Euler gives v_n = v0 - g n h, x_n = x0 + v0 t - g h^2 n (n + 1) / 2."""
    scene = box_scene(size=(0.2, 0.2, 0.2), center=(0, 0, 5.0), elements=64, gravity=(0, 0, -G),
                      velocity=(1.0, 0.0, 2.0), material=RUBBER)
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=1 / 60)
    start = sim.snapshot()["vertex_pos"]
    sim.advance(0.5)
    n, h = sim.steps, sim.dt
    assert n == 30 and h == 1 / 60
    moved = sim.snapshot()["vertex_pos"] - start
    # The body moves rigidly (no strain arises), to the CG tolerance: 1e-9 m is far below a step's g h^2.
    assert np.abs(moved[:, 0] - 1.0 * n * h).max() < 1e-9
    assert np.abs(moved[:, 2] - (2.0 * n * h - 0.5 * G * h * h * n * (n + 1))).max() < 1e-9


def test_static_cantilever_sag_matches_the_explicit_integrator(cpu):
    """The static solution does not depend on the integrator: backward Euler's numerical damping
    (amplitude x 1/sqrt(1 + (omega h)^2) per step, 0.88 for the first mode here) leaves the sag after
    1.5 s; the issue asks for 2%, measured 1e-6."""
    material = sb.Material(E=1e8, nu=0.0, density=1000.0, damping=1e-5)
    scene = box_scene(size=(1.0, 0.1, 0.1), center=(0.5, 0, 0), material=material, elements=384,
                      gravity=(0, 0, -G), pinned=lambda p: p[:, 0] < 1e-9)
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=1 / 60)
    sim.advance(1.5)
    x, rest = sim.snapshot()["vertex_pos"], sim.model.rest_pos
    tip = rest[:, 0] > 1.0 - 1e-9
    implicit = -(x[tip, 2] - rest[tip, 2]).mean()
    explicit = cantilever_sag(384)[0] * (1000.0 * G * 0.01 / (8 * 1e8 * 0.1 ** 4 / 12))
    assert implicit == pytest.approx(explicit, rel=0.02)


def test_hanging_bar_elongation(cpu):
    """rho g L^2 / (2 E) (nu = 0: exactly 1D; linear tets hold the linear stress exactly), within 1% as
    for the explicit integrator."""
    material = sb.Material(E=1e6, nu=0.0, density=1000.0, damping=1e-4)
    scene = box_scene(size=(0.1, 0.1, 1.0), center=(0, 0, -0.5), material=material, elements=800,
                      gravity=(0, 0, -G), pinned=lambda p: p[:, 2] > -1e-9)
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=1 / 60)
    sim.advance(2.0)
    x, rest = sim.snapshot()["vertex_pos"], sim.model.rest_pos
    bottom = rest[:, 2] < -1.0 + 1e-9
    elongation = -(x[bottom, 2] - rest[bottom, 2]).mean()
    assert elongation == pytest.approx(1000.0 * G / (2 * 1e6), rel=1e-2)


def test_energy_never_rises_in_undamped_free_vibration(cpu):
    """Backward Euler only loses energy: a bar set vibrating (no damping, no gravity) has a kinetic plus
    elastic energy that falls step after step (to the CG tolerance, 1e-9 of it)."""
    material = dataclasses.replace(RUBBER, damping=0.0)
    scene = box_scene(size=(0.4, 0.1, 0.1), elements=256, material=material,
                      velocity=lambda p: np.stack([2.0 * p[:, 0], 0 * p[:, 0], 0 * p[:, 0]], axis=1))
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=1 / 240)
    energies, elastic = [energy(sim)], []
    for _ in range(40):
        sim.advance(sim.dt)
        energies.append(energy(sim))
        elastic.append(sim.metrics()["energy"]["elastic"])
    energies = np.array(energies)
    assert np.all(np.diff(energies) <= 1e-9 * energies[0])
    # It does vibrate (the kinetic energy turns elastic: the bar's 37 Hz stretch mode, omega h = 1) and it
    # loses energy (backward Euler's amplitude factor 1 / sqrt(1 + (omega h)^2) per step): not a frozen bar.
    assert max(elastic) > 0.2 * energies[0]
    assert energies[-1] < 0.5 * energies[0]


def concrete_drop(elements, seconds, h):
    material = dataclasses.replace(sb.materials.CONCRETE, tensile_strength=float("inf"))
    scene = box_scene(size=(2.0, 0.25, 1.5), center=(0, 0, 0.95), material=material, elements=elements,
                      gravity=(0, 0, -G), ground={}, fracture=None)
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=h)
    sim.advance(seconds)
    return sim


def test_concrete_is_stable_at_a_frame_step_and_comes_to_rest(cpu):
    """A concrete wall dropped 0.2 m at h = 1/60 s (1700 times its explicit stable step): no blow-up,
    nothing below the ground, and it lies still on it after a second (a vertex's speed below 1 mm/s)."""
    sim = concrete_drop(1024, 1.0, 1 / 60)
    assert sim.dt > 1000 * sim.model.stable_dt(0.5)
    s = sim.snapshot()
    assert s["vertex_pos"][:, 2].min() >= -1e-9
    assert np.abs(s["vertex_vel"]).max() < 1e-3
    assert sim.stepper.last["residual"] < 1e-5


def test_concrete_is_stable_at_a_frame_step_at_16k(cpu):
    """The same at 16384 elements over 0.25 s (the drop and the landing): bounded speeds, no NaN."""
    sim = concrete_drop(16384, 0.25, 1 / 60)
    v = sim.snapshot()["vertex_vel"]
    assert np.isfinite(v).all() and np.abs(v).max() < 3.0     # the landing speed is sqrt(2 g 0.2) = 2 m/s


def test_resting_block_does_not_drift(cpu):
    """A block on the ground for 10 s at h = 1/60 s stays where it is: no sinking, no creep (< 1 mm)."""
    scene = box_scene(size=(0.5, 0.5, 0.5), center=(0, 0, 0.25), material=sb.materials.CONCRETE, elements=256,
                      gravity=(0, 0, -G), ground={}, fracture=None)
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=1 / 60)
    start = sim.snapshot()["vertex_pos"]
    sim.advance(10.0)
    moved = sim.snapshot()["vertex_pos"] - start
    assert np.abs(moved).max() < 1e-3
    assert sim.snapshot()["vertex_pos"][:, 2].min() >= -1e-9


def test_same_run_twice_is_bitwise_equal(cpu):
    a = concrete_drop(256, 0.3, 1 / 60).snapshot()["vertex_pos"]
    b = concrete_drop(256, 0.3, 1 / 60).snapshot()["vertex_pos"]
    assert np.array_equal(a, b)


def test_bad_integrator_arguments_are_refused(cpu):
    scene = box_scene(elements=64)
    with pytest.raises(sb.BadInput, match="integrator must be one of explicit, implicit, hybrid"):
        sb.Simulation(scene, integrator="backward")
    with pytest.raises(sb.BadInput, match=r"implicit_dt must be in \[1e-06, 0.1\] s"):
        sb.Simulation(scene, integrator="implicit", implicit_dt=0.5)


def test_block_stack_stands_without_drift(cpu):
    """Three concrete blocks stacked (each 2 cm off the one below) on the ground for 10 s at h = 1/60 s:
    the contact springs are in the step's matrix (k = m_eff (10 / h)^2), so the upper blocks sink by
    g h^2 / 100 times the block's mass over its touching vertices' (measured 0.6 and 0.9 mm). The landing
    on the springs leaves a slow sway (0.1 to 0.2 mm, decaying: 2.5 mm/s at 1 s, 0.16 mm/s at 10 s),
    and no drift: the top block's mean moves less than 0.2 mm from 5 s to 10 s (measured 0.09 mm)."""
    scene = sb.Scene(name="stack", duration=10.0)
    scene.add_ground()
    for k in range(3):
        scene.add_body(sb.shapes.Box(size=(0.5, 0.5, 0.5), center=(0.02 * k, 0, 0.25 + 0.5 * k)),
                       material=sb.materials.CONCRETE, elements=256, fracture=None, name=f"block{k}")
    sim = sb.Simulation(scene, integrator="implicit", implicit_dt=1 / 60)
    top = slice(sim.model.bodies[2].vertex_start, sim.model.bodies[2].vertex_stop)
    start = sim.snapshot()["vertex_pos"]
    sim.advance(5.0)
    early = sim.snapshot()["vertex_pos"][top].mean(axis=0)
    sim.advance(5.0)
    s = sim.snapshot()
    late = s["vertex_pos"]
    assert sim.contact.count > 0
    assert np.abs(late - start).max() < 2e-3
    assert np.linalg.norm(late[top].mean(axis=0) - early) < 2e-4
    assert np.abs(s["vertex_vel"]).max() < 1e-3
    assert -2e-3 < (late - start)[top, 2].mean() < -1e-4      # it rests on the springs, not in the air


def shaken_pair(peak_g: float, friction: float = 0.7):
    """A concrete block resting on another whose foot is pinned and shaken along x (x = A sin(w t), ramped
    over the first 0.2 s, peak acceleration A w^2 = peak_g g, 2 Hz), stepped implicitly at 1/120 s for
    0.6 s. Returns the top block's x, the lower block's top x (the mean of its top vertices) and the
    largest principal stress [Pa], per step."""
    w = 2 * np.pi * 2.0
    amplitude = peak_g * G / w ** 2

    def motion(t):
        return (min(1.0, t / 0.2) * amplitude * np.sin(w * t), 0.0, 0.0)
    concrete = dataclasses.replace(sb.materials.CONCRETE, friction=friction)
    scene = sb.Scene(name="shaken", duration=0.6)
    scene.add_body(sb.shapes.Box(size=(0.5, 0.5, 0.5), center=(0, 0, 0.25)), material=concrete, elements=256,
                   fracture=None, pinned=lambda p: p[:, 2] < 1e-6, support_motion=motion, name="base")
    # Flat (0.4 x 0.4 x 0.15 m): it would tip only beyond 2.7 g (half its width over half its height).
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.15), center=(0, 0, 0.575)), material=concrete, elements=128,
                   fracture=None, name="top")
    sim = sb.Simulation(scene, integrator="implicit")
    base, top = (slice(b.vertex_start, b.vertex_stop) for b in sim.model.bodies)
    rest = sim.snapshot()["vertex_pos"]
    upper = np.flatnonzero(rest[base, 2] > 0.5 - 1e-6)
    out = []
    for _ in range(72):
        sim.advance(1 / 120)
        s = sim.snapshot()
        x = s["vertex_pos"][:, 0] - rest[:, 0]
        out.append((x[top].mean(), x[base][upper].mean(), np.linalg.eigvalsh(s["tet_stress"])[:, -1].max()))
    return np.array(out)


def test_friction_between_pieces_is_in_the_solve(cpu):
    """Friction at the contact pairs is part of the implicit system: a sticking pair's tangential spring;
    where it would pull harder than mu times the pair's solved normal impulse, the kinetic impulse in b,
    solved again. Shaken at 0.3 g under mu = 0.7 the top block sticks: it follows the lower block's top
    within 2 mm (peak travel 19 mm), and the stress stays that of the shaking, below 0.1 MPa (the top
    block's inertia over the contact, 58 kg x 0.3 g / 0.16 m^2, is 1 kPa; friction impulses added to
    single vertices after the solve made 42 MPa in a shaken column). At 1.5 g it slips: its largest lag
    behind the lower block, 82.9 mm (the explicit integrator: 82.6 mm), is a rigid block's on a Coulomb
    support, 82.9 mm (integrated at 1e-5 s), within 5%."""
    stick = shaken_pair(0.3)
    assert np.abs(stick[:, 1]).max() > 0.015                 # the shaking moved the lower block's top
    assert np.abs(stick[:, 0] - stick[:, 1]).max() < 2e-3
    assert stick[:, 2].max() < 1e5
    slip = shaken_pair(1.5)
    assert np.abs(slip[:, 0] - slip[:, 1]).max() == pytest.approx(rigid_block_lag(1.5, 0.7), rel=0.05)
    assert slip[:, 2].max() < 1e6


def rigid_block_lag(peak_g: float, mu: float) -> float:
    """The largest lag of a rigid block on a support moving as in shaken_pair, under Coulomb friction."""
    dt = 1e-5
    t = np.arange(0.0, 0.6, dt)
    w = 2 * np.pi * 2.0
    x = np.minimum(1.0, t / 0.2) * peak_g * G / w ** 2 * np.sin(w * t)
    vb = np.gradient(x, dt)
    ab = np.gradient(vb, dt)
    u = xp = lag = 0.0
    for k in range(len(t)):
        rel = u - vb[k]
        if abs(rel) < 1e-6 and abs(ab[k]) <= mu * G:
            u = vb[k]
        else:
            u -= np.sign(rel if abs(rel) > 1e-9 else -ab[k]) * mu * G * dt
        xp += u * dt
        lag = max(lag, abs(xp - x[k]))
    return lag


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_a_block_slides_on_a_slab_with_kinetic_friction(cpu, mu):
    """A concrete block sent at 2 m/s along a pinned slab, stepped implicitly at 1/120 s, decelerates at
    mu g within 5% (from 1/30 s on, after its landing: it starts just touching) and at 0 for mu = 0
    within 0.02 m/s^2. Pairs are ranked at the step's end: a slab vertex the block's front face had just
    reached, ranked by the present depth, paired with that face and stopped the block; a pair that
    separated stayed in the system as a spring pulling it back."""
    concrete = dataclasses.replace(sb.materials.CONCRETE, friction=mu)
    scene = sb.Scene(name="slide", duration=0.2)
    scene.add_body(sb.shapes.Box(size=(2.0, 1.0, 0.3), center=(0, 0, 0.15)), material=concrete, elements=512,
                   fracture=None, pinned=lambda p: p[:, 2] < 1e-6, name="slab")
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.15), center=(-0.5, 0, 0.375)), material=concrete,
                   elements=128, fracture=None, name="block", velocity=(2.0, 0, 0))
    sim = sb.Simulation(scene, integrator="implicit")
    block = slice(sim.model.bodies[1].vertex_start, sim.model.bodies[1].vertex_stop)
    speeds = []
    for _ in range(20):
        sim.advance(1 / 120)
        speeds.append(sim.snapshot()["vertex_vel"][block, 0].mean())
    decel = (speeds[3] - speeds[19]) / (16 / 120)
    if mu == 0.0:
        assert abs(decel) < 0.02 and min(speeds) > 1.99
    else:
        assert decel == pytest.approx(mu * G, rel=0.05)


def test_an_overlap_its_approach_does_not_explain_is_let_go_slowly(cpu):
    """A block started 2 mm deep in a pinned slab (as crack faces split overlapping, or a vertex slid onto
    a deeper triangle, present it): the implicit step pushes such a depth out at body_contact.RECOVERY
    (0.1 m/s) at most, as the explicit step absorbs it, instead of at once (2 mm within one 1/120 s step
    is 0.24 m/s; on a crumbling column's faces that flung pieces at 16 m/s)."""
    from sandbox.fem.body_contact import RECOVERY

    scene = sb.Scene(name="overlap", duration=0.2, gravity=(0.0, 0.0, 0.0))
    scene.add_body(sb.shapes.Box(size=(1.0, 1.0, 0.3), center=(0, 0, 0.15)), material=sb.materials.CONCRETE,
                   elements=256, fracture=None, pinned=lambda p: p[:, 2] < 1e-6, name="slab")
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.15), center=(0, 0, 0.3 + 0.075 - 0.002)),
                   material=sb.materials.CONCRETE, elements=128, fracture=None, name="block")
    sim = sb.Simulation(scene, integrator="implicit")
    block = slice(sim.model.bodies[1].vertex_start, sim.model.bodies[1].vertex_stop)
    start = sim.snapshot()["vertex_pos"][block, 2].mean()
    speeds = []
    for _ in range(12):
        sim.advance(1 / 120)
        speeds.append(sim.snapshot()["vertex_vel"][block, 2].mean())
    assert 0.3 * RECOVERY < max(speeds) < 1.5 * RECOVERY        # it is pushed out, slowly
    assert sim.snapshot()["vertex_pos"][block, 2].mean() > start + 0.0015


def knock(integrator):
    """A steel ball (0.15 m, 5 m/s) sent at a concrete block resting on the ground, 0.75 m away."""
    scene = sb.Scene(name="knock", duration=1.0)
    scene.add_ground(friction=0.6)
    scene.add_body(sb.shapes.Box(size=(0.4, 0.2, 0.4), center=(0.0, 0.0, 0.2)), material=sb.materials.CONCRETE,
                   elements=128, fracture=None, name="block")
    scene.add_impactor(sb.shapes.Sphere(radius=0.15), material=sb.materials.STEEL, position=(0.0, -1.0, 0.2),
                       velocity=(0.0, 5.0, 0.0), name="ball")
    sim = sb.Simulation(scene, integrator=integrator)
    modes, times, speeds = [], [], []
    for _ in range(30):
        sim.advance(1 / 30)
        modes.append(sim.mode)
        times.append(sim.time)
        speeds.append(float(sim.snapshot()["vertex_vel"][:, 1].mean()))
    return sim, modes, times, speeds


def test_hybrid_steps_implicitly_until_the_impact_and_matches_the_explicit_run(cpu):
    """The hybrid runs backward Euler while the ball is far (more than its size plus its travel in
    HYBRID_HOLD from the block), explicit substeps through the impact, and implicit steps again in the
    knocked block's flight (until it tumbles too fast for 8 solves a step); frames stay on exact times
    through the switches. The impact is the explicit
    step's, so the block leaves it as in the explicit run (its mean speed at 0.3 s within 1%, measured
    0.1%) and the ball rebounds alike (within 1%). What follows differs: the block tumbles and lands,
    and an implicit landing is inelastic, so where it ends is not compared (1.6 to 2.4 m against 1.7 m
    explicitly, depending on which steps were implicit)."""
    explicit, _, _, fast = knock("explicit")
    hybrid, modes, times, mixed = knock("hybrid")
    first = modes.index("explicit")
    assert modes[0] == "implicit" and "implicit" in modes[first:]      # and implicit again after the impact
    assert hybrid.stepper.implicit_steps >= 4
    assert max(abs(t - (k + 1) / 30) for k, t in enumerate(times)) < 1e-12
    assert fast[8] > 3.0 and mixed[8] == pytest.approx(fast[8], rel=0.01)
    ball = [s.impactors.state()["vel"][0] for s in (explicit, hybrid)]
    assert ball[1][1] == pytest.approx(ball[0][1], rel=0.01)


def test_hybrid_is_implicit_where_nothing_happens(cpu):
    """A block at rest on the ground: every step after the first is implicit (2 s: 240 steps at 1/120 s)
    and the block stays put."""
    scene = box_scene(size=(0.5, 0.5, 0.5), center=(0, 0, 0.25), material=sb.materials.CONCRETE, elements=256,
                      gravity=(0, 0, -G), ground={})
    sim = sb.Simulation(scene, integrator="hybrid")
    start = sim.snapshot()["vertex_pos"]
    sim.advance(2.0)
    assert sim.mode == "implicit" and sim.stepper.implicit_steps == 240 and sim.steps == 240
    assert np.abs(sim.snapshot()["vertex_pos"] - start).max() < 1e-4
    assert sim.metrics()["integrator"] == "hybrid" and sim.metrics()["implicit_steps"] == 240


def test_a_time_budget_caps_the_iterations(cpu):
    """With a wall-time budget per step the CG stops at budget / (measured cost of an iteration), never
    below MIN_ITERATIONS; the next steps, warm-started, go on converging."""
    from sandbox.fem.implicit import MIN_ITERATIONS

    sim = concrete_drop(1024, 0.0, 1 / 60)
    x, v = sim.state.x.to_numpy(), sim.state.v.to_numpy()
    sim._step(1)
    free = sim.stepper.last["iterations"]
    assert free > 2 * MIN_ITERATIONS          # unbudgeted: to the tolerance
    # The same first step again (state and warm start reset), on a budget no iteration fits.
    sim.state.x.from_numpy(x)
    sim.state.v.from_numpy(v)
    sim.stepper.dv.fill(0.0)
    sim.stepper.budget = 1e-9
    sim._step(1)
    assert sim.stepper.last["iterations"] == MIN_ITERATIONS


@pytest.mark.parametrize("split", [True, False])
def test_a_spinning_block_is_split_into_solves_it_can_follow(cpu, split):
    """A concrete block spinning at 10 rad/s (no gravity): a linearised step of 1/120 s moves it along
    tangents, a ghost stretch of (omega h)^2 / 2 = 3.5e-3, 100 MPa, which cracks it (the control, split
    off). Split into solves that turn no element by more than sqrt(2 x 0.1 f_t / E) (here ~19 a step),
    it spins uncracked, its stress below 0.5 MPa (measured 0.41 MPa; 158 MPa unsplit, broken at the first
    check)."""
    import math

    scene = sb.Scene(name="spin", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.6, 0.3, 0.3), center=(0, 0, 1)), material=sb.materials.CONCRETE,
                   elements=256, angular_velocity=(0, 0, 10.0), fracture=sb.Fracture(model=sb.FractureModel.BRITTLE))
    sim = sb.Simulation(scene, integrator="implicit")
    if not split:
        sim.stepper.spin_angle = math.inf
    sim.advance(0.3)          # half a turn: the spin estimate must hold at every orientation
    stress = np.abs(sim.stress_energy()[0]).max()
    if split:
        assert sim.stepper.splits_total / sim.stepper.implicit_steps > 10
        assert stress < 0.5e6 and sim.metrics()["first_fracture_time"] is None
    else:
        assert sim.metrics()["first_fracture_time"] is not None


def torn_bar(tmp_path, integrator, h, g=1000.0):
    """A concrete bar 1 x 0.1 x 0.1 m (damping off, cohesive) hanging from its end x = 0.5 m under gravity g
    along -x, with a sharp pre-crack over 80% of its depth at mid-length: its ligament, 0.1 x 0.02 m,
    carries 6 MPa at 1000 m/s^2, twice the strength, and tears within half a millisecond."""
    path = write_box(tmp_path / "bar.vtu", (1.0, 0.1, 0.1), (20, 4, 10), notch=(0.0, 0.08))
    scene = sb.Scene(name="torn_bar", duration=1.0, gravity=(-g, 0.0, 0.0))
    scene.add_body(sb.shapes.TetFile(path), material=dataclasses.replace(CONCRETE, damping=0.0), elements=None,
                   pinned=lambda p: p[:, 0] > 0.5 - 1e-9, fracture=sb.Fracture(), debris=None)
    return sb.Simulation(scene, integrator=integrator, implicit_dt=h)


def tears_at(sim, step=1e-5, until=0.002) -> float:
    """When the bar has come apart into two pieces [s] (looked at every `step`)."""
    t = 0.0
    while sim.metrics()["fragments"] < 2 and t < until:
        t += step
        sim.advance_to(t)
    return sim.time


def test_cohesive_faces_torn_implicitly_spend_g_f_per_broken_area(cpu, tmp_path):
    """The bar stepped by backward Euler at h = 1e-5 s (8.5 explicit substeps), its crack faces in the
    solve: it tears through the ligament into two pieces, within 10% of when the explicit run does
    (measured 0.570 against 0.550 ms; 0.63 ms at h = 3e-5 s), the broken area is the ligament's (within
    5%) and the faces spent G_f x that area (within 2%, as explicitly: partly opened faces beside the
    crack are the difference; measured 0.0%). The steps were split, so that softening faces hold their
    start's secant over little of their law (OPEN_SHARE), and the ledger books the faces' own account for
    implicit steps (to rounding). Their springs keep the law of the explicit substep (spring_dt): every
    face's peak is its strength."""
    sim = torn_bar(tmp_path, "implicit", 1e-5)
    explicit = tears_at(torn_bar(tmp_path, "explicit", 1 / 120))
    assert tears_at(sim) == pytest.approx(explicit, rel=0.10)
    m = sim.metrics()
    co = sim.fracture.cohesive
    assert m["fragments"] == 2
    assert m["crack_area"] == pytest.approx(0.1 * 0.02, rel=0.05)
    own = co.dissipated()
    assert own == pytest.approx(CONCRETE.fracture_energy * m["crack_area"], rel=0.02)
    assert m["energy"]["dissipated"]["fracture"] == pytest.approx(own, rel=1e-9)
    held = np.flatnonzero(co.state != 0)
    assert len(held) > 10 and np.array_equal(co.peak[held], co.sigma_c[held])
    assert sim.stepper.splits_total > sim.stepper.implicit_steps


def test_hybrid_steps_implicitly_beside_cohesive_faces_that_hold(cpu, tmp_path):
    """The bar under 400 m/s^2: the first implicit step loads its ligament quasi-statically, the notch
    tip's faces activate (a few: the crack stops), the hybrid runs explicit for HYBRID_HOLD after that
    pass, then implicit with the faces active, and the bar comes to rest (it used to stay explicit as
    long as any face was active). The faces activated during an implicit step keep the law of the
    explicit substep (spring_dt): their peak is their strength (capped at h = 1/120 s, the peak fell
    to a fraction of it)."""
    sim = torn_bar(tmp_path, "hybrid", 1 / 120, g=400.0)
    sim.advance(0.2)
    co = sim.fracture.cohesive
    assert sim.mode == "implicit" and sim.stepper.implicit_steps >= 10
    assert co.count >= 1 and sim.metrics()["fragments"] == 1
    assert np.array_equal(co.peak[co.active], co.sigma_c[co.active])
    assert np.abs(sim.snapshot()["vertex_vel"]).max() < 1e-6


def test_pillar_quake_cracks_implicitly_with_its_crack_faces_closing_under_their_penalty(cpu):
    """pillar_quake (cohesive, 1024 tets) stepped implicitly at 1/120 s over 1.2 s: its columns crack where
    the shaken slab bends them, and the faces' corners that close within a step meet the closing penalty in
    that step: a corner's spring is switched to the regime it ends the solve in, and the solve repeated.
    Checked every step: no corner within the penalty's reach goes deeper than 0.1 mm, and the faces never
    hold more than 10 J (measured 21 um and 2.2 J; without the switch, a corner predicted to open that
    closed went 0.16 mm deep by 1.1 s, the penalty then held 66 J, and threw it back out)."""
    from sandbox.fem import arrays as A

    scene = sb.load_scene("pillar_quake").build(sb.SceneParams(elements=1024))
    sim = sb.Simulation(scene, integrator="implicit")
    co = sim.fracture.cohesive
    deepest, held = 0.0, 0.0
    while sim.time < 1.2 - 1e-9:
        sim.advance(sim.dt)
        if co.count:
            x = sim.state.positions(sim.topology.vertex_count)
            ids = A.read(co.vertex, co.count)
            a, b = x[ids[:, :3]], x[ids[:, 3:]]
            mid = 0.5 * (a + b)
            n = np.cross(mid[:, 1] - mid[:, 0], mid[:, 2] - mid[:, 0])
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            d = b - a
            reach = np.linalg.norm(d, axis=2) < 0.1 * np.sqrt(2.0 * co.area[co.active])[:, None]
            deepest = min(deepest, float((np.einsum("fkj,fj->fk", d, n) * reach).min()))
            held = max(held, co.stored(x))
    m = sim.metrics()
    assert m["crack_area"] > 0.0 and co.count > 0
    assert deepest > -1e-4 and held < 10.0
    assert np.isfinite(sim.snapshot()["vertex_vel"]).all()
