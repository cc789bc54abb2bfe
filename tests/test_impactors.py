"""Rigid impactors: kinematic paths, pendulums, momentum exchange with bodies, ground bounce."""
import math

import numpy as np
import pytest

import sandbox as sb

STEEL = sb.materials.STEEL


def test_kinematic_impactor_follows_its_path_exactly(cpu):
    scene = sb.Scene(name="press", duration=1.0)
    path = lambda t: (0.5 * t, 0.0, 1.0 + 0.1 * math.sin(5 * t))  # noqa: E731
    scene.add_impactor(sb.shapes.Box(size=(0.2, 0.2, 0.2)), material=STEEL, kinematic=True, path=path)
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(3, 0, 0.5)), material=sb.materials.RUBBER,
                   elements=64)
    sim = sb.Simulation(scene)
    for _ in range(3):
        sim.advance(0.0173)
        assert np.allclose(sim.snapshot()["impactor_pos"][0], path(sim.time), atol=1e-12)


def test_ball_hitting_a_free_block_conserves_momentum(cpu):
    scene = sb.Scene(name="hit", duration=1.0, gravity=(0, 0, 0))
    block = sb.Material(E=5e6, nu=0.3, density=1000.0, damping=1e-4)
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.4)), material=block, elements=384, fracture=None)
    scene.add_impactor(sb.shapes.Sphere(radius=0.1), material=STEEL, position=(0, -0.6, 0), velocity=(0, 10.0, 0))
    sim = sb.Simulation(scene)
    m0 = sim.metrics()
    sim.advance(0.15)
    m1 = sim.metrics()
    p0, p1 = np.array(m0["linear_momentum"]), np.array(m1["linear_momentum"])
    # Impulses are exchanged pairwise between vertex and ball: conserved to rounding.
    assert np.allclose(p1, p0, rtol=1e-9, atol=1e-9 * np.abs(p0).max())
    block_v = sim.snapshot()["vertex_vel"].mean(axis=0)
    assert block_v[1] > 0.5                                   # the block was pushed
    assert m1["impactor_momentum"][1] < m0["impactor_momentum"][1]
    e0 = m0["energy"]["kinetic"] + m0["energy"]["elastic"]
    e1 = m1["energy"]["kinetic"] + m1["energy"]["elastic"]
    assert e1 <= e0 * (1 + 1e-6)                              # contact does not inject energy
    # No vertex inside the ball (tolerance: one substep of approach, 10 m/s x dt).
    x = sim.snapshot()["vertex_pos"]
    c = sim.snapshot()["impactor_pos"][0]
    assert np.linalg.norm(x - c, axis=1).min() > 0.1 - 10.0 * sim.dt * 2


def test_pendulum_keeps_its_rod_and_does_not_gain_energy(cpu):
    scene = sb.Scene(name="pendulum", duration=1.0)
    scene.add_impactor(sb.shapes.Sphere(radius=0.2), material=STEEL, position=(1.0, 0, 2.0), pivot=(0, 0, 2.0))
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(5, 0, 0.5)), material=sb.materials.RUBBER,
                   elements=64, fracture=None)
    sim = sb.Simulation(scene)
    top = sim.snapshot()["impactor_pos"][0][2]
    lowest = top
    for _ in range(10):
        sim.advance(0.05)
        c = sim.snapshot()["impactor_pos"][0]
        assert np.linalg.norm(c - [0, 0, 2.0]) == pytest.approx(1.0, abs=1e-9)
        assert c[2] <= top + 1e-6
        lowest = min(lowest, c[2])
    assert lowest < 1.2          # it swung down (a quarter period of a 1 m pendulum is 0.5 s)


def test_ball_bounces_on_the_ground_with_the_restitution(cpu):
    scene = sb.Scene(name="bounce", duration=1.0)
    scene.add_ground(restitution=0.5, friction=0.3)
    scene.add_impactor(sb.shapes.Sphere(radius=0.1), material=STEEL, position=(0, 0, 1.1))
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(5, 0, 0.1)), material=sb.materials.RUBBER,
                   elements=64, fracture=None)
    sim = sb.Simulation(scene)
    heights = []
    for _ in range(60):
        sim.advance(0.02)
        heights.append(sim.snapshot()["impactor_pos"][0][2])
    heights = np.array(heights)
    assert heights.min() >= 0.1 - 1e-9
    # Lands at t = sqrt(2 h / g) = 0.45 s, apex 0.225 s later, lands again at 0.90 s.
    t = 0.02 * np.arange(1, 61)
    bounce = heights[(t > 0.47) & (t < 0.88)].max() - 0.1
    # Falls 1 m; rebounds to e^2 = 0.25 m (sampled every 20 ms: within 3 cm).
    assert bounce == pytest.approx(0.25, abs=0.03)


