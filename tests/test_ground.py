"""The impedance ground (Lysmer & Kuhlemeyer 1969): a landing makes the contact stress of two elastic
half-spaces, v Z1 Z2 / (Z1 + Z2), and a body rests on the ground's spring."""
import numpy as np
import pytest

import sandbox as sb

CONCRETE = sb.materials.CONCRETE


def landing_stress(ground_material, elements=500, length=1.0, speed=1.0):
    """Mean compressive stress [Pa] of the bottom layer of a concrete column landing flat at `speed`,
    averaged while the first wave travels up and back (0.3 to 0.9 of 2 L / c, before the reflection)."""
    scene = sb.Scene(name="landing", duration=1.0, gravity=(0, 0, 0))
    scene.add_ground(friction=0.5, material=ground_material, depth=1e3)   # a weak spring: the dashpot alone
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, length), center=(0, 0, length / 2 + 1e-9)), material=CONCRETE,
                   elements=elements, velocity=(0, 0, -speed), fracture=None)
    sim = sb.Simulation(scene)
    z = sim.model.rest_pos[sim.model.tets].mean(axis=1)[:, 2]
    bottom = z < z.min() + 0.05
    stress = []
    for frac in np.linspace(0.3, 0.9, 7):
        sim.advance_to(frac * 2 * length / CONCRETE.p_wave_speed)
        stress.append(-sim.stress_energy()[0][bottom, 2, 2].mean())
    return float(np.mean(stress))


def impedance(m):
    return m.density * m.p_wave_speed


def test_landing_stress_is_that_of_two_half_spaces(cpu):
    z1 = impedance(CONCRETE)
    rigid = landing_stress(None)
    # The rigid wall's rho c v (9.38 MPa) is what refinement cannot remove; the bottom layer's mean in
    # the first wave reads 6% under it at 500 tets (the layer's own thickness and the wave's rise).
    assert rigid == pytest.approx(z1 * 1.0, rel=0.08)
    for ground, tolerance in ((CONCRETE, 0.05), (sb.materials.SOIL, 0.05)):
        z2 = impedance(ground)
        expected = 1.0 * z1 * z2 / (z1 + z2)        # concrete on concrete: half; on soil about a sixteenth
        # Measured 0.97 (concrete floor) and 0.99 (soil) of the two half-spaces' stress.
        assert landing_stress(ground) == pytest.approx(expected, rel=tolerance)


def test_a_block_rests_on_the_ground_spring(cpu):
    """Under its weight a block sinks into an impedance ground by sigma / k = rho g H depth / M and stays."""
    scene = sb.Scene(name="rest", duration=1.0)
    soil, depth, height = sb.materials.SOIL, 10.0, 0.2
    scene.add_ground(material=soil, depth=depth)
    scene.add_body(sb.shapes.Box(size=(0.3, 0.3, height), center=(0, 0, height / 2)), material=CONCRETE,
                   elements=256, fracture=None)
    sim = sb.Simulation(scene)
    sim.settle(max_seconds=5.0)
    x = sim.snapshot()["vertex_pos"]
    bottom = sim.model.rest_pos[:, 2] < 1e-9
    sink = -x[bottom, 2].mean()
    expected = CONCRETE.density * 9.81 * height * depth / (soil.lame_lambda + 2 * soil.mu)
    # Measured 1.0000 of it (the footprints tile the flat bottom exactly); 2% covers the settle's stop.
    assert sink == pytest.approx(expected, rel=0.02)
    assert np.all(x[:, 2] > -10 * expected)


def test_ground_material_and_depth_are_validated():
    with pytest.raises(ValueError, match="ground material"):
        sb.Scene(name="s", duration=1.0).add_ground(material="soil")
    with pytest.raises(ValueError, match="ground depth"):
        sb.Scene(name="s", duration=1.0).add_ground(material=sb.materials.SOIL, depth=0.0)
