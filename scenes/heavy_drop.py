"""A 500 kg steel block dropped onto a concrete slab resting on two concrete supports breaks the slab."""
import sandbox as sb

DEFAULT_ELEMENTS = 2048
PARAMS = {"speed": "the block's speed as it meets the slab [m/s] (6.3: released 2 m above it)"}


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="heavy_drop", duration=1.0, seed=params.seed)
    scene.add_ground(friction=0.6)
    # Two supports (unbreakable, their own bodies) and a free slab lying on them: body-body contact.
    for x in (-1.1, 1.1):
        scene.add_body(sb.shapes.Box(size=(0.4, 1.0, 0.6), center=(x, 0.0, 0.3)), material=sb.materials.CONCRETE,
                       elements=max(48, params.elements // 16), fracture=None, name=f"support{x:+.0f}")
    scene.add_body(sb.shapes.Box(size=(3.0, 1.0, 0.12), center=(0.0, 0.0, 0.66)), material=sb.materials.CONCRETE,
                   elements=params.elements, name="slab",
                   fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0))
    # Released 2 m above the slab: it arrives at sqrt(2 g 2) = 6.3 m/s; started just above at that speed.
    scene.add_impactor(sb.shapes.Box(size=(0.4, 0.4, 0.4)), material=sb.materials.STEEL,
                       position=(0.0, 0.0, 0.95), velocity=(0.0, 0.0, -params.get("speed", 6.3)), name="block")
    scene.add_camera(eye=(3.6, -4.2, 2.4), target=(0.0, 0.0, 0.5), fov=40)
    return scene


def check(result) -> None:
    m = sb.check_broken(result, "the block should crack the slab")
    assert m["fragments"] >= 4, "the slab should break into pieces (plus the two supports)"
