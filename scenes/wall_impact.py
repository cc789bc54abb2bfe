"""A concrete wall anchored at its base, hit by a steel ball at 25 m/s."""
import sandbox as sb

DEFAULT_ELEMENTS = 4096
PARAMS = {"speed": "the ball's speed [m/s]", "ball_radius": "the steel ball's radius [m]",
          "material": "the wall's material (a preset name)"}


def build(params: sb.SceneParams) -> sb.Scene:
    speed, radius = params.get("speed", 25.0), params.get("ball_radius", 0.2)
    scene = sb.Scene(name="wall_impact", duration=1.5, seed=params.seed)
    scene.add_ground(friction=0.6)
    scene.add_body(sb.shapes.Box(size=(2.0, 0.25, 1.5), center=(0.0, 0.0, 0.75)),
                   material=params.get("material", sb.materials.CONCRETE), elements=params.elements,
                   pinned=lambda p: p[:, 2] < 1e-6, name="wall",
                   fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0))
    scene.add_impactor(sb.shapes.Sphere(radius=radius), material=sb.materials.STEEL,
                       position=(0.0, -2.0, 0.9), velocity=(0.0, speed, 0.0), name="ball")
    scene.add_camera(eye=(3.5, -4.5, 2.2), target=(0.0, 0.0, 0.7), fov=40)
    return scene


def check(result) -> None:
    m = sb.check_broken(result, "the ball should break the wall")
    # The ball lost forward momentum to the wall.
    p = m.get("params", {})
    speed, radius = p.get("speed", 25.0), p.get("ball_radius", 0.2)
    assert m["impactor_momentum"][1] < 0.9 * 7850 * 4 / 3 * 3.14159 * radius**3 * speed
