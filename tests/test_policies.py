"""The physics checks that depend on how the step is launched and in which precision, run over the
launch policies (serial and threads: one launch per chunk of substeps, on one CPU thread or on all;
parallel: kernels per substep, the GPU's path) and both precisions (f64, the CPU default; f32, the GPU default), on the CPU.

Tolerances: f64 as in the single-policy tests; f32 carries about 7 significant digits, so a quantity
that is a difference of nearly equal numbers (a 1e-5 m sag of 1 m coordinates) is compared at 1e-2."""
import dataclasses
import math

import numpy as np
import pytest

import sandbox as sb
from conftest import box_scene, mesh_scene
from sandbox import runtime

G = 9.81
REST = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
TET_MATERIAL = sb.Material(E=1e6, nu=0.3, density=1000.0, damping=0.0)


@pytest.fixture(scope="module", params=["f64", "f32"])
def precision(request):
    """The CPU runtime in the given precision for this module's tests, then back to the session's f64."""
    runtime.ensure("cpu", request.param)
    yield request.param
    runtime.ensure("cpu", "f64")


@pytest.fixture(params=["serial", "threads", "parallel"])
def policy(request):
    return request.param


def relative(precision, f64):
    """A tolerance stated for f64, widened to what f32's 24-bit mantissa allows."""
    return f64 if precision == "f64" else max(f64, 2e-5)


def test_single_tet_rigid_rotation_has_no_force_and_hooke_holds(precision, policy):
    sim = sb.Simulation(mesh_scene(sb.TetMesh(REST, np.array([[0, 1, 2, 3]])), material=TET_MATERIAL),
                        policy=policy)
    assert sim.runtime.precision == precision and sim.stepper.policy == policy
    angle = 0.7
    R = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    sim.state.set_positions(REST @ R.T + 0.3)
    # Forces scale as E h^2 = 1e4 N: rounding of the positions (1e-16 or 6e-8 relative) times that.
    scale = TET_MATERIAL.E * 0.1**2
    assert np.abs(sim.corner_forces()).max() < (1e-9 if precision == "f64" else 5e-3) * scale
    eps = 1e-3
    sim.state.set_positions(REST * np.array([1.0 + eps, 1.0, 1.0]))
    sigma = sim.stress_energy()[0][0]
    # Cauchy stress divides by J = 1 + eps: relative difference of order eps.
    assert sigma[0, 0] == pytest.approx((TET_MATERIAL.lame_lambda + 2 * TET_MATERIAL.mu) * eps, rel=2 * eps)


def test_free_fall(precision, policy):
    scene = box_scene(size=(0.2, 0.2, 0.2), center=(0, 0, 5.0), elements=64, gravity=(0, 0, -G),
                      velocity=(1.0, 0.0, 2.0))
    sim = sb.Simulation(scene, policy=policy)
    start = sim.snapshot()["vertex_pos"].mean(axis=0)
    sim.advance(0.3)
    end = sim.snapshot()["vertex_pos"].mean(axis=0)
    n, dt = sim.steps, sim.dt
    # Symplectic Euler: x_n = v0 n dt - g dt^2 n (n + 1) / 2 exactly, up to rounding. f32 rounds each of
    # the n position updates to half an ulp of |z| (5 m); the increments change slowly, so the roundings
    # do not cancel as a random walk would (one compilation's came to 0.21 of all n in one direction):
    # the bound is n of them.
    rounding = 1e-12 * 5.0 if precision == "f64" else n * 0.5 * np.spacing(np.float32(5.3))
    assert abs(end[0] - start[0] - n * dt) <= max(rounding, 1e-12)
    assert abs(end[2] - start[2] - (2.0 * n * dt - 0.5 * G * dt**2 * n * (n + 1))) <= rounding


def test_hanging_bar_elongation(precision, policy):
    """A bar hanging from its top face stretches by rho g L^2 / (2 E) (nu = 0: exactly 1D)."""
    material = sb.Material(E=1e6, nu=0.0, density=1000.0, damping=1e-4)
    length = 1.0
    scene = box_scene(size=(0.1, 0.1, length), center=(0, 0, -length / 2), material=material,
                      elements=400, gravity=(0, 0, -G), pinned=lambda p: p[:, 2] > -1e-9)
    sim = sb.Simulation(scene, policy=policy)
    # f32's kinetic energy floor is far above 1e-10 of the elastic energy: a looser stop.
    sim.settle(max_seconds=10.0, tolerance=1e-10 if precision == "f64" else 1e-6)
    x, rest = sim.snapshot()["vertex_pos"], sim.model.rest_pos
    bottom = rest[:, 2] < -length + 1e-9
    elongation = -(x[bottom, 2] - rest[bottom, 2]).mean()
    # Lumped gravity and the settle tolerance (measured 3e-5 in f64); f32 rounds 5 mm of 1 m to ~1e-7 m.
    assert elongation == pytest.approx(material.density * G * length**2 / (2 * material.E),
                                       rel=1e-2 if precision == "f64" else 2e-2)


