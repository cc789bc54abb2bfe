"""A concrete wall anchored at its base, hit by a thrown rubber ball (the steel impactor comes with contact)."""
import sandbox as sb

DEFAULT_ELEMENTS = 4096


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="wall_impact", duration=1.5, seed=params.seed)
    scene.add_ground(friction=0.6, restitution=0.2)
    scene.add_body(sb.shapes.Box(size=(2.0, 0.25, 1.5), center=(0.0, 0.0, 0.75)),
                   material=sb.materials.CONCRETE, elements=params.elements,
                   pinned=lambda p: p[:, 2] < 1e-6, name="wall")
    # A rubber ball lobbed in front of the wall: it lands, squashes and bounces on the ground.
    scene.add_body(sb.shapes.Sphere(radius=0.2, center=(-0.9, -1.6, 1.2)), material=sb.materials.RUBBER,
                   elements=max(64, params.elements // 4), velocity=(1.2, 0.6, 1.5),
                   angular_velocity=(0.0, 4.0, 0.0), name="ball")
    scene.add_camera(eye=(3.5, -4.5, 2.2), target=(0.0, 0.0, 0.7), fov=40)
    return scene


def check(result) -> None:
    m = result.metrics
    assert m["status"] == "ok", m["status"]
    assert m["mass_error"] < 1e-9, m["mass_error"]
    assert m["energy"]["kinetic"] < 50.0, "the ball should have slowed down on the ground"
