"""A 1.2 t steel wrecking ball on a 5 m rod swings into a concrete column and knocks its top off."""
import math

import sandbox as sb

DEFAULT_ELEMENTS = 2048
PARAMS = {"speed": "the ball's speed 15 degrees before the bottom of its swing [m/s]"}


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="wrecking_ball", duration=1.0, seed=params.seed)
    scene.add_ground(friction=0.7)
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 3.0), center=(0.0, 0.0, 1.5)), material=sb.materials.CONCRETE,
                   elements=params.elements, pinned=lambda p: p[:, 2] < 1e-6, name="column",
                   fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0),
                   # Crush only where the stress is far past the strength, with little spread: the rigid
                   # ball's stress spike would otherwise turn the whole contact zone into a cloud.
                   debris=sb.Debris(threshold=8.0, spread=0.05))
    pivot = (0.0, -0.5, 7.2)
    rod, start = 5.0, math.radians(15.0)
    # Caught 15 degrees before the bottom of its swing, moving at 6.8 m/s: it meets the column at 7 m/s,
    # sqrt(v0^2 + 2 g L (1 - cos 15)).
    position = (0.0, pivot[1] - rod * math.sin(start), pivot[2] - rod * math.cos(start))
    speed = params.get("speed", 6.76)
    velocity = (0.0, speed * math.cos(start), -speed * math.sin(start))
    scene.add_impactor(sb.shapes.Sphere(radius=0.33), material=sb.materials.STEEL, position=position,
                       velocity=velocity, pivot=pivot, name="ball")
    scene.add_camera(eye=(5.0, -3.8, 3.0), target=(0.0, -0.6, 1.8), fov=45)
    return scene


def check(result) -> None:
    sb.check_broken(result, "the ball should break the column")
