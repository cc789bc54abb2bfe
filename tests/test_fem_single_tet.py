"""A single tetrahedron: forces at rest, under rotation, and against the energy gradient; a mesh against
the benchmark's NumPy reference of the same step."""
import numpy as np
import pytest

import sandbox as sb
from conftest import mesh_scene

REST = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) * 0.1
MAT = sb.Material(E=1e6, nu=0.3, density=1000.0, damping=0.0)


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def tet_sim(cpu):
    return sb.Simulation(mesh_scene(sb.TetMesh(REST, np.array([[0, 1, 2, 3]])), material=MAT))


def set_positions(sim, x):
    sim.state.set_positions(x)


def forces(sim, x):
    set_positions(sim, x)
    return sim.corner_forces()[0]


def energy(sim, x):
    set_positions(sim, x)
    return float(sim.stress_energy()[1].sum())


def test_zero_force_at_rest(cpu):
    sim = tet_sim(cpu)
    # Tolerance: rounding only; forces scale as E h^2 = 1e4 N, so 1e-9 N is 1e-13 relative.
    assert np.abs(forces(sim, REST)).max() < 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_zero_force_and_energy_under_rigid_rotation(cpu, seed):
    rng = np.random.default_rng(seed)
    sim = tet_sim(cpu)
    R = random_rotation(rng)
    x = REST @ R.T + rng.normal(size=3)
    # The rotation extraction converges to 1e-12 rad; forces then vanish to rounding (scale 1e4 N).
    assert np.abs(forces(sim, x)).max() < 1e-6
    assert energy(sim, x) < 1e-12


def test_stretch_force_matches_hooke(cpu):
    """Uniaxial stretch eps along x: sigma_xx = (lambda + 2 mu) eps exactly (linear in the rotated frame)."""
    sim = tet_sim(cpu)
    eps = 1e-3
    x = REST * np.array([1.0 + eps, 1.0, 1.0])
    set_positions(sim, x)
    sigma = sim.stress_energy()[0][0]
    expected = (MAT.lame_lambda + 2 * MAT.mu) * eps
    # Cauchy stress divides by J = 1 + eps: relative difference of order eps.
    assert sigma[0, 0] == pytest.approx(expected, rel=2 * eps)
    assert sigma[1, 1] == pytest.approx(MAT.lame_lambda * eps, rel=2 * eps)


@pytest.mark.parametrize("seed", range(3))
def test_forces_are_minus_energy_gradient(cpu, seed):
    rng = np.random.default_rng(seed)
    sim = tet_sim(cpu)
    x = (REST + 0.01 * rng.normal(size=(4, 3))) @ random_rotation(rng).T
    f = forces(sim, x)
    h = 1e-7
    grad = np.zeros((4, 3))
    for i in range(4):
        for k in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, k] += h
            xm[i, k] -= h
            grad[i, k] = (energy(sim, xp) - energy(sim, xm)) / (2 * h)
    # Central differences: truncation O(h^2 E) and rounding O(eps_mach W psi / h); 1e-5 relative covers both.
    assert np.allclose(f, -grad, rtol=1e-5, atol=1e-5 * np.abs(f).max())


def test_inverted_tet_is_pushed_back(cpu):
    """Inversion safety: a tet flipped through its base gets a force that restores positive volume."""
    sim = tet_sim(cpu)
    x = REST.copy()
    x[3, 2] = -0.05
    f = forces(sim, x)
    assert f[3, 2] > 0.0


def test_mass_is_density_times_volume(cpu):
    sim = tet_sim(cpu)
    volume = 0.1**3 / 6.0
    snap = sim.snapshot()
    assert snap["vertex_mass"].sum() == pytest.approx(MAT.density * volume, rel=1e-12)
    assert np.allclose(snap["vertex_mass"], MAT.density * volume / 4.0, rtol=1e-12)


def test_the_benchmark_s_numpy_reference_computes_the_step_s_forces(cpu):
    """`sandbox bench` compares the step with NumpyReference, the same model written in NumPy (SVD polar
    rotation, relaxed damping on the corotated strain rate). On a rotated, strained and moving 256-tet concrete
    box its vertex forces equal the step's within 1e-8 of the largest (the two rotations agree to
    about 1e-12; the sums run in different orders)."""
    from conftest import box_scene
    from sandbox.bench import NumpyReference

    sim = sb.Simulation(box_scene(material=sb.materials.CONCRETE, elements=256, size=(0.4, 0.3, 0.2)))
    rng = np.random.default_rng(3)
    rest = sim.model.rest_pos
    x = rest @ random_rotation(rng).T + 1e-4 * rng.normal(size=rest.shape)
    v = 0.5 * rng.normal(size=rest.shape)
    sim.state.set_positions(x)
    sim.state.set_velocities(v)
    corner = sim.corner_forces()
    ours = np.zeros_like(x)
    np.add.at(ours, sim.model.tets.ravel(), corner.reshape(-1, 3))
    theirs = NumpyReference(sim.model).forces(x, v, sim.dt)
    assert sim.model.tet_beta.max() > 0.0
    assert np.abs(ours - theirs).max() < 1e-8 * np.abs(ours).max()
