"""Materials, shapes and scenes: values, presets and clear errors for bad input."""
import math

import numpy as np
import pytest

import sandbox as sb
from sandbox.materials import PRESETS


def test_lame_constants_use_the_corrected_formula():
    m = sb.Material(E=210e9, nu=0.3, density=7800.0)
    assert m.lame_lambda == pytest.approx(210e9 * 0.3 / (1.3 * 0.4), rel=1e-15)
    assert m.mu == pytest.approx(210e9 / 2.6, rel=1e-15)
    # Consistency with the bulk modulus K = E / (3 (1 - 2 nu)) = lambda + 2 mu / 3.
    assert m.lame_lambda + 2 * m.mu / 3 == pytest.approx(210e9 / (3 * 0.4), rel=1e-14)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_physical(name):
    m = PRESETS[name]
    assert 1e3 <= m.E <= 1e12 and 500 <= m.density <= 10000
    assert m.p_wave_speed == pytest.approx(math.sqrt((m.lame_lambda + 2 * m.mu) / m.density))
    assert m.breakable == (name != "steel")


@pytest.mark.parametrize("kwargs, field", [
    ({"E": -1.0}, "E must be a number > 0"),
    ({"E": 0.0}, "E must be a number > 0"),
    ({"nu": 0.5}, r"nu must be in \(-1, 0.5\), got 0.5"),
    ({"nu": -1.0}, "nu must be in"),
    ({"density": 0}, "density must be a number > 0"),
    ({"tensile_strength": -5.0}, "tensile_strength must be a number > 0"),
    ({"fracture_energy": 0.0}, "fracture_energy must be a number > 0"),
    ({"damping": -1e-3}, r"damping must be in \[0, 1\)"),
    ({"color": (2, 0, 0)}, "color must be three floats"),
])
def test_invalid_material_names_the_field(kwargs, field):
    args = {"E": 1e6, "nu": 0.3, "density": 1000.0} | kwargs
    with pytest.raises(ValueError, match=field):
        sb.Material(**args)


def test_material_is_frozen():
    with pytest.raises(AttributeError):
        sb.materials.CONCRETE.E = 1.0


@pytest.mark.parametrize("make, message", [
    (lambda: sb.shapes.Box(size=(1, -1, 1)), "Box.size"),
    (lambda: sb.shapes.Box(size=(1, 1)), "Box.size must be three"),
    (lambda: sb.shapes.Sphere(radius=0), "Sphere.radius must be a finite number > 0"),
    (lambda: sb.shapes.Sphere(radius=1, center=(0, 0, math.inf)), "Sphere.center"),
    (lambda: sb.shapes.Cylinder(radius=1, height=-2), "Cylinder.height"),
    (lambda: sb.shapes.Cylinder(axis="w"), "Cylinder.axis"),
    (lambda: sb.shapes.Cylinder(axis=(0, 0, 0)), "non-zero"),
    (lambda: sb.shapes.MeshFile("/no/such/file.obj"), "no such file"),
    (lambda: sb.shapes.TetFile("/no/such/file.msh"), "no such file"),
])
def test_invalid_shapes_say_what_is_wrong(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_scene_validation():
    with pytest.raises(ValueError, match="duration"):
        sb.Scene(name="x", duration=-1)
    with pytest.raises(ValueError, match="name"):
        sb.Scene(name="", duration=1)
    scene = sb.Scene(name="x", duration=1)
    box = sb.shapes.Box()
    with pytest.raises(ValueError, match="elements must be an integer"):
        scene.add_body(box, material=sb.materials.JELLY, elements=2)
    with pytest.raises(ValueError, match="elements is required"):
        scene.add_body(box, material=sb.materials.JELLY, elements=None)
    with pytest.raises(ValueError, match="material must be"):
        scene.add_body(box, material="concrete", elements=64)
    with pytest.raises(ValueError, match="shape must be one of"):
        scene.add_body("box", material=sb.materials.JELLY, elements=64)
    with pytest.raises(TypeError):
        scene.add_body(box, material=sb.materials.JELLY, elements=64, colour="red")  # misspelt keyword
    with pytest.raises(ValueError, match="restitution"):
        scene.add_ground(restitution=2)
    with pytest.raises(ValueError, match="fov"):
        scene.add_camera(eye=(1, 1, 1), target=(0, 0, 0), fov=0)
    with pytest.raises(ValueError, match="elements"):
        sb.SceneParams(elements=0)


def test_pinned_must_return_a_mask(cpu):
    scene = sb.Scene(name="x", duration=1)
    scene.add_body(sb.shapes.Box(), material=sb.materials.JELLY, elements=64, pinned=lambda p: p[:, 2])
    with pytest.raises(ValueError, match="pinned .* must return a boolean array"):
        sb.Simulation(scene)


def test_angular_velocity_spins_about_the_centre_of_mass(cpu):
    scene = sb.Scene(name="x", duration=1, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Sphere(radius=0.3, center=(2, 0, 1)), material=sb.materials.JELLY,
                   elements=300, angular_velocity=(0, 0, 4.0))
    sim = sb.Simulation(scene)
    m = sim.metrics()
    assert np.allclose(m["linear_momentum"], 0.0, atol=1e-12)   # spin alone moves no mass centre
    assert m["angular_momentum"][2] > 0


def test_empty_scene_is_an_error(cpu):
    with pytest.raises(ValueError, match="no bodies"):
        sb.Simulation(sb.Scene(name="empty", duration=1))


def test_import_starts_nothing():
    import subprocess
    import sys

    code = "import sandbox, sys; from sandbox import runtime; assert runtime.current() is None; " \
           "assert 'taichi' not in sys.modules, 'taichi imported at import time'"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("make, field", [
    (lambda: sb.Material(E=1e6, nu=0.3, density=1000.0, color="red"), "color"),
    (lambda: sb.Material(E=1e6, nu=0.3, density=1000.0, color=(0.5, "x", 0.5)), "color"),
    (lambda: sb.shapes.Box(size="1x1x1"), "size"),
    (lambda: sb.shapes.Box(center=(0, "up", 0)), "center"),
    (lambda: sb.Scene(name="s", duration=1.0, gravity=("0", "0", "down")), "gravity"),
])
def test_strings_where_numbers_belong_are_named(make, field):
    with pytest.raises(ValueError, match=field):
        make()