def test_box_impactor_presses_into_a_block_without_vertices_inside(cpu):
    scene = sb.Scene(name="press", duration=1.0)
    scene.add_ground(friction=0.8)
    scene.add_body(sb.shapes.Box(size=(0.6, 0.6, 0.3), center=(0, 0, 0.15)), material=sb.materials.RUBBER,
                   elements=512, fracture=None)
    scene.add_impactor(sb.shapes.Box(size=(0.2, 0.2, 0.2)), material=STEEL, kinematic=True,
                       path=lambda t: (0.0, 0.0, 0.4 - 0.5 * t))
    sim = sb.Simulation(scene)
    sim.advance(0.3)   # the press is 5 cm into the block
    x = sim.snapshot()["vertex_pos"]
    c = sim.snapshot()["impactor_pos"][0]
    # Vertices are projected out before the press moves on within the substep: tolerance 2 dt x 0.5 m/s.
    inside = np.all(np.abs(x - c) < 0.1 - 2 * 0.5 * sim.dt, axis=1)
    assert not inside.any()
    assert sim.snapshot()["vertex_vel"][:, 2].min() < -0.1     # the block is being squashed
    assert x[:, 2].min() >= -1e-9


@pytest.mark.parametrize("kwargs, message", [
    ({"shape": sb.shapes.Box(), "kinematic": True}, "needs path"),
    ({"shape": sb.shapes.Box(), "path": lambda t: (0, 0, 0)}, "only for kinematic"),
    ({"shape": "ball"}, "Sphere, Box or Cylinder"),
    ({"shape": sb.shapes.Sphere(), "pivot": (0, 0, 0)}, "pivot must differ"),
])
def test_invalid_impactors(kwargs, message):
    scene = sb.Scene(name="x", duration=1.0)
    with pytest.raises(ValueError, match=message):
        scene.add_impactor(material=STEEL, **kwargs)


def test_a_kinematic_paddle_s_work_is_booked_in_the_energy_ledger():
    """A kinematic box driven at 2 m/s into a free rubber block (no gravity, inelastic frictionless
    contact) does work on it, most of it pressing against the block for many substeps: the ledger's
    balance (held + dissipated - work_in) stays at its start within 1% of that work (measured 0.14%;
    booking the contact's loss as kinetic energy before minus after, which counts the kick the
    block's forces give each pressed vertex every substep, read 10.7%)."""
    import dataclasses

    rubber = dataclasses.replace(sb.materials.RUBBER, friction=0.0, restitution=0.0)
    steel = dataclasses.replace(STEEL, friction=0.0, restitution=0.0)
    scene = sb.Scene(name="paddle", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.4)), material=rubber, elements=256, fracture=None,
                   debris=None)
    scene.add_impactor(sb.shapes.Box(size=(0.1, 0.6, 0.6)), material=steel, position=(-0.26, 0, 0),
                       kinematic=True, path=lambda t: (-0.26 + 2.0 * t, 0.0, 0.0))
    sim = sb.Simulation(scene)
    start = sim.metrics()["energy"]["balance"]
    sim.advance(0.08)
    e = sim.metrics()["energy"]
    assert e["work_in"] > 100.0
    assert e["work"]["impactors"] == e["work_in"]
    assert abs(e["balance"] - start) < 0.01 * e["work_in"]


def test_a_resting_block_on_an_impactor_keeps_its_balance():
    """A concrete block (undamped) resting under gravity on a fixed kinematic slab, whose contact has
    a restitution of 0.32: pressed by gravity every substep, its bottom vertices neither bounce in place
    nor book the kick the contact takes back, so over 0.04 s (4600 substeps) the ledger's balance moves
    by less than 1e-4 J (measured 1.4e-5; kinetic energy before minus after booked 5.0e-3, and the
    mean-velocity rule without the restitution threshold gained 3.6e-3)."""
    import dataclasses

    mat = dataclasses.replace(sb.materials.CONCRETE, damping=0.0)
    scene = sb.Scene(name="rest", duration=1.0)
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.2), center=(0, 0, 0.2)), material=mat, elements=256,
                   fracture=None, debris=None)
    scene.add_impactor(sb.shapes.Box(size=(1.0, 1.0, 0.2)), material=STEEL, position=(0, 0, 0.0),
                       kinematic=True, path=lambda t: (0.0, 0.0, 0.0))
    sim = sb.Simulation(scene)
    start = sim.metrics()["energy"]["balance"]
    sim.advance(0.04)
    assert abs(sim.metrics()["energy"]["balance"] - start) < 1e-4