def cantilever_sag(policy: str, tolerance: float) -> float:
    """Tip sag / Euler-Bernoulli of a clamped 1 m beam, two cells across its thickness, settled."""
    material = sb.Material(E=1e8, nu=0.0, density=1000.0, damping=1e-5)
    scene = box_scene(size=(1.0, 0.1, 0.1), center=(0.5, 0, 0), material=material, elements=384,
                      gravity=(0, 0, -G), pinned=lambda p: p[:, 0] < 1e-9)
    sim = sb.Simulation(scene, policy=policy)
    sim.settle(max_seconds=20.0, tolerance=tolerance)
    x, rest = sim.snapshot()["vertex_pos"], sim.model.rest_pos
    tip = rest[:, 0] > 1.0 - 1e-9
    euler_bernoulli = material.density * G * 0.1**2 / (8 * material.E * 0.1**4 / 12)
    return -(x[tip, 2] - rest[tip, 2]).mean() / euler_bernoulli


def test_cantilever_sag_is_the_same_whatever_the_launch(precision):
    # f32's kinetic floor is near 1e-6 of the elastic energy: a looser stop (at 1e-5 it could stop on an
    # early peak of the kinetic damping, 2% short of the sag).
    tolerance = 1e-12 if precision == "f64" else 3e-6
    serial, parallel = cantilever_sag("serial", tolerance), cantilever_sag("parallel", tolerance)
    # Two cells across the thickness lock to 0.63 of beam theory (test_fem_physics checks the
    # convergence rate); both launches compute the same sums in the same order, so they agree to the
    # settle's stopping point (1e-6 in f64) or f32 rounding of a 0.9 mm sag (1%).
    assert serial == pytest.approx(0.63, abs=0.01) and parallel == pytest.approx(0.63, abs=0.01)
    assert parallel == pytest.approx(serial, rel=1e-6 if precision == "f64" else 1e-2)


def test_momentum_in_contact(precision, policy):
    """A ball hitting a free block: impulses exchanged pairwise, so momentum is conserved to rounding."""
    scene = sb.Scene(name="hit", duration=1.0, gravity=(0, 0, 0))
    block = sb.Material(E=5e6, nu=0.3, density=1000.0, damping=1e-4)
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.4)), material=block, elements=384, fracture=None)
    scene.add_impactor(sb.shapes.Sphere(radius=0.1), material=sb.materials.STEEL, position=(0, -0.6, 0),
                       velocity=(0, 10.0, 0))
    sim = sb.Simulation(scene, policy=policy)
    m0 = sim.metrics()
    sim.advance(0.1)
    m1 = sim.metrics()
    p0, p1 = np.array(m0["linear_momentum"]), np.array(m1["linear_momentum"])
    assert np.allclose(p1, p0, rtol=0, atol=relative(precision, 1e-9) * np.abs(p0).max())
    assert sim.snapshot()["vertex_vel"].mean(axis=0)[1] > 0.5      # the block was pushed


def test_device_copies_write_and_read_exactly_the_rows_asked(precision):
    """arrays.upload / upload_rows / upload_at / read / read_rows (serialized kernels on the CPU) for
    scalar, vector, integer and matrix arrays: each row where it was sent, the rest as filled or left."""
    from sandbox.fem import arrays as A

    rng = np.random.default_rng(1)
    for dtype, shape in [(None, ()), (A.vec3, (3,)), (A.ti.i32, ()), (A.ivec4, (4,)), (A.mat3, (3, 3))]:
        arr = A.new(dtype, 50)
        integer = dtype in (A.ti.i32, A.ivec4)
        data = rng.integers(-9, 9, (20,) + shape) if integer else rng.normal(size=(20,) + shape)
        A.upload(arr, data, fill=7)
        expect = np.full((50,) + shape, 7.0)
        expect[:20] = data
        assert np.allclose(A.read(arr), expect, rtol=relative(precision, 1e-15))
        assert np.allclose(A.read(arr, 12), expect[:12], rtol=relative(precision, 1e-15))
        if shape in ((), (3,), (4,)):
            A.upload_rows(arr, data[:5], 30)
            rows = np.array([44, 2, 17])
            A.upload_at(arr, rows, data[5:8])
            expect[30:35] = data[:5]
            expect[rows] = data[5:8]
            assert np.allclose(A.read(arr), expect, rtol=relative(precision, 1e-15))
            if shape and not integer:
                assert np.allclose(A.read_rows(arr, 40), expect[:40], rtol=relative(precision, 1e-15))



