"""A 1.5 t vehicle-sized crash block at 72 km/h hits a concrete road barrier at 15 degrees and cracks it."""
import math

import numpy as np

import sandbox as sb
from sandbox.mesh.generate import tetrahedralize

DEFAULT_ELEMENTS = 1024
PARAMS = {"speed": "the vehicle's speed [m/s] (20 m/s = 72 km/h)", "angle": "the heading into the barrier [degrees]"}
# A deformable stand-in for a car: 1.5 t in a 4.0 x 1.7 x 1.0 m box (221 kg/m^3), soft and damped like a
# crumple zone (E 30 MPa: its impedance rho c v, ~0.5 MPa at 5 m/s, is what a crushing car body transmits).
VEHICLE = sb.Material(name="vehicle", E=3e7, nu=0.3, density=1500.0 / (4.0 * 1.7 * 1.0), damping=2e-3,
                      restitution=0.1, friction=0.5, color=(0.62, 0.12, 0.10), interior_color=(0.3, 0.3, 0.3))


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="guardrail_crash", duration=0.6, seed=params.seed)
    scene.add_ground(friction=0.7)
    # A barrier segment anchored to the road along its base (3 m long, 0.6 m wide, 0.8 m high).
    scene.add_body(sb.shapes.Box(size=(3.0, 0.6, 0.8), center=(0.0, 0.0, 0.4)), material=sb.materials.CONCRETE,
                   elements=params.elements, pinned=lambda p: p[:, 2] < 1e-6, name="barrier",
                   fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0),
                   debris=sb.Debris(threshold=8.0, spread=0.05))
    angle = math.radians(params.get("angle", 15.0))
    speed = params.get("speed", 20.0)
    # Heading 15 degrees into the barrier (the box turned to its heading), its front corner 5 cm short of it.
    box = tetrahedralize(sb.shapes.Box(size=(4.0, 1.7, 1.0)), max(64, params.elements // 4))
    c, s = math.cos(angle), math.sin(angle)
    turned = box.vertices @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    corner = turned[np.argmax(turned[:, 0] + 10.0 * turned[:, 1])]       # the front corner nearest the barrier
    offset = np.array([-1.0, -0.3 - 0.05, 0.65]) - np.array([corner[0], corner[1], 0.0])
    vehicle = sb.TetMesh(turned + offset, box.tets)
    scene.add_body(vehicle, material=VEHICLE, elements=None, fracture=None, name="vehicle",
                   velocity=(speed * c, speed * s, 0.0))
    scene.add_camera(eye=(3.0, 6.0, 2.6), target=(0.3, 0.0, 0.4), fov=40)   # from the far side of the barrier
    return scene


def check(result) -> None:
    m = sb.check_broken(result, "the impact should crack the barrier")
    # Cohesive fracture: the barrier cracks through where it is hit (0.3 to 0.4 m^2 at 256 to 1024
    # elements) but keeps its pieces together within 0.6 s; the brittle model broke pieces off.
    assert m["crack_area"] > 0.1, f"the barrier should crack through, crack area {m['crack_area']:.3f} m^2"
