"""A 1.5 t vehicle-sized crash block at 72 km/h hits a concrete road barrier at 20 degrees and breaks it."""
import math

import sandbox as sb

DEFAULT_ELEMENTS = 2048
# A deformable stand-in for a car: 1.5 t in a 4.0 x 1.7 x 1.0 m box (221 kg/m^3), soft and heavily damped
# like a crumple zone (E 100 MPa: the contact lasts tens of ms instead of a rigid body's instant).
VEHICLE = sb.Material(name="vehicle", E=1e8, nu=0.3, density=1500.0 / (4.0 * 1.7 * 1.0), damping=2e-3,
                      restitution=0.1, friction=0.5, color=(0.62, 0.12, 0.10), interior_color=(0.3, 0.3, 0.3))


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="guardrail_crash", duration=0.6, seed=params.seed)
    scene.add_ground(friction=0.7)
    # A barrier segment anchored to the road along its base (3 m long, 0.35 m wide, 0.8 m high).
    scene.add_body(sb.shapes.Box(size=(3.0, 0.35, 0.8), center=(0.0, 0.0, 0.4)), material=sb.materials.CONCRETE,
                   elements=params.elements, pinned=lambda p: p[:, 2] < 1e-6, name="barrier",
                   fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0))
    angle = math.radians(20.0)
    speed = 20.0
    # Heading along the barrier (x), closing on it at 20 degrees; its side is 0.1 m from the barrier.
    scene.add_body(sb.shapes.Box(size=(4.0, 1.7, 1.0), center=(-2.0, -1.125, 0.65)), material=VEHICLE,
                   elements=max(64, params.elements // 4), fracture=None, name="vehicle",
                   velocity=(speed * math.cos(angle), speed * math.sin(angle), 0.0))
    scene.add_camera(eye=(4.5, -6.0, 3.2), target=(0.0, 0.0, 0.4), fov=40)
    return scene


def check(result) -> None:
    m = result.metrics
    assert m["status"] == "ok", m["status"]
    assert m["mass_error"] < 1e-9, m["mass_error"]
    assert m["broken_faces"] > 0, "the impact should crack the barrier"
    assert m["fragments"] >= 3, "pieces should break off the barrier (the vehicle is one more fragment)"
