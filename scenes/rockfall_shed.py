"""Two granite boulders fall 6 m onto the roof slab of a concrete rock shed standing on four pillars."""
import sandbox as sb

DEFAULT_ELEMENTS = 2048
PARAMS = {"speed": "the boulders' speed as they meet the roof [m/s] (10.8: a 6 m fall)",
          "rock": "the boulders' material (a preset name)"}


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="rockfall_shed", duration=0.8, seed=params.seed)
    scene.add_ground(friction=0.7)
    height = 2.0
    # Four pillars anchored in the ground, a free roof slab resting on them (body-body contact).
    for x in (-1.4, 1.4):
        for y in (-0.7, 0.7):
            scene.add_body(sb.shapes.Box(size=(0.3, 0.3, height), center=(x, y, height / 2)),
                           material=sb.materials.CONCRETE, elements=max(48, params.elements // 24),
                           pinned=lambda p: p[:, 2] < 1e-6, name=f"pillar{x:+.1f}{y:+.1f}",
                           fracture=sb.Fracture(strength_spread=0.2))
    scene.add_body(sb.shapes.Box(size=(3.4, 2.0, 0.2), center=(0.0, 0.0, height + 0.1)), material=sb.materials.CONCRETE,
                   elements=params.elements, name="roof", fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0))
    # Released 6 m above the roof: sqrt(2 g 6) = 10.8 m/s at impact; started just above at that speed.
    speed, rock = params.get("speed", 10.8), params.get("rock", sb.materials.GRANITE)
    for (x, y, r) in ((-0.5, -0.2, 0.45), (0.7, 0.3, 0.35)):
        scene.add_impactor(sb.shapes.Sphere(radius=r), material=rock, position=(x, y, height + 0.2 + r + 0.05),
                           velocity=(0.0, 0.0, -speed), name="boulder")
    scene.add_camera(eye=(4.8, -5.5, 4.5), target=(0.0, 0.0, 1.2), fov=40)
    return scene


def check(result) -> None:
    sb.check_broken(result, "the boulders should crack the roof")