def feature_scene() -> sb.Scene:
    """Everything the step does at once: a weak column on a shaken support (cohesive cracks, a moving
    support), a block dropped onto it (body contact), a steel ball hitting it (an impactor) and a soil
    ground (the impedance boundary), with gravity."""
    scene = sb.Scene(name="features", duration=1.0)
    scene.add_ground(material=sb.materials.SOIL)
    weak = dataclasses.replace(sb.materials.CONCRETE, tensile_strength=3e5)
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.6), center=(0.0, 0.0, 0.3)), material=weak, elements=300,
                   pinned=lambda p: p[:, 2] < 1e-6, support_motion=lambda t: (0.002 * math.sin(300.0 * t), 0.0, 0.0))
    scene.add_body(sb.shapes.Box(size=(0.15, 0.15, 0.1), center=(0.0, 0.0, 0.652)), material=weak, elements=120,
                   velocity=(0.0, 0.0, -3.0), fracture=None)
    scene.add_body(sb.shapes.Box(size=(0.1, 0.1, 0.1), center=(0.4, 0.0, 0.051)), material=weak, elements=64,
                   velocity=(0.0, 0.0, -1.0), fracture=None)
    scene.add_impactor(sb.shapes.Sphere(radius=0.05), material=sb.materials.STEEL, position=(0.0, -0.16, 0.45),
                       velocity=(0.0, 40.0, 0.0))
    return scene


def test_threads_give_the_serial_result_bit_for_bit(precision):
    """The threads policy (here on more workers than this machine has threads) computes every substep
    with the same operations as the serial one, whichever worker takes a chunk: the state and every
    metric are equal to the last bit, through cracks, body contact, an impactor, a moving support and
    an impedance ground."""
    runs = {}
    for policy, workers in (("serial", 1), ("threads", 3)):
        sim = sb.Simulation(feature_scene(), policy=policy)
        sim.stepper.workers = workers
        sim.advance(0.003)
        runs[policy] = (sim.snapshot(), sim.metrics(), sim)
    (serial, serial_metrics, _), (threads, threads_metrics, sim) = runs["serial"], runs["threads"]
    # Each feature was exercised, or the comparison would say little.
    assert sim.stepper.contact.count > 0 and sim.fracture.cohesive.count > 0
    energy = threads_metrics["energy"]["dissipated"]
    assert energy["ground"] > 0 and energy["contact"] > 0
    assert np.abs(threads["vertex_vel"][:, 1]).max() > 1.0          # the ball's push
    for key in ("vertex_pos", "vertex_vel", "tets", "fragment_id", "particle_pos"):
        assert np.array_equal(serial[key], threads[key]), key
    assert serial_metrics == threads_metrics


def test_threads_come_from_the_runtime_and_one_thread_steps_serially(monkeypatch):
    """SANDBOX_THREADS sets the runtime's CPU threads (a bad value names it and what is valid); on one
    thread the auto policy steps serially, on more it runs the threads policy on at most that many."""
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("SANDBOX_THREADS", bad)
        with pytest.raises(sb.BadInput, match="SANDBOX_THREADS must be a whole number of at least 1"):
            runtime.default_threads()
    monkeypatch.setenv("SANDBOX_THREADS", "3")
    assert runtime.default_threads() == 3
    with pytest.raises(sb.BadInput, match="threads must be a whole number of at least 1"):
        runtime.ensure("cpu", threads=0)
    scene = box_scene(size=(0.2, 0.2, 1.0), elements=1000)
    before = runtime.ensure("cpu", "f64").threads
    try:
        assert runtime.ensure("cpu", threads=1).threads == 1
        sim = sb.Simulation(scene)
        assert (sim.stepper.policy, sim.stepper.workers) == ("serial", 1)
        assert runtime.ensure("cpu", threads=2).threads == 2
        sim = sb.Simulation(scene)
        assert (sim.stepper.policy, sim.stepper.workers) == ("threads", 2)
    finally:
        runtime.ensure("cpu", "f64", threads=before)
